"""Missions: the wire model's checks, and the mission runner driving a real navigation simulation
(waypoints in order, heading and wait honoured, loops repeat, cancel stops) and the robot's command."""

from __future__ import annotations

import json
import math

import pytest
from pydantic import ValidationError
from support import wait_for

from nav.mission import MissionRunner, MissionWaypoint
from nav.navsim import NavSimulation
from protocol import keys
from protocol.messages import MAX_WAYPOINTS, MissionCommand, MissionState, Status, decode
from robot import messages as wire
from robot.commands import COMMANDS

WORLD = "examples/worlds/paper_experiment.yaml"
#: three near, free waypoints ahead of the world's start (-3.275, 4.975): the second with a heading
THREE = [{"x_m": -2.6, "y_m": 4.975, "wait_s": 0.5}, {"x_m": -2.0, "y_m": 5.3, "theta_rad": 1.57},
         {"x_m": -2.7, "y_m": 5.2}]
MISSION_KINDS = ("mission_started", "waypoint_reached", "mission_lap", "mission_completed", "mission_cancelled",
                 "mission_failed")


# --------------------------------------------------------------------------- the wire model


def test_a_mission_command_round_trips_and_has_its_own_key():
    cmd = MissionCommand(mission_id="patrol-1", waypoints=THREE, loop=False)
    again = decode(keys.CMD_MISSION, cmd.to_bytes())
    assert again == cmd and [w.wait_s for w in again.waypoints] == [0.5, 0.0, 0.0]
    assert again.waypoints[1].theta_rad == 1.57 and again.waypoints[0].theta_rad is None
    assert keys.cmd_mission("robot1") == "robots/robot1/cmd/mission"
    assert keys.CMD_MISSION in keys.COMMAND_TOPICS and keys.CMD_MISSION in COMMANDS


@pytest.mark.parametrize("body, words", [
    ({"waypoints": []}, "at least one waypoint"),
    ({"waypoints": [{"x_m": 0.0, "y_m": 0.0}] * (MAX_WAYPOINTS + 1)}, f"at most {MAX_WAYPOINTS} waypoints"),
    ({"waypoints": [{"x_m": 1.0, "y_m": 1.0}], "loop": True}, "looping mission needs at least 2"),
    ({"waypoints": [{"x_m": 1.0, "y_m": 1.0, "wait_s": -1.0}]}, "greater than or equal to 0"),
    ({"waypoints": [{"x_m": 1.0}]}, "y_m"),
    ({"waypoints": [{"x_m": 1.0, "y_m": 1.0, "heading": 1.0}]}, "heading"),
    ({"waypoints": [{"x_m": 1.0, "y_m": 1.0, "theta_rad": 7.0}]}, "theta_rad"),
])
def test_a_bad_mission_is_refused_naming_what_is_wrong(body, words):
    with pytest.raises(ValidationError) as err:
        MissionCommand.model_validate(body)
    assert words in str(err.value)


def test_the_runner_and_the_wire_contract_bound_a_mission_alike():
    import nav.mission

    assert nav.mission.MAX_WAYPOINTS == MAX_WAYPOINTS
    assert set(MissionState.model_fields["phase"].annotation.__args__) == {
        "driving", "waiting", "completed", "cancelled", "failed"}
    assert {f"mission_{p}" for p in ("completed", "cancelled", "failed")} <= set(MISSION_KINDS)


def test_mission_state_index_must_be_within_count():
    MissionState(mission_id="m", index=2, count=3, phase="driving")
    with pytest.raises(ValidationError, match="past its 3 waypoints"):
        MissionState(mission_id="m", index=3, count=3, phase="driving")


def test_the_runner_refuses_bad_waypoints_before_planning():
    planned = []
    runner = MissionRunner(lambda *g: planned.append(g), lambda *a, **k: None)
    with pytest.raises(ValueError, match="finite"):
        runner.start([MissionWaypoint(math.nan, 0.0)])
    with pytest.raises(ValueError, match="1 to 100"):
        runner.start([])
    assert planned == [] and runner.state() is None


# --------------------------------------------------------------------------- the runner on a navigation simulation


def _sim() -> NavSimulation:
    return NavSimulation.from_file(WORLD, record=False, local_planner="path")


