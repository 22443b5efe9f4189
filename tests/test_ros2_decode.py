"""The ROS 2 decoding without zenoh: messages in CDR as rmw_zenoh carries them, through
``backend.adapters.ros2.decode``, to our telemetry and status (known answers)."""

from __future__ import annotations

import math

import pytest

rm = pytest.importorskip("interop.ros2msg")

from backend.adapters.ros2 import decode as D  # noqa: E402
from protocol.messages import Goal  # noqa: E402


def _wire(msg, typ):
    """The message as the transport hands it over: encoded to CDR and decoded again."""
    return rm.decode(rm.encode(msg, typ), typ)


def test_odometry_in_the_odom_frame_is_put_in_the_map_frame_with_its_reference():
    r = D.RobotState("tb3", "/tb3")
    tf = rm.tf_message([rm.Transform2D("map", "odom", 1.0, 2.0, math.pi / 2, 0.0)])
    assert D.apply(r, "tf", _wire(tf, rm.TF_MESSAGE), 10.0, 100.0, 0.0).kept
    assert D.apply(r, "cmd_vel", _wire(rm.twist(0.3, 0.1), rm.TWIST), 10.0, 100.0, 0.0).kept
    odom = rm.odometry(1.0, 0.0, 0.0, 0.25, 0.05, 42.0)
    out = D.apply(r, "odom", _wire(odom, rm.ODOMETRY), 10.5, 100.5, 0.0)
    t = out.telemetry
    # (1, 0) in odom, rotated a quarter turn and moved by (1, 2): (1, 3) in map, heading pi/2
    assert (t["x_m"], t["y_m"], t["theta_rad"]) == pytest.approx((1.0, 3.0, math.pi / 2))
    assert (t["seq"], t["t_robot_s"], t["t_wall_s"]) == (1, 42.0, 100.5)
    assert t["v_r_mps"] == pytest.approx(0.3) and t["e_v_mps"] == pytest.approx(0.25 - 0.3)
    assert t["e_omega_radps"] == pytest.approx(0.05 - 0.1)
    # a velocity command older than CMD_VEL_FRESH_S is no reference any more
    late = D.apply(r, "odom", _wire(odom, rm.ODOMETRY), 10.0 + D.CMD_VEL_FRESH_S + 0.01, 101.0, 0.0)
    assert "v_r_mps" not in {k for k, v in late.telemetry.items() if v is not None}


def test_odometry_is_kept_at_the_telemetry_rate():
    r = D.RobotState("r", "/")
    odom = _wire(rm.odometry(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, frame_id="map"), rm.ODOMETRY)
    kept = [D.apply(r, "odom", odom, mono, 1000.0 + mono, 10.0) for mono in (0.0, 0.05, 0.1, 0.15)]
    assert [k.kept for k in kept] == [True, False, True, False]
    assert [k.skipped for k in kept] == [None, "rate_skipped", None, "rate_skipped"]
    assert r.seq == 2


def test_an_unchanged_global_plan_is_skipped():
    r = D.RobotState("r", "/")
    from protocol.messages import Path, Pose2D

    plan = Path(frame_id="map", poses=[Pose2D(x=0.0, y=0.0, theta=0.0), Pose2D(x=1.0, y=0.5, theta=0.0)])
    msg = rm.path(plan, 3.0)
    first = D.apply(r, "plan", _wire(msg, rm.PATH), 0.0, 0.0, 0.0)
    assert first.kept and first.latest[0][0] == "plan/global"
    assert [(p.x, p.y) for p in first.latest[0][1].poses] == [(0.0, 0.0), (1.0, 0.5)]
    again = D.apply(r, "plan", _wire(msg, rm.PATH), 1.0, 1.0, 0.0)
    assert (again.kept, again.skipped) == (False, "unchanged")


def test_nav2_goal_states_become_a_status_that_takes_the_goal_sent():
    r = D.RobotState("r", "/tb3")
    sent = Goal(x_m=2.0, y_m=1.0, theta_rad=0.0)
    gid = bytes(range(16))
    st, took = D.status_of(r, [rm.GoalState(gid, 5.0, 2)], 50.0, sent)
    assert took and st.nav_state == "following" and st.goal == sent and st.seq == 1
    assert st.events[0].detail == {"from": None, "to": "following", "action": "/tb3/navigate_to_pose",
                                   "goal_id": gid.hex(), "goal_status": "EXECUTING"}
    assert D.status_of(r, [rm.GoalState(gid, 5.0, 2)], 51.0, None) is None  # nothing changed
    st, took = D.status_of(r, [rm.GoalState(gid, 5.0, 6)], 52.0, None)
    assert not took and st.nav_state == "failed" and st.failure_reason.startswith("Nav2 aborted goal")
    assert st.goal == sent and st.seq == 2
