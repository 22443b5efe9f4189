"""Reference trajectories: the paper's formulas and analytic derivatives vs finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.trajectories import LineTrajectory, SineTrajectory, WaypointSplineTrajectory, reference_array

TRAJS = [
    LineTrajectory(),
    SineTrajectory(),
    WaypointSplineTrajectory([[0, 0], [1, 0.5], [2, 0], [2.5, -1.0], [1.5, -2.0], [0.0, -1.5]], speed_m_s=0.3),
]


def test_paper_formulas():
    t = np.linspace(0, 20, 41)
    q, dq, _ = LineTrajectory().sample(t)
    assert np.allclose(q, np.stack([0.25 * t, 0.25 * t, np.full_like(t, math.pi / 4)], -1))
    q, dq, _ = SineTrajectory().sample(t)
    ref = np.stack([0.2 * t + 1, 1 + 0.25 * np.sin(0.2 * np.pi * t), np.arctan(0.25 * np.pi * np.cos(0.2 * np.pi * t))], -1)
    assert np.allclose(q, ref, atol=1e-14)
    # heading is the direction of the velocity
    assert np.allclose(np.arctan2(dq[:, 1], dq[:, 0]), q[:, 2])


@pytest.mark.parametrize("traj", TRAJS, ids=["line", "sine", "spline"])
def test_derivatives_match_finite_differences(traj):
    end = getattr(traj, "duration_s", 20.0)
    t = np.linspace(0.05, end - 0.05, 157)
    h = 1e-5
    q, dq, ddq = traj.sample(t)
    qp, dqp, _ = traj.sample(t + h)
    qm, dqm, _ = traj.sample(t - h)
    assert np.max(np.abs((qp - qm) / (2 * h) - dq)) < 1e-6
    if isinstance(traj, WaypointSplineTrajectory):
        # third derivative of a cubic spline jumps at the knots: stay away from them
        knots = traj.times_s
        far = np.min(np.abs(t[:, None] - knots[None, :]), axis=1) > 1e-3
        assert np.max(np.abs((dqp - dqm)[far] / (2 * h) - ddq[far])) < 1e-5
    else:
        assert np.max(np.abs((dqp - dqm) / (2 * h) - ddq)) < 1e-6


def test_spline_passes_waypoints_and_heading_is_continuous():
    traj = TRAJS[2]
    q, _, _ = traj.sample(traj.times_s)
    assert np.allclose(q[:, :2], traj.waypoints_m, atol=1e-12)
    t = np.linspace(0, traj.duration_s, 5000)
    th = traj.sample(t)[0][:, 2]
    assert np.max(np.abs(np.diff(th))) < 0.05  # unwrapped (the path turns through more than pi)
    assert th[-1] - th[0] < -math.pi / 2


def test_reference_array_layout():
    r = reference_array(SineTrajectory(), np.array([0.0, 1.0]))
    assert r.shape == (2, 9)
    assert r[0, 3] == pytest.approx(0.2)


def test_invalid_trajectories_refused():
    with pytest.raises(ValueError, match="non-zero velocity"):
        LineTrajectory(0.0, 0.0)
    with pytest.raises(ValueError, match="waypoints_m"):
        WaypointSplineTrajectory([[0, 0]])
    with pytest.raises(ValueError, match="strictly increasing"):
        WaypointSplineTrajectory([[0, 0], [1, 1]], times_s=[1.0, 1.0])


def test_spline_holds_end_pose_after_its_last_time():
    traj = TRAJS[2]
    end = traj.times_s[-1]
    q_end, _, _ = traj.sample(end)
    q, dq, ddq = traj.sample(np.array([end + 1.0, end + 30.0]))
    assert np.allclose(q, q_end[None, :]) and not np.any(dq) and not np.any(ddq)
    q0, dq0, _ = traj.sample(-1.0)
    assert np.allclose(q0, traj.sample(0.0)[0]) and not np.any(dq0)


# ---------------------------------------------------------------- references of one's own

def _max_diff(a, b):
    return max(float(np.max(np.abs(u - v))) for u, v in zip(a, b, strict=True))


def test_expression_equals_builtin_line_and_sine():
    from sim.trajectories import ExpressionTrajectory

    t = np.linspace(0, 20, 2001)
    assert _max_diff(ExpressionTrajectory("0.25*t", "0.25*t").sample(t), LineTrajectory().sample(t)) < 1e-12
    sine = ExpressionTrajectory("x0 + 0.2*t", "1 + A*sin(0.2*pi*t)", params={"x0": 1.0, "A": 0.25})
    assert _max_diff(sine.sample(t), SineTrajectory().sample(t)) < 1e-12


def test_expression_heading_continuous_and_derivatives():
    from sim.trajectories import lemniscate_trajectory

    traj = lemniscate_trajectory(1.5, 31.4)
    t = np.linspace(0.0, 60.0, 6001)
    q, dq, ddq = traj.sample(t)
    assert np.max(np.abs(np.diff(q[:, 2]))) < 0.05  # no 2 pi jumps
    h = 1e-5
    qp, dqp, _ = traj.sample(t + h)
    qm, dqm, _ = traj.sample(t - h)
    assert np.max(np.abs((qp - qm) / (2 * h) - dq)) < 1e-6
    assert np.max(np.abs((dqp - dqm) / (2 * h) - ddq)) < 1e-5


@pytest.mark.parametrize("text", ['__import__("os")', "t.real", "x + 1", "sin(t, 2)", "t if t else 1",
                                  "[t]", "t // 2", "sin(t=1)", "'a'"])
def test_expression_refuses_anything_else(text):
    from sim.trajectories import ExpressionError, ExpressionTrajectory

    with pytest.raises(ExpressionError, match="column .* allowed|not a valid expression"):
        ExpressionTrajectory(text, "t")


@pytest.mark.parametrize(("text", "match"), [
    ("t/0", "infinite or undefined"),
    ("t + log(0)", "infinite or undefined"),
    ("sqrt(-1)*t", "complex number"),
    ("t + 10**10**8", r"\(10\) \*\* \(1e\+08\).* overflows"),
    ("t + (-8)**(1/3)", r"\(-8\) \*\* \(0\.333333\).* not a real number"),
    ("+".join(["t"] * 20000), "nested too deeply"),
])
def test_expression_without_a_finite_real_value_is_refused_quickly(text, match):
    from sim.trajectories import ExpressionError, ExpressionTrajectory

    # each of these used to escape as a KeyError/TypeError/RecursionError from sympy and numpy, or (the
    # exact integer power) to run for hours
    with pytest.raises(ExpressionError, match=match):
        ExpressionTrajectory(text, "t")


def test_expression_powers_of_numbers_keep_their_value():
    from sim.trajectories import ExpressionTrajectory

    traj = ExpressionTrajectory("2**0.5*t + 3**2", "t")
    q, dq, _ = traj.sample(np.array([2.0]))
    assert q[0, 0] == pytest.approx(math.sqrt(2) * 2 + 9) and dq[0, 0] == pytest.approx(math.sqrt(2))


def test_expression_complex_where_not_real_reads_as_not_finite():
    from sim.trajectories import ExpressionError, ExpressionTrajectory

    with pytest.raises(ExpressionError, match="not finite at t = 0"):
        ExpressionTrajectory("t + asin(2)", "t")


def test_expression_zero_speed_needs_theta():
    from sim.trajectories import ExpressionError, ExpressionTrajectory

    with pytest.raises(ExpressionError, match=r"zero at t = 1\.5708"):
        ExpressionTrajectory("sin(t)", "0", check_until_s=5.0)
    traj = ExpressionTrajectory("cos(t)", "0", theta="0", check_until_s=5.0)  # back and forth, heading kept
    q, dq, _ = traj.sample(np.array([1.0]))
    assert q[0, 2] == 0 and dq[0, 0] == pytest.approx(-math.sin(1.0))


def test_timed_waypoints_pass_their_points_at_their_times():
    times = np.array([0.0, 2.0, 5.0, 6.0, 9.0])
    pts = np.array([[0, 0], [1, 0.5], [2, 0], [2.2, -0.4], [3, 0]], dtype=float)
    traj = WaypointSplineTrajectory(pts, times_s=times)
    q, _, _ = traj.sample(times)
    assert np.max(np.abs(q[:, :2] - pts)) < 1e-12
    with pytest.raises(ValueError, match="strictly increasing: point 2"):
        WaypointSplineTrajectory(pts, times_s=[0, 2, 2, 6, 9])


def test_line_heading_speed_reversing_circle_spin():
    from sim.trajectories import CircleTrajectory, SpinTrajectory

    t = np.linspace(0, 10, 11)
    q, dq, _ = LineTrajectory.at_heading(0.5, -0.2, 1.0, 2.0).sample(t)
    assert np.allclose(q[:, 2], 0.5) and np.allclose(q[-1, :2], [1 - 2 * math.cos(0.5), 2 - 2 * math.sin(0.5)])
    q, dq, ddq = CircleTrajectory(2.0, 0.5).sample(t)
    assert np.allclose(np.hypot(q[:, 0], q[:, 1]), 2.0) and np.allclose(dq[:, 2], 0.25)
    q, dq, _ = SpinTrajectory(0.3, 1.0, 1.0, 0.1).sample(t)
    assert np.allclose(q[:, :2], 1.0) and np.allclose(q[:, 2], 0.1 + 0.3 * t)


def test_reversing_reference_is_tracked():
    from sim.engine import RunSpec, simulate

    traj = LineTrajectory.at_heading(0.5, -0.25)
    x0 = np.array([0.1, -0.1, 0.5, 0.0, 0.0])
    res = simulate([RunSpec("abhsmc", trajectory=traj, x0=x0, duration_s=10.0, record_every=100)])[0]
    e = res.error
    assert not res.diverged and np.hypot(e[-1, 0], e[-1, 1]) < 1e-3 and abs(e[-1, 2]) < 1e-2
    v_final = res.state[-1, 3]
    assert v_final == pytest.approx(-0.25, abs=1e-3)  # driven backwards


def test_back_and_forth_waypoints_refused_without_heading():
    with pytest.raises(ValueError, match=r"turns back near t = 3\.3.* jumps by 3\.14"):
        WaypointSplineTrajectory([[0, 0], [1, 0], [0, 0]], speed_m_s=0.3)
    # with the heading given it is a reversing reference
    traj = WaypointSplineTrajectory([[0, 0], [1, 0], [0, 0]], times_s=[0, 4, 8], theta_rad=[0, 0, 0])
    q, dq, _ = traj.sample(np.array([6.0]))
    assert q[0, 2] == 0 and dq[0, 0] < 0


def test_nan_waypoint_is_named():
    with pytest.raises(ValueError, match=r"waypoints_m\[1\]\[0\] is nan"):
        WaypointSplineTrajectory([[0, 0], [float("nan"), 1]])


def test_timed_waypoints_are_c2_through_their_inner_points():
    times = np.array([0.0, 2.0, 5.0, 6.0, 9.0])
    pts = np.array([[0, 0], [1, 0.5], [2, 0], [2.2, -0.4], [3, 0]], dtype=float)
    traj = WaypointSplineTrajectory(pts, times_s=times)
    h = 1e-7
    _, dl, ddl = traj.sample(times[1:-1] - h)
    _, dr, ddr = traj.sample(times[1:-1] + h)
    # x and y: velocity and acceleration do not jump at the points (a jump would be of order 0.1 here)
    assert np.max(np.abs(dr[:, :2] - dl[:, :2])) < 1e-6 and np.max(np.abs(ddr[:, :2] - ddl[:, :2])) < 1e-6
    # the heading of the velocity: its rate is continuous; its second derivative takes the spline's jerk, which
    # a cubic spline changes at its knots, so it jumps there (the limit of a C2 interpolant)
    assert np.max(np.abs(dr[:, 2] - dl[:, 2])) < 1e-5
    assert np.max(np.abs(ddr[:, 2] - ddl[:, 2])) > 0.1
