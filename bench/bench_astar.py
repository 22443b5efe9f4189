"""A* speed: our numba planner vs pyastar2d (C++) and PythonRobotics' pure-Python A*, same grids, one command.

Run::

    .venv/bin/python bench/bench_astar.py [--repeats 7] [--no-pythonrobotics]

Scenario 1 (target: median <= 150 ms): a 1000 x 1000 costmap (0.05 m cells, 50 m x 50 m)
of seeded random boxes and five long walls with staggered gaps, inflated like costmap_2d
(robot radius 0.22 m, inflation 0.55 m, scaling 10), planned corner to corner with
alpha = 2. Timed: ``AStarPlanner.create_plan`` (costmap -> passable/multiplier arrays,
search, path reconstruction, smoothing), and the search kernel alone.

pyastar2d on the same costmap: weights ``1 + alpha * cost / 252`` (inf for cost >= 253).
Its semantics differ from ours (hence different path costs): every move, diagonal or
not, costs the weight of the entered cell (a diagonal step is as cheap as a straight one),
diagonal moves may cut corners, heuristic is the L-inf norm, and it has no closed set
(a node can be expanded again). Reported beside ours as the compiled C++ peer.

Scenario 2: PythonRobotics' ``PathPlanning/AStar/a_star.py`` (Atsushi Sakai, MIT) on a
200 x 200 binary grid of the same kind (cost-free, robot radius 0), against our planner on
that grid with alpha = 0, robot radius 0. Its semantics: 8-connected, diagonal sqrt 2,
corner cutting allowed, Euclidean heuristic; its open list is a dict scanned with
``min()`` at every pop. The module is imported at run time from a fetched copy of
AtsushiSakai/PythonRobotics (``$PYTHONROBOTICS`` or /work/.mirror/...; its code is not
part of this repository); its obstacle map is filled directly from our grid (its own
``calc_obstacle_map`` is an O(cells x obstacle points) Python loop that is not A*).
Without the copy a plain heapq A* written here stands in, labelled as such.

Size sweep (target: ``create_plan`` <= 1.0x pyastar2d at every size): the map of scenario 1 at
250, 500, 1000 and 2000 cells a side (``--sizes``), always 50 m x 50 m (cells of 50 m / n) with the
same box density (:data:`BOX_DENSITY`), so each size is the same world at another resolution and the
goal stays reachable.  ``create_plan`` and pyastar2d are timed alternately ``--repeats`` times (CPU
time; the machine is shared), and the median and spread of the per-pair ratio are printed.
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import io
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from planner.astar import AStarPlanner, grid_search, step_multiplier_lut  # noqa: E402
from planner.costmap import Costmap2D  # noqa: E402
from planner.maps import OccupancyMap  # noqa: E402
from planner.types import Pose2D  # noqa: E402

PR_MIRROR = Path("/work/.mirror/AtsushiSakai+PythonRobotics/repo")


#: share of the cells covered by the random boxes of :func:`make_grid`, at every size (the 1000 x 1000 map of
#: the former generator, whose box count grew with the area and whose box sides grew with the size too, so
#: its density grew as the square of the size: 4 % at 250, 17 % at 1000, 48 % at 2000, goal cut off)
BOX_DENSITY = 0.17


def make_grid(n: int, seed: int = 42, density: float = BOX_DENSITY) -> np.ndarray:
    """Occupancy int8 (n x n): random boxes covering ``density`` of the cells (sides scaled with ``n``) and five
    walls with staggered gaps; corners kept free.  The same kind of map at every size, so sizes compare."""
    rng = np.random.default_rng(seed)
    g = np.zeros((n, n), dtype=np.int8)
    s = n / 1000.0
    boxes = np.zeros((n, n), dtype=bool)
    target = density * n * n
    covered = 0
    while covered < target:
        x, y = rng.integers(0, n, 2)
        w, h = (rng.integers(max(2, int(8 * s)), max(3, int(60 * s)), 2))
        boxes[y : y + h, x : x + w] = True
        covered = int(boxes.sum()) if covered + w * h >= target else covered + w * h
    g[boxes] = 100
    for k in range(1, 6):
        c = int(k * n / 6)
        gap = int(0.04 * n) + 3
        lo = int(0.1 * n) if k % 2 else int(0.8 * n)
        wall = max(1, int(4 * s))
        g[:, c : c + wall] = 100
        margin = int(0.03 * n) + 2  # keep the approach to each gap open
        g[lo : lo + gap, max(0, c - margin) : c + wall + margin] = 0
    corner = max(4, int(0.03 * n))
    g[:corner, :corner] = 0
    g[-corner:, -corner:] = 0
    return g


def timed(fn, repeats: int) -> tuple[float, list[float], object, float]:
    """Median wall time [ms], all wall times, the last result, median process CPU time [ms].

    CPU time is reported beside wall time: on the shared 2-core machine other processes' load
    stretches wall time, not CPU time (all timed code here is single-threaded).
    """
    times, cpu, out = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
    return statistics.median(times), times, out, statistics.median(cpu)


def load_pythonrobotics():
    """The AStarPlanner class of PythonRobotics from a fetched copy, or None."""
    root = Path(os.environ.get("PYTHONROBOTICS", PR_MIRROR))
    src = None
    if (root / "PathPlanning/AStar/a_star.py").is_file():
        src = (root / "PathPlanning/AStar/a_star.py").read_text()
    elif (root / "HEAD").exists() or (root / "objects").is_dir():
        try:
            src = subprocess.run(["git", "--git-dir", str(root), "show", "HEAD:PathPlanning/AStar/a_star.py"],
                                 capture_output=True, text=True, check=True).stdout
        except (OSError, subprocess.CalledProcessError):
            src = None
    if src is None:
        return None
    try:
        import matplotlib.pyplot  # noqa: F401
    except ImportError:  # the module imports pyplot for its animation only
        mpl = types.ModuleType("matplotlib")
        mpl.pyplot = types.ModuleType("matplotlib.pyplot")
        sys.modules.setdefault("matplotlib", mpl)
        sys.modules.setdefault("matplotlib.pyplot", mpl.pyplot)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "pythonrobotics_a_star.py"
        p.write_text(src)
        import importlib.util

        spec = importlib.util.spec_from_file_location("pythonrobotics_a_star", p)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    mod.show_animation = False
    return mod.AStarPlanner


def pythonrobotics_planner(cls, occupied: np.ndarray):
    """An instance of PythonRobotics' AStarPlanner over our grid (resolution 1, origin 0)."""
    pr = cls.__new__(cls)
    h, w = occupied.shape
    pr.resolution, pr.rr = 1.0, 0.0
    pr.min_x, pr.min_y, pr.max_x, pr.max_y = 0, 0, w, h
    pr.x_width, pr.y_width = w, h
    pr.motion = cls.get_motion_model()
    pr.obstacle_map = occupied.T.tolist()  # its layout: obstacle_map[ix][iy]
    return pr


