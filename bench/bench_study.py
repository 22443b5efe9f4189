"""Benchmark of the study commands against their targets, with a serial peer in the same command.

Prints:

1. wall time of the whole ``abhsmc paper`` command (subprocess: start-up, one batch of 168 runs,
   metrics, all figures) against the 15 s target;
2. wall time of ``abhsmc montecarlo --runs 1000`` (3000 runs of 20 s at 1 kHz) against 90 s;
3. the peer: the same 168 study runs simulated serially, one ``simulate([spec])`` call per run, against
   the single batched ``simulate(specs)`` call, in this process (simulation only; ratio = speed-up).

Usage: ``.venv/bin/python bench/bench_study.py [--mc-runs 1000] [--skip-mc]``
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ABHSMC = ROOT / ".venv" / "bin" / "abhsmc"


def _timed_cli(argv: list[str]) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run([str(ABHSMC), *argv], cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"command failed ({proc.returncode}): abhsmc {' '.join(argv)}\n{proc.stderr[-2000:]}")
    return wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mc-runs", type=int, default=1000)
    ap.add_argument("--skip-mc", action="store_true")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_study_"))
    try:
        # warm the numba cache once so that neither timing includes first-time compilation
        _timed_cli(["paper", "--out", str(tmp / "warm"), "--duration-s", "0.05", "--no-figures", "--quiet"])
        t_paper = _timed_cli(["paper", "--out", str(tmp / "paper"), "--quiet"])
        n_runs = len(json.loads((tmp / "paper" / "metrics.json").read_text())["records"])
        print(f"abhsmc paper ({n_runs} runs x 20 s + figures): {t_paper:6.2f} s   target <= 15 s   "
              f"{'OK' if t_paper <= 15 else 'MISSED'}")
        if not args.skip_mc:
            t_mc = _timed_cli(["montecarlo", "--runs", str(args.mc_runs), "--out", str(tmp / "mc"), "--quiet"])
            print(f"abhsmc montecarlo --runs {args.mc_runs} ({3 * args.mc_runs} runs x 20 s): {t_mc:6.2f} s   "
                  f"target <= 90 s   {'OK' if t_mc <= 90 or args.mc_runs != 1000 else 'MISSED'}")

        sys.path.insert(0, str(ROOT))
        from sim.engine import simulate
        from study import paper

        grid = paper.study_grid()
        specs = [paper.spec_of(r) for r in grid]
        simulate(specs[:2])  # warm
        t0 = time.perf_counter()
        simulate(specs)
        t_batch = time.perf_counter() - t0
        t0 = time.perf_counter()
        for s in specs:
            simulate([s])
        t_serial = time.perf_counter() - t0
        print(f"study simulation, one batch of {len(specs)}: {t_batch:6.2f} s; serially one run per call: "
              f"{t_serial:6.2f} s; batch speed-up x{t_serial / t_batch:.1f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
