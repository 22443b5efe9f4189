"""``abhsmc montecarlo --runs N`` or ``--spec SPEC.yaml``: randomised robustness study of the controllers.

See :mod:`study.montecarlo` for the distributions, the spec file and the definition of success.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from abhsmc.errors import UserError

#: options a spec file replaces, with their defaults
_SPEC_OPTIONS = {"runs": 1000, "seed": 0, "trajectory": "line", "mode": "paper", "variant": "corrected",
                 "duration_s": 20.0}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--spec", type=Path, default=None,
                        help="YAML file of the study: runs, seed, distributions, controllers (with gains), "
                             "trajectories, success (see study/montecarlo.py); replaces the options below")
    parser.add_argument("--runs", type=int, default=None, help="random samples (each run by all controllers); 1000")
    parser.add_argument("--seed", type=int, default=None, help="seed of the draws (sample i uses [seed, i]); 0")
    parser.add_argument("--out", type=Path, default=None, help="directory for montecarlo.json (summary + runs)")
    parser.add_argument("--trajectory", choices=("line", "sine", "lemniscate"), default=None, help="reference; line")
    parser.add_argument("--mode", choices=("paper", "realistic"), default=None, help="plant mode; paper")
    parser.add_argument("--variant", choices=("literal", "corrected"), default=None, help="law variant; corrected")
    parser.add_argument("--duration-s", type=float, default=None, help="length of each run [s]; 20")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                        help="send chunks of the samples to this running Dask scheduler")
    parser.add_argument("--workers", type=int, default=None,
                        help="start a local Dask cluster of N worker processes for the study")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _spec(args: argparse.Namespace):
    from study import montecarlo as mc

    given = [k for k in _SPEC_OPTIONS if getattr(args, k) is not None]
    if args.spec is not None:
        if given:
            opts = ", ".join("--" + k.replace("_", "-") for k in given)
            raise UserError(f"{opts}: set by the spec file {args.spec}; change it there, or leave out --spec")
        return mc.load_spec(args.spec)
    v = {k: (getattr(args, k) if getattr(args, k) is not None else d) for k, d in _SPEC_OPTIONS.items()}
    if v["runs"] < 1:
        raise UserError(f"--runs must be at least 1, got {v['runs']}")
    if v["seed"] < 0:
        raise UserError(f"--seed must be >= 0, got {v['seed']}")
    if not (math.isfinite(v["duration_s"]) and 0 < v["duration_s"] <= 3600):
        raise UserError(f"--duration-s must be in (0, 3600] seconds, got {v['duration_s']}")
    return mc.MonteCarloSpec(runs=v["runs"], seed=v["seed"], trajectories=[v["trajectory"]], mode=v["mode"],
                             variant=v["variant"], duration_s=v["duration_s"])


def run(args: argparse.Namespace) -> int:
    from abhsmc.commands._cluster import check_cluster_options

    check_cluster_options(args)
    spec = _spec(args)
    if args.out is not None:
        from abhsmc.commands._output import ensure_output_dir

        ensure_output_dir(args.out)  # before the runs: an unwritable --out fails at once
    from study import montecarlo as mc
    from study.progress import tqdm_progress

    n_c, n_t = len(spec.controllers), len(spec.trajectories)
    t0 = time.perf_counter()
    with tqdm_progress(f"monte carlo ({spec.runs} x {n_c * n_t} runs)", disable=args.quiet) as progress:
        records = mc.run_montecarlo_spec(spec, progress=progress, scheduler=args.scheduler, workers=args.workers)
    t_sim = time.perf_counter() - t0
    summary = mc.summarize(records, mass_bins_kg=tuple(spec.mass_bins_kg))
    from study.provenance import gain_set, provenance
    from study.stats import monte_carlo_paired, paired_table

    differences = monte_carlo_paired(records)
    prov = provenance([gain_set(c.id, c.gains, spec.variant) for c in spec.controller_list()],
                      [r["seed"] for r in records], base_seed=spec.seed)
    refs = [label for label, _ in spec.trajectory_list()]
    names = [c.name for c in spec.controller_list()]
    paired = None if spec.paired_baseline is None else mc.paired_summary(records, spec.paired_baseline, names,
                                                                          seed=spec.seed)
    # results go to disk before anything is printed: a closed stdout (`| head`) must not lose them
    path = None
    if args.out is not None:
        d = spec.distributions
        settings = {"runs": spec.runs, "seed": spec.seed, "trajectory": ",".join(refs), "mode": spec.mode,
                    "variant": spec.variant, "duration_s": spec.duration_s,
                    "success_tol_m": spec.success.tol_m, "success_window_s": spec.window_s,
                    "spec": spec.model_dump(mode="json")}
        if args.spec is None:  # the default distributions, as the study has always reported them
            settings.update({"mass_range_kg": d.mass_kg.uniform,
                             "disturbance_scale_range": d.disturbance_scale.uniform,
                             "offset_xy_m": d.dx_m.uniform[1], "offset_theta_rad": d.dtheta_rad.uniform[1]})
        doc = {"settings": settings, "wall_s": t_sim, "summary": summary, "paired": differences,
               "provenance": prov, "runs": records}
        if paired is not None:
            doc["paired_ratio"] = {"baseline": spec.paired_baseline, "by_reference": paired}
            (args.out / "paired.md").write_text(mc.paired_table(paired, spec.paired_baseline) + "\n", encoding="utf-8")
        path = args.out / "montecarlo.json"
        path.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    print(f"Monte Carlo: {spec.runs} samples x {n_c} controllers x {n_t} reference(s) ({', '.join(refs)}), "
          f"{spec.mode} mode, {spec.variant} law, {spec.duration_s:g} s each; {t_sim:.1f} s wall")
    print(f"success = not diverged and position error < {100 * spec.success.tol_m:g} cm over the final "
          f"{spec.window_s:g} s" + ("" if args.spec is not None else
                                   f"; m ~ U{mc.MASS_RANGE_KG} kg, disturbance scale ~ U{mc.DISTURBANCE_SCALE_RANGE}, "
                                   f"offsets ±{mc.OFFSET_XY_M} m, ±{math.degrees(mc.OFFSET_THETA_RAD):.0f}°"))
    print(mc.summary_table(summary))
    if differences:
        print("\npaired differences A − B on the same draws (mean [95 % interval]):\n")
        print(paired_table(differences))
    if paired is not None:
        print(f"\npaired on the same samples, ratios to {spec.paired_baseline}:\n")
        print(mc.paired_table(paired, spec.paired_baseline))
    if any(c.id == "rbfn_sosmc" for c in spec.controller_list()):
        print("rbfn_sosmc = RBFN-SOSMC, our reconstruction of the paper's baseline [23] (docs/controllers.md)")
    if path is not None:
        print(f"wrote {path}")
    return 0