def heapq_astar(passable: np.ndarray, start, goal) -> float:
    """Stand-in peer: textbook heapq A*, same moves as ours (8-conn., no corner cutting)."""
    h, w = passable.shape
    sx, sy = start
    gx, gy = goal
    pas = passable.tolist()
    g = {start: 0.0}
    closed = set()
    heap = [(0.0, start)]
    moves = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0)] + [
        (dx, dy, math.sqrt(2)) for dx in (-1, 1) for dy in (-1, 1)
    ]
    while heap:
        _, cur = heapq.heappop(heap)
        if cur in closed:
            continue
        if cur == goal:
            return g[cur]
        closed.add(cur)
        x, y = cur
        for dx, dy, c in moves:
            nx, ny = x + dx, y + dy
            if not (0 <= nx < w and 0 <= ny < h) or not pas[ny][nx]:
                continue
            if dx and dy and not (pas[y][nx] and pas[ny][x]):
                continue
            ng = g[cur] + c
            if ng < g.get((nx, ny), math.inf):
                g[(nx, ny)] = ng
                ddx, ddy = abs(nx - gx), abs(ny - gy)
                heapq.heappush(heap, (ng + max(ddx, ddy) + (math.sqrt(2) - 1) * min(ddx, ddy), (nx, ny)))
    return math.inf


