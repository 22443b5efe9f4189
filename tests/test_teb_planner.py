"""Behaviour of the TEB local planner: known answers, obstacles, homotopy, warm start, sampler, API."""

from __future__ import annotations

import numpy as np
import pytest

from planner.errors import NoValidControl
from planner.teb import (
    ObstacleSet,
    TebConfig,
    TebLocalPlanner,
    TebTrajectory,
    TimedElasticBand,
    TrajectorySampler,
    costmap_lookup,
    init_band,
    make_obstacles,
    obstacle_points_from_costmap,
    optimize_band,
    select_local_goal,
    thin_points,
)
from planner.teb.band import auto_resize
from planner.teb.terms import kinematics
from planner.teb.terms._common import segment_velocities
from planner.types import Path


def _straight_path(length_m: float = 6.0, step_m: float = 0.05) -> Path:
    xs = np.arange(0.0, length_m + 1e-9, step_m)
    return Path(np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)]))


def _optimise(cfg, start, goal, obstacles=None, cycles=6, v0=(0.0, 0.0), goal_vel=(0.0, 0.0)):
    band = init_band(start, goal, max_vel_x=cfg.max_vel_x_mps, max_vel_theta=cfg.max_vel_theta_radps, dt_ref=cfg.dt_ref_s)
    res = None
    for _ in range(cycles):
        res = optimize_band(band, cfg, start_velocity=v0, goal_velocity=goal_vel, obstacles=obstacles or ObstacleSet())
    return band, res


