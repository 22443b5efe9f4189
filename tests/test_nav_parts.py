"""The navigator's parts on their own, with known answers: goals (nav.goals), its own references
(nav.maneuvers), its view of space (nav.surroundings), on a real costmap and A*."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nav.config import NavigatorConfig
from nav.goals import MAX_GOAL_HEADING_RAD, at_goal, checked_goal, goal_pose, plan_path
from nav.maneuvers import approach_reference, backup_reference
from nav.surroundings import Surroundings
from planner.astar import AStarPlanner
from planner.costmap import Costmap2D
from planner.errors import StartOccupied
from planner.maps import OccupancyMap
from planner.types import Path

CFG = NavigatorConfig()


def _room(width_m=8.0, height_m=5.0, res=0.05) -> OccupancyMap:
    g = np.zeros((int(height_m / res), int(width_m / res)), dtype=np.int8)
    g[0, :] = g[-1, :] = 100
    g[:, 0] = g[:, -1] = 100
    return OccupancyMap(grid=g, resolution_m=res, origin=(0.0, 0.0, 0.0))


@pytest.fixture
def space():
    cm = Costmap2D(_room(), robot_radius_m=CFG.robot_radius_m)
    return cm, Surroundings(CFG, cm)


def test_checked_goal_wraps_the_heading_and_refuses_what_is_not_a_goal():
    assert checked_goal(1, 2.5) == (1.0, 2.5, None)
    x, y, th = checked_goal(1.0, 2.0, 3 * math.pi / 2)
    assert (x, y) == (1.0, 2.0) and th == pytest.approx(-math.pi / 2)
    for bad in ((math.nan, 1.0), (1.0, math.inf), (True, 1.0), ("1", 1.0)):
        with pytest.raises(ValueError, match="must be a finite number"):
            checked_goal(*bad)
    with pytest.raises(ValueError, match="not a usable heading"):
        checked_goal(0.0, 0.0, MAX_GOAL_HEADING_RAD * 2)


def test_goal_pose_and_at_goal():
    path = Path(poses=np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.7]]))
    assert goal_pose((1.0, 1.0, None), path).tolist() == [1.0, 1.0, 0.7]
    assert goal_pose((1.0, 1.0, None), None).tolist() == [1.0, 1.0, 0.0]
    g = np.array([1.0, 1.0, 0.5])
    ok, d, e = at_goal(CFG, np.array([1.0, 1.0 + CFG.xy_goal_tolerance_m / 2, 0.5, 0.0, 0.0]), g, True)
    assert ok and d == pytest.approx(CFG.xy_goal_tolerance_m / 2) and e == 0.0
    # moving, or turned away, is not there yet; without a heading the turn does not count
    assert not at_goal(CFG, np.array([1.0, 1.0, 0.5, 0.2, 0.0]), g, True)[0]
    assert not at_goal(CFG, np.array([1.0, 1.0, 2.0, 0.0, 0.0]), g, True)[0]
    assert at_goal(CFG, np.array([1.0, 1.0, 2.0, 0.0, 0.0]), g, False) == (True, 0.0, 0.0)


def test_plan_path_from_a_start_in_the_inscribed_zone_joins_the_nearest_free_cell(space):
    cm, around = space
    astar = AStarPlanner(cm)
    start = np.array([0.1, 2.5, 0.0])  # 0.1 m from the wall: inside the inscribed radius
    with pytest.raises(StartOccupied):
        plan_path(astar, lambda s: None, start, (4.0, 2.5, None))
    free = around.free_start_near(start)
    assert free is not None and math.hypot(free[0] - start[0], free[1] - start[1]) <= CFG.free_start_search_radius_m
    path = plan_path(astar, around.free_start_near, start, (4.0, 2.5, None))
    np.testing.assert_array_equal(path.poses[0], start)  # joined from the robot's own pose
    np.testing.assert_allclose(path.poses[1, :2], free, atol=cm.resolution_m)
    # no goal heading: the path ends along its last segment
    d = path.poses[-1, :2] - path.poses[-2, :2]
    assert path.poses[-1, 2] == pytest.approx(math.atan2(d[1], d[0]))


def test_segment_and_path_checks_see_a_wall_and_leave_the_robot_out(space):
    cm, around = space
    line = np.array([[1.0, 2.5, 0.0], [5.0, 2.5, 0.0]])
    assert not around.segment_blocked(line)
    cm.mark_points(np.array([[3.0, 2.5]]))
    assert around.segment_blocked(line)
    # the mark is within the robot's radius of skip_xy: it does not count there
    assert not around.segment_blocked(np.array([[3.0, 2.5, 0.0], [3.05, 2.5, 0.0]]), skip_xy=(3.0, 2.5))
    ahead = np.column_stack([np.linspace(1.0, 5.0, 81), np.full(81, 2.5), np.zeros(81)])
    assert around.path_ahead_blocked(ahead, np.array([1.0, 2.5, 0.0, 0.0, 0.0]))
    # a mark beyond path_check_distance_m ahead is not looked at (yet)
    x_mark = 1.0 + CFG.path_check_distance_m + 0.5
    cm.clear_dynamic()
    cm.mark_points(np.array([[x_mark, 2.5]]))
    long_ahead = np.column_stack([np.linspace(1.0, 7.0, 121), np.full(121, 2.5), np.zeros(121)])
    assert around.segment_blocked(long_ahead)
    assert not around.path_ahead_blocked(long_ahead, np.array([1.0, 2.5, 0.0, 0.0, 0.0]))
    x0, y0, x1, y1 = around.map_bounds()
    assert (x0, y0) == (0.0, 0.0) and (x1, y1) == pytest.approx((8.0, 5.0))


def test_scan_hits_near_the_robot_are_thinned(space):
    _, around = space
    scan = {"ranges": [1.0, 1.0, 1.0, 10.0], "angle_min": 0.0, "angle_increment": 1e-3, "range_min": 0.1,
            "range_max": 8.0, "pose": (2.03, 2.53, 0.0)}
    around.on_scan(scan)
    assert around.obstacle_points.shape == (3, 2)  # the 10 m beam is beyond range_max: no hit
    near = around.nearby_obstacles(np.array([2.03, 2.53, 0.0]))
    assert len(near) == 1 and near[0] == pytest.approx([3.03, 2.53], abs=1e-5)  # three hits in one cell
    assert len(around.nearby_obstacles(np.array([3.03 - CFG.obstacle_range_m - 0.1, 2.53, 0.0]))) == 0


def test_backup_reference_backs_up_the_distance_facing_forward():
    x = np.array([2.0, 1.0, math.pi / 2, 0.0, 0.0])
    ref = backup_reference(CFG, x)
    assert ref.kind == "backup"
    q, dq, _ = ref.sample(ref.duration_s + 1.0)
    np.testing.assert_allclose(q, [2.0, 1.0 - CFG.recovery_backup_distance_m, math.pi / 2], atol=1e-9)
    assert not dq.any()
    _, dq_mid, _ = ref.sample(ref.duration_s / 2)
    assert dq_mid[1] < 0 and abs(dq_mid[0]) < 1e-12  # moving backwards along -y


@pytest.mark.parametrize("v0", [0.0, 0.2])
def test_approach_reference_ends_at_rest_on_the_goal_with_its_heading(space, v0):
    _, around = space
    x = np.array([2.0, 2.5, 0.0, v0, 0.0])
    g = np.array([3.0, 2.8, 1.0])
    ref = approach_reference(CFG, x, g, True, around.segment_blocked)
    q, dq, _ = ref.sample(ref.duration_s + 1.0)
    np.testing.assert_allclose(q, g, atol=1e-9)
    assert not dq.any()
    assert math.hypot(*ref.sample(0.0)[1][:2]) == pytest.approx(v0, abs=0.02)  # starts at the robot's speed
    # no goal heading: it ends where the drive ends, without a turn
    q, _, _ = approach_reference(CFG, x, g, False, around.segment_blocked).sample(100.0)
    np.testing.assert_allclose(q[:2], g[:2], atol=1e-9)


def test_approach_reference_refuses_a_blocked_line(space):
    cm, around = space
    cm.mark_points(np.array([[2.5, 2.5]]))
    x = np.array([1.5, 2.5, 0.0, 0.0, 0.0])
    assert approach_reference(CFG, x, np.array([3.5, 2.5, 0.0]), False, around.segment_blocked) is None