def _run(sim: NavSimulation, max_s: float, until=lambda s: not s.mission.active):
    """Step until ``until(sim)``; the mission events and the goal changes (time, goal) on the way."""
    events, goals, last = [], [], None
    while sim.t_s < max_s and not until(sim):
        sim.step()
        events += [e for e in sim.drain_events() if e["kind"] in MISSION_KINDS]
        goal = sim.status()["goal"]
        if goal != last:
            goals.append((sim.t_s, goal))
            last = goal
    return events, goals


def test_a_mission_of_three_waypoints_completes_in_order_with_heading_and_wait(repo_root):
    sim = _sim()
    mission_id = sim.mission.start(THREE)
    start_t = sim.t_s
    events, goals = _run(sim, 60.0)
    kinds = [(e["kind"], e["detail"].get("index")) for e in events]
    assert kinds == [("mission_started", None), ("waypoint_reached", 0), ("waypoint_reached", 1),
                     ("waypoint_reached", 2), ("mission_completed", 2)]
    assert all(e["detail"]["mission_id"] == mission_id for e in events)
    assert events[0]["detail"]["waypoints"][1] == {"x_m": -2.0, "y_m": 5.3, "theta_rad": 1.57, "wait_s": 0.0}
    times = [e["t_s"] for e in events]
    assert times == sorted(times) and times[0] == start_t
    # the goals handed to the navigator, one per waypoint, in order
    assert [g for _, g in goals] == [[-2.6, 4.975, None], [-2.0, 5.3, pytest.approx(1.57, abs=1e-12)],
                                     [-2.7, 5.2, None]]
    # waypoint 0 had a 0.5 s wait: the next goal came 0.5 s of robot time after it was reached
    assert goals[1][0] - events[1]["t_s"] == pytest.approx(0.5, abs=sim.control_dt_s * 1.5)
    st = sim.status()
    mission = sim.mission.state()
    assert mission["phase"] == "completed" and mission["index"] == 2 and st["nav_state"] == "goal_reached"
    x, y = sim.estimated_pose[:2]
    assert math.hypot(x + 2.7, y - 5.2) <= sim.cfg.xy_goal_tolerance_m + 1e-9
    # the status carries it as the wire model
    msg = wire.status_message(sim, "r1", 0, 1.0e9, [], heartbeat=False, log=print)
    assert isinstance(msg, Status) and msg.mission.count == 3 and msg.mission.phase == "completed"


def test_the_heading_of_a_waypoint_is_reached_before_it_counts(repo_root):
    sim = _sim()
    sim.mission.start([{"x_m": -2.5, "y_m": 4.975, "theta_rad": 1.5}, {"x_m": -2.3, "y_m": 5.5}])
    headings = []
    while sim.t_s < 40 and sim.mission.active:
        sim.step()
        for e in sim.drain_events():
            if e["kind"] == "waypoint_reached" and e["detail"]["index"] == 0:
                headings.append(float(sim.estimated_pose[2]))
    assert sim.mission.phase == "completed"
    assert len(headings) == 1
    err = abs(math.remainder(headings[0] - 1.5, 2 * math.pi))
    assert err <= sim.cfg.yaw_goal_tolerance_rad + 1e-9


def test_a_looping_mission_repeats_until_cancelled(repo_root):
    sim = _sim()
    sim.mission.start(THREE[:2], loop=True, mission_id="patrol")
    events, _ = _run(sim, 80.0, until=lambda s: s.mission.lap >= 2 and s.mission.index == 1)
    kinds = [(e["kind"], e["detail"].get("index"), e["detail"].get("lap")) for e in events]
    assert kinds == [("mission_started", None, None), ("waypoint_reached", 0, 0), ("waypoint_reached", 1, 0),
                     ("mission_lap", None, 1), ("waypoint_reached", 0, 1), ("waypoint_reached", 1, 1),
                     ("mission_lap", None, 2), ("waypoint_reached", 0, 2)]
    assert sim.mission.active
    sim.cancel()
    cancelled = [e for e in sim.drain_events() if e["kind"] == "mission_cancelled"]
    assert len(cancelled) == 1 and cancelled[0]["detail"]["lap"] == 2
    for _ in range(100):
        sim.step()
    st = sim.status()
    assert st["nav_state"] == "idle" and st["goal"] is None and sim.mission.state()["phase"] == "cancelled"


