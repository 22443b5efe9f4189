"""Robots of one world share it: each is a moving obstacle of its footprint in the others' lidar, costmap
and clearance; they start apart on free cells and drive to different goals; the table they share holds
across processes (a memory-mapped file) and keeps a robot's last pose for its restart."""

from __future__ import annotations

import math
import multiprocessing
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from nav.navsim import NavSimulation
from nav.simworld import FLEET_MARGIN_M, FleetTable, SimulatedWorld, fleet_world, spread_poses
from nav.world import load_world, load_world_map
from planner.costmap import INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE
from robot.fleet import create_fleet_file, open_fleet_file

WORLD = Path(__file__).resolve().parents[1] / "examples" / "worlds" / "paper_experiment.yaml"


def _noise_free_world():
    w = load_world(WORLD)
    return replace(w, lidar=w.lidar.model_copy(update={"noise_std_m": 0.0, "noise_relative": 0.0}))


def _pair(n=2):
    world = _noise_free_world()
    occ = load_world_map(world)
    fleet = FleetTable.in_memory(n)
    sims = []
    for k in range(n):
        w = fleet_world(world, occ, k, n)
        sim = NavSimulation(w, controller_id=w.controller, record=False)
        sim.truth.join_fleet(fleet, k, sim.state_vector)
        sims.append(sim)
    return world, fleet, sims


def _ray_circle(px, py, ang, cx, cy, r):
    """Distance along the ray from (px, py) at angle ``ang`` to the circle (analytic), or inf."""
    dx, dy = math.cos(ang), math.sin(ang)
    ox, oy = cx - px, cy - py
    proj = ox * dx + oy * dy
    perp2 = ox * ox + oy * oy - proj * proj
    if proj <= 0 or perp2 > r * r:
        return math.inf
    return proj - math.sqrt(r * r - perp2)


def test_starts_are_free_and_apart_and_goals_differ():
    world = load_world(WORLD)
    occ = load_world_map(world)
    r = world.navigator.robot_radius_m
    members = [fleet_world(world, occ, k, 3) for k in range(3)]
    assert members[0].robot.start == world.robot.start and members[0].goal == world.goal, "robot 1 is the world's"
    truth = SimulatedWorld(occ, world.obstacles, r, world.lidar.unknown_is_obstacle)
    gap = 2 * r + FLEET_MARGIN_M
    for attr in ("start", "goal"):
        pts = [m.robot.start if attr == "start" else m.goal for m in members]
        for i in range(3):
            assert truth.clearance_m(pts[i][0], pts[i][1]) >= world.navigator.min_obstacle_dist_m
            for j in range(i):
                assert math.hypot(pts[i][0] - pts[j][0], pts[i][1] - pts[j][1]) >= gap - 1e-9, (attr, i, j)
    # side by side: the offset is across the start heading (theta 0 here: along y), one pitch for the first
    s0, s1 = members[0].robot.start, members[1].robot.start
    assert s1[0] == pytest.approx(s0[0]) and abs(s1[1] - s0[1]) == pytest.approx(gap)
    assert members[1].goal != members[0].goal


def test_spread_poses_refuses_a_start_without_room():
    with pytest.raises(ValueError, match="only 1 free poses"):
        spread_poses(lambda x, y: -1.0, (0.0, 0.0, 0.0), 2, 0.7, max_search_m=2.0)


def test_each_robot_is_in_the_others_lidar_costmap_and_clearance():
    world, fleet, (a, b) = _pair()
    r = world.navigator.robot_radius_m
    bx, by = b.state_vector[:2]
    assert np.allclose(fleet.circles(exclude=0), [[bx, by, r]])
    a.step()  # step 0 scans
    scan = a.last_scan
    sx, sy, sth = scan["pose"]
    angles = sth + scan["angle_min"] + scan["angle_increment"] * np.arange(len(scan["ranges"]))
    expected = np.array([_ray_circle(sx, sy, t, bx, by, r) for t in angles])
    hits_b = np.isfinite(expected)
    assert hits_b.sum() >= 5, "B subtends several beams at 0.74 m"
    ranges = np.asarray(scan["ranges"])
    # every beam toward B ends on B's circle (nothing of the map lies between them)
    assert np.allclose(ranges[hits_b], expected[hits_b], atol=1e-9)
    d = math.hypot(bx - sx, by - sy)
    assert ranges[hits_b].min() == pytest.approx(d - r, abs=1e-3)
    # the costmap's obstacle layer marks B's near side lethal and its footprint within the inscribed radius
    cm = a.costmap
    k = int(np.argmin(np.where(hits_b, expected, np.inf)))
    hx, hy = sx + expected[k] * math.cos(angles[k]), sy + expected[k] * math.sin(angles[k])
    assert int(cm.cost_at(hx, hy)) == LETHAL_OBSTACLE
    assert int(cm.cost_at(bx, by)) >= INSCRIBED_INFLATED_OBSTACLE
    # clearance footprint to footprint: centre distance minus both radii
    ax, ay = a.state_vector[:2]
    gap = math.hypot(ax - bx, ay - by) - 2 * r
    assert a.clearance_m() == pytest.approx(gap), "B is nearer than any wall"
    alone = SimulatedWorld(a.occupancy_map, world.obstacles, r, world.lidar.unknown_is_obstacle)
    assert alone.clearance_m(ax, ay) > gap


