"""The navigation step loop's CPU, against another checkout of the project, and whether both navigate alike.

Each world (``examples/worlds/<name>.yaml``) is run headless by ``nav.navsim.run_navigation`` in a fresh
process of this tree and, with ``--other TREE``, of another checkout (an older commit, say:
``git worktree add /tmp/before <commit>``), alternately for ``--rounds`` rounds. In each process a short
warm-up run comes first (numba compiles or loads its kernels there), then the timed run: CPU seconds of
``run_navigation`` (``time.process_time``; imports, kernel loading and the warm-up left out, so other
processes on a shared machine move it less than wall time).

Printed per world: this tree's and the other's CPU per round, the ratio of their medians (this / other;
below 1 = this tree faster) and whether the two trees' metrics agree. They must agree byte for byte, but
for ``scan_match_hz`` (a wall-clock rate): a change that only makes the loop faster changes nothing else.

    .venv/bin/python bench/bench_nav.py --other /tmp/before [--worlds paper_experiment,willow_office] [--rounds 3]
    .venv/bin/python bench/bench_nav.py                     # this tree alone: its CPU per world
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: what one process runs: argv = world path; prints {"cpu_s": ..., "metrics": ...} as the last line
CHILD = """
import json, sys, time
from nav.navsim import run_navigation
world = sys.argv[1]
run_navigation(world, max_time_s=1.0)  # numba compiles or loads its kernels here
t0 = time.process_time()
res = run_navigation(world)
cpu = time.process_time() - t0
print(json.dumps({"cpu_s": cpu, "metrics": res.metrics}, default=str))
"""

#: metrics that measure the machine (wall-clock rates), not the navigation
WALL_CLOCK_METRICS = ("scan_match_hz",)

DEFAULT_WORLDS = ("paper_experiment", "moving_obstacles", "narrow_corridor", "willow_office")


def run_once(tree: Path, world: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    path = tree / "examples" / "worlds" / f"{world}.yaml"
    out = subprocess.run([sys.executable, "-c", CHILD, str(path)], cwd=tree, env=env, capture_output=True,
                         text=True, timeout=1800, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{world} in {tree} failed:\n{out.stderr[-2000:]}")
    result = json.loads(out.stdout.strip().splitlines()[-1])
    for k in WALL_CLOCK_METRICS:
        result["metrics"].pop(k, None)
    # compared as text: NaN (a metric of a run that never moved) equals itself there, not as a float
    result["metrics"] = {k: json.dumps(v, sort_keys=True) for k, v in result["metrics"].items()}
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--other", type=Path, default=None, help="another checkout of the project to compare with")
    ap.add_argument("--worlds", default=",".join(DEFAULT_WORLDS),
                    help="comma-separated names of examples/worlds/*.yaml (default: %(default)s)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds per world (default: %(default)s)")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")
    trees = [("this", ROOT)]
    if args.other is not None:
        other = args.other.resolve()
        if not (other / "nav" / "navsim.py").is_file():
            ap.error(f"--other {args.other}: not a checkout of this project (no nav/navsim.py there)")
        trees.append(("other", other))
    worlds = [w.strip() for w in args.worlds.split(",") if w.strip()]
    for w in worlds:
        for _, tree in trees:
            if not (tree / "examples" / "worlds" / f"{w}.yaml").is_file():
                ap.error(f"--worlds: no examples/worlds/{w}.yaml in {tree}")
    print(f"navigation step loop, CPU seconds of run_navigation per run ({args.rounds} rounds, alternating)")
    header = f"{'world':<28} {'this [s]':<24}"
    if len(trees) == 2:
        header += f" {'other [s]':<24} {'this/other':>10}  metrics"
    print(header)
    exit_code = 0
    for w in worlds:
        cpu: dict[str, list[float]] = {name: [] for name, _ in trees}
        metrics: dict[str, dict] = {}
        for r in range(args.rounds):
            for name, tree in (trees if r % 2 == 0 else trees[::-1]):
                print(f"  {w}: round {r + 1}/{args.rounds}, {name} tree…", file=sys.stderr, flush=True)
                res = run_once(tree, w)
                cpu[name].append(res["cpu_s"])
                metrics.setdefault(name, res["metrics"])
                if res["metrics"] != metrics[name]:
                    print(f"  {w}: the {name} tree's metrics differ from run to run", file=sys.stderr)
                    exit_code = 1
        line = f"{w:<28} {' '.join(f'{c:.2f}' for c in cpu['this']):<24}"
        if len(trees) == 2:
            ratio = statistics.median(cpu["this"]) / statistics.median(cpu["other"])
            same = metrics["this"] == metrics["other"]
            exit_code |= 0 if same else 1
            line += f" {' '.join(f'{c:.2f}' for c in cpu['other']):<24} {ratio:>10.2f}  {'same' if same else 'DIFFER'}"
            if not same:
                diff = sorted(k for k in set(metrics["this"]) | set(metrics["other"])
                              if metrics["this"].get(k) != metrics["other"].get(k))
                line += f" ({', '.join(diff[:6])}{'…' if len(diff) > 6 else ''})"
        print(line, flush=True)
    return exit_code


if __name__ == "__main__":
    sys.exit(main())
