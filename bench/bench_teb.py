"""TEB local-planner cycle time: ours (numba kernels + banded-Cholesky LM) vs scipy least_squares.

Run::

    .venv/bin/python bench/bench_teb.py [--episodes 2] [--cycles 30] [--no-dense]

Scenario (targets: median <= 25 ms, p95 <= 50 ms per cycle): a straight global path, the
local goal ~4 m ahead (bands of ~40 poses at dt_ref 0.3 s), 30 point obstacles — a blocking
cluster of 15 points across the path 2 m ahead plus 15 scattered points beside the corridor
— so both homotopy classes (left and right of the cluster) are optimised every cycle. The
robot follows the selected plan at 10 Hz (it advances to the reference at t = 0.1 s), so
every cycle after the first of an episode is warm-started. Timed: ``compute_trajectory`` (local
goal, warm start, exploration, both optimisations, selection, trajectory) per cycle, wall
clock (median, p95) and thread CPU time (median; insensitive to other processes on a shared
machine), first (cold) cycles of an episode reported apart.

Peers, same planner code, same scenario, only the inner solver replaced (each call: at most
``no_inner_iterations`` evaluations, ΔT >= min_dt as bounds):

* ``least_squares(method="trf", jac="2-point")`` — dense finite-difference Jacobian (slow:
  run on the first ``--dense-cycles`` cycles of one episode only);
* ``least_squares(method="trf", jac=<our analytic sparse Jacobian>, tr_solver="lsmr")``.

Ratios are peer / ours (higher = ours faster).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
from scipy.optimize import least_squares
from tqdm import tqdm

from common.angles import wrap_angle
from planner.teb import TebConfig, TebLocalPlanner, TrajectorySampler
from planner.teb.solver import SolveInfo
from planner.types import Path


def _scenario(seed: int):
    rng = np.random.default_rng(seed)
    xs = np.arange(0.0, 10.0 + 1e-9, 0.05)
    path = Path(np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)]))
    cluster = np.column_stack([np.full(15, 2.0) + rng.normal(0, 0.05, 15), np.linspace(-0.25, 0.3, 15)])
    side = np.column_stack([rng.uniform(0.5, 5.0, 15), rng.choice([-1.0, 1.0], 15) * rng.uniform(1.3, 2.0, 15)])
    return path, np.vstack([cluster, side])


def _ls_solver(jac_mode: str):
    def solve(problem, z, *, max_iterations, lam0, rel_cost_tol, min_dt):
        del lam0
        n = (len(z) + 1) // 4
        lo = np.full(4 * n - 7, -np.inf)
        lo[0::4] = min_dt  # free vector starts with ΔT_0, then (x, y, θ, ΔT) per interior pose
        x0 = np.maximum(z[3: 4 * n - 4], lo)

        def full(x):
            zz = z.copy()
            zz[3: 4 * n - 4] = x
            return zz

        def fun(x):
            return problem.evaluate(full(x))[0]

        def jac(x):
            return problem.evaluate(full(x))[1]

        r0 = fun(x0)
        kw = {"jac": "2-point"} if jac_mode == "dense" else {"jac": jac, "tr_solver": "lsmr"}
        res = least_squares(fun, x0, bounds=(lo, np.inf), method="trf", max_nfev=max_iterations,
                            ftol=rel_cost_tol, **kw)
        zz = full(res.x)
        return zz, SolveInfo(int(res.nfev), float(r0 @ r0), float(2 * res.cost)), 1e-3

    return solve


def run(label: str, inner_solver, episodes: int, cycles: int, cfg: TebConfig):
    warm, cold, poses, ncand, cpu = [], [], [], [], []
    bar = tqdm(total=episodes * cycles, desc=label, file=sys.stderr, leave=False)
    for ep in range(episodes):
        path, pts = _scenario(ep)
        teb = TebLocalPlanner(cfg, inner_solver=inner_solver)
        pose, vel = np.array([0.0, 0.0, 0.0]), (0.3, 0.0)
        for k in range(cycles):
            c0 = time.thread_time()
            t0 = time.perf_counter()
            plan = teb.compute_trajectory(pose, vel, path, pts)
            dt_ms = (time.perf_counter() - t0) * 1e3
            (cold if k == 0 else warm).append(dt_ms)
            if k:
                cpu.append((time.thread_time() - c0) * 1e3)
            poses.append(len(plan.poses))
            ncand.append(plan.meta["n_candidates"])
            q, _, _ = TrajectorySampler(plan).sample(0.1)
            pose = np.array([q[0], q[1], wrap_angle(q[2])])
            vel = teb.compute_command(pose, vel, plan)
            bar.update()
    bar.close()
    return {
        "median": statistics.median(warm),
        "p95": float(np.percentile(warm, 95)),
        "cpu_median": statistics.median(cpu),
        "cold_median": statistics.median(cold),
        "poses": float(np.mean(poses)),
        "two_bands": float(np.mean(np.asarray(ncand) >= 2)),
        "n": len(warm),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--cycles", type=int, default=30)
    ap.add_argument("--lookahead-m", type=float, default=3.7, help="local-goal distance; 3.7 m gives ~40 poses")
    ap.add_argument("--no-dense", action="store_true", help="skip the (slow) dense finite-difference peer")
    ap.add_argument("--dense-cycles", type=int, default=8, help="cycles of the dense peer (1 episode; it is slow)")
    args = ap.parse_args(argv)
    cfg = TebConfig(lookahead_dist_m=args.lookahead_m)
    # compile/load the numba kernels outside the timing
    run("warm-up", None, 1, 2, cfg)
    results = {"ours: numba kernels + banded-Cholesky LM": run("ours", None, args.episodes, args.cycles, cfg)}
    results["peer: least_squares trf, analytic sparse J, lsmr"] = run("ls-sparse", _ls_solver("sparse"),
                                                                      args.episodes, args.cycles, cfg)
    if not args.no_dense:
        results["peer: least_squares trf, dense 2-point FD J"] = run("ls-dense", _ls_solver("dense"),
                                                                    1, args.dense_cycles, cfg)
    ours = next(iter(results.values()))
    print(f"TEB cycle time, {args.episodes} episodes x {args.cycles} cycles at 10 Hz, 30 point obstacles "
          f"(warm cycles: n = {ours['n']}; dense peer: 1 episode x {args.dense_cycles} cycles)")
    print(f"{'solver':52s} {'median ms':>10s} {'p95 ms':>8s} {'cpu ms':>7s} {'cold ms':>8s} {'poses':>6s} "
          f"{'2 bands':>8s} {'ratio':>7s}")
    for name, r in results.items():
        ratio = r["median"] / ours["median"]
        print(f"{name:52s} {r['median']:10.2f} {r['p95']:8.2f} {r['cpu_median']:7.2f} {r['cold_median']:8.2f} "
              f"{r['poses']:6.1f} "
              f"{100 * r['two_bands']:7.0f}% {ratio:7.1f}x")
    ok_med = ours["median"] <= 25.0
    ok_p95 = ours["p95"] <= 50.0
    print(f"target median <= 25 ms: {ours['median']:.2f} ms {'PASS' if ok_med else 'FAIL'}; "
          f"target p95 <= 50 ms: {ours['p95']:.2f} ms {'PASS' if ok_p95 else 'FAIL'}")
    return 0 if ok_med and ok_p95 else 1


if __name__ == "__main__":
    raise SystemExit(main())
