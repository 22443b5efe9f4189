"""A ROS 2 robot's mission as the bridge sequences it (``backend.adapters.ros2.mission``), without zenoh:
the legs of a mission, the waypoint of Nav2's ``number_of_poses_remaining``, and a run driven by a scripted
action server (known answers)."""

from __future__ import annotations

import threading

import pytest
from support import wait_for

from backend.adapters.ros2 import mission as M
from interop import ros2msg as rm
from protocol.messages import Waypoint


def _wps(*waits):
    return [Waypoint(x_m=float(i), y_m=0.0, wait_s=w) for i, w in enumerate(waits)]


@pytest.mark.parametrize("waits, legs", [
    ((0, 0, 0), [(0, 2, 0.0)]),  # no wait: one goal through all
    ((0, 2, 0, 0), [(0, 1, 2.0), (2, 3, 0.0)]),
    ((1, 0, 3), [(0, 0, 1.0), (1, 2, 3.0)]),  # a wait at the first and at the last
    ((1, 1, 1), [(0, 0, 1.0), (1, 1, 1.0), (2, 2, 1.0)]),
    ((0,), [(0, 0, 0.0)]),
])
def test_a_mission_is_split_after_each_waypoint_with_a_wait(waits, legs):
    assert [(leg.first, leg.last, leg.wait_s) for leg in M.mission_legs(_wps(*waits))] == legs


@pytest.mark.parametrize("remaining, index", [(4, 2), (3, 3), (2, 4), (1, 5), (0, 5), (9, 2)])
def test_the_waypoint_of_the_poses_remaining(remaining, index):
    # a leg of waypoints 2..5: Nav2 counts the pose driven to and the ones after it (never below 1)
    assert M.leg_index(M.Leg(2, 5, 0.0), remaining) == index


class Script:
    """A scripted action server: every goal accepted (unless :attr:`refuse`) and recorded."""

    def __init__(self):
        self.sent: list[tuple[bytes, list]] = []
        self.cancelled: list[bytes] = []
        self.published: list = []
        self.refuse = None
        self.hold = threading.Event()
        self.hold.set()

    def send(self, poses):
        self.hold.wait(10)
        if self.refuse:
            return False, self.refuse, None
        gid = bytes([len(self.sent) + 1]) * 16
        self.sent.append((gid, poses))
        return True, None, gid

    def publish(self, state, events, pose):
        self.published.append((state, events, pose))

    def kinds(self):
        return [k for _, evs, _ in self.published for k, _ in evs]


def _run(script, waits, loop=False):
    wps = _wps(*waits)
    poses = [(w.x_m, w.y_m, 0.0) for w in wps]
    run = M.MissionRun("m", wps, loop, poses, poses, script.send, script.cancelled.append, script.publish)
    ok, _, gid = script.send(poses[:run.legs[0].last + 1])
    assert ok
    run.start(gid)
    return run


def _end(run, gid, status):
    run.on_status([rm.GoalState(gid, 1.0, status)])


def test_a_runaway_patrol_is_stopped():
    script = Script()
    run = _run(script, (0, 0), loop=True)
    for n in range(1, M.MAX_QUICK_LAPS + 1):
        gid = wait_for(lambda n=n: len(script.sent) >= n and script.sent[n - 1][0], 5, f"lap {n}")
        _end(run, gid, M.SUCCEEDED)
    wait_for(lambda: run.phase == "failed", 5, "the patrol stopped")
    assert "laps in a row" in run.reason and run.lap == M.MAX_QUICK_LAPS - 1
    assert len(script.sent) == M.MAX_QUICK_LAPS and script.kinds().count("mission_lap") == M.MAX_QUICK_LAPS - 1


def test_a_leg_accepted_while_the_mission_stops_is_cancelled():
    script = Script()
    run = _run(script, (0.01, 0))
    script.hold.clear()  # the second leg's answer is late
    _end(run, script.sent[0][0], M.SUCCEEDED)
    wait_for(lambda: run.phase == "driving" and run.index == 1, 5, "the second leg on its way")
    assert run.stop("cancelled") is None  # nothing accepted yet
    script.hold.set()
    wait_for(lambda: script.cancelled, 5, "the late leg cancelled")
    assert script.cancelled == [script.sent[1][0]] and run.phase == "cancelled"
    run.join(5)
    assert script.kinds() == ["mission_started", "waypoint_reached", "mission_cancelled"]


def test_a_goal_nav2_never_shows_ends_the_mission(monkeypatch):
    monkeypatch.setattr(M, "STATUS_SILENCE_S", 0.2)
    script = Script()
    run = _run(script, (0, 0))
    wait_for(lambda: run.phase == "failed", 5, "the mission failed")
    assert run.reason == (f"waypoint 1 of 2: Nav2 accepted goal {script.sent[0][0].hex()} but never showed it on "
                          "its status within 0.2 s")
    # a goal seen running is waited for however long it takes
    script2 = Script()
    run2 = _run(script2, (0, 0))
    run2.on_status([rm.GoalState(script2.sent[0][0], 1.0, 2)])
    threading.Event().wait(0.5)
    assert run2.phase == "driving"
    _end(run2, script2.sent[0][0], M.SUCCEEDED)
    wait_for(lambda: run2.phase == "completed", 5, "the mission completed")
    assert [(s.phase, s.index) for s, _, _ in script2.published] == [("driving", 0), ("driving", 1), ("completed", 1)]
    assert script2.kinds() == ["mission_started", "waypoint_reached", "waypoint_reached", "mission_completed"]


def test_a_refused_or_unanswered_leg_ends_the_mission_with_the_reason():
    script = Script()
    run = _run(script, (0.01, 0))
    script.refuse = "Nav2 rejected the mission: no"
    _end(run, script.sent[0][0], M.SUCCEEDED)
    wait_for(lambda: run.phase == "failed", 5, "the mission failed")
    assert run.reason == "waypoint 2 of 2: Nav2 rejected the mission: no" and run.index == 1

    def silent(poses):
        raise TimeoutError("no navigate_through_poses action server answered")

    wps = _wps(0.01, 0)
    poses = [(w.x_m, w.y_m, 0.0) for w in wps]
    script2 = Script()
    run2 = M.MissionRun("m2", wps, False, poses, poses, silent, script2.cancelled.append, script2.publish)
    run2.start(b"\x01" * 16)
    _end(run2, b"\x01" * 16, M.SUCCEEDED)
    wait_for(lambda: run2.phase == "failed", 5, "the second mission failed")
    assert run2.reason == "waypoint 2 of 2: no navigate_through_poses action server answered"
