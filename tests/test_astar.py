"""planner.astar: known optimal costs, cost-aware detours, typed failures, tolerance, time-out, registry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.astar import AStarPlanner, shortest_grid_path
from planner.costmap import Costmap2D
from planner.errors import (
    GoalOccupied,
    GoalOutsideMap,
    NoPathFound,
    PlannerError,
    PlannerTimedOut,
    StartOccupied,
    StartOutsideMap,
)
from planner.maps import OccupancyMap, load_map
from planner.registry import make_global_planner
from planner.types import Path, Pose2D

SQ2 = math.sqrt(2.0)


def _map(grid, res=0.1, origin=(0.0, 0.0, 0.0)):
    return OccupancyMap(np.asarray(grid, dtype=np.int8), res, origin)


def _planner(grid, res=0.1, radius=0.0, inflation=0.0, **kw):
    cm = Costmap2D.from_map(_map(grid, res), robot_radius_m=radius, inflation_radius_m=inflation)
    return AStarPlanner(cm, **kw), cm


def test_empty_grid_octile_cost_exact():
    planner, cm = _planner(np.zeros((20, 30)), alpha=0.0)
    x0, y0 = cm.cell_to_world(2, 3)
    x1, y1 = cm.cell_to_world(25, 10)
    path = planner.create_plan(Pose2D(float(x0), float(y0)), Pose2D(float(x1), float(y1), 1.0))
    # 23 x 7 cells: 7 diagonals + 16 straight
    assert path.cost == pytest.approx((16 + 7 * SQ2) * 0.1, abs=1e-12)
    assert isinstance(path, Path) and path.frame_id == "map"
    # smoothing may only shorten (never below the straight line)
    straight = math.hypot(x1 - x0, y1 - y0)
    assert straight - 1e-9 <= path.length_m <= path.cost + 1e-9
    assert path.poses[-1, 2] == 1.0
    np.testing.assert_allclose(path.poses[0, :2], [x0, y0])
    np.testing.assert_allclose(path.poses[-1, :2], [x1, y1])
    # headings point along the path
    d = np.diff(path.poses[:, :2], axis=0)
    np.testing.assert_allclose(path.poses[:-1, 2], np.arctan2(d[:, 1], d[:, 0]))


def test_no_corner_cutting_around_wall_end():
    g = np.zeros((5, 5))
    g[2, 0:3] = 100  # wall in row 2, columns 0..2
    res = shortest_grid_path(g == 0, (1, 1), (1, 3))
    # every diagonal past the wall end (2,2) would cut it, so the path is all cardinal:
    # (1,1)->(3,1) 2, ->(3,3) 2, ->(1,3) 2  = 6 (with corner cutting it would be 2 + 2 sqrt2 = 4.83)
    assert res.cost_cells == pytest.approx(6.0)
    assert res.cost_cells == pytest.approx(_dijkstra_no_corner_cutting(g == 0, (1, 1), (1, 3)))
    diag_allowed = shortest_grid_path(np.ones((3, 3), bool), (0, 0), (2, 2))
    assert diag_allowed.cost_cells == pytest.approx(2 * SQ2)
    g2 = np.ones((2, 2), bool)
    g2[0, 1] = False  # one orthogonal neighbour blocked -> the diagonal is forbidden
    assert shortest_grid_path(g2, (0, 0), (1, 1)).cost_cells == pytest.approx(2.0)


def _dijkstra_no_corner_cutting(passable, start, goal, mult=None):
    from scipy.sparse import lil_matrix
    from scipy.sparse.csgraph import dijkstra

    h, w = passable.shape
    mult = np.ones((h, w)) if mult is None else mult
    A = lil_matrix((h * w, h * w))
    for y in range(h):
        for x in range(w):
            if not passable[y, x]:
                continue
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    nx, ny = x + dx, y + dy
                    if not (dx or dy) or not (0 <= nx < w and 0 <= ny < h) or not passable[ny, nx]:
                        continue
                    if dx and dy and not (passable[y, nx] and passable[ny, x]):
                        continue
                    A[y * w + x, ny * w + nx] = math.hypot(dx, dy) * mult[ny, nx]
    return dijkstra(A.tocsr(), indices=start[1] * w + start[0])[goal[1] * w + goal[0]]


def test_alpha_trades_length_for_cost():
    # an obstacle bar between start and goal: alpha 0 hugs it, alpha 2 keeps away from the inflation
    grid = np.zeros((40, 60), dtype=np.int8)
    grid[10:30, 30] = 100
    m = _map(grid, 0.05)
    cm = Costmap2D.from_map(m, robot_radius_m=0.1, inflation_radius_m=0.55, cost_scaling_factor=3.0)
    start = Pose2D(*[float(v) for v in m.cell_to_world(5, 20)])
    goal = Pose2D(*[float(v) for v in m.cell_to_world(55, 20)])
    p0 = AStarPlanner(cm, alpha=0.0).create_plan(start, goal)
    p2 = AStarPlanner(cm, alpha=2.0).create_plan(start, goal)
    mult2 = 1.0 + 2.0 * cm.costs.astype(float) / 252.0

    def weighted(path, mult):
        c = path.meta["grid_cells"]
        return np.sum(np.hypot(*np.diff(c, axis=0).T) * mult[c[1:, 1], c[1:, 0]]) * 0.05

    assert p0.cost == pytest.approx(p0.meta["grid_length_m"])
    assert p2.cost == pytest.approx(weighted(p2, mult2))
    # each is optimal for its own objective, and the two objectives really disagree here
    assert p0.meta["grid_length_m"] < p2.meta["grid_length_m"]
    assert weighted(p2, mult2) < weighted(p0, mult2)
    passable = cm.costs < 253
    sx, sy = 5, 20
    assert p2.cost == pytest.approx(_dijkstra_no_corner_cutting(passable, (sx, sy), (55, 20), mult2) * 0.05)


def test_alpha_cost_equals_weighted_sum_on_grid_path():
    rng = np.random.default_rng(0)
    costs = rng.integers(0, 253, size=(15, 15)).astype(np.uint8)
    mult = 1.0 + 2.0 * costs.astype(float) / 252.0
    res = shortest_grid_path(np.ones((15, 15), bool), (0, 0), (14, 9), costs=costs, alpha=2.0)
    c = res.cells
    steps = np.hypot(*np.diff(c, axis=0).T)
    assert res.cost_cells == pytest.approx(np.sum(steps * mult[c[1:, 1], c[1:, 0]]), rel=1e-12)
    ref = _dijkstra_no_corner_cutting(np.ones((15, 15), bool), (0, 0), (14, 9), mult)
    assert res.cost_cells == pytest.approx(ref, rel=1e-12)


def test_typed_failures_say_which_and_where():
    grid = np.zeros((20, 20), dtype=np.int8)
    grid[:, 10] = 100  # full wall: two components
    planner, cm = _planner(grid, radius=0.1, inflation=0.2, alpha=0.0)
    with pytest.raises(StartOutsideMap, match=r"start \(-1\.000 m, 0\.500 m\) is outside the map"):
        planner.create_plan(Pose2D(-1.0, 0.5), Pose2D(0.5, 0.5))
    with pytest.raises(GoalOutsideMap, match=r"goal \(0\.500 m, 9\.000 m\)"):
        planner.create_plan(Pose2D(0.5, 0.5), Pose2D(0.5, 9.0))
    with pytest.raises(StartOccupied, match=r"start \(1\.050 m, 0\.500 m\) is on a wall; choose a point in "
                                             r"free space at least 0\.10 m from walls") as exc:
        planner.create_plan(Pose2D(1.05, 0.5), Pose2D(0.5, 0.5))
    assert exc.value.reason == "start_occupied"
    # the goal cell's centre is one cell (0.1 m) from the wall's: inside the 0.1 m footprint radius
    with pytest.raises(GoalOccupied, match=r"^goal \(0\.950 m, 0\.500 m\) is too close to a wall \(0\.10 m from it; "
                                           r"the robot needs more than 0\.10 m, its footprint radius\)$") as exc:
        planner.create_plan(Pose2D(0.5, 0.5), Pose2D(0.95, 0.5))
    assert exc.value.reason == "goal_occupied"
    assert "cost" not in str(exc.value) and "inscribed" not in str(exc.value)
    with pytest.raises(NoPathFound, match=r"no path from start \(0\.500 m, 0\.500 m\) to goal \(1\.500 m"):
        planner.create_plan(Pose2D(0.5, 0.5), Pose2D(1.5, 0.5))
    with pytest.raises(ValueError, match="finite"):
        planner.create_plan(Pose2D(float("nan"), 0.5), Pose2D(1.5, 0.5))
    assert issubclass(NoPathFound, PlannerError)


def test_refusals_name_the_obstacle_and_the_distance_in_metres():
    grid = np.zeros((40, 40), dtype=np.int8)
    grid[:, 0] = 100  # a wall along x = 0.05 m
    grid[30:, 30:] = -1  # an unmapped corner
    cm = Costmap2D.from_map(_map(grid, 0.1), robot_radius_m=0.22, inflation_radius_m=0.5, unknown_as="lethal")
    cm.mark_points(np.array([[2.05, 1.05]]))  # a lidar hit in the middle of the room
    planner = AStarPlanner(cm)
    start = Pose2D(1.05, 2.05)
    # 2 cells (0.2 m, cell centres) from the wall, less than the 0.22 m footprint radius
    with pytest.raises(GoalOccupied, match=r"goal \(0\.250 m, 2\.050 m\) is too close to a wall \(0\.20 m from it; "
                                           r"the robot needs more than 0\.22 m"):
        planner.create_plan(start, Pose2D(0.25, 2.05))
    with pytest.raises(GoalOccupied, match=r"is too close to an obstacle the lidar sees \(0\.10 m from it; "
                                           r"the robot needs more than 0\.22 m"):
        planner.create_plan(start, Pose2D(2.15, 1.05))
    with pytest.raises(GoalOccupied, match=r"is on an obstacle the lidar sees"):
        planner.create_plan(start, Pose2D(2.05, 1.05))
    with pytest.raises(GoalOccupied, match=r"is in an unmapped part of the map.*; choose a goal in mapped") as exc:
        planner.create_plan(start, Pose2D(3.55, 3.55))
    assert exc.value.reason == "goal_occupied"
    # a start there names the start as what to move
    with pytest.raises(StartOccupied, match=r"^start \(3\.550 m, 3\.550 m\) is in an unmapped part of the map.*; "
                                            r"choose a start in mapped free space$"):
        planner.create_plan(Pose2D(3.55, 3.55), start)


def test_goal_tolerance():
    grid = np.zeros((30, 30), dtype=np.int8)
    grid[15, 15] = 100
    planner, cm = _planner(grid, radius=0.0, inflation=0.0, alpha=0.0, tolerance_m=0.15)
    goal = Pose2D(1.55, 1.55)  # centre of the occupied cell (15, 15)
    path = planner.create_plan(Pose2D(0.55, 1.55), goal)
    gx, gy = path.meta["goal_cell"]
    assert math.hypot(gx - 15, gy - 15) == pytest.approx(1.0)  # a 4-neighbour: closest free cell
    assert not path.meta["reached_exact_goal"]
    assert path.cost == pytest.approx(0.9)  # (5,15) -> (14,15)
    with pytest.raises(GoalOccupied, match="tolerance 0.050"):
        AStarPlanner(cm, tolerance_m=0.05).create_plan(Pose2D(0.55, 1.55), goal)
    # unreachable goal region: a boxed-in pocket, tolerance reaches the box's outside
    grid2 = np.zeros((30, 30), dtype=np.int8)
    grid2[10:15, 10] = grid2[10:15, 14] = grid2[10, 10:15] = grid2[14, 10:15] = 100
    pl2, cm2 = _planner(grid2, alpha=0.0, tolerance_m=0.35)
    p = pl2.create_plan(Pose2D(0.25, 0.25), Pose2D(1.25, 1.25))  # inside the pocket (cell 12, 12)
    gx, gy = p.meta["goal_cell"]
    assert not (10 <= gx <= 14 and 10 <= gy <= 14)
    with pytest.raises(NoPathFound):
        AStarPlanner(cm2, tolerance_m=0.1).create_plan(Pose2D(0.25, 0.25), Pose2D(1.25, 1.25))


def test_timeout_and_max_expansions():
    planner, cm = _planner(np.zeros((400, 400)), alpha=0.0, max_expansions=100)
    with pytest.raises(PlannerTimedOut, match=r"from start \(0\.050 m, 0\.050 m\) to goal \(39\.900 m, 39\.900 m\)"
                                               r": A\* stopped after max_expansions=100"):
        planner.create_plan(Pose2D(0.05, 0.05), Pose2D(39.9, 39.9))
    slow, _ = _planner(np.zeros((400, 400)), alpha=0.0, timeout_s=1e-9)
    grid = np.zeros((400, 400), dtype=np.int8)
    grid[1:, 200] = 100
    slow, _ = _planner(grid, alpha=0.0, timeout_s=1e-9)
    with pytest.raises(PlannerTimedOut, match="timed out"):
        slow.create_plan(Pose2D(0.05, 39.9), Pose2D(39.9, 39.9))


def test_same_cell_start_goal():
    planner, cm = _planner(np.zeros((10, 10)), alpha=0.0)
    path = planner.create_plan(Pose2D(0.51, 0.52), Pose2D(0.55, 0.55, 2.0))
    assert path.cost == 0.0 and len(path) == 2 and path.poses[-1, 2] == 2.0


def test_registry_and_parameter_validation():
    cm = Costmap2D.from_map(_map(np.zeros((10, 10))), robot_radius_m=0.0, inflation_radius_m=0.0)
    p = make_global_planner("astar", cm, alpha=1.0)
    assert isinstance(p, AStarPlanner) and p.alpha == 1.0
    from planner.interfaces import GlobalPlanner

    assert isinstance(p, GlobalPlanner)
    with pytest.raises(ValueError, match="did you mean 'astar'"):
        make_global_planner("astr", cm)
    with pytest.raises(ValueError, match="bad parameter"):
        make_global_planner("astar", cm, beta=1.0)
    with pytest.raises(ValueError, match="alpha"):
        AStarPlanner(cm, alpha=-1.0)


def test_replans_see_obstacle_layer_updates():
    planner, cm = _planner(np.zeros((30, 30)), radius=0.1, inflation=0.3, alpha=2.0)
    start, goal = Pose2D(0.25, 1.55), Pose2D(2.85, 1.55)
    p1 = planner.create_plan(start, goal)
    cm.mark_points(np.column_stack([np.full(9, 1.55), np.linspace(1.15, 1.95, 9)]))
    p2 = planner.create_plan(start, goal)
    assert p2.cost > p1.cost
    assert np.all(cm.is_free(p2.poses[:, 0], p2.poses[:, 1]))


def test_real_map_plans_stay_free(shared_data):
    from planner.smoothing import segments_collision_free

    m = load_map(shared_data / "maps" / "willow_garage.yaml")
    cm = Costmap2D.from_map(m)
    free = np.argwhere(cm.costs == 0)
    rng = np.random.default_rng(1)
    planner = AStarPlanner(cm)
    found = 0
    for _ in range(8):
        a, b = free[rng.integers(len(free), size=2)]
        s = Pose2D(*[float(v) for v in m.cell_to_world(a[1], a[0])])
        g = Pose2D(*[float(v) for v in m.cell_to_world(b[1], b[0])])
        try:
            path = planner.create_plan(s, g)
        except NoPathFound:
            continue
        found += 1
        assert segments_collision_free(path.poses[:, :2], cm)
        assert path.length_m <= path.meta["grid_length_m"] + 1e-9
        assert path.cost >= path.meta["grid_length_m"] - 1e-9  # multiplier >= 1
    assert found >= 3


@pytest.mark.parametrize("seed", range(12))
def test_random_grids_match_independent_dijkstra(seed):
    """Obstacles + random costs + alpha: A* cost equals scipy's Dijkstra on the explicit graph."""
    rng = np.random.default_rng(seed)
    h, w = 12, 14
    passable = rng.random((h, w)) > 0.25
    costs = rng.integers(0, 253, size=(h, w)).astype(np.uint8)
    alpha = float(rng.choice([0.0, 0.5, 2.0]))
    free = np.argwhere(passable)
    (sy, sx), (gy, gx) = free[rng.choice(len(free), 2, replace=False)]
    mult = 1.0 + alpha * costs.astype(float) / 252.0
    ref = _dijkstra_no_corner_cutting(passable, (sx, sy), (gx, gy), mult)
    res = shortest_grid_path(passable, (sx, sy), (gx, gy), costs=costs, alpha=alpha)
    if not np.isfinite(ref):
        assert res is None
    else:
        assert res.cost_cells == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_smoothing_helpers():
    from planner.smoothing import remove_duplicates, with_headings

    xy = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0]])
    np.testing.assert_array_equal(remove_duplicates(xy), [[0, 0], [1, 0], [1, 1]])
    poses = with_headings(remove_duplicates(xy), goal_theta_rad=-1.0)
    np.testing.assert_allclose(poses[:, 2], [0.0, math.pi / 2, -1.0])
    assert with_headings(np.array([[2.0, 3.0]]), start_theta_rad=0.4)[0, 2] == 0.4


@pytest.mark.parametrize("kwargs,match", [
    ({"start_cell": (3, 0)}, "start_cell"),          # ix == width: would index the padded border/next row
    ({"goal_cell": (0, -1)}, "goal_cell"),
    ({"start_cell": (0.5, 0)}, "start_cell"),
    ({"costs": np.full((2, 3), 300)}, "0..252"),     # a uint8 cast would wrap it to 44
    ({"costs": np.full((2, 3), -1)}, "0..252"),
    ({"costs": np.full((2, 3), 1.5)}, "integers"),
    ({"costs": np.zeros((3, 2), np.uint8)}, "shape"),
])
def test_shortest_grid_path_refuses_bad_cells_and_costs(kwargs, match):
    args = {"passable": np.ones((2, 3), bool), "start_cell": (0, 0), "goal_cell": (2, 1), **kwargs}
    with pytest.raises(ValueError, match=match):
        shortest_grid_path(**args)