def test_cancel_stops_the_mission_and_the_robot(repo_root):
    sim = _sim()
    sim.mission.start(THREE)
    for _ in range(50):
        sim.step()
    sim.cancel()
    before = [e["kind"] for e in sim.drain_events() if e["kind"] in MISSION_KINDS]
    assert before == ["mission_started", "mission_cancelled"]
    events, _ = _run(sim, sim.t_s + 5.0, until=lambda s: False)
    assert [e["kind"] for e in events] == []  # nothing after the cancel: no waypoint is reached any more
    assert sim.mission.phase == "cancelled" and sim.status()["goal"] is None
    assert abs(sim.state_vector[3]) < 0.02  # braked to rest


def test_a_new_goal_replaces_the_mission_and_a_refused_mission_keeps_it(repo_root):
    sim = _sim()
    out = COMMANDS[keys.CMD_MISSION](sim, MissionCommand(waypoints=THREE).to_bytes())
    assert out.reply.accepted and out.reply.detail["count"] == 3 and out.user_command
    mission_id = out.reply.detail["mission_id"]
    # a mission whose first waypoint is in a wall is refused and the running one goes on
    bad = COMMANDS[keys.CMD_MISSION](sim, json.dumps({"waypoints": [{"x_m": 1e5, "y_m": 0.0}]}).encode())
    assert not bad.reply.accepted and bad.reply.reason
    assert sim.mission.active and sim.mission.mission_id == mission_id
    bad_json = COMMANDS[keys.CMD_MISSION](sim, b'{"waypoints": []}')
    assert not bad_json.reply.accepted and "at least one waypoint" in bad_json.reply.reason
    # a goal ends it
    goal = COMMANDS[keys.CMD_GOAL](sim, b'{"x_m": -2.9, "y_m": 4.975}')
    assert goal.reply.accepted
    ended = [e for e in sim.drain_events() if e["kind"] == "mission_cancelled"]
    assert ended and ended[0]["detail"]["reason"] == "a new goal replaced it"
    assert sim.mission.state()["phase"] == "cancelled"


# --------------------------------------------------------------------------- the robot process over zenoh


def test_the_robot_process_runs_a_mission_sent_over_zenoh(repo_root):
    from protocol.messages import CommandReply
    from tests.test_robot_node import running_node

    with running_node(repo_root / WORLD, "missionbot") as (rec, node, sim):
        def command(topic, body):
            return CommandReply.from_bytes(rec.query(keys.key("missionbot", topic), body))

        assert command(keys.CMD_CANCEL, {}).accepted  # from rest, off the world's goal
        rec.wait_for(keys.STATUS, lambda p: Status.from_bytes(p).nav_state == "idle", robot_id="missionbot")
        wait_for(lambda: abs(sim.state_vector[3]) < 0.01, 20, "the robot at rest")
        x, y = (float(v) for v in sim.state_vector[:2])
        body = {"mission_id": "zenoh-1", "waypoints": [{"x_m": x + 0.6, "y_m": y}, {"x_m": x + 1.1, "y_m": y + 0.3}]}
        bad = command(keys.CMD_MISSION, {"waypoints": []})
        assert not bad.accepted and "at least one waypoint" in bad.reason
        reply = command(keys.CMD_MISSION, body)
        assert reply.accepted, reply.reason
        assert reply.detail == {"mission_id": "zenoh-1", "count": 2, "loop": False}
        done = Status.from_bytes(rec.wait_for(
            keys.STATUS, lambda p: (m := Status.from_bytes(p).mission) is not None and m.phase != "driving"
            and m.phase != "waiting", timeout=60, robot_id="missionbot"))
        assert done.mission.phase == "completed", done.mission.reason
        assert done.mission.mission_id == "zenoh-1" and done.mission.index == 1 and done.mission.count == 2
        events = [e for p in rec.of(keys.STATUS, "missionbot") for e in Status.from_bytes(p).events
                  if e.kind in MISSION_KINDS]
        assert [(e.kind, e.detail.get("index")) for e in events] == [
            ("mission_started", None), ("waypoint_reached", 0), ("waypoint_reached", 1), ("mission_completed", 1)]
        # the status said which waypoint the robot was on while it drove
        indices = {Status.from_bytes(p).mission.index for p in rec.of(keys.STATUS, "missionbot")
                   if Status.from_bytes(p).mission is not None}
        assert indices == {0, 1}