def test_a_robot_alone_does_not_see_the_other():
    world = _noise_free_world()
    occ = load_world_map(world)
    w1 = fleet_world(world, occ, 1, 2)
    alone = NavSimulation(fleet_world(world, occ, 0, 2), record=False)
    alone.step()
    bx, by = w1.robot.start[:2]
    assert int(alone.costmap.cost_at(bx, by)) < INSCRIBED_INFLATED_OBSTACLE, "free where B would be"


def test_moving_peer_moves_in_the_scan():
    world, fleet, (a, b) = _pair()
    r = world.navigator.robot_radius_m
    ax, ay, _ = a.state_vector[:3]
    fleet.put(1, ax + 1.5, ay, 0.0, r)  # B now 1.5 m straight ahead of A
    for _ in range(a._scan_every):
        a.step()
    scan = a.last_scan
    sx, sy, sth = scan["pose"]
    ranges = np.asarray(scan["ranges"])
    angles = sth + scan["angle_min"] + scan["angle_increment"] * np.arange(len(ranges))
    expected = np.array([_ray_circle(sx, sy, t, ax + 1.5, ay, r) for t in angles])
    hit = np.isfinite(expected)
    assert hit.any() and np.allclose(ranges[hit], expected[hit], atol=1e-9)


def _writer(path: str, slot: int, n: int) -> None:
    table = open_fleet_file(path)
    for i in range(n):
        table.put(slot, float(i), -float(i), 0.5, 0.22)


def test_the_table_is_shared_between_processes(tmp_path):
    path = create_fleet_file(tmp_path / "fleet.bin", 3)
    ctx = multiprocessing.get_context("fork")  # a process of its own, mapping the file itself
    p = ctx.Process(target=_writer, args=(str(path), 2, 2000))
    p.start()
    table = open_fleet_file(path)
    seen = []
    while p.is_alive() or not seen:
        got = table.read(2)
        if got is not None:
            seen.append(got)
    p.join()
    assert p.exitcode == 0
    assert all(x == -y and th == 0.5 and rr == 0.22 for x, y, th, rr in seen), "never half of two writes"
    assert table.read(2) == (1999.0, -1999.0, 0.5, 0.22), "the last pose stays for a restart"
    assert table.read(0) is None and table.read(1) is None
    assert np.allclose(table.circles(exclude=0), [[1999.0, -1999.0, 0.22]])


def test_a_bad_fleet_file_is_named(tmp_path):
    bad = tmp_path / "f.bin"
    bad.write_bytes(b"123")
    with pytest.raises(ValueError, match="not a whole number"):
        open_fleet_file(bad)
    with pytest.raises(ValueError, match="not found"):
        open_fleet_file(tmp_path / "none.bin")
    with pytest.raises(ValueError, match="slots 0..1"):
        FleetTable.in_memory(2).put(2, 0, 0, 0, 0.2)


def test_a_restarted_robot_resumes_where_it_stood():
    world = load_world(WORLD)
    occ = load_world_map(world)
    w = fleet_world(world, occ, 1, 2, resume=(-2.0, 4.3, 0.4))
    assert w.robot.start == (-2.0, 4.3, 0.4) and w.robot.initial_velocity == (0.0, 0.0)
    assert w.goal == fleet_world(world, occ, 1, 2).goal


def test_a_robot_is_never_placed_behind_a_wall():
    from planner.maps import OccupancyMap

    # a 6 m x 3 m room split by a wall at x = 3 m: the free point 1.2 m across it is refused, the one
    # beside the start on its own side taken
    grid = np.zeros((60, 120), dtype=np.int8)
    grid[:, 59:61] = 100
    grid[[0, -1], :] = 100
    grid[:, [0, -1]] = 100
    occ = OccupancyMap(grid, resolution_m=0.05)
    truth = SimulatedWorld(occ, [], 0.22, True)
    near = truth.reachable_clearance((2.4, 1.5), 0.1)
    assert near(2.4, 1.5) == pytest.approx(truth.clearance_m(2.4, 1.5))
    assert truth.clearance_m(3.6, 1.5) > 0.1 and near(3.6, 1.5) == -math.inf, "free, but across the wall"
    poses = spread_poses(near, (2.4, 1.5, 0.0), 3, 0.74)
    assert all(x < 3.0 for x, _, _ in poses)