def test_straight_band_is_time_optimal_trapezoid() -> None:
    """Free space, rest to rest over 3 m: a straight line at max_vel_x with bounded accelerations.

    Continuous-time answer: T = d/v_max + v_max/a_max = 7.5 s + 0.8 s = 8.3 s; the band's
    discretisation (segment-mean velocities, accelerations between segment midpoints) must agree
    to 1 %, with the cruise speed at v_max. Stiff limit weights and zero epsilon make the soft
    bounds (nearly) hard.
    """
    cfg = TebConfig(weight_max_vel_x=1000, weight_acc_lim_x=1000, weight_max_vel_theta=1000,
                    weight_acc_lim_theta=1000, penalty_epsilon=0.0)
    band, _ = _optimise(cfg, np.array([0.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0]), cycles=8)
    sv = segment_velocities(band.poses, band.dts)
    assert np.max(np.abs(band.poses[:, 1])) < 1e-6 and np.max(np.abs(band.poses[:, 2])) < 1e-6
    assert band.total_time_s == pytest.approx(8.3, rel=0.01)
    mid = sv.v[len(sv.v) // 3: 2 * len(sv.v) // 3]
    np.testing.assert_allclose(mid, 0.4, atol=0.004)
    # accelerations between segment midpoints (and the rest states at t = 0 and t = T)
    acc = np.diff(np.concatenate([[0.0], sv.v, [0.0]])) / np.concatenate(
        [[0.5 * band.dts[0]], 0.5 * (band.dts[1:] + band.dts[:-1]), [0.5 * band.dts[-1]]])
    assert np.max(np.abs(acc)) <= 0.5 * 1.02
    # ΔT stay in the auto-resize band dt_ref ± dt_hysteresis
    assert np.all(band.dts > 0.2 - 1e-9) and np.all(band.dts < 0.4 + 1e-9)


def test_default_weights_respect_bounds_up_to_soft_margin() -> None:
    cfg = TebConfig()
    band, _ = _optimise(cfg, np.array([0.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0]))
    sv = segment_velocities(band.poses, band.dts)
    # soft constraint: the optimum lies between max_vel_x - eps and slightly above max_vel_x
    assert 0.3 < sv.v.max() < 0.42
    assert 3.0 / 0.42 < band.total_time_s < 3.0 / 0.3 + 0.8


def test_blocking_obstacle_keeps_min_obstacle_dist() -> None:
    cfg = TebConfig()
    obs = make_obstacles(circles=np.array([[1.5, 0.0, 0.15]]))
    start, goal = np.array([0.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])
    band = init_band(start, goal, max_vel_x=0.4, max_vel_theta=0.3, dt_ref=0.3, waypoints=np.array([[1.5, 0.6]]))
    for _ in range(6):
        optimize_band(band, cfg, start_velocity=(0.0, 0.0), goal_velocity=(0.0, 0.0), obstacles=obs)
    d = np.hypot(band.poses[:, 0] - 1.5, band.poses[:, 1]) - 0.15
    assert d.min() >= cfg.min_obstacle_dist_m - 0.01
    # and the kinematic constraint is met after optimisation (residual before weighting, metres)
    e = kinematics.residuals(band.poses, band.dts, weight_nh=1.0, weight_forward=0.0).r
    assert np.max(np.abs(e)) < 5e-3


def test_auto_resize_inserts_and_removes() -> None:
    band = init_band(np.zeros(3), np.array([1.0, 0.0, 0.0]), max_vel_x=0.4, max_vel_theta=0.3, dt_ref=0.3)
    band.dts[:] = 1.0
    auto_resize(band, 0.3, 0.1, 3, 500)
    assert np.all(band.dts <= 0.4)
    n_big = band.n
    band.dts[:] = 0.05
    auto_resize(band, 0.3, 0.1, 3, 500)
    assert band.n < n_big
    assert np.all(band.dts[:-1] >= 0.2 - 1e-12)
    np.testing.assert_allclose(band.poses[-1], [1.0, 0.0, 0.0])


def test_auto_resize_preserves_total_time_and_end_poses() -> None:
    band = init_band(np.zeros(3), np.array([2.0, 1.0, 0.5]), max_vel_x=0.4, max_vel_theta=0.3, dt_ref=0.3)
    band.dts *= 3.0
    T = band.total_time_s
    p0, p1 = band.poses[0].copy(), band.poses[-1].copy()
    assert auto_resize(band, 0.3, 0.1, 3, 500)
    assert band.total_time_s == pytest.approx(T)
    np.testing.assert_allclose(band.poses[0], p0)
    np.testing.assert_allclose(band.poses[-1], p1)
    assert np.all(band.dts <= 0.4 + 1e-12)


def test_auto_resize_split_is_the_numpy_midpoint_with_wrapped_heading() -> None:
    """A split pose is exactly ``0.5 (a + b)`` with heading ``θ_a + 0.5 · wrap_angle(θ_b − θ_a)``, as on numpy rows."""
    from common.angles import wrap_angle

    rng = np.random.default_rng(4)
    heads = [np.pi, -np.pi, 0.0, -0.0, 3.0, -3.0, *rng.uniform(-4.0, 4.0, 40)]
    for th_a in heads:
        for th_b in heads[::7]:
            a, b = np.array([rng.normal(), rng.normal(), th_a]), np.array([rng.normal(), rng.normal(), th_b])
            band = TimedElasticBand(np.stack([a, b]), [0.5])
            assert auto_resize(band, 0.3, 0.1, 2, 10) and band.n == 3
            want = 0.5 * (a + b)
            want[2] = a[2] + 0.5 * wrap_angle(b[2] - a[2])
            want[2] = wrap_angle(want[2])
            assert band.poses[1].tobytes() == want.tobytes() and band.dts.tolist() == [0.25, 0.25]


def _run(planner, pose, v, path, obs, cycles, step=True):
    plans = []
    for _ in range(cycles):
        plan = planner.compute_trajectory(pose, v, path, obs)
        plans.append(plan)
        if step:
            pose = plan.poses[1].copy()
            v = (plan.segment_v[0], plan.segment_omega[0])
    return plans


def test_left_and_right_homotopies_found_and_choice_is_stable() -> None:
    path = _straight_path()
    obs = make_obstacles(circles=np.array([[1.5, 0.05, 0.15]]))  # slightly left of the path: right is cheaper
    teb = TebLocalPlanner(TebConfig())
    plan = teb.compute_trajectory(np.zeros(3), (0.0, 0.0), path, obs)
    labels = sorted(c.meta["label"] for c in teb.candidates)
    assert labels == ["left", "right"]
    left = next(c for c in teb.candidates if c.meta["label"] == "left")
    right = next(c for c in teb.candidates if c.meta["label"] == "right")
    assert np.max(left.poses[:, 1]) > 0.3 and np.min(right.poses[:, 1]) < -0.3
    assert plan.meta["label"] == "right"
    chosen = plan.homotopy_id
    # small perturbations of the obstacle (2 cm jitter) must not flip the selection
    rng = np.random.default_rng(3)
    for _ in range(4):
        c = np.array([[1.5 + rng.normal(0, 0.02), 0.05 + rng.normal(0, 0.02), 0.15]])
        plan = teb.compute_trajectory(np.zeros(3), (0.0, 0.0), path, make_obstacles(circles=c))
        assert plan.homotopy_id == chosen


def test_hysteresis_keeps_current_class_when_costs_are_close() -> None:
    """A symmetric obstacle makes both classes (almost) equally expensive: no flicker either way."""
    path = _straight_path()
    teb = TebLocalPlanner(TebConfig())
    ids = []
    rng = np.random.default_rng(0)
    for _ in range(5):
        c = np.array([[1.5, rng.normal(0, 0.01), 0.15]])
        ids.append(teb.compute_trajectory(np.zeros(3), (0.0, 0.0), path, make_obstacles(circles=c)).homotopy_id)
    assert len(set(ids)) == 1


def test_warm_start_reduces_iterations() -> None:
    path = _straight_path()
    obs = make_obstacles(circles=np.array([[1.8, 0.05, 0.15]]))
    # a generous inner budget so the count is "iterations to converge", not the cap
    teb = TebLocalPlanner(TebConfig(no_inner_iterations=30, lm_rel_cost_tol=1e-3))
    plans = _run(teb, np.zeros(3), (0.0, 0.0), path, obs, 5)
    cold = plans[0].iterations
    warm = np.mean([p.iterations for p in plans[1:]])
    assert cold < 4 * 30
    assert warm < 0.6 * cold


def test_sampler_derivatives_match_finite_differences() -> None:
    teb = TebLocalPlanner(TebConfig())
    obs = make_obstacles(circles=np.array([[1.5, 0.05, 0.15]]))
    plan = teb.compute_trajectory(np.zeros(3), (0.2, 0.0), _straight_path(), obs)
    s = TrajectorySampler(plan)
    h = 1e-5
    for t in np.linspace(0.05, plan.duration_s - 0.05, 13):
        q, dq, ddq = s.sample(t)
        qp, dqp, _ = s.sample(t + h)
        qm, dqm, _ = s.sample(t - h)
        np.testing.assert_allclose(dq, (qp - qm) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(ddq, (dqp - dqm) / (2 * h), atol=1e-4)
    q0, dq0, _ = s.sample(0.0)
    np.testing.assert_allclose(q0, plan.poses[0], atol=1e-12)
    np.testing.assert_allclose(dq0, [0.2, 0.0, 0.0], atol=1e-12)  # clamped to odometry
    qe, dqe, ddqe = s.sample(plan.duration_s + 1.0)
    np.testing.assert_allclose(qe[:2], plan.poses[-1, :2])
    assert not np.any(dqe) and not np.any(ddqe)
    # vectorised like sim.trajectories: t.shape + (3,)
    tt = np.linspace(-0.5, plan.duration_s + 0.5, 7).reshape(7, 1)
    qv, dqv, ddqv = s.sample(tt)
    assert qv.shape == (7, 1, 3)
    for i in range(7):
        qi, dqi, ddqi = s.sample(float(tt[i, 0]))
        np.testing.assert_allclose(qv[i, 0], qi)
        np.testing.assert_allclose(dqv[i, 0], dqi)
    # the reference heading follows the direction of travel where the robot moves
    ts = np.linspace(0.5, plan.duration_s - 1.0, 20)
    checked = 0
    for t in ts:
        q, dq, _ = s.sample(t)
        if np.hypot(dq[0], dq[1]) > 0.1:
            ang = np.arctan2(dq[1], dq[0])
            assert abs((q[2] - ang + np.pi) % (2 * np.pi) - np.pi) < 0.1
            checked += 1
    assert checked >= 15, checked  # the check above must not be skipped for (nearly) every sample


def test_sampler_is_bit_identical_to_scipy_cubic_splines() -> None:
    """The sampler's own spline arithmetic gives exactly the values of three clamped ``CubicSpline`` objects."""
    from scipy.interpolate import CubicSpline

    rng = np.random.default_rng(3)
    for trial in range(200):
        n = int(rng.integers(2, 45))
        times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.6, n - 1))])
        poses = np.column_stack([np.cumsum(rng.normal(0, 0.1, n)), np.cumsum(rng.normal(0, 0.1, n)),
                                 rng.uniform(-np.pi, np.pi, n)])
        v, w = rng.normal(0, 0.3, n), rng.normal(0, 0.5, n)
        if trial % 5 == 0:
            v[0], w[-1] = 0.0, -0.0
        traj = TebTrajectory(poses, times, v, w, v[:-1], w[:-1])
        th = np.unwrap(poses[:, 2])
        splines = [CubicSpline(times, poses[:, 0], bc_type=((1, v[0] * np.cos(th[0])), (1, v[-1] * np.cos(th[-1])))),
                   CubicSpline(times, poses[:, 1], bc_type=((1, v[0] * np.sin(th[0])), (1, v[-1] * np.sin(th[-1])))),
                   CubicSpline(times, th, bc_type=((1, w[0]), (1, w[-1])))]
        end = np.array([poses[-1, 0], poses[-1, 1], th[-1]])
        ts = np.concatenate([times, rng.uniform(-0.5, times[-1] + 0.5, 10), [-0.0, np.nextafter(times[-1], 0.0)]])
        sampler = TrajectorySampler(traj)
        for t in (*ts, ts[:, None]):  # every scalar, then all at once as an array
            tc = np.clip(t, 0.0, times[-1])
            after = (np.asarray(t) >= times[-1])[..., None]
            want = [np.where(after, end if k == 0 else 0.0, np.stack([s(tc, k) for s in splines], axis=-1))
                    for k in range(3)]
            for got, exp in zip(sampler.sample(t), want, strict=True):
                assert got.shape == exp.shape and got.tobytes() == exp.tobytes(), (trial, t)


