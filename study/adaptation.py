"""What the lumped adaptation buys: the paired Monte Carlo of the uncertain and of the nominal robot, and the
network's estimate of the lumped terms against the truth.

``python -m study.adaptation --out out/adaptation`` runs

* the Monte Carlo of ``examples/montecarlo/uncertain.yaml`` (what a 10 kg robot's controller does not know)
  and of ``examples/montecarlo/nominal_realistic.yaml`` (the robot it is designed for), every controller on
  the same draws, with the paired comparison against BHSMC (:func:`study.montecarlo.paired_summary`);
* the estimation runs (:func:`estimation_runs`): ABHSMC ``adaptation: lumped``, with and without the
  input-gain adaptation, on the paper's sinusoid in realistic mode with the 25 kg robot, and the normalised
  RMS error of the estimates after 5 s (:func:`estimation_nrmse`), with one figure of Δ̂ against Δ per case;

and writes ``adaptation.md`` (the tables of docs/paper-reproduction.md, "What the adaptation buys"),
``adaptation.json`` (settings, summaries, run records) and ``figures/lumped_*.html``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

#: the specs of the two Monte Carlo studies, relative to the repository root
SPECS = {"uncertain": Path("examples/montecarlo/uncertain.yaml"),
         "nominal": Path("examples/montecarlo/nominal_realistic.yaml")}
#: time [s] after which the estimation error is measured
ESTIMATION_FROM_S = 5.0
#: the estimation cases: label -> (true mass [kg], friction scale, disturbance scale)
ESTIMATION_CASES = {"sine_mass25": (25.0, 1.0, 0.0), "sine_mass25_friction5": (25.0, 5.0, 0.0),
                    "sine_mass25_disturbance": (25.0, 1.0, 1.0)}
#: the estimating laws: label -> ABHSMC gains
ESTIMATORS = {"lumped": {"adaptation": "lumped"}, "lumped_b2": {"adaptation": "lumped", "gamma_b2": 2.0}}


def estimation_nrmse(t_s: np.ndarray, delta_hat: np.ndarray, delta_true: np.ndarray,
                     from_s: float = ESTIMATION_FROM_S, average_s: float = 0.0) -> list[float]:
    """Normalised RMS estimation error ``rms(delta_hat - delta) / rms(delta)`` of each column over
    ``t >= from_s`` (samples with a non-finite truth, the last record, left out).

    ``average_s`` > 0 first averages both over a sliding window of that length (a centred moving average of
    the samples): the error of the estimate against the slowly varying part of the truth. 0: the raw truth.
    """
    t = np.asarray(t_s, dtype=float)
    dh = np.asarray(delta_hat, dtype=float)
    dt_ = np.asarray(delta_true, dtype=float)
    ok = np.isfinite(dt_).all(axis=1) & np.isfinite(dh).all(axis=1)
    dh, dt_, t = dh[ok], dt_[ok], t[ok]
    if average_s > 0 and t.size > 1:
        n = max(1, int(round(average_s / (t[1] - t[0]))))
        k = np.ones(n) / n
        dh = np.column_stack([np.convolve(dh[:, i], k, mode="same") for i in range(dh.shape[1])])
        dt_ = np.column_stack([np.convolve(dt_[:, i], k, mode="same") for i in range(dt_.shape[1])])
    sel = t >= from_s
    out = []
    for i in range(dh.shape[1]):
        den = math.sqrt(float(np.mean(dt_[sel, i] ** 2)))
        out.append(math.sqrt(float(np.mean((dh[sel, i] - dt_[sel, i]) ** 2))) / den if den > 0 else math.nan)
    return out


def estimation_runs(duration_s: float = 20.0, seed: int = 2023):
    """Simulate the estimation cases: ``[(case, estimator, RunSpec, SimResult), ...]`` (realistic mode, the
    paper's sinusoid and start, the controller's nominal 10 kg robot)."""
    import dataclasses

    from sim.disturbance import DisturbanceSpec
    from sim.dynamics import RobotParams
    from sim.engine import RunSpec, simulate
    from sim.trajectories import SineTrajectory

    base = RobotParams()
    specs = []
    for case, (mass, fric, dist) in ESTIMATION_CASES.items():
        tp = dataclasses.replace(base, viscous_nm_s_rad=fric * base.viscous_nm_s_rad,
                                 coulomb_nm=fric * base.coulomb_nm).with_mass(mass)
        for est, gains in ESTIMATORS.items():
            specs.append((case, est, RunSpec(
                "abhsmc", "corrected", gains=gains, true_params=tp, mode="realistic",
                disturbance=DisturbanceSpec(seed=seed, scale=dist) if dist > 0 else None,
                x0=np.array([0.8, 1.2, 0.0, 0.0, 0.0]), trajectory=SineTrajectory(), duration_s=duration_s,
                control_dt_s=0.01, seed=seed, record_every=1)))
    results = simulate([sp for *_, sp in specs])
    return [(c, e, sp, r) for (c, e, sp), r in zip(specs, results, strict=True)]


def estimation_table(rows: list[dict[str, Any]]) -> str:
    from study.tables import markdown_table

    body = [[r["case"], r["estimator"], f"{r['nrmse'][0]:.2f}", f"{r['nrmse'][1]:.2f}",
             f"{r['nrmse_avg'][0]:.2f}", f"{r['nrmse_avg'][1]:.2f}", f"{1e3 * r['final_window_rms_m']:.2f}",
             f"{r['control_effort']:.1f}"] for r in rows]
    return markdown_table(body, ["case", "law", "NRMSE Δv", "NRMSE Δω", "NRMSE Δv (0.25 s avg.)",
                                 "NRMSE Δω (0.25 s avg.)", "final-window RMS [mm]", "effort [N²m²s]"])


def run(out_dir: Path, runs: int | None = None, root: Path | None = None, quiet: bool = False) -> dict[str, Any]:
    """Run everything of the module docstring into ``out_dir``; returns the document of ``adaptation.json``."""
    from study import figures
    from study import montecarlo as mc
    from study.metrics import run_metrics

    root = root or Path(__file__).resolve().parent.parent
    out_dir = Path(out_dir)
    (out_dir / "figures").mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {"studies": {}}
    md = ["# What the adaptation buys\n"]
    for name, rel in SPECS.items():
        spec = mc.load_spec(root / rel)
        if runs is not None:
            spec = spec.model_copy(update={"runs": int(runs)})
        t0 = time.perf_counter()
        records = mc.run_montecarlo_spec(spec)
        wall = time.perf_counter() - t0
        names = [c.name for c in spec.controller_list()]
        paired = mc.paired_summary(records, spec.paired_baseline, names, seed=spec.seed)
        doc["studies"][name] = {"spec": str(rel), "runs": spec.runs, "wall_s": wall, "paired": paired,
                                "records": records}
        md.append(f"## {name}: `{rel}`, {spec.runs} paired draws, {spec.mode} mode ({wall:.0f} s wall)\n")
        md.append(mc.paired_table(paired, spec.paired_baseline) + "\n")
        if not quiet:
            print(f"{name}: {spec.runs} draws in {wall:.0f} s", flush=True)
    rows = []
    est_runs = estimation_runs()
    for case, est, _sp, res in est_runs:
        m = run_metrics(res.t_s, res.state, res.reference, res.torque, res.diverged, control=res.control)
        rows.append({"case": case, "estimator": est, "nrmse": estimation_nrmse(res.t_s, res.delta_hat, res.delta_true),
                     "nrmse_avg": estimation_nrmse(res.t_s, res.delta_hat, res.delta_true, average_s=0.25),
                     "final_window_rms_m": m["final_window_rms_m"], "control_effort": m["control_effort"]})
    for case in ESTIMATION_CASES:
        sel = [(e, r) for c, e, _, r in est_runs if c == case]
        fig = figures.lumped_figure(sel[0][1].t_s, [(e, r.delta_hat, r.delta_true) for e, r in sel],
                                    f"ABHSMC lumped adaptation: estimated vs true lumped terms — {case}")
        figures.write_html(fig, out_dir / "figures" / f"lumped_{case}.html")
    doc["estimation"] = rows
    md.append(f"## Estimation of the lumped terms (sinusoid, realistic mode, NRMSE over t >= {ESTIMATION_FROM_S:g} s)\n")
    md.append(estimation_table(rows) + "\n")
    (out_dir / "adaptation.md").write_text("\n".join(md), encoding="utf-8")
    (out_dir / "adaptation.json").write_text(json.dumps(doc, indent=1, allow_nan=False, default=_none) + "\n",
                                             encoding="utf-8")
    return doc


def _none(x):  # pragma: no cover - json fallback
    return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m study.adaptation", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("out/adaptation"), help="output directory; out/adaptation")
    p.add_argument("--runs", type=int, default=None, help="draws of each Monte Carlo (the specs' 200 by default)")
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args(argv)
    if a.runs is not None and a.runs < 1:
        p.error(f"--runs must be at least 1, got {a.runs}")
    run(a.out, a.runs, quiet=a.quiet)
    print(f"wrote {a.out / 'adaptation.md'}, {a.out / 'adaptation.json'} and {a.out / 'figures'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