def size_sweep(sizes, repeats: int) -> None:
    """create_plan vs pyastar2d on the same 50 m world at several grid sizes (see the module docstring)."""
    try:
        import pyastar2d
    except ImportError:
        print("size sweep: pyastar2d not installed (pip install pyastar2d); skipped")
        return
    print(f"size sweep: {BOX_DENSITY:.0%} box density, 50 m x 50 m, corner to corner, alpha 2, CPU time, "
          f"{repeats} alternating repeats")
    print(f"  {'cells':>11} {'occupied':>8} {'expanded':>9} {'ours ms':>9} {'pyastar2d ms':>12} "
          f"{'ours/pyastar2d (spread)':>26}")
    worst = 0.0
    for n in sizes:
        res = 50.0 / n
        occ = OccupancyMap(make_grid(n), res, (0.0, 0.0, 0.0))
        cm = Costmap2D.from_map(occ, robot_radius_m=0.22, inflation_radius_m=0.55, cost_scaling_factor=10.0)
        start, goal = Pose2D(0.5 * res, 0.5 * res), Pose2D((n - 0.5) * res, (n - 0.5) * res)
        planner = AStarPlanner(cm, alpha=2.0, timeout_s=None)
        path = planner.create_plan(start, goal)  # numba: load the cached compiled kernels
        costs = cm.costs
        weights = np.where(costs < 253, 1.0 + 2.0 * costs.astype(float) / 252.0, np.inf).astype(np.float32)
        pyastar2d.astar_path(weights, (0, 0), (n - 1, n - 1), allow_diagonal=True)
        ours, peer = [], []
        for _ in range(repeats):
            c0 = time.process_time()
            planner.create_plan(start, goal)
            ours.append((time.process_time() - c0) * 1e3)
            c0 = time.process_time()
            pyastar2d.astar_path(weights, (0, 0), (n - 1, n - 1), allow_diagonal=True)
            peer.append((time.process_time() - c0) * 1e3)
        ratio = [a / b for a, b in zip(ours, peer, strict=True)]
        med = statistics.median(ratio)
        worst = max(worst, med)
        print(f"  {f'{n}x{n}':>11} {float((occ.grid == 100).mean()):>8.1%} {path.expanded_nodes:>9} "
              f"{statistics.median(ours):>9.2f} {statistics.median(peer):>12.2f} "
              f"{f'{med:.2f} ({min(ratio):.2f}-{max(ratio):.2f})':>26}"
              + ("" if path.meta["reached_exact_goal"] else "  (goal not reached)"))
    print(f"  worst median ratio {worst:.2f} (target <= 1.00): {'meets' if worst <= 1.0 else 'MISSES'}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-pythonrobotics", action="store_true")
    ap.add_argument("--sizes", type=int, nargs="*", default=[250, 500, 1000, 2000],
                    help="grid sizes (cells a side) of the sweep against pyastar2d; none: no sweep")
    args = ap.parse_args(argv)
    if args.repeats < 1 or any(n < 50 for n in args.sizes):
        ap.error("--repeats must be >= 1 and every --sizes value >= 50 cells")

    # ---------------------------------------------------------- scenario 1
    n, res = 1000, 0.05
    occ = OccupancyMap(make_grid(n), res, (0.0, 0.0, 0.0))
    t0 = time.perf_counter()
    cm = Costmap2D.from_map(occ, robot_radius_m=0.22, inflation_radius_m=0.55, cost_scaling_factor=10.0)
    costmap_ms = (time.perf_counter() - t0) * 1e3
    start = Pose2D(0.05, 0.05)
    goal = Pose2D(n * res - 0.05, n * res - 0.05)
    planner = AStarPlanner(cm, alpha=2.0, timeout_s=None)
    planner.create_plan(start, goal)  # numba: load the cached compiled kernels
    ours_ms, ours_all, path, ours_cpu = timed(lambda: planner.create_plan(start, goal), args.repeats)

    costs = cm.costs
    passable = costs < 253
    mult = 1.0 + 2.0 * costs.astype(float) / 252.0
    s_cell, g_cell = (0, 0), (n - 1, n - 1)
    lut = step_multiplier_lut(2.0)
    kern_ms, _, _, kern_cpu = timed(lambda: grid_search(costs, lut, s_cell, g_cell), args.repeats)

    try:
        import pyastar2d
    except ImportError:
        pyastar2d = None
    weights = np.where(passable, mult, np.inf).astype(np.float32)
    if pyastar2d is not None:
        pya_ms, pya_all, pya_path, pya_cpu = timed(
            lambda: pyastar2d.astar_path(weights, (0, 0), (n - 1, n - 1), allow_diagonal=True), args.repeats
        )
        pya_len = float(np.sum(np.hypot(*np.diff(pya_path, axis=0).T))) * res
        pya_cost_own = float(weights.ravel()[np.ravel_multi_index(pya_path[1:].T, weights.shape)].sum())

    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"# A* benchmark  (python {sys.version.split()[0]}, {os.cpu_count()} CPUs, load average {load}, "
          f"repeats {args.repeats})")
    print(f"scenario 1: {n}x{n} costmap @ {res} m, {int((occ.grid == 100).sum())} occupied cells, "
          f"{int(passable.sum())} passable; costmap build {costmap_ms:.0f} ms")
    print(f"  ours  create_plan (alpha 2, smoothed): median {ours_ms:7.1f} ms  "
          f"[min {min(ours_all):.1f}, max {max(ours_all):.1f}; CPU {ours_cpu:.1f}]  expanded {path.expanded_nodes}, "
          f"grid length {path.meta['grid_length_m']:.2f} m, smoothed {path.length_m:.2f} m, cost {path.cost:.2f}")
    print(f"  ours  search kernel only            : median {kern_ms:7.1f} ms  [CPU {kern_cpu:.1f}]")
    verdict = "meets" if ours_ms <= 150 else "MISSES"
    if pyastar2d is not None:
        print(f"  pyastar2d (C++, own semantics)      : median {pya_ms:7.1f} ms  "
              f"[min {min(pya_all):.1f}, max {max(pya_all):.1f}; CPU {pya_cpu:.1f}]  path {len(pya_path)} cells, "
              f"geometric length {pya_len:.2f} m, its own cost {pya_cost_own:.1f}")
        print(f"  ratio ours/pyastar2d = {ours_ms / pya_ms:.2f} wall, {ours_cpu / pya_cpu:.2f} CPU  "
              f"(kernel only {kern_ms / pya_ms:.2f} wall, {kern_cpu / pya_cpu:.2f} CPU); "
              f"target median <= 150 ms: {verdict} (CPU {ours_cpu:.1f} ms)")
    else:
        print(f"  pyastar2d not installed (pip install pyastar2d); target median <= 150 ms: {verdict}")

    # ---------------------------------------------------------- scenario 2
    n2 = 200
    occ2 = make_grid(n2, seed=7)
    free2 = occ2 == 0
    m2 = OccupancyMap(occ2, 1.0)
    cm2 = Costmap2D.from_map(m2, robot_radius_m=0.0, inflation_radius_m=0.0)
    p2 = AStarPlanner(cm2, alpha=0.0, timeout_s=None)
    s2, g2 = Pose2D(0.5, 0.5), Pose2D(n2 - 0.5, n2 - 0.5)
    p2.create_plan(s2, g2)
    ours2_ms, _, path2, ours2_cpu = timed(lambda: p2.create_plan(s2, g2), args.repeats)
    print(f"scenario 2: {n2}x{n2} binary grid (resolution 1), corner to corner")
    print(f"  ours  create_plan (alpha 0)         : median {ours2_ms:9.2f} ms  optimal length "
          f"{path2.cost:.3f} (no corner cutting)")
    cls = None if args.no_pythonrobotics else load_pythonrobotics()
    if cls is not None:
        pr = pythonrobotics_planner(cls, ~free2)

        def run_pr():
            with contextlib.redirect_stdout(io.StringIO()):
                return pr.planning(0, 0, n2 - 1, n2 - 1)

        reps = max(1, min(3, args.repeats))
        pr_ms, _, (rx, ry), pr_cpu = timed(run_pr, reps)
        pr_len = float(np.sum(np.hypot(np.diff(rx), np.diff(ry))))
        print(f"  PythonRobotics AStarPlanner.planning: median {pr_ms:9.2f} ms  length {pr_len:.3f} "
              f"(corner cutting allowed; {reps} repeats)")
        label = "PythonRobotics"
    else:
        reps = max(1, min(3, args.repeats))
        pr_ms, _, L, pr_cpu = timed(lambda: heapq_astar(free2, (0, 0), (n2 - 1, n2 - 1)), reps)
        print(f"  plain heapq A* (stand-in, PythonRobotics copy not found): median {pr_ms:9.2f} ms  length {L:.3f}")
        label = "heapq A*"
    print(f"  ratio {label}/ours = {pr_ms / ours2_ms:.0f}x wall, {pr_cpu / ours2_cpu:.0f}x CPU")
    if args.sizes:
        size_sweep(args.sizes, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
