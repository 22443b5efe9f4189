"""Navigator: reference profiles (known answers) and the state machine on a real costmap, A*, plant and
controller (no lidar: obstacles are marked in the costmap directly)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nav.config import NavigatorConfig
from nav.follower import PathFollowerPlanner, project_on_polyline, prune_to_nearest
from nav.navigator import NAV_STATES, Navigator, NavState
from nav.profiles import (
    HoldReference,
    PathReference,
    Profile1D,
    RotateReference,
    stop_reference,
)
from planner.types import Path


@pytest.mark.parametrize(("dist", "v0"), [(1.0, 0.0), (1.0, 0.25), (0.05, 0.25), (3.0, 0.4), (0.3, 0.6)])
def test_stop_profile_ends_at_rest_exactly_on_the_mark(dist, v0):
    p = Profile1D.stop_at(dist, v0, v_max=0.4, a_acc=0.5, a_dec=0.15)
    assert p.length == pytest.approx(dist, abs=1e-9)
    t = np.linspace(0, p.duration_s + 1.0, 4001)
    s, v, a = np.array([p.eval(tt) for tt in t]).T
    assert v[0] == pytest.approx(v0)
    assert s.max() <= dist + 1e-9          # never past the mark: no overshoot
    assert np.all(np.diff(s) >= -1e-12)    # monotone
    assert abs(v[-1]) < 1e-9 and s[-1] == pytest.approx(dist)
    assert np.max(np.abs(np.diff(v))) < 0.01  # continuous speed
    assert v.max() <= max(0.4, v0) + 1e-9


def test_path_reference_derivatives_match_finite_differences_on_a_circle():
    R = 2.0
    phi = np.linspace(0, math.pi / 2, 400)
    xy = np.column_stack([R * np.sin(phi), R - R * np.cos(phi)])  # starts at origin heading +x, turns left
    prof = Profile1D.stop_at(R * math.pi / 2 * 0.99, 0.2, 0.4, 0.5, 0.3)
    ref = PathReference(xy, prof)
    h = 1e-3
    for t in (0.5, 2.0, 4.0):
        q, dq, ddq = ref.sample(t)
        qp, dqp, _ = ref.sample(t + h)
        qm, dqm, _ = ref.sample(t - h)
        assert np.allclose((qp[:2] - qm[:2]) / (2 * h), dq[:2], atol=2e-3)
        assert np.allclose((dqp - dqm) / (2 * h), ddq, atol=5e-3)
        v = math.hypot(dq[0], dq[1])
        assert dq[2] == pytest.approx(v / R, rel=0.03)  # yaw rate = v * curvature
        assert math.hypot(q[0], q[1] - R) == pytest.approx(R, abs=1e-3)


def test_rotate_reference_turns_by_delta_and_stops():
    ref = RotateReference([1.0, 2.0], 3.0, 1.0, 0.0, 0.6, 0.6)  # wraps past +pi
    q_end, dq_end, _ = ref.sample(ref.duration_s + 0.1)
    assert q_end[2] == pytest.approx(4.0 - 2 * math.pi)
    assert np.allclose(q_end[:2], [1.0, 2.0]) and dq_end[2] == 0.0


def test_stop_reference_brakes_along_heading():
    x = np.array([0.0, 0.0, math.pi / 2, 0.3, 0.0])
    ref = stop_reference(x, 0.5)
    q, dq, _ = ref.sample(10.0)
    assert q[1] == pytest.approx(0.09) and abs(q[0]) < 1e-12 and np.allclose(dq, 0)


def test_projection_on_polyline():
    s, cum = project_on_polyline(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), [1.2, 0.5])
    assert s == pytest.approx(1.5) and cum[-1] == pytest.approx(2.0)


def test_prune_keeps_the_path_from_the_nearest_vertex_on():
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    assert np.array_equal(prune_to_nearest(poses, [1.9, 0.3]), poses[2:])
    assert np.array_equal(prune_to_nearest(poses, [-5.0, 0.0]), poses)


def test_every_navigator_setting_names_its_unit():
    import dataclasses
    import typing

    units = ("_m", "_s", "_rad", "_mps", "_radps", "_mps2", "_radps2", "_nm")
    hints = typing.get_type_hints(NavigatorConfig)
    names = [f.name for f in dataclasses.fields(NavigatorConfig)] if dataclasses.is_dataclass(NavigatorConfig) \
        else list(NavigatorConfig.model_fields)
    # counts, ratios and gains are dimensionless
    dimensionless = {"max_recoveries", "max_approach_tries", "approach_bezier_min_samples", "replan_min_gain",
                     "cancel_decel_factor", "cost_scaling_factor", "astar_alpha"}
    for name in names:
        assert name.endswith(units) or name in dimensionless, name
        if name in dimensionless and hints[name] is float:
            assert name.endswith(("_gain", "_factor", "_alpha")), name


def test_nav_states_are_the_wire_strings():
    from protocol import NAV_STATES as WIRE

    assert NAV_STATES == WIRE
    assert [s.value for s in NavState] == list(WIRE)
    # a state is its wire string: equal, same hash, same JSON
    import json

    assert NavState.GOAL_REACHED == "goal_reached" and str(NavState.BLOCKED) == "blocked"
    assert json.dumps({"s": NavState.FOLLOWING}) == '{"s": "following"}'


def test_follower_satisfies_the_local_planner_protocol_and_stops_at_the_path_end():
    from planner.interfaces import LocalPlanner

    cfg = NavigatorConfig()
    follower = PathFollowerPlanner(cfg)
    assert isinstance(follower, LocalPlanner)
    path = Path(poses=np.column_stack([np.linspace(0.0, 2.0, 41), np.zeros(41), np.zeros(41)]))
    ref = follower.compute_plan(np.zeros(3), (0.0, 0.0), path).reference
    assert isinstance(ref, PathReference)
    q_end, dq_end, _ = ref.sample(ref.duration_s + 1.0)
    assert np.allclose(q_end[:2], [2.0, 0.0], atol=1e-9) and np.allclose(dq_end, 0.0)  # at rest on the end
    # robot behind the path, facing away from it and at rest: turns in place towards it first
    ref = follower.compute_plan(np.array([0.0, 0.0, math.pi]), (0.0, 0.0), path).reference
    assert isinstance(ref, RotateReference)
    # at the end already: holds
    assert isinstance(follower.compute_plan(np.array([2.0, 0.0, 0.0]), (0.0, 0.0), path).reference, HoldReference)


def test_the_path_follower_is_registered_and_returns_a_local_plan():
    from planner.interfaces import TimedReference
    from planner.registry import LOCAL_PLANNERS, make_local_planner
    from planner.types import LocalPlan

    assert LOCAL_PLANNERS["path"] is PathFollowerPlanner
    cfg = NavigatorConfig()
    follower = make_local_planner("path", cfg=cfg)
    assert isinstance(follower, PathFollowerPlanner) and follower.cfg is cfg
    path = Path(poses=np.column_stack([np.linspace(0.0, 2.0, 41), np.zeros(41), np.zeros(41)]))
    x = np.array([0.0, 0.1, 0.0])
    plan = follower.compute_plan(x, (0.1, 0.0), path)
    ref = follower.compute_reference(x, (0.1, 0.0), path)
    assert isinstance(plan, LocalPlan) and plan.trajectory is None and isinstance(plan.reference, TimedReference)
    assert plan.kind == "path" == ref.kind and plan.duration_s == ref.duration_s
    for t in (0.0, 0.5, plan.duration_s + 1.0):
        for got, want in zip(plan.reference.sample(t), ref.sample(t), strict=True):
            np.testing.assert_array_equal(got, want)


# ------------------------------------------------------------------------------------- closed loop


def _room(width_m=8.0, height_m=5.0, res=0.05):
    from planner.maps import OccupancyMap

    g = np.zeros((int(height_m / res), int(width_m / res)), dtype=np.int8)
    g[0, :] = g[-1, :] = 100
    g[:, 0] = g[:, -1] = 100
    return OccupancyMap(grid=g, resolution_m=res, origin=(0.0, 0.0, 0.0))


class _Loop:
    """Plant (RK4, 1 kHz) + navigator at 100 Hz, without a lidar."""

    def __init__(self, occ, x0, cfg=None, controller_id="abhsmc"):
        from controller import make_controller
        from planner.astar import AStarPlanner
        from planner.costmap import Costmap2D
        from sim.dynamics import RobotParams

        self.cfg = cfg or NavigatorConfig()
        self.params = RobotParams()
        self.costmap = Costmap2D(occ, robot_radius_m=self.cfg.robot_radius_m)
        ctl = make_controller(controller_id, robot_params=self.params)
        self.nav = Navigator(self.cfg, self.costmap, AStarPlanner(self.costmap, alpha=2.0),
                             PathFollowerPlanner(self.cfg), ctl)
        self.x = np.asarray(x0, dtype=float)
        self.t = 0.0
        self.xs = []
        self.events = []

    def run(self, seconds, until=("goal_reached", "failed"), hook=None):
        from sim.dynamics import dynamics
        from sim.integrate import rk4_step

        for _ in range(int(round(seconds / 0.01))):
            if hook is not None:
                hook(self)
            u, _ = self.nav.control(self.t, self.x)
            for i in range(10):
                self.x = rk4_step(dynamics, self.t + i * 1e-3, self.x, u, 1e-3, self.params)
            self.t += 0.01
            self.xs.append(self.x.copy())
            self.events += self.nav.drain_events()
            if self.nav.state in until:
                break
        return np.array(self.xs)


def test_reaches_goal_with_heading_and_no_overshoot():
    loop = _Loop(_room(), [1.0, 2.5, 0.0, 0.25, 0.0])
    loop.nav.set_goal(0.0, loop.x, 5.0, 2.5, math.pi / 2)
    assert loop.nav.state == "planning"
    xs = loop.run(40.0)
    assert loop.nav.state == "goal_reached"
    assert math.hypot(xs[-1, 0] - 5.0, xs[-1, 1] - 2.5) < 0.05
    assert abs((xs[-1, 2] - math.pi / 2 + math.pi) % (2 * math.pi) - math.pi) < 0.1
    assert xs[:, 0].max() < 5.0 + 0.05  # never drove past the goal
    states = [e["detail"]["state"] for e in loop.events if e["kind"] == "nav_state"]
    assert states == ["planning", "following", "goal_reached"]
    # the events carry plain strings (what the wire publishes), not the enum
    assert all(type(e["detail"]["state"]) is str and type(e["detail"]["previous"]) is str
               for e in loop.events if e["kind"] == "nav_state")


def test_blocked_path_replans_around_a_new_obstacle():
    loop = _Loop(_room(), [1.0, 2.5, 0.0, 0.0, 0.0])
    loop.nav.set_goal(0.0, loop.x, 6.5, 2.5, None)
    marked = []

    def drop(lp):
        if not marked and lp.x[0] > 2.0:
            # a 0.4 m wide block across the straight path, 1.2 m ahead
            xs, ys = np.meshgrid(np.arange(3.2, 3.6, 0.05), np.arange(2.3, 2.7, 0.05))
            lp.costmap.mark_points(np.column_stack([xs.ravel(), ys.ravel()]))
            marked.append(lp.t)

    xs = loop.run(60.0, hook=drop)
    kinds = [e["kind"] for e in loop.events]
    assert "path_blocked" in kinds and loop.nav.replans >= 1
    assert loop.nav.state == "goal_reached"
    # the robot went around the block: its centre never entered the block's inflated core
    inside = (xs[:, 0] > 3.2 - 0.22) & (xs[:, 0] < 3.6 + 0.22) & (np.abs(xs[:, 1] - 2.5) < 0.2 + 0.22)
    assert not inside.any()


def test_unreachable_goal_recovers_then_fails_with_typed_reason():
    cfg = NavigatorConfig(max_recoveries=2, blocked_timeout_s=1.0)
    loop = _Loop(_room(), [1.0, 2.5, 0.0, 0.0, 0.0], cfg=cfg)
    loop.nav.set_goal(0.0, loop.x, 6.5, 2.5, None)
    walled = []

    def wall(lp):
        if not walled and lp.t > 1.0:
            ys = np.arange(0.0, 5.0, 0.025)
            lp.costmap.mark_points(np.column_stack([np.full_like(ys, 4.5), ys]))
            walled.append(lp.t)

    xs = loop.run(60.0, hook=wall)
    states = [e["detail"]["state"] for e in loop.events if e["kind"] == "nav_state"]
    assert "blocked" in states and "recovery" in states
    assert loop.nav.state == "failed" and loop.nav.failure_reason == "no_path_found"
    assert loop.nav.recoveries == 2
    assert xs[:, 0].max() < 4.5 - 0.22  # never touched the wall
    assert xs[:, 3].min() == pytest.approx(-0.13, abs=0.01)  # backed up at the paper robot's 0.13 m/s
    assert abs(xs[-1, 3]) < 0.05        # and stopped


def test_occupied_goal_is_refused_and_state_kept():
    from planner.errors import GoalOccupied, GoalOutsideMap

    loop = _Loop(_room(), [1.0, 2.5, 0.0, 0.0, 0.0])
    with pytest.raises(GoalOccupied):
        loop.nav.set_goal(0.0, loop.x, 0.05, 2.5)
    with pytest.raises(GoalOutsideMap):
        loop.nav.set_goal(0.0, loop.x, 50.0, 2.5)
    with pytest.raises(ValueError, match="finite"):
        loop.nav.set_goal(0.0, loop.x, float("nan"), 2.5)
    assert loop.nav.state == "idle" and loop.nav.goal is None


def test_goal_heading_is_wrapped_and_an_absurd_one_refused():
    from planner.errors import GoalOutsideMap

    loop = _Loop(_room(), [1.0, 2.5, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"theta_rad = 1e\+30 rad is not a usable heading"):
        loop.nav.set_goal(0.0, loop.x, 6.5, 2.5, 1e30)
    assert loop.nav.state == "idle" and loop.nav.goal is None
    loop.nav.set_goal(0.0, loop.x, 6.5, 2.5, 2 * math.pi + 0.5)
    assert loop.nav.goal[2] == pytest.approx(0.5, abs=1e-12)
    # a huge coordinate is named readably, not with its 309 digits
    with pytest.raises(GoalOutsideMap, match=r"goal \(1e\+308 m, 2\.500 m\) is outside the map") as exc:
        loop.nav.set_goal(0.0, loop.x, 1e308, 2.5)
    assert len(str(exc.value)) < 200


def test_cancel_stops_the_robot():
    loop = _Loop(_room(), [1.0, 2.5, 0.0, 0.3, 0.0])
    loop.nav.set_goal(0.0, loop.x, 6.5, 2.5)
    loop.run(2.0)
    loop.nav.cancel(loop.t, loop.x)
    xs = loop.run(3.0, until=())
    assert loop.nav.state == "idle" and abs(xs[-1, 3]) < 0.01


def test_start_in_inscribed_zone_plans_from_nearest_free_cell():
    loop = _Loop(_room(), [2.0, 2.5, 0.0, 0.0, 0.0])
    loop.costmap.mark_points(np.array([[2.0, 2.35]]))  # an obstacle 0.15 m beside the robot (< 0.22 m radius)
    assert loop.costmap.cost_at(2.0, 2.5) >= 253
    loop.nav.set_goal(0.0, loop.x, 6.0, 2.5)
    path = loop.nav.global_path.poses
    assert np.allclose(path[0, :2], [2.0, 2.5])                 # joined from the robot position
    assert loop.costmap.cost_at(path[1, 0], path[1, 1]) < 253   # then from a free cell
    assert np.hypot(*(path[1, :2] - [2.0, 2.5])) <= 0.3
