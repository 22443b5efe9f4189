"""``abhsmc paper --out DIR``: reproduce the paper's simulation study (metrics table + figures)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from abhsmc.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out/paper"),
                        help="output directory for metrics.json, metrics.md and figures/ (default: out/paper)")
    parser.add_argument("--duration-s", type=float, default=20.0,
                        help="length of every run [s] (the paper: 20)")
    parser.add_argument("--seed", type=int, default=2023, help="base seed of disturbances and sensor noise")
    parser.add_argument("--seeds", type=int, default=1, metavar="N",
                        help="run every case over N seeds (disturbance and noise realisations) and report per cell "
                             "the mean with its 95 %% interval and the paired difference ABHSMC − BHSMC (default 1)")
    parser.add_argument("--no-figures", action="store_true", help="write only metrics.json and metrics.md")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.duration_s) and 0 < args.duration_s <= 3600):
        raise UserError(f"--duration-s must be in (0, 3600] seconds, got {args.duration_s}")
    if not 1 <= args.seeds <= 1000:
        raise UserError(f"--seeds must be a whole number in [1, 1000], got {args.seeds}")
    from abhsmc.commands._output import ensure_output_dir

    out = ensure_output_dir(Path(args.out))  # before the study runs: an unwritable --out fails at once
    from study.paper import run_study
    from study.progress import tqdm_progress

    t0 = time.perf_counter()
    with tqdm_progress("paper study", disable=args.quiet) as progress:
        summary = run_study(out, duration_s=args.duration_s, seed=args.seed, figures=not args.no_figures,
                            progress=progress, n_seeds=args.seeds)
    wall = time.perf_counter() - t0
    from study.paper import SEEDS_PER_BATCH

    batches = -(-args.seeds // SEEDS_PER_BATCH)
    print(f"{summary['runs']} runs simulated in {summary['simulate_wall_s']:.1f} s "
          f"({'one batch' if batches == 1 else f'{batches} batches of up to {SEEDS_PER_BATCH} seeds'}); "
          f"figures {summary['figures_wall_s']:.1f} s; total {wall:.1f} s")
    print(f"wrote {summary['metrics_json']}, {summary['metrics_md']}"
          + (f", {len(summary['figures'])} figures in {out / 'figures'}; open {out / 'index.html'}"
             if summary["figures"] else ""))
    sys.stdout.flush()
    return 0
