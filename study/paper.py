"""The paper's simulation study (§6.1, Figures 8, 9, 11–14), reproduced as one batch.

Grid: 2 trajectories (q_r1 line, q_r2 sinusoid) × 7 cases × 3 controllers × 2 plant modes × 2 law
variants = 168 runs of 20 s, all handed to :func:`sim.engine.simulate` in ONE call (the engine carries
a leading batch axis through plant and controllers).

Cases (§6.1.2): ``nominal``; ``disturbance`` (the engine's seeded wheel-torque disturbance, our
assumption for the paper's unspecified Figure 10 signal); ``mass15``/``mass25`` (true mass 15/25 kg
while every controller keeps the nominal 10 kg of Table 1); and the two mass changes together with the
disturbance, as the paper's Figures 11–14 show them.  Supplementary ``nominal_path_start``: the nominal
robot started on the path 0.2 m behind the reference (no cross-track offset), so the settling-time claim
can be checked for the literal law as well.

Initial condition (the paper gives none): the robot at rest, 0.2 m behind in x and 0.2 m aside in y of
the reference's start point, heading 0 rad — see :data:`START_OFFSET` and ``docs/paper-reproduction.md``
for the reasons.  Literal and corrected laws start from exactly the same state; the same case uses the
same disturbance seed for every controller and variant so that they face the same signal.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controller.gains import gains_type
from controller.registry import PAPER_CONTROLLER_IDS
from study import runspec
from study.metrics import run_metrics

TRAJECTORIES = ("line", "sine")
CASES = ("nominal", "disturbance", "mass15", "mass25", "mass15_disturbance", "mass25_disturbance")
#: supplementary case: nominal robot started ON the path, 0.2 m behind the reference, heading theta_r(0),
#: at rest -- no cross-track offset, so the literal law can settle too (fair test of the settling claim)
PATH_START_CASE = "nominal_path_start"
PATH_START_BEHIND_M = 0.2
ALL_CASES = CASES + (PATH_START_CASE,)
CONTROLLERS = PAPER_CONTROLLER_IDS
MODES = ("paper", "realistic")
VARIANTS = ("literal", "corrected")

#: start = reference pose at t = 0 + (dx_m, dy_m), heading theta0_rad, at rest
START_OFFSET = {"dx_m": -0.2, "dy_m": 0.2, "theta0_rad": 0.0}

#: paper figures each (trajectory, case) figure mirrors, per the paper's captions: Figs. 8 and 9 the
#: nominal line and sinusoid; Fig. 11 the system responses and Fig. 12 the tracking errors of the line
#: under mass change and disturbance, Figs. 13 and 14 the same for the sinusoid (each of our figures has
#: both the responses and the errors, one figure per mass); Fig. 10 (the disturbance) is ``fig10_disturbance``
PAPER_FIGURE = {
    ("line", "nominal"): "fig08",
    ("sine", "nominal"): "fig09",
    ("line", "mass15_disturbance"): "fig11-12",
    ("line", "mass25_disturbance"): "fig11-12",
    ("sine", "mass15_disturbance"): "fig13-14",
    ("sine", "mass25_disturbance"): "fig13-14",
}


def case_mass_kg(case: str) -> float:
    """True robot mass [kg] of a case (the nominal 10 kg of Table 1 unless ``mass15``/``mass25``)."""
    if case.startswith("mass15"):
        return 15.0
    if case.startswith("mass25"):
        return 25.0
    return 10.0


def case_disturbed(case: str) -> bool:
    """Whether the case adds the external disturbance."""
    return case.endswith("disturbance")


@dataclass(frozen=True)
class StudyRun:
    """One cell of the study grid (labels as written to ``metrics.json``)."""

    trajectory: str
    case: str
    mode: str
    controller: str
    variant: str
    seed: int
    x0: tuple[float, float, float, float, float]
    true_mass_kg: float
    disturbance: bool
    duration_s: float
    control_dt_s: float
    labels: dict[str, Any] = field(default_factory=dict)
    seed_index: int = 0


#: seed stride between the repetitions of ``--seeds N`` (larger than any offset within one grid)
SEED_STRIDE = 1000


def study_grid(duration_s: float = 20.0, seed: int = 2023, n_seeds: int = 1) -> list[StudyRun]:
    """Every run of the study, in a fixed order (seed index, trajectory, case, mode, variant, controller).

    Repetition ``k`` of ``n_seeds`` uses the seeds of repetition 0 shifted by ``k * SEED_STRIDE`` (the
    disturbance realisation and the sensor noise change; everything else stays); repetition 0 is the
    single-seed study.
    """
    if n_seeds < 1:
        raise ValueError(f"n_seeds must be at least 1, got {n_seeds}")
    return [r for k in range(n_seeds) for r in _grid_one_seed(duration_s, seed + SEED_STRIDE * k, k)]


def _grid_one_seed(duration_s: float, seed: int, seed_index: int) -> list[StudyRun]:
    runs = []
    for ti, traj in enumerate(TRAJECTORIES):
        q0 = runspec.reference_pose0(traj)
        x0 = (q0[0] + START_OFFSET["dx_m"], q0[1] + START_OFFSET["dy_m"], START_OFFSET["theta0_rad"], 0.0, 0.0)
        back = (q0[0] - PATH_START_BEHIND_M * np.cos(q0[2]), q0[1] - PATH_START_BEHIND_M * np.sin(q0[2]))
        x0_path = (float(back[0]), float(back[1]), float(q0[2]), 0.0, 0.0)
        for ci, case in enumerate(ALL_CASES):
            for mi, mode in enumerate(MODES):
                # same seed for every controller/variant of a (trajectory, case, mode): same disturbance
                run_seed = seed + 100 * ti + 10 * ci + mi
                for variant in VARIANTS:
                    for ctrl in CONTROLLERS:
                        runs.append(StudyRun(
                            trajectory=traj, case=case, mode=mode, controller=ctrl, variant=variant,
                            seed=run_seed, x0=x0_path if case == PATH_START_CASE else x0,
                            true_mass_kg=case_mass_kg(case),
                            disturbance=case_disturbed(case), duration_s=duration_s,
                            control_dt_s=runspec.default_control_dt_s(mode), seed_index=seed_index,
                        ))
    return runs


RECORD_DT_S = 0.01


def spec_of(run: StudyRun):
    """The engine RunSpec of one study cell (recorded at 100 Hz in both modes)."""
    record_every = max(1, round(RECORD_DT_S / run.control_dt_s))
    return runspec.make_spec(
        trajectory=runspec.make_trajectory(run.trajectory),
        controller_id=run.controller, variant=run.variant, gains=None,
        true_overrides={"m": run.true_mass_kg}, nominal_overrides={},
        mode=run.mode, disturbance=run.disturbance, disturbance_params={},
        x0=np.asarray(run.x0, dtype=float), duration_s=run.duration_s, plant_dt_s=0.001,
        control_dt_s=run.control_dt_s, seed=run.seed, record_every=record_every,
    )


def record_of(run: StudyRun, result) -> dict[str, Any]:
    """The ``metrics.json`` record of one finished run."""
    rec: dict[str, Any] = {
        "trajectory": run.trajectory, "case": run.case, "mode": run.mode, "controller": run.controller,
        "variant": run.variant,
    }
    rec.update(run_metrics(result.t_s, result.state, result.reference, result.torque, result.diverged))
    rec.update({"true_mass_kg": run.true_mass_kg, "disturbance": run.disturbance, "seed": run.seed,
                "seed_index": run.seed_index, "x0": list(run.x0), "duration_s": run.duration_s, "control_dt_s": run.control_dt_s})
    return rec


#: seed repetitions simulated per engine batch (bounds the recorded signals held at once: ~0.34 MB per run)
SEEDS_PER_BATCH = 4


def study_provenance(grid: list[StudyRun], base_seed: int, n_seeds: int) -> dict[str, Any]:
    """The provenance block (:mod:`study.provenance`) of a study over ``grid``."""
    from study.provenance import gain_set, provenance

    sets = [gain_set(c, None, v) for c in CONTROLLERS for v in VARIANTS]
    return provenance(sets, [r.seed for r in grid], base_seed=base_seed, n_seeds=n_seeds)


def run_study(out_dir: Path, duration_s: float = 20.0, seed: int = 2023, figures: bool = True,
              progress: Callable | None = None, log: Callable[[str], None] | None = None,
              n_seeds: int = 1) -> dict[str, Any]:
    """Run the whole grid (``n_seeds`` repetitions of it) and write metrics.json, metrics.md,
    comparison.md, study.json and the figures (of repetition 0).

    With ``n_seeds > 1`` the tables report per cell the mean over the seeds with its 95 % interval and the
    paired difference ABHSMC − BHSMC (:mod:`study.stats`); the repetitions go to the engine
    :data:`SEEDS_PER_BATCH` at a time.  Returns a summary dict (paths, run count, wall times [s]).
    """
    from sim.engine import simulate
    from study import tables

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    grid = study_grid(duration_s=duration_s, seed=seed, n_seeds=n_seeds)
    per_seed = len(grid) // n_seeds
    prov = study_provenance(grid, seed, n_seeds)  # before the runs: the tree as it was when they started
    records: list[dict[str, Any]] = []
    first_results: list = []
    t0 = time.perf_counter()
    for a in range(0, n_seeds, SEEDS_PER_BATCH):
        part = grid[a * per_seed:min(n_seeds, a + SEEDS_PER_BATCH) * per_seed]
        results = simulate([spec_of(r) for r in part], progress=progress)
        records.extend(record_of(r, res) for r, res in zip(part, results, strict=True))
        if a == 0:
            first_results = results[:per_seed]
        del results
        if log is not None:
            log(f"seeds {a + 1}-{min(n_seeds, a + SEEDS_PER_BATCH)} of {n_seeds} done, "
                f"{time.perf_counter() - t0:.1f} s")
    t_sim = time.perf_counter() - t0
    (out_dir / "metrics.json").write_text(json.dumps({"provenance": prov, "records": records}, indent=1,
                                                     allow_nan=False) + "\n", encoding="utf-8")
    seeds_text = ("" if n_seeds == 1 else
                  f" Each cell: mean over {n_seeds} seeds (disturbance and noise realisations); a metric that is "
                  f"undefined for some seeds is averaged over the others.")
    header = (
        "# Paper study metrics\n\n"
        f"{len(records)} runs of {duration_s:g} s ({t_sim:.1f} s wall). Start: reference start point "
        f"+ ({START_OFFSET['dx_m']}, {START_OFFSET['dy_m']}) m, θ0 = {START_OFFSET['theta0_rad']} rad, at rest "
        f"(case {PATH_START_CASE}: on the path {PATH_START_BEHIND_M} m behind, θ0 = θ_r(0), at rest). "
        "Settling band: max(2 % of the initial position error, 5 mm); '—' = never settled/undefined. "
        f"RBFN-SOSMC is our reconstruction of the paper's baseline [23].{seeds_text}\n\n"
    )
    (out_dir / "metrics.md").write_text(header + tables.study_markdown(mean_records(records)), encoding="utf-8")
    (out_dir / "comparison.md").write_text(comparison_markdown(records), encoding="utf-8")
    t1 = time.perf_counter()
    written: list[str] = []
    if figures:
        written = write_figures(out_dir / "figures", grid[:per_seed], first_results)
    t_fig = time.perf_counter() - t1
    if figures:
        write_index(out_dir, written, [r for r in records if r["seed_index"] == 0])
    summary = {"runs": len(records), "simulate_wall_s": t_sim, "figures_wall_s": t_fig,
               "metrics_json": str(out_dir / "metrics.json"), "metrics_md": str(out_dir / "metrics.md"),
               "figures": written, "seed": seed, "n_seeds": n_seeds, "start_offset": START_OFFSET,
               "duration_s": duration_s, "provenance": prov}
    (out_dir / "study.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    return summary


def load_records(path: Path) -> list[dict[str, Any]]:
    """The run records of a ``metrics.json`` written by :func:`run_study` (also the older bare list)."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    return doc["records"] if isinstance(doc, dict) else doc


