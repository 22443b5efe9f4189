"""planner.costmap: inflation formula against an independent brute force, obstacle layer marking/clearing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.costmap import (
    DEFAULT_ROBOT_RADIUS_M,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Costmap2D,
)
from planner.maps import OccupancyMap, load_map
from planner.types import Pose2D


def _empty_map(w=60, h=50, res=0.05, origin=(0.0, 0.0, 0.0)):
    return OccupancyMap(np.zeros((h, w), dtype=np.int8), res, origin)


def _brute_force_costs(grid_lethal, res, r_ins, r_inf, k):
    """Per-cell formula with an explicit nearest-obstacle search (independent of the EDT)."""
    obs = np.argwhere(grid_lethal)
    h, w = grid_lethal.shape
    out = np.zeros((h, w), dtype=np.uint8)
    for iy in range(h):
        for ix in range(w):
            d = np.min(np.hypot(obs[:, 0] - iy, obs[:, 1] - ix)) * res
            if d == 0:
                c = 254
            elif d <= r_ins:
                c = 253
            elif d <= r_inf:
                c = math.floor(252 * math.exp(-k * (d - r_ins)))
            else:
                c = 0
            out[iy, ix] = c
    return out


def test_inflation_matches_costmap2d_formula():
    grid = np.zeros((30, 40), dtype=np.int8)
    grid[10, 5] = 100
    grid[20:23, 30] = 100
    m = OccupancyMap(grid, 0.05)
    cm = Costmap2D.from_map(m, robot_radius_m=0.22, inflation_radius_m=0.55, cost_scaling_factor=10.0)
    expected = _brute_force_costs(grid == 100, 0.05, 0.22, 0.55, 10.0)
    np.testing.assert_array_equal(cm.costs, expected)
    # a cell at exactly 0.25 m: floor(252 exp(-10 * 0.03)) = 186
    assert cm.costs[10, 10] == math.floor(252 * math.exp(-0.3)) == 186
    assert cm.costs[10, 5] == LETHAL_OBSTACLE
    assert cm.costs[10, 9] == INSCRIBED_INFLATED_OBSTACLE  # 0.20 m <= 0.22 m
    assert cm.distance_to_obstacle(*[float(v) for v in m.cell_to_world(10, 10)]) == pytest.approx(0.25)


def test_default_footprint_radius_from_paper_geometry():
    # half track L = 0.19 m (paper Table 1) + wheel half-width/overhang
    assert DEFAULT_ROBOT_RADIUS_M == pytest.approx(0.22)
    assert DEFAULT_ROBOT_RADIUS_M > 0.19


@pytest.mark.parametrize("unknown_as, expected", [("lethal", 254), ("free", 0), ("unknown", NO_INFORMATION)])
def test_unknown_cells(unknown_as, expected):
    grid = np.zeros((20, 20), dtype=np.int8)
    grid[:, 15:] = -1
    cm = Costmap2D.from_map(OccupancyMap(grid, 0.05), unknown_as=unknown_as)
    assert cm.costs[10, 18] == expected
    if unknown_as == "lethal":
        assert cm.costs[10, 14] == INSCRIBED_INFLATED_OBSTACLE  # inflated around unknown
    if unknown_as != "lethal":
        assert cm.costs[10, 14] == 0


def test_bad_parameters_refused():
    m = _empty_map()
    with pytest.raises(ValueError, match="inflation_radius_m"):
        Costmap2D.from_map(m, robot_radius_m=0.5, inflation_radius_m=0.3)
    with pytest.raises(ValueError, match="unknown_as"):
        Costmap2D.from_map(m, unknown_as="maybe")
    with pytest.raises(ValueError, match="robot_radius_m"):
        Costmap2D.from_map(m, robot_radius_m=float("nan"))
    with pytest.raises(ValueError, match="dynamic_distance_limit_m"):  # was silently raised to 0.55 m
        Costmap2D(m, inflation_radius_m=0.55, dynamic_distance_limit_m=0.3)
    assert Costmap2D(m, inflation_radius_m=1.5).dynamic_distance_limit_m == 1.5
    assert Costmap2D(m, inflation_radius_m=0.55).dynamic_distance_limit_m == 1.0


def test_scan_marks_hits_and_clears_along_beams():
    m = _empty_map()  # 3.0 m x 2.5 m
    cm = Costmap2D.from_map(m, robot_radius_m=0.0, inflation_radius_m=0.1)
    # a hit 1.0 m ahead of a sensor at (0.5, 1.25) facing +x
    cm.update_scan(Pose2D(0.5, 1.25, 0.0), np.array([0.0]), np.array([1.0]), range_max_m=12.0)
    assert cm.cost_at(1.5, 1.25) == LETHAL_OBSTACLE
    assert cm.lethal_mask.sum() == 1
    # now the obstacle is gone: the next beam passes it and hits 2.0 m away -> old mark cleared
    cm.update_scan(Pose2D(0.5, 1.25, 0.0), np.array([0.0]), np.array([2.0]), range_max_m=12.0)
    assert cm.cost_at(1.5, 1.25) == 0
    assert cm.cost_at(2.5, 1.25) == LETHAL_OBSTACLE
    # a beam with no return (inf) clears out to range_max
    cm.update_scan(Pose2D(0.5, 1.25, 0.0), np.array([0.0]), np.array([np.inf]), range_max_m=12.0)
    assert cm.lethal_mask.sum() == 0
    # rotated sensor: beam at +90 deg from heading pi/2 points along -x
    cm.update_scan(Pose2D(2.0, 1.0, math.pi / 2), np.array([math.pi / 2]), np.array([1.2]), range_max_m=12.0)
    assert cm.cost_at(0.8, 1.0) == LETHAL_OBSTACLE
    cm.clear_dynamic()
    assert cm.lethal_mask.sum() == 0
    # obstacle_range: a hit beyond it clears but does not mark
    cm.update_scan(Pose2D(0.5, 1.25, 0.0), np.array([0.0]), np.array([2.0]), range_max_m=12.0,
                   obstacle_range_m=1.5)
    assert cm.lethal_mask.sum() == 0


def test_clearing_never_removes_static_obstacles_and_reveals_unknown():
    grid = np.full((50, 60), -1, dtype=np.int8)
    grid[25, 40] = 100
    cm = Costmap2D.from_map(OccupancyMap(grid, 0.05), robot_radius_m=0.0, inflation_radius_m=0.0,
                            unknown_as="unknown")
    assert cm.cost_at(1.0, 1.275) == NO_INFORMATION
    # a beam through the static obstacle's row that reports no return
    cm.update_scan((0.2, 1.275, 0.0), np.array([0.0]), np.array([np.inf]), range_max_m=5.0)
    assert cm.cost_at(2.025, 1.275) == LETHAL_OBSTACLE  # static stays
    assert cm.cost_at(1.0, 1.275) == 0  # seen free space
    assert cm.cost_at(1.0, 2.0) == NO_INFORMATION


def test_full_scan_vectorised_ring():
    m = _empty_map(100, 100, 0.05)
    cm = Costmap2D.from_map(m, robot_radius_m=0.0, inflation_radius_m=0.0)
    angles = np.deg2rad(np.arange(360.0))
    cm.update_scan((2.5, 2.5, 0.0), angles, np.full(360, 1.0), range_max_m=12.0)
    hits = np.argwhere(cm.lethal_mask)
    x, y = m.cell_to_world(hits[:, 1], hits[:, 0])
    r = np.hypot(x - 2.5, y - 2.5)
    assert len(hits) > 100
    assert np.all(np.abs(r - 1.0) <= 0.05 * math.sqrt(2))
    # everything well inside the ring is free
    assert cm.cost_at(2.5, 2.5) == 0 and cm.cost_at(3.0, 2.7) == 0


def test_mark_points_outside_ignored_and_queries_outside():
    cm = Costmap2D.from_map(_empty_map(), robot_radius_m=0.1, inflation_radius_m=0.2)
    assert cm.mark_points(np.array([[1.0, 1.0], [-5.0, 0.0], [np.nan, 1.0]])) == 1
    assert cm.cost_at(1.0, 1.0) == LETHAL_OBSTACLE
    assert cm.cost_at(-1.0, 0.0) == NO_INFORMATION
    assert not cm.is_free(-1.0, 0.0)
    np.testing.assert_array_equal(cm.is_free(np.array([1.0, 2.0]), np.array([1.0, 1.0])), [False, True])


def test_real_map_costmap(shared_data):
    m = load_map(shared_data / "maps" / "turtlebot3_world.yaml")
    cm = Costmap2D.from_map(m)
    assert cm.costs.dtype == np.uint8 and cm.shape == (384, 384)
    assert np.all(cm.costs[m.occupied_mask] == LETHAL_OBSTACLE)
    # the TurtleBot3 world: the middle one of the 3x3 pillars stands at the world origin
    assert cm.cost_at(0.0, 0.0) == LETHAL_OBSTACLE
    assert cm.is_free(-2.0, -0.5) and cm.is_free(2.0, 0.5)


def test_observed_obstacles_inflate_like_static_ones():
    """Stamped obstacle-layer inflation equals a full distance transform with the same cells static."""
    rng = np.random.default_rng(5)
    base = np.zeros((60, 80), dtype=np.int8)
    base[5:8, 10:40] = 100
    m = OccupancyMap(base, 0.05)
    cm = Costmap2D.from_map(m, robot_radius_m=0.22, inflation_radius_m=0.55, cost_scaling_factor=10.0)
    pts = rng.uniform([0.0, 0.0], [4.0, 3.0], size=(25, 2))
    cm.mark_points(pts)
    ix, iy = m.world_to_cell(pts[:, 0], pts[:, 1])
    both = base.copy()
    both[iy, ix] = 100
    ref = Costmap2D.from_map(OccupancyMap(both, 0.05), robot_radius_m=0.22, inflation_radius_m=0.55,
                             cost_scaling_factor=10.0)
    np.testing.assert_array_equal(cm.costs, ref.costs)
    near = ref.distance_field_m <= cm.dynamic_distance_limit_m
    np.testing.assert_allclose(cm.distance_field_m[near], ref.distance_field_m[near], atol=1e-12)
    cm.clear_dynamic()
    np.testing.assert_array_equal(cm.costs, Costmap2D.from_map(m).costs)


def test_rotated_map_scan_and_numpy_parameters():
    yaw = 0.5
    m = OccupancyMap(np.zeros((60, 60), dtype=np.int8), 0.05, (1.0, 1.0, yaw))
    cm = Costmap2D.from_map(m, robot_radius_m=np.float32(0.0), inflation_radius_m=np.float64(0.0))
    # a sensor at the centre of cell (30, 30) looking along the map's +x axis, hit 1.0 m ahead
    x, y = (float(v) for v in m.cell_to_world(30, 30))
    cm.update_scan((x, y, yaw), np.array([0.0]), np.array([1.0]), range_max_m=12.0)
    hx, hy = x + math.cos(yaw), y + math.sin(yaw)
    assert cm.cost_at(hx, hy) == LETHAL_OBSTACLE
    ix, iy = m.world_to_cell(hx, hy)
    assert (int(ix), int(iy)) == (50, 30)
    assert cm.lethal_mask.sum() == 1


def _cells_crossed(m, sx, sy, ex, ey):
    """The cells the clearing rule crosses on the segments (sx, sy) -> (ex[b], ey[b]), one beam and one
    sample at a time: samples k = 0 .. n - 1 of n = max(|du|, |dv|) (cell units, floored ends) at
    t = k / n, in cell floor(c0 + 0.5 + t (c1 - c0)); samples off the grid are dropped."""
    u0, v0 = m.world_to_map_continuous(sx, sy)
    a, b = math.floor(u0), math.floor(v0)
    cells = set()
    for x, y in zip(ex, ey, strict=True):
        u1, v1 = m.world_to_map_continuous(x, y)
        c, d = math.floor(u1), math.floor(v1)
        n = int(max(abs(c - a), abs(d - b)))
        for k in range(n):
            t = k / max(n, 1)
            cu, cv = math.floor(a + 0.5 + t * (c - a)), math.floor(b + 0.5 + t * (d - b))
            if 0 <= cu < m.width and 0 <= cv < m.height:
                cells.add((cv, cu))
    return cells


def test_scans_clear_and_mark_the_cells_of_a_beam_by_beam_reference():
    """A sequence of random scans (hits, no returns, beams leaving the map, a sensor outside it) on a map of
    unknown space with walls: after each scan the costs are those the documented rules give, walked beam
    by beam in plain Python: crossed cells lose their marks and become seen, then the hits are marked."""
    rng = np.random.default_rng(11)
    grid = np.full((40, 56), -1, dtype=np.int8)
    grid[10, 5:30] = 100
    grid[20:35, 40] = 100
    m = OccupancyMap(grid, 0.05, (-0.3, 0.2, 0.0))
    cm = Costmap2D.from_map(m, robot_radius_m=0.0, inflation_radius_m=0.0, unknown_as="unknown")
    static = grid == 100
    marked, seen = set(), set()
    range_max = 2.0
    poses = [(0.6, 0.9, 0.3), (2.0, 1.6, -2.0), (1.0, 1.1, 1.2), (-0.5, 0.5, 0.0), (2.4, 0.4, 2.9)]
    for sx, sy, sth in poses:
        angles = rng.uniform(-math.pi, math.pi, 120)
        ranges = rng.uniform(0.05, 2.5, 120)  # past range_max: no return
        ranges[rng.random(120) < 0.15] = np.inf
        cm.update_scan((sx, sy, sth), angles, ranges, range_max_m=range_max)
        hit = np.isfinite(ranges) & (ranges < range_max)
        length = np.where(hit, ranges, range_max)
        a = sth + angles
        crossed = _cells_crossed(m, sx, sy, sx + length * np.cos(a), sy + length * np.sin(a))
        marked -= crossed
        seen |= crossed
        hx, hy = sx + ranges[hit] * np.cos(a[hit]), sy + ranges[hit] * np.sin(a[hit])
        ix, iy = m.world_to_cell(hx, hy)
        inside = m.in_bounds(ix, iy)
        marked |= set(zip(iy[inside].tolist(), ix[inside].tolist(), strict=True))
        expected = np.full(grid.shape, NO_INFORMATION, dtype=np.uint8)
        for cells, cost in ((seen, 0), (marked, LETHAL_OBSTACLE)):
            if cells:
                rows, cols = zip(*cells, strict=True)
                expected[list(rows), list(cols)] = cost
        expected[static] = LETHAL_OBSTACLE
        np.testing.assert_array_equal(cm.costs, expected)
    assert len(seen) > 500 and len(marked) > 50  # the scans did reach into the map


def test_the_cost_of_one_point_is_the_vectorised_lookups():
    """cost_at_point (one point, Python floats) gives cost_at's cell on a rotated map: inside, on cell
    edges, outside, and for NaN and infinite coordinates."""
    rng = np.random.default_rng(3)
    grid = np.zeros((30, 40), dtype=np.int8)
    grid[5:9, 10:30] = 100
    grid[20, :] = -1
    m = OccupancyMap(grid, 0.05, (0.4, -0.2, 0.3))
    cm = Costmap2D.from_map(m, robot_radius_m=0.1, inflation_radius_m=0.3, unknown_as="unknown")
    cm.mark_points(np.array([[1.0, 0.8], [1.5, 1.2]]))
    xs = np.concatenate([rng.uniform(-0.5, 2.8, 400), [0.4, 0.45, np.nan, np.inf, -np.inf, 1e300]])
    ys = np.concatenate([rng.uniform(-0.8, 2.2, 400), [-0.2, -0.15, 0.5, 0.5, np.nan, -1e300]])
    expected = cm.cost_at(xs, ys)
    got = [cm.cost_at_point(float(x), float(y)) for x, y in zip(xs, ys, strict=True)]
    assert got == expected.tolist()
    assert len(set(got)) >= 4  # free, inflated, lethal and unknown cells were all asked
