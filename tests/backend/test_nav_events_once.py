"""One navigator transition is one stored event: the robot process linked to the service over a real zenoh
session, sent goals and a cancel through the REST routes; the events read back from the history route
(``GET /api/robots/{id}/events``) hold each transition once. A robot that reports no transitions of its
own gets the service's, once; one that does report them is not second-guessed."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from service_support import CONTROL, connect_robot, wait_for  # noqa: E402

from protocol.messages import Event, Status  # noqa: E402
from zenohsec.config import make_config  # noqa: E402

WORLD = Path(__file__).resolve().parents[2] / "examples/worlds/paper_experiment.yaml"
RID = "navonce"


def _transitions(live, robot_id: str) -> list[tuple]:
    events = live.http.get(f"/api/robots/{robot_id}/events", params={"kind": "nav_state", "last_s": 3600}).json()
    out = []
    for ev in events["events"]:
        d = ev["detail"]
        out.append((d.get("previous", d.get("from")), d.get("state", d.get("to")), ev["source"],
                    ev.get("t_robot_s")))
    return out


def _stored(live, robot_id: str, n: int) -> list[tuple]:
    """The stored transitions once at least ``n`` are committed (the writer batches them)."""
    return wait_for(lambda: (lambda t: t if len(t) >= n else None)(_transitions(live, robot_id)), 20,
                    f"{n} stored transitions")


def test_each_transition_of_the_robot_process_is_stored_once(live):
    from nav.navsim import NavSimulation
    from robot.node import RobotNode

    sim = NavSimulation.from_file(WORLD, record=False)
    session = zenoh.open(make_config("peer", connect=[live.zenoh_endpoint]))
    node = RobotNode(sim, RID, session, speed=4.0, log=lambda m: None, latch_period_s=2.0)
    thread = threading.Thread(target=node.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: live.http.get(f"/api/robots/{RID}").status_code == 200
                 and live.http.get(f"/api/robots/{RID}").json()["status"] is not None, 180, "the robot on the service")
        x0, y0 = sim.state_vector[:2]
        goals = [tuple(sim.world.goal[:2]), tuple(sim.world.robot.start[:2])]
        gx, gy = max(goals, key=lambda g: math.hypot(g[0] - x0, g[1] - y0))
        for _ in range(3):  # goal, cancel, goal: each command changes the navigator's state at once
            r = live.http.post(f"/api/robots/{RID}/goal", json={"x_m": gx, "y_m": gy},
                               headers={"Authorization": f"Bearer {CONTROL}"})
            assert r.status_code == 200 and r.json()["accepted"], r.text
            wait_for(lambda: sim.status()["nav_state"] in ("following", "blocked", "goal_reached"), 30, "following")
            r = live.http.post(f"/api/robots/{RID}/cancel", json={}, headers={"Authorization": f"Bearer {CONTROL}"})
            assert r.status_code == 200 and r.json()["accepted"], r.text
            wait_for(lambda: sim.status()["nav_state"] == "idle", 10, "idle")
        stored = _stored(live, RID, 6)
        time.sleep(1.5)  # a second copy would be committed by now
        stored = _transitions(live, RID)
    finally:
        node.stop()
        thread.join(10)
        node.close()
        session.close()
    # one entry per change: the transitions chain (each starts where the one before ended); a copy of one
    # would repeat it, X -> Y, X -> Y
    broken = [(a, b) for a, b in zip(stored, stored[1:], strict=False) if b[0] != a[1]]
    assert broken == [], stored
    assert [s for s in stored if s[2] == "service"] == [], "the robot reports its transitions itself"
    arrivals = [(a, b) for a, b, _, _ in stored if b == "idle"]
    assert len(arrivals) == 3, stored  # the three cancels


def test_a_robot_without_transitions_of_its_own_gets_the_services_once(live):
    robot = connect_robot(live, "navsvc")
    try:
        for i, state in enumerate(["idle", "idle", "following", "following", "goal_reached", "goal_reached"]):
            robot.put("status", Status(nav_state=state, controller_id="abhsmc", kind="sim", t_robot_s=float(i)))
            wait_for(lambda t=float(i): (s := live.parts.latest.get("navsvc", "status")) is not None
                     and s.t_robot_s == t, 10, f"status {i}")
        stored = _stored(live, "navsvc", 2)
    finally:
        robot.close()
    assert stored == [("idle", "following", "service", 2.0), ("following", "goal_reached", "service", 4.0)]


def test_a_robot_that_reports_its_transitions_is_not_second_guessed(live):
    """Its status may show a new state before the transition's event arrives (the next status carries it):
    still one entry, the robot's."""
    rid = "navlate"
    robot = connect_robot(live, rid)

    def put(i: int, state: str, *events: tuple[str, str]) -> None:
        evs = [Event(t_s=float(i) - 0.5, kind="nav_state", detail={"previous": a, "state": b}) for a, b in events]
        robot.put("status", Status(nav_state=state, controller_id="abhsmc", kind="sim", t_robot_s=float(i),
                                   events=evs))
        wait_for(lambda: (s := live.parts.latest.get(rid, "status")) is not None and s.t_robot_s == float(i),
                 10, f"status {i}")

    try:
        put(0, "idle")
        put(1, "following", ("idle", "following"))  # the event with the status that shows it
        put(2, "goal_reached")  # the state shown first ...
        put(3, "goal_reached", ("following", "goal_reached"))  # ... its event in the next status
        stored = _stored(live, rid, 2)
        time.sleep(1.0)
        stored = _transitions(live, rid)
    finally:
        robot.close()
    assert stored == [("idle", "following", "robot", 0.5), ("following", "goal_reached", "robot", 2.5)], stored
