"""A* optimality against the Moving AI benchmark (Sturtevant 2012), files in tests/data/movingai.

Optimal lengths assume 8-connected moves (1, sqrt 2) without corner cutting. The
2011 scenario files (den520d, 16room_000) round lengths to ~6 significant digits.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from planner.astar import AStarPlanner, shortest_grid_path
from planner.costmap import Costmap2D
from planner.maps import OccupancyMap, load_movingai_map, load_movingai_scen
from planner.types import Pose2D


def read_movingai_map(path: Path) -> np.ndarray:
    return load_movingai_map(path)


def read_scen(path: Path):
    return load_movingai_scen(path)


def _sample(problems, per_bucket):
    """Up to ``per_bucket`` problems from every bucket, spread over the bucket."""
    by_bucket: dict[int, list] = {}
    for p in problems:
        by_bucket.setdefault(p[0], []).append(p)
    chosen = []
    for b in sorted(by_bucket):
        items = by_bucket[b]
        idx = np.unique(np.linspace(0, len(items) - 1, min(per_bucket, len(items))).astype(int))
        chosen += [items[i] for i in idx]
    return chosen


CASES = [
    # map, problems per bucket (None = all), relative tolerance, absolute tolerance
    ("arena", None, 0.0, 1e-6),
    ("Boston_0_512", 3, 0.0, 1e-6),
    ("den520d", None, 1e-3, 0.0),
    ("16room_000", 2, 1e-3, 0.0),
]
TOL = {name: (rtol, atol) for name, _, rtol, atol in CASES}


@pytest.mark.parametrize("name, per_bucket, rtol, atol", CASES)
def test_optimal_lengths(shared_data, name, per_bucket, rtol, atol):
    _check(shared_data, name, per_bucket, rtol, atol)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["Boston_0_512", "16room_000"])
def test_optimal_lengths_every_scenario(shared_data, name):
    """All 1890 Boston and 1860 16room problems (tens of seconds)."""
    _check(shared_data, name, None, *TOL[name])


def _check(shared_data, name, per_bucket, rtol, atol):
    grid = read_movingai_map(shared_data / "movingai" / f"{name}.map")
    problems = read_scen(shared_data / "movingai" / f"{name}.map.scen")
    assert all(p[1] == f"{name}.map" for p in problems)
    assert all((p[2], p[3]) == (grid.shape[1], grid.shape[0]) for p in problems)
    chosen = problems if per_bucket is None else _sample(problems, per_bucket)
    assert len({p[0] for p in chosen}) == len({p[0] for p in problems})  # every bucket covered
    ws = None
    for bucket, _, _, _, sx, sy, gx, gy, optimal in chosen:
        res = shortest_grid_path(grid, (sx, sy), (gx, gy), workspace=ws)
        assert res is not None, f"{name} bucket {bucket}: no path ({sx},{sy})->({gx},{gy})"
        ws = res.workspace
        tol = max(atol, rtol * optimal)
        assert abs(res.cost_cells - optimal) <= tol, (
            f"{name} bucket {bucket} ({sx},{sy})->({gx},{gy}): A* {res.cost_cells:.8f} vs optimal {optimal:.8f}"
        )
        cells = res.cells
        assert tuple(cells[0]) == (sx, sy) and tuple(cells[-1]) == (gx, gy)
        steps = np.diff(cells, axis=0)
        assert np.all(np.abs(steps).max(axis=1) == 1)  # 8-connected unit moves
        assert grid[cells[:, 1], cells[:, 0]].all()
        diag = np.abs(steps).sum(axis=1) == 2
        a, s = cells[:-1][diag], steps[diag]
        # no corner cutting: both orthogonal neighbours of every diagonal move are passable
        assert grid[a[:, 1], a[:, 0] + s[:, 0]].all() and grid[a[:, 1] + s[:, 1], a[:, 0]].all()
        length = np.sum(np.where(diag, math.sqrt(2), 1.0))
        assert length == pytest.approx(res.cost_cells, abs=1e-9)


def test_planner_on_movingai_grid_as_occupancy_map(shared_data):
    """The full planner (costmap, robot radius 0, alpha 0) reproduces the arena optimal lengths in metres."""
    grid = read_movingai_map(shared_data / "movingai" / "arena.map")
    res_m = 0.1
    occ = np.where(grid, 0, 100).astype(np.int8)[::-1]  # file row 0 is the top: flip to row 0 = lowest y
    m = OccupancyMap(occ, res_m, (-3.0, 2.0, 0.0))
    cm = Costmap2D.from_map(m, robot_radius_m=0.0, inflation_radius_m=0.0)
    planner = AStarPlanner(cm, alpha=0.0)
    h = grid.shape[0]
    problems = _sample(read_scen(shared_data / "movingai" / "arena.map.scen"), 2)
    for _, _, _, _, sx, sy, gx, gy, optimal in problems:
        x0, y0 = m.cell_to_world(sx, h - 1 - sy)
        x1, y1 = m.cell_to_world(gx, h - 1 - gy)
        path = planner.create_plan(Pose2D(float(x0), float(y0)), Pose2D(float(x1), float(y1), 0.5))
        assert path.cost == pytest.approx(optimal * res_m, abs=1e-6 * res_m)
        assert path.meta["grid_length_m"] == pytest.approx(optimal * res_m, abs=1e-6)
        # the smoothed path never gets longer than the grid path and never enters an obstacle
        assert path.length_m <= path.cost + 1e-9
        assert np.all(cm.costs[m.world_to_cell(path.poses[:, 0], path.poses[:, 1])[::-1]] < 253)
        assert path.poses[-1, 2] == 0.5