def test_obstacle_links_and_components_match_the_full_distance_matrix_and_scipy() -> None:
    """The pruned link matrix equals the full surface-distance test, the labels scipy's connected components."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    from planner.teb.homotopy import _component_labels, _linked

    rng = np.random.default_rng(7)
    for trial in range(300):
        k = int(rng.integers(1, 120))
        if trial % 2:  # grid-aligned points (costmap cells): many exact ties in |Δx|, |Δy|
            c = np.round(rng.uniform(-3, 3, (k, 2)) / 0.05) * 0.05
        else:
            c = rng.uniform(-2, 2, (k, 2)) * rng.uniform(0.1, 3)
        r = np.zeros(k) if trial % 3 == 0 else rng.uniform(0, 0.3, k)
        gap = float(rng.choice([0.05, 0.3, 0.6]))
        full = np.hypot(*(c[:, None, :] - c[None, :, :]).transpose(2, 0, 1)) - r[:, None] - r[None, :] < gap
        links = _linked(c, r, gap)
        assert np.array_equal(links, full)
        count, labels = _component_labels(links)
        want_count, want_labels = connected_components(csr_matrix(full), directed=False)
        assert count == want_count and np.array_equal(labels, want_labels)


def test_compute_command_is_first_segment_and_within_limits() -> None:
    cfg = TebConfig()
    teb = TebLocalPlanner(cfg)
    plan = teb.compute_trajectory(np.zeros(3), (0.3, 0.0), _straight_path(), None)
    v, w = teb.compute_command(np.zeros(3), (0.3, 0.0), plan)
    assert v == pytest.approx(min(plan.segment_v[0], cfg.max_vel_x_mps))
    assert abs(v - 0.3) < 0.2  # the start-acceleration term keeps the command near odometry
    assert abs(w) < 1e-6


def test_goal_reached_returns_stationary_plan() -> None:
    teb = TebLocalPlanner()
    plan = teb.compute_trajectory(np.array([5.98, 0.0, 0.0]), (0.0, 0.0), _straight_path(), None,
                            goal_reached_tolerance_m=0.05)
    assert teb.compute_command(None, None, plan) == (0.0, 0.0)
    q, dq, _ = TrajectorySampler(plan).sample(0.1)
    np.testing.assert_allclose(q, [5.98, 0.0, 0.0])
    # still moving at 0.2 m/s within the tolerance: no abrupt stop, a band to rest on the goal
    plan = teb.compute_trajectory(np.array([5.98, 0.0, 0.0]), (0.2, 0.0), _straight_path(), None,
                            goal_reached_tolerance_m=0.05)
    assert not plan.meta.get("stationary")
    np.testing.assert_allclose(plan.poses[-1], [6.0, 0.0, 0.0])


def test_final_goal_band_stops_at_goal() -> None:
    teb = TebLocalPlanner()
    plan = teb.compute_trajectory(np.array([4.5, 0.0, 0.0]), (0.3, 0.0), _straight_path(), None)
    assert plan.meta["local_goal_is_final"]
    np.testing.assert_allclose(plan.poses[-1], [6.0, 0.0, 0.0])
    assert plan.v[-1] == 0.0 and abs(plan.segment_v[-1]) < 0.2


def test_feasibility_check_raises_no_valid_control() -> None:
    res = 0.05
    cost = np.zeros((100, 200), np.uint8)
    cost[:, 6:9] = 254  # a wall 0.3–0.45 m ahead spanning the whole map: no way around
    cost_at = costmap_lookup(cost, res, [0.0, -2.5])
    teb = TebLocalPlanner()
    with pytest.raises(NoValidControl, match="infeasible"):
        teb.compute_trajectory(np.array([0.1, 0.0, 0.0]), (0.0, 0.0), _straight_path(), None, cost_at=cost_at)
    # free costmap: no error
    free = costmap_lookup(np.zeros((100, 200), np.uint8), res, [0.0, -2.5])
    teb.compute_trajectory(np.array([0.1, 0.0, 0.0]), (0.0, 0.0), _straight_path(), None, cost_at=free)


def test_costmap_lookup_given_at_construction_is_the_default() -> None:
    res = 0.05
    wall = np.zeros((100, 200), np.uint8)
    wall[:, 6:9] = 254
    teb = TebLocalPlanner(cost_at=costmap_lookup(wall, res, [0.0, -2.5]))
    with pytest.raises(NoValidControl, match="infeasible"):
        teb.compute_trajectory(np.array([0.1, 0.0, 0.0]), (0.0, 0.0), _straight_path(), None)
    # a lookup given to the call wins over the planner's own
    free = costmap_lookup(np.zeros((100, 200), np.uint8), res, [0.0, -2.5])
    plan = teb.compute_trajectory(np.array([0.1, 0.0, 0.0]), (0.0, 0.0), _straight_path(), None, cost_at=free)
    assert len(plan.poses) >= 2


def test_local_planner_registry_and_protocol() -> None:
    from planner.interfaces import LocalPlanner
    from planner.registry import LOCAL_PLANNERS, make_local_planner

    teb = make_local_planner("teb", config=TebConfig(max_vel_x_mps=0.3))
    assert isinstance(teb, TebLocalPlanner) and teb.config.max_vel_x_mps == 0.3
    assert isinstance(teb, LocalPlanner) and LOCAL_PLANNERS["teb"] is TebLocalPlanner
    with pytest.raises(ValueError, match="did you mean 'teb'"):
        make_local_planner("tebb")
    with pytest.raises(ValueError, match="bad parameter"):
        make_local_planner("teb", weight=1.0)


def test_compute_plan_is_the_trajectory_as_a_local_plan() -> None:
    from planner.interfaces import TimedReference
    from planner.teb import TebReference
    from planner.types import LocalPlan

    pose, vel = np.array([0.1, 0.0, 0.0]), (0.2, 0.0)
    plan = TebLocalPlanner(TebConfig()).compute_plan(pose, vel, _straight_path(), None)
    traj = TebLocalPlanner(TebConfig()).compute_trajectory(pose, vel, _straight_path(), None)
    assert isinstance(plan, LocalPlan) and isinstance(plan.reference, TebReference)
    assert isinstance(plan.reference, TimedReference) and plan.kind == "teb"
    np.testing.assert_array_equal(plan.trajectory.poses, traj.poses)
    assert plan.duration_s == traj.duration_s
    sampler = TrajectorySampler(traj)
    for t in np.linspace(0.0, traj.duration_s, 9)[:-1]:
        for got, want in zip(plan.reference.sample(t), sampler.sample(t), strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # from its end on the reference holds the last pose at rest
    q, dq, ddq = plan.reference.sample(traj.duration_s + 2.0)
    np.testing.assert_allclose(q[:2], traj.poses[-1, :2], atol=1e-12)
    assert not dq.any() and not ddq.any()
    poses, times = plan.reference.poses_times()
    assert poses is plan.reference.poses and np.array_equal(times, traj.times_s)
    # a single pose holds it
    one = TebTrajectory(poses=pose[None, :], times_s=np.zeros(1), v=np.zeros(1), omega=np.zeros(1),
                        segment_v=np.zeros(0), segment_omega=np.zeros(0))
    held = TebReference(one)
    assert held.duration_s == 0.0 and np.array_equal(held.sample(3.0)[0], pose) and not held.sample(0.0)[1].any()
    # the velocity command reads the same from the plan and from its trajectory
    teb = TebLocalPlanner(TebConfig())
    assert teb.compute_command(pose, vel, plan) == teb.compute_command(pose, vel, traj)


def test_planner_registry_register_refuses_a_taken_id_and_bad_entries() -> None:
    from planner.registry import PlannerRegistry

    reg = PlannerRegistry("local planner")
    assert reg.register("teb", TebLocalPlanner) is TebLocalPlanner
    reg.register("teb", TebLocalPlanner)  # the same class again: a module imported twice
    assert dict(reg) == {"teb": TebLocalPlanner} and len(reg) == 1

    class Other:
        pass

    with pytest.raises(ValueError, match="'teb' is taken by planner.teb.planner.TebLocalPlanner"):
        reg.register("teb", Other)
    with pytest.raises(ValueError, match="non-empty string"):
        reg.register("", Other)
    with pytest.raises(ValueError, match="class or callable"):
        reg.register("x", 3)
    with pytest.raises(ValueError, match="unknown local planner id 'tb' — did you mean 'teb'"):
        reg.lookup("tb")
    with pytest.raises(TypeError):
        reg["y"] = Other  # read-only: only register() adds


def test_obstacle_points_from_costmap_world_coordinates() -> None:
    cost = np.zeros((40, 60), np.uint8)
    cost[10, 20] = 254  # cell centre: x = 1 + 20.5*0.1, y = -2 + 10.5*0.1
    cost[30, 55] = 254  # far away
    cost[11, 20] = 200  # below threshold
    pts = obstacle_points_from_costmap(cost, 0.1, [1.0, -2.0, 0.0], [3.0, -1.0, 0.0], radius_m=1.0)
    np.testing.assert_allclose(pts, [[3.05, -0.95]])
    # rotated origin (90°): grid x axis points along world +y
    pts = obstacle_points_from_costmap(cost, 0.1, [0.0, 0.0, np.pi / 2], [-1.05, 2.05], radius_m=0.5)
    np.testing.assert_allclose(pts, [[-1.05, 2.05]], atol=1e-12)
    assert costmap_lookup(cost, 0.1, [1.0, -2.0])(3.05, -0.95) == 254


def test_select_local_goal_lookahead() -> None:
    path = _straight_path()
    lg = select_local_goal(path, [1.0, 0.2, 0.0], 3.0, 0.5)
    np.testing.assert_allclose(lg.pose, [4.0, 0.0, 0.0], atol=1e-9)
    assert not lg.is_final
    np.testing.assert_allclose(lg.via_points[:, 0], [1.5, 2.0, 2.5, 3.0, 3.5])
    lg = select_local_goal(path, [4.0, 0.0, 0.0], 3.0)
    assert lg.is_final


def test_config_rejects_unknown_keys_with_hint() -> None:
    with pytest.raises(ValueError, match="did you mean 'max_vel_x_mps'"):
        TebConfig.from_mapping({"max_vel_x": 0.5})
    with pytest.raises(ValueError):
        TebConfig(dt_ref_s=0.1, dt_hysteresis_s=0.2)
    assert TebConfig.from_mapping({"max_vel_x_mps": 0.5}).max_vel_x_mps == 0.5
    for key in ("max_vel_x_mps", "viapoint_separation_m"):  # inf passed gt=0, NaN the unbounded field
        for bad in (float("inf"), float("nan")):
            with pytest.raises(ValueError, match=key):
                TebConfig.from_mapping({key: bad})


def test_bad_inputs_are_reported() -> None:
    teb = TebLocalPlanner()
    with pytest.raises(ValueError, match="pose"):
        teb.compute_trajectory([0.0, 0.0], (0.0, 0.0), _straight_path(), None)
    with pytest.raises(ValueError, match="shape"):
        make_obstacles(points=np.zeros((3, 4)))
    with pytest.raises(ValueError, match="pose 1 is"):
        Path(np.array([[0.0, 0.0, 0.0], [1.0, np.nan, 0.0]]))
    with pytest.raises(ValueError, match="strictly increasing"):
        TrajectorySampler(TebTrajectory(np.zeros((2, 3)), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(1),
                                        np.zeros(1)))


def test_obstacle_appearing_on_the_band_is_avoided() -> None:
    """Sudden obstacle (paper §5): a warm band running through it is dropped, detours take over."""
    path = _straight_path()
    teb = TebLocalPlanner(TebConfig())
    pose, v = np.zeros(3), (0.25, 0.0)
    for _ in range(3):  # free space: cruise along the path
        plan = teb.compute_trajectory(pose, v, path, None)
        pose, v = plan.poses[1].copy(), (plan.segment_v[0], plan.segment_omega[0])
    assert plan.meta["label"] == "path"
    obs = make_obstacles(circles=np.array([[pose[0] + 1.3, 0.0, 0.2]]))
    min_clear = np.inf
    for _ in range(25):
        plan = teb.compute_trajectory(pose, v, path, obs)
        d = np.hypot(plan.poses[:, 0] - obs.centres[0, 0], plan.poses[:, 1]) - 0.2
        min_clear = min(min_clear, d.min())
        pose, v = plan.poses[1].copy(), (plan.segment_v[0], plan.segment_omega[0])
    assert plan.meta["label"] in ("left", "right")
    assert min_clear >= TebConfig().min_obstacle_dist_m - 0.03
    assert pose[0] > obs.centres[0, 0] - 0.5  # progress past the obstacle region, not stuck


def test_local_goal_inside_obstacle_slides_along_the_path() -> None:
    path = _straight_path()
    obs = make_obstacles(circles=np.array([[3.0, 0.0, 0.2]]))  # sits on the 3 m look-ahead point
    teb = TebLocalPlanner(TebConfig())
    plan = teb.compute_trajectory(np.zeros(3), (0.0, 0.0), path, obs)
    g = plan.meta["local_goal"]
    assert np.hypot(g[0] - 3.0, g[1]) - 0.2 >= TebConfig().min_obstacle_dist_m
    assert g[0] > 3.0 and g[0] <= 3.0 + 2.0 + 1e-9
    np.testing.assert_allclose(plan.poses[-1], g)


def test_pruned_path_copies_do_not_skip_ahead() -> None:
    """Callers may pass the remaining (pruned) path each cycle: the local goal stays 3 m ahead."""
    full = _straight_path(10.0)
    teb = TebLocalPlanner(TebConfig())
    teb.compute_trajectory(np.array([4.0, 0.0, 0.0]), (0.3, 0.0), full, None)
    pruned = Path(full.poses[full.poses[:, 0] >= 4.0 - 1e-9])
    plan = teb.compute_trajectory(np.array([4.05, 0.0, 0.0]), (0.3, 0.0), pruned, None)
    np.testing.assert_allclose(plan.meta["local_goal"][:2], [7.05, 0.0], atol=0.051)


def test_thin_points_keeps_nearest_per_cell_within_radius() -> None:
    pts = np.array([[1.02, 0.01], [1.07, 0.03], [1.01, 0.02], [0.5, 0.5], [5.0, 0.0], [np.nan, 1.0]])
    out = thin_points(pts, (0.0, 0.0), radius_m=2.0, thin_cell_m=0.1)
    # (1.01, 0.02), (1.02, 0.01) and (1.07, 0.03) share the cell [1.0, 1.1) x [0, 0.1): the nearest survives
    np.testing.assert_allclose(out, [[0.5, 0.5], [1.01, 0.02]])
    assert len(thin_points(pts, (0.0, 0.0), radius_m=2.0, thin_cell_m=None, max_points=2)) == 2


def test_output_trajectory_respects_velocity_limits_exactly() -> None:
    """Soft bounds let the band overspeed a little; the returned plan's timing is saturated."""
    cfg = TebConfig()
    xs = np.arange(0.0, 6.01, 0.05)
    path = Path(np.column_stack([xs, 0.3 * np.sin(xs), np.zeros_like(xs)]))
    teb = TebLocalPlanner(cfg)
    pose, v = np.zeros(3), (0.3, 0.0)
    stretched = 0.0
    for _ in range(6):
        plan = teb.compute_trajectory(pose, v, path, make_obstacles(circles=np.array([[2.5, 0.2, 0.15]])))
        assert np.all(plan.segment_v <= cfg.max_vel_x_mps + 1e-9)
        assert np.all(plan.segment_v >= -cfg.max_vel_x_backwards_mps - 1e-9)
        assert np.all(np.abs(plan.segment_omega) <= cfg.max_vel_theta_radps + 1e-9)
        stretched = max(stretched, plan.meta["time_stretch_s"])
        pose, v = plan.poses[1].copy(), teb.compute_command(pose, v, plan)
    assert stretched > 0.0  # the raw band did overspeed somewhere: the saturation was exercised