_CELL = ("trajectory", "case", "mode", "variant", "controller")


def _cells(records: list[dict[str, Any]]) -> dict[tuple, list[dict[str, Any]]]:
    """Records per cell (trajectory, case, mode, variant, controller), in seed order."""
    cells: dict[tuple, list[dict[str, Any]]] = {}
    for r in records:
        cells.setdefault(tuple(r[k] for k in _CELL), []).append(r)
    for recs in cells.values():
        recs.sort(key=lambda r: r.get("seed_index", 0))
    return cells


def mean_records(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One record per cell: numeric metrics averaged over the seeds that define them, ``diverged`` true if
    any seed diverged (the records themselves for a single seed)."""
    cells = _cells(records)
    if all(len(v) == 1 for v in cells.values()):
        return [v[0] for v in cells.values()]
    out = []
    for recs in cells.values():
        m = dict(recs[0])
        for key, val in recs[0].items():
            if key in _CELL or key in ("seed", "seed_index", "x0") or isinstance(val, (str, list, dict)):
                continue
            if key == "diverged" or isinstance(val, bool):
                m[key] = any(bool(r[key]) for r in recs)
                continue
            vals = [r.get(key) for r in recs if isinstance(r.get(key), (int, float))]
            m[key] = sum(vals) / len(vals) if vals else None
        m["n_seeds"] = len(recs)
        out.append(m)
    return out


def comparison_markdown(records: list[dict[str, Any]]) -> str:
    """Compact tables for the paper's claims (pasted into docs/paper-reproduction.md).

    1. settling time, nominal robot: the paper reports 1.8 s (ABHSMC) and 4 s (RBFN-SOSMC) on the line;
    2. per mode and law variant, per (trajectory, case): each controller's settling time, RMS position
       error after settling and final position error, and the paired differences ABHSMC − BHSMC.

    Over several seeds every cell is ``mean [95 % interval]`` (:mod:`study.stats`), with ``(k/N)`` when
    only k of the N seeds define the metric (e.g. settled); a single seed gives the value alone.
    """
    from study.stats import fmt_ci, mean_ci, paired_difference
    from study.tables import markdown_table

    cells = _cells(records)
    n_seeds = max((len(v) for v in cells.values()), default=1)

    def col(traj, case, mode, variant, ctrl, key):
        recs = cells.get((traj, case, mode, variant, ctrl), [])
        return [None if r["diverged"] else r[key] for r in recs], recs

    def stat(traj, case, mode, variant, ctrl, key, spec, unit=""):
        vals, recs = col(traj, case, mode, variant, ctrl, key)
        if not recs:
            return "?"
        n_div = sum(bool(r["diverged"]) for r in recs)
        if n_div == len(recs):
            return "diverged"
        text = fmt_ci(mean_ci(vals), spec, total=len(recs) if len(recs) > 1 else None)
        if unit and text != "—" and not text.startswith("—"):
            text = text.replace(" [", f"{unit} [", 1) if "[" in text else text + unit
        return text + (f", {n_div} diverged" if n_div else "")

    def diff(traj, case, mode, variant, key, spec):
        a, _ = col(traj, case, mode, variant, "abhsmc", key)
        b, _ = col(traj, case, mode, variant, "bhsmc", key)
        if not a or len(a) != len(b):
            return "?"
        return fmt_ci(paired_difference(a, b), spec, total=len(a) if len(a) > 1 else None)

    seeds_note = ("" if n_seeds == 1 else
                  f" — mean [95 % interval] over {n_seeds} seeds; (k/{n_seeds}): only k seeds settled")
    parts = []
    rows = []
    starts = {"nominal": "offset (−0.2, +0.2) m, θ0 = 0", PATH_START_CASE: f"on path, {PATH_START_BEHIND_M} m behind"}
    for traj in TRAJECTORIES:
        for case, start in starts.items():
            for mode in MODES:
                for variant in VARIANTS:
                    rows.append([traj, start, mode, variant]
                                + [stat(traj, case, mode, variant, c, "settling_time_s", "{:.2f}") for c in CONTROLLERS]
                                + [diff(traj, case, mode, variant, "settling_time_s", "{:+.2f}")])
    parts.append("#### Settling time [s], nominal robot (the paper, line: ABHSMC 1.8 s, RBFN-SOSMC 4 s)"
                 + seeds_note + "\n\n"
                 + markdown_table(rows, ["trajectory", "start", "mode", "variant", "ABHSMC", "BHSMC",
                                         "RBFN-SOSMC (rec.)", "ABHSMC − BHSMC"]))
    for mode in MODES:
        for variant in VARIANTS:
            rows = []
            for traj in TRAJECTORIES:
                for case in ALL_CASES:
                    row = [traj, case]
                    for c in CONTROLLERS:
                        row.append(f"{stat(traj, case, mode, variant, c, 'settling_time_s', '{:.2f}', ' s')} / "
                                   f"{stat(traj, case, mode, variant, c, 'rms_position_after_settling_m', '{:.1e}')} / "
                                   f"{stat(traj, case, mode, variant, c, 'final_position_error_m', '{:.1e}')}")
                    row.append(f"{diff(traj, case, mode, variant, 'settling_time_s', '{:+.2f}')} / "
                               f"{diff(traj, case, mode, variant, 'final_position_error_m', '{:+.1e}')}")
                    rows.append(row)
            parts.append(f"#### {mode} mode, {variant} law: settling [s] / RMS position error after settling [m] / "
                         "final position error [m]" + seeds_note + "\n\n"
                         + markdown_table(rows, ["trajectory", "case", "ABHSMC", "BHSMC", "RBFN-SOSMC (rec.)",
                                                 "ABHSMC − BHSMC: settling [s] / final error [m]"]))
    return "\n\n".join(parts) + "\n"


def write_figures(fig_dir: Path, grid: list[StudyRun], results: list) -> list[str]:
    """One tracking figure and one RBF figure per (trajectory, case); returns the written paths."""
    from study import figures

    by_key: dict[tuple[str, str], list] = {}
    for run, res in zip(grid, results, strict=True):
        estimates = "n_neurons" in gains_type(run.controller).model_fields  # a law with an RBF estimator
        view = figures.RunView(run.controller, run.mode, run.variant, np.asarray(res.t_s), np.asarray(res.state),
                               np.asarray(res.reference),
                               None if res.f_true is None else np.asarray(res.f_true),
                               None if res.f_hat is None or not estimates else np.asarray(res.f_hat),
                               None if not estimates else np.asarray(res.rbf_param_norm))
        by_key.setdefault((run.trajectory, run.case), []).append(view)
    written = []
    for (traj, case), views in by_key.items():
        fig_id = PAPER_FIGURE.get((traj, case), "extra")
        name = f"{fig_id}_{traj}_{case}"
        mirrors = {"fig08": "Fig. 8", "fig09": "Fig. 9", "fig11-12": "Figs. 11 (responses) and 12 (errors)",
                   "fig13-14": "Figs. 13 (responses) and 14 (errors)"}.get(fig_id, fig_id)
        title = (f"{traj} trajectory, case {case} (true m = {case_mass_kg(case):g} kg"
                 f"{', disturbed' if case_disturbed(case) else ''}); mirrors the paper's {mirrors}"
                 if fig_id != "extra" else f"{traj} trajectory, case {case}")
        written.append(str(figures.write_html(figures.tracking_figure(views, title), fig_dir / f"{name}.html")))
        rbf_views = [v for v in views if v.f_hat is not None]
        if rbf_views:
            written.append(str(figures.write_html(
                figures.rbf_figure(rbf_views, f"RBF estimates vs true f — {traj}, {case}"),
                fig_dir / f"rbf_{traj}_{case}.html")))
    disturbed = [r for r in grid if r.disturbance]
    if disturbed:
        written.append(str(figures.write_html(disturbance_figure(disturbed[0]), fig_dir / "fig10_disturbance.html")))
    return written


def disturbance_figure(run: StudyRun) -> dict:
    """Fig. 10 analogue: the external disturbance torque on each wheel [N m] of ``run``'s seed over the run,
    and its first second (our signal, :mod:`sim.disturbance`; the paper gives only its plot)."""
    from plotly.subplots import make_subplots

    dist = spec_of(run).disturbance
    t = np.arange(int(round(run.duration_s * 1000)) + 1) / 1000.0
    d = np.asarray(dist.torque(t))
    fig = make_subplots(rows=2, cols=1, subplot_titles=(f"disturbance torque [N m], {run.duration_s:g} s",
                                                        "first second"), vertical_spacing=0.12)
    for row, keep in ((1, slice(None)), (2, t <= 1.0)):
        for j, (name, color) in enumerate((("right wheel", "#d62728"), ("left wheel", "#1f77b4"))):
            fig.add_scatter(x=t[keep], y=d[keep, j], name=name, line={"color": color, "width": 1},
                            showlegend=row == 1, row=row, col=1)
    fig.update_xaxes(title_text="t [s]", row=2, col=1)
    fig.update_layout(title={"text": f"Fig. 10 analogue: the disturbance (seed {run.seed}; tones at 2, 5, 9 Hz "
                                      "+ band-limited 5-30 Hz noise)"}, height=700, template="plotly_white")
    return fig.to_plotly_json()


def write_index(out_dir: Path, figure_paths: list[str], records: list[dict[str, Any]]) -> Path:
    """``DIR/index.html``: links to every figure and the comparison tables (offline, no script)."""
    import html

    from study.tables import fmt

    links = []
    for p in sorted(figure_paths, key=lambda q: (Path(q).name.startswith("rbf"), Path(q).name)):
        rel = Path(p).relative_to(out_dir).as_posix()
        links.append(f'<li><a href="{html.escape(rel)}">{html.escape(Path(p).stem)}</a></li>')
    head = ["trajectory", "case", "mode", "variant", "controller", "settling [s]", "RMS after settling [m]",
            "final error [m]", "peak torque [N·m]", "diverged"]
    rows = []
    for r in records:
        cells = [r["trajectory"], r["case"], r["mode"], r["variant"], r["controller"],
                 fmt(r["settling_time_s"], "{:.2f}"), fmt(r["rms_position_after_settling_m"], "{:.2e}"),
                 fmt(r["final_position_error_m"], "{:.2e}"), fmt(r["peak_torque_nm"], "{:.2f}"),
                 fmt(r["diverged"], "{}")]
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>")
    doc = (
        "<!doctype html><html><head><meta charset='utf-8'><title>ABHSMC paper study</title><style>"
        "body{font-family:sans-serif;margin:2em}td,th{padding:2px 8px;border-bottom:1px solid #ddd}"
        "</style></head><body><h1>The paper's simulation study, reproduced</h1>"
        f"<p>{len(records)} runs; metrics in <a href='metrics.json'>metrics.json</a> / "
        "<a href='metrics.md'>metrics.md</a>; analysis in docs/paper-reproduction.md.</p>"
        "<h2>Figures</h2><ul>" + "".join(links) + "</ul><h2>Runs</h2><table><tr>"
        + "".join(f"<th>{h}</th>" for h in head) + "</tr>" + "".join(rows) + "</table></body></html>\n"
    )
    path = out_dir / "index.html"
    path.write_text(doc, encoding="utf-8")
    return path
