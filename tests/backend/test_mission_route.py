"""``POST /api/robots/{id}/mission``: a mission is forwarded as one ``cmd/mission`` query, bad missions
answer 422 naming the field (nothing forwarded), a refusal is 409 with the robot's reason, and the
outcome is an event."""

from __future__ import annotations

from protocol.messages import CommandReply, MissionCommand

BODY = {"mission_id": "patrol-a", "loop": True,
        "waypoints": [{"x_m": 1.0, "y_m": 2.0, "wait_s": 1.5}, {"x_m": 3.0, "y_m": 2.0, "theta_rad": 1.0}]}


def test_a_mission_goes_to_the_robot_as_one_command(live, robot_factory):
    robot = robot_factory("mis1")
    h = live.control()
    robot.handlers["cmd/mission"] = lambda p: CommandReply.ok(mission_id="patrol-a", count=2, loop=True)
    r = live.http.post("/api/robots/mis1/mission", json=BODY, headers=h)
    assert r.status_code == 200, r.text
    assert r.json()["detail"] == {"mission_id": "patrol-a", "count": 2, "loop": True}
    missions = [(t, p) for t, p in robot.requests if t == "cmd/mission"]
    assert len(missions) == 1 and MissionCommand.from_bytes(missions[0][1]) == MissionCommand.model_validate(BODY)

    robot.handlers["cmd/mission"] = lambda p: CommandReply.refuse("waypoint 1 is inside a wall")
    r = live.http.post("/api/robots/mis1/mission", json=BODY, headers=h)
    assert r.status_code == 409 and r.json()["reason"] == "waypoint 1 is inside a wall"

    n = len(robot.requests)
    r = live.http.post("/api/robots/mis1/mission", json={"waypoints": []}, headers=h)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "waypoints"]
    assert "at least one waypoint" in r.json()["detail"][0]["msg"]
    r = live.http.post("/api/robots/mis1/mission", json={"waypoints": [{"x_m": 1.0, "y_m": 1.0, "wait_s": -2}]},
                       headers=h)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "waypoints", 0, "wait_s"]
    assert len(robot.requests) == n  # nothing forwarded
    assert live.http.post("/api/robots/mis1/mission", json=BODY).status_code == 401  # control token needed

    live.parts.writer.flush()
    ev = live.http.get("/api/robots/mis1/events").json()["events"]
    sent = [e for e in ev if e["detail"].get("command") == "cmd/mission"]
    assert [e["kind"] for e in sent] == ["command", "command_refused"]
    assert sent[0]["detail"]["request"]["waypoints"][0] == {"x_m": 1.0, "y_m": 2.0, "wait_s": 1.5}
