"""The robot's wire messages and commands without zenoh: pure functions of a real navigation simulation.

The node (tests/test_robot_node.py) publishes what these functions return; here each is checked against
the simulation's own state, and the command table against what the simulation then does.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from nav.navsim import NavSimulation
from protocol import keys
from protocol.messages import CommandReply, Gains, LaserScan, OccupancyGrid, Path, Status, Telemetry
from robot import messages as wire
from robot.commands import COMMANDS, Outcome
from robot.simulation import RobotSimulation

WORLD = "examples/worlds/paper_experiment.yaml"
LOCALIZING_WORLD = "examples/worlds/paper_experiment_scan_matching.yaml"


@pytest.fixture
def sim(repo_root):
    s = NavSimulation.from_file(repo_root / WORLD)
    for _ in range(30):
        s.step()
    return s


def _json(model) -> dict:
    return json.loads(model.to_bytes())


def test_the_navigation_simulation_is_a_robot_simulation(sim):
    assert isinstance(sim, RobotSimulation)

    class Partial:  # a simulation without the commands is not one
        t_s = 0.0

        def step(self):
            pass

    assert not isinstance(Partial(), RobotSimulation)


def test_telemetry_message_carries_the_simulation_sample(sim):
    msg = wire.telemetry_message(sim, "r1", "run-1", seq=7, t_wall_s=123.5)
    assert isinstance(msg, Telemetry)
    ref = sim.telemetry()
    assert (msg.robot_id, msg.run_id, msg.seq, msg.t_wall_s) == ("r1", "run-1", 7, 123.5)
    for k in ("x_m", "y_m", "theta_rad", "v_mps", "e_x_m", "torque_right_nm"):
        assert getattr(msg, k) == pytest.approx(ref[k], abs=0, rel=1e-12), k
    # ground truth mode: no separate truth
    assert (msg.x_true_m, msg.y_true_m, msg.theta_true_rad) == (None, None, None)


def test_telemetry_of_an_estimate_carries_the_truth_beside_it(repo_root):
    s = NavSimulation.from_file(repo_root / LOCALIZING_WORLD)
    for _ in range(20):
        s.step()
    msg = wire.telemetry_message(s, "r1", "run-1", 0, 1.0)
    est = np.asarray(s.estimated_pose)
    true = np.asarray(s.state_vector)
    assert [msg.x_m, msg.y_m, msg.theta_rad] == pytest.approx(est[:3].tolist(), abs=1e-12)
    assert [msg.x_true_m, msg.y_true_m, msg.theta_true_rad] == pytest.approx(true[:3].tolist(), abs=1e-12)
    assert msg.e_x_m == pytest.approx(est[0] - msg.x_r_m, abs=1e-12)


def test_a_non_finite_telemetry_value_is_null_on_the_wire(sim, monkeypatch):
    sample = dict(sim.telemetry(), e_x_m=math.nan, torque_left_nm=math.inf, distance_to_goal_m=-1.0)
    monkeypatch.setattr(sim, "telemetry", lambda: sample)
    msg = wire.telemetry_message(sim, "r1", "run-1", 0, 1.0)
    assert msg.e_x_m is None and msg.torque_left_nm is None and msg.distance_to_goal_m is None
    assert msg.torque_right_nm == sample["torque_right_nm"]
    json.loads(msg.to_bytes(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))


def test_plan_and_scan_messages(sim):
    sim.set_goal(2.0, 3.0)
    for _ in range(15):
        sim.step()
    gp = wire.global_plan_message(sim, "r1")
    assert isinstance(gp, Path) and gp.kind == "global"
    np.testing.assert_allclose([[p.x, p.y, p.theta] for p in gp.poses], sim.global_path, atol=1e-12)
    lp = wire.local_plan_message(sim, "r1")
    poses, times = sim.local_plan
    assert lp.kind == "local" and len(lp.poses) == len(poses) and lp.times_s == pytest.approx(list(times))
    scan = sim.last_scan
    msg = wire.scan_message(scan, "r1", stamp_s=sim.t_s)
    assert isinstance(msg, LaserScan) and msg.robot_id == "r1"
    d = scan.to_dict() if hasattr(scan, "to_dict") else scan
    ranges = np.asarray(d["ranges"], dtype=float)
    ok = np.isfinite(ranges) & (ranges >= 0)
    assert [r is None for r in msg.ranges] == (~ok).tolist()
    assert [r for r in msg.ranges if r is not None] == pytest.approx(ranges[ok].tolist())


def test_scan_message_of_a_plain_dict():
    d = {"angle_min": -1.0, "angle_max": 1.0, "angle_increment": 1.0, "range_min": 0.1, "range_max": 5.0,
         "ranges": [1.0, math.inf, -1.0], "x_m": 1.0, "y_m": 2.0, "theta_rad": 0.5}
    msg = wire.scan_message(d, "r1", stamp_s=4.0)
    assert msg.ranges == [1.0, None, None] and msg.stamp_s == 4.0
    assert (msg.pose.x, msg.pose.y, msg.pose.theta) == (1.0, 2.0, 0.5)


def test_gains_message_with_its_specification(sim):
    cache = wire.GainSpecCache(size=2)
    msg = wire.gains_message(sim, "r1", cache.specs)
    assert isinstance(msg, Gains) and msg.controller_id == "abhsmc"
    assert msg.values == wire.gain_values(sim.current_gains())
    assert set(msg.specs) == set(msg.values)
    # the cache gives the same table for the same gains, and keeps at most `size` of them
    assert cache.specs(sim, "abhsmc", msg.values) == msg.specs
    cache.specs(sim, "abhsmc", dict(msg.values, k2=31.0))
    cache.specs(sim, "abhsmc", dict(msg.values, k2=32.0))
    assert len(cache._tables) == 2
    assert wire.gain_spec_table(sim, "no_such_controller", {}) is None


def test_gain_values_keeps_scalars_and_leaves_out_arrays_and_non_finite():
    got = wire.gain_values({"a": np.float64(1.5), "b": 2, "c": True, "d": "x", "e": np.zeros(3), "f": math.nan})
    assert got == {"a": 1.5, "b": 2, "c": True, "d": "x"} and type(got["a"]) is float


def test_status_message_and_events(sim):
    sim.set_goal(2.0, 3.0)
    records, rolled = wire.simulation_events(sim.drain_events(), sim.t_s)
    assert not rolled and {"nav_state", "global_plan"} <= {r["kind"] for r in records}
    logs: list[str] = []
    events = wire.valid_events(records + [{"t_s": 0.0, "kind": ""}], logs.append)
    assert len(events) == len(records) and len(logs) == 1
    msg = wire.status_message(sim, "r1", seq=3, t_wall_s=1.0, events=events, heartbeat=False, log=logs.append)
    assert isinstance(msg, Status)
    assert (msg.nav_state, msg.seq, msg.map_revision) == ("planning", 3, None)
    assert (msg.goal.x_m, msg.goal.y_m, msg.goal.theta_rad) == (2.0, 3.0, None)
    assert wire.status_key(sim.status()) == ("planning", (2.0, 3.0, None), None, "abhsmc", (None, None, None, None))
    mission = {"mission_id": "m", "index": 1, "lap": 0, "phase": "waiting"}
    assert wire.status_key(sim.status(), mission)[4] == ("m", 1, 0, "waiting")
    # a fault that rolled the gains back is told apart
    _, rolled = wire.simulation_events([{"t_s": 1.0, "kind": "fault", "detail": {"gains_rolled_back": True}}], 0.0)
    assert rolled
    rec = wire.event_record("fault", 1.0, {"values": {"x_m": math.nan}, "at": np.array([1.0, np.inf])})
    assert rec == {"t_s": 1.0, "kind": "fault", "detail": {"values": {"x_m": None}, "at": [1.0, None]}}


def test_map_message_is_the_world_map_with_the_costmap_radii(sim):
    msg = wire.map_message(sim, "r1")
    assert isinstance(msg, OccupancyGrid) and msg.revision is None
    occ = sim.occupancy_map
    assert (msg.info.width, msg.info.height) == occ.grid.shape[::-1]
    assert msg.robot_radius_m == sim.costmap.robot_radius_m
    assert wire.map_revision(sim) is None


def test_error_text_lists_pydantic_errors_field_by_field():
    from pydantic import ValidationError

    from protocol.messages import GoalCommand

    with pytest.raises(ValidationError) as info:
        GoalCommand.model_validate({"x_m": "a", "y_m": 1.0})
    assert wire.error_text(info.value).startswith("x_m: ")
    assert wire.error_text(ValueError("  ")) == "ValueError"


# ---------------------------------------------------------------------------------------- commands

def test_the_command_table_has_one_handler_per_command_key():
    assert set(COMMANDS) == {keys.CMD_GOAL, keys.CMD_GAINS, keys.CMD_CONTROLLER, keys.CMD_CANCEL, keys.CMD_OBSTACLE,
                             keys.CMD_MISSION}


def test_goal_command_plans_and_says_what_to_publish(sim):
    out = COMMANDS[keys.CMD_GOAL](sim, b'{"x_m": 2.0, "y_m": 3.0}')
    assert isinstance(out, Outcome) and out.reply.accepted and out.user_command
    assert sim.status()["goal"] == [2.0, 3.0, None] and sim.global_path is not None
    assert out.publish == (keys.PLAN_GLOBAL, keys.STATUS)
    assert out.events == [("goal", {"x_m": 2.0, "y_m": 3.0, "theta_rad": None, "source": "command"})]


@pytest.mark.parametrize(("command", "payload", "reason"), [
    (keys.CMD_GOAL, b"", "empty payload: send the GoalCommand JSON"),
    (keys.CMD_GOAL, b'{"x_m": 100.0, "y_m": 3.0}', "outside"),
    (keys.CMD_GAINS, b'{"controller_id": "bhsmc", "values": {"k2": 1.0}}', "the active controller is 'abhsmc'"),
    (keys.CMD_CONTROLLER, b'{"controller_id": "abhsmcc"}', "abhsmc"),
    (keys.CMD_OBSTACLE, b'{"action": "move", "obstacle_id": "nope", "x_m": 1.0, "y_m": 1.0}', "unknown obstacle id 'nope'"),
    (keys.CMD_CANCEL, b"{not json", ""),
])
def test_a_refused_command_changes_nothing_and_says_why(sim, command, payload, reason):
    before = (sim.status(), sim.current_gains(), [o["id"] for o in sim.obstacles()])
    out = COMMANDS[command](sim, payload)
    assert not out.reply.accepted and reason in out.reply.reason
    assert out.events == [] and out.publish == () and not out.user_command
    assert (sim.status(), sim.current_gains(), [o["id"] for o in sim.obstacles()]) == before


def test_gains_controller_cancel_and_obstacle_commands(sim):
    k2 = sim.current_gains()["k2"]
    out = COMMANDS[keys.CMD_GAINS](sim, json.dumps({"values": {"k2": k2 + 1.0}}).encode())
    assert out.reply.accepted and sim.current_gains()["k2"] == k2 + 1.0
    assert out.events == [("gains_changed", {"controller_id": "abhsmc", "values": {"k2": k2 + 1.0},
                                             "previous": {"k2": k2}})]
    assert out.publish == (keys.GAINS, keys.STATUS) and out.reply.detail["values"]["k2"] == k2 + 1.0

    out = COMMANDS[keys.CMD_CONTROLLER](sim, b'{"controller_id": "bhsmc"}')
    assert out.reply.accepted and sim.status()["controller_id"] == "bhsmc"
    assert out.events == [("controller_switched", {"controller_id": "bhsmc", "previous": "abhsmc"})]

    out = COMMANDS[keys.CMD_OBSTACLE](sim, b'{"action": "add", "shape": "circle", "x_m": 1.0, "y_m": 6.0, '
                                           b'"radius_m": 0.2}')
    assert out.reply.accepted
    oid = out.reply.detail["obstacle_id"]
    assert oid in [o["id"] for o in sim.obstacles()] and [o["id"] for o in out.obstacles] == [o["id"] for o in
                                                                                           sim.obstacles()]
    out = COMMANDS[keys.CMD_OBSTACLE](sim, json.dumps({"action": "remove", "obstacle_id": oid}).encode())
    assert out.reply.accepted and oid not in [o["id"] for o in sim.obstacles()]

    sim.set_goal(2.0, 3.0)
    out = COMMANDS[keys.CMD_CANCEL](sim, b"")
    assert out.reply.accepted and out.user_command and sim.status()["nav_state"] == "idle"
    assert isinstance(out.reply, CommandReply) and out.events == [("cancel", {})]
