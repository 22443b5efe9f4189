"""Commands for robots that post over HTTP: capabilities, the mailbox's long-poll, acknowledgements, expiry,
bounds and hostile input, on the real service (uvicorn, SQLite file; zenoh off: such a robot needs none)."""

from __future__ import annotations

import math
import threading
import time

import pytest
from service_support import CONTROL, INGEST, LiveServer
from support import wait_for

ING = {"Authorization": f"Bearer {INGEST}"}
CTL = {"Authorization": f"Bearer {CONTROL}"}


@pytest.fixture(scope="module")
def svc(tmp_path_factory):
    s = LiveServer(tmp_path_factory.mktemp("mbox"), zenoh_enabled=False, mailbox_max_commands=8)
    yield s
    s.stop()


def _robot(svc, rid: str, accepts=("goal", "cancel", "gains", "mission")) -> None:
    r = svc.http.post(f"/api/robots/{rid}/telemetry", content=b'{"t": 1.0, "x": 0.5, "y": 0.25}', headers=ING)
    assert r.status_code == 200, r.text
    if accepts is not None:
        r = svc.http.put(f"/api/robots/{rid}/capabilities", json={"accepts": list(accepts)}, headers=ING)
        assert r.status_code == 200, r.text


def _events(svc, rid: str, need=lambda events: bool(events), timeout_s: float = 5.0) -> list[dict]:
    """The robot's stored events once ``need`` holds for them (events are committed a moment after they
    happen), or the last read after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        events = svc.http.get(f"/api/robots/{rid}/events").json()["events"]
        if need(events) or time.monotonic() > deadline:
            return events
        time.sleep(0.05)


def test_an_http_robot_announces_telemetry_only_until_it_declares_more(svc):
    _robot(svc, "cap1", accepts=None)
    row = next(r for r in svc.http.get("/api/robots").json()["robots"] if r["robot_id"] == "cap1")
    assert row["capabilities"]["can"] == ["telemetry"]
    assert row["capabilities"]["commands_via"] == "mailbox"
    assert row["capabilities"]["why_not"]["goal"] == "this robot posts telemetry over HTTP and has not said it accepts goals"
    # the page's goal is refused with that reason, nothing queued
    r = svc.http.post("/api/robots/cap1/goal", json={"x_m": 1.0, "y_m": 2.0}, headers=CTL)
    assert r.status_code == 409
    assert "has not said it accepts goals" in r.json()["detail"]
    assert svc.http.get("/api/robots/cap1/mailbox").json()["commands"] == []
    # declared: goal and cancel, in the listing and per robot
    r = svc.http.put("/api/robots/cap1/capabilities", json={"accepts": {"goal": True, "cancel": True, "gains": False}},
                     headers=ING)
    assert r.status_code == 200, r.text
    assert r.json()["can"] == ["telemetry", "goal", "cancel"]
    got = svc.http.get("/api/robots/cap1").json()["robot"]["capabilities"]
    assert got["declared"] is True and got["can"] == ["telemetry", "goal", "cancel"]
    assert got["why_not"]["gains"] == "this robot posts telemetry over HTTP and said it does not accept gains"
    assert "simulation" in got["why_not"]["obstacles"]
    assert svc.http.get("/api/robots/cap1/capabilities").json()["can"] == ["telemetry", "goal", "cancel"]
    assert any(e["kind"] == "capabilities"
               for e in _events(svc, "cap1", lambda evs: any(e["kind"] == "capabilities" for e in evs)))


def test_a_declaration_with_a_wrong_name_or_token_is_refused(svc):
    _robot(svc, "cap2", accepts=None)
    r = svc.http.put("/api/robots/cap2/capabilities", json={"accepts": ["goals"]}, headers=ING)
    assert r.status_code == 422
    assert "did you mean 'goal'" in r.text
    r = svc.http.put("/api/robots/cap2/capabilities", json={"accepts": ["obstacles"]}, headers=ING)
    assert r.status_code == 422
    assert svc.http.put("/api/robots/cap2/capabilities", json={"accepts": ["goal"]}, headers=CTL).status_code == 401
    assert svc.http.put("/api/robots/cap2/capabilities", json={"accepts": ["goal"]}).status_code == 401
    assert svc.http.put("/api/robots/nobody/capabilities", json={"accepts": ["goal"]}, headers=ING).status_code == 404
    assert svc.http.get("/api/robots/cap2/capabilities").json()["can"] == ["telemetry"]


def test_a_goal_reaches_the_robot_by_long_poll_and_its_ack_is_recorded(svc):
    _robot(svc, "esp1")
    got: dict = {}

    def poll():
        t0 = time.monotonic()
        got["r"] = svc.http.get("/api/robots/esp1/commands", params={"wait_s": 5, "after": 0}, headers=ING)
        got["dt"] = time.monotonic() - t0

    th = threading.Thread(target=poll)
    th.start()
    time.sleep(0.3)  # the long-poll is waiting
    r = svc.http.post("/api/robots/esp1/goal", json={"x_m": 1.5, "y_m": -2.0, "theta_rad": 0.5}, headers=CTL)
    assert r.status_code == 200, r.text
    queued = r.json()
    # the waiting long-poll may take it before this answer is written: delivered already, or still pending
    assert queued["accepted"] is True and queued["detail"]["queued"] is True
    assert queued["detail"]["state"] in ("pending", "delivered")
    cid = queued["detail"]["command_id"]
    th.join(10)
    assert got["r"].status_code == 200, got["r"].text
    assert got["dt"] < 2.0  # answered when the goal came, not at the end of the wait
    body = got["r"].json()
    [cmd] = body["commands"]
    assert cmd["command_id"] == cid and cmd["kind"] == "goal"
    assert cmd["payload"] == {"x_m": 1.5, "y_m": -2.0, "theta_rad": 0.5}
    assert body["after"] == cmd["seq"]
    # delivered; a poll after its seq does not return it again
    [row] = svc.http.get("/api/robots/esp1/mailbox").json()["commands"]
    assert row["state"] == "delivered"
    again = svc.http.get("/api/robots/esp1/commands", params={"wait_s": 0, "after": body["after"]}, headers=ING)
    assert again.json()["commands"] == []
    # after a restart of the robot (after=0) the unacknowledged command comes again
    assert [c["command_id"] for c in svc.http.get("/api/robots/esp1/commands", headers=ING).json()["commands"]] == [cid]
    r = svc.http.post(f"/api/robots/esp1/commands/{cid}/ack", headers=ING)
    assert r.status_code == 200, r.text
    assert r.json()["state"] == "acknowledged" and r.json()["accepted"] is True
    assert svc.http.get("/api/robots/esp1/commands", headers=ING).json()["commands"] == []
    def mine(events):
        return [e["kind"] for e in events if (e.get("detail") or {}).get("command_id") == cid]

    kinds = mine(_events(svc, "esp1", lambda evs: len(mine(evs)) >= 3))
    assert kinds == ["command_queued", "command_delivered", "command_acknowledged"]


def test_cancel_and_gains_are_queued_and_a_refusal_carries_the_robots_reason(svc):
    _robot(svc, "esp2")
    r = svc.http.post("/api/robots/esp2/gains", json={"values": {"k1": 2.5}}, headers=CTL)
    assert r.status_code == 200, r.text
    gid = r.json()["detail"]["command_id"]
    r = svc.http.post("/api/robots/esp2/cancel", headers=CTL)
    assert r.status_code == 200, r.text
    cmds = svc.http.get("/api/robots/esp2/commands", headers=ING).json()["commands"]
    assert [(c["kind"], c["payload"]) for c in cmds] == [("gains", {"values": {"k1": 2.5}}), ("cancel", {})]
    r = svc.http.post(f"/api/robots/esp2/commands/{gid}/ack", json={"accepted": False, "reason": "k1 above 2"},
                      headers=ING)
    assert r.status_code == 200
    assert (r.json()["state"], r.json()["accepted"], r.json()["reason"]) == ("acknowledged", False, "k1 above 2")
    # the same answer again is harmless; the other answer is a conflict
    assert svc.http.post(f"/api/robots/esp2/commands/{gid}/ack", json={"accepted": False}, headers=ING).status_code == 200
    r = svc.http.post(f"/api/robots/esp2/commands/{gid}/ack", json={"accepted": True}, headers=ING)
    assert r.status_code == 409
    ev = next(e for e in _events(svc, "esp2", lambda evs: any(e["kind"] == "command_acknowledged" for e in evs))
              if e["kind"] == "command_acknowledged")
    assert ev["detail"]["accepted"] is False and ev["detail"]["reason"] == "k1 above 2"


def test_a_mission_is_queued_with_its_payload_checked_by_the_mission_model_and_for_size(svc):
    _robot(svc, "esp3")
    mission = {"waypoints": [{"x_m": 1.0, "y_m": 0.0}, {"x_m": 2.0, "y_m": 1.0, "wait_s": 3.0}], "loop": True}
    r = svc.http.post("/api/robots/esp3/commands", json={"kind": "mission", "payload": mission}, headers=CTL)
    assert r.status_code == 200, r.text
    assert r.json()["state"] == "pending" and r.json()["payload"] == mission
    [cmd] = svc.http.get("/api/robots/esp3/commands", headers=ING).json()["commands"]
    assert cmd["kind"] == "mission" and cmd["payload"] == mission
    deep: dict = {}
    node = deep
    for _ in range(12):
        node["a"] = {}
        node = node["a"]
    for payload, status in ((deep, 422), ({"w": "x" * 20_000}, 422), ([1, 2], 422),
                            ({"waypoints": []}, 422), ({"waypoints": [{"x_m": 1.0}]}, 422)):
        r = svc.http.post("/api/robots/esp3/commands", json={"kind": "mission", "payload": payload}, headers=CTL)
        assert r.status_code == status, r.text
    r = svc.http.post("/api/robots/esp3/commands", json={"kind": "mission", "payload": {"waypoints": [{"x_m": 1.0}]}},
                      headers=CTL)
    assert r.json()["detail"][0]["loc"][:4] == ["body", "payload", "waypoints", "0"], r.text  # names the field
    r = svc.http.post("/api/robots/esp3/commands", json={"kind": "goal", "payload": {"x_m": "far"}}, headers=CTL)
    assert r.status_code == 422 and {tuple(e["loc"][2:]) for e in r.json()["detail"]} >= {("x_m",), ("y_m",)}
    r = svc.http.post("/api/robots/esp3/commands", json={"kind": "dance", "payload": {}}, headers=CTL)
    assert r.status_code == 422 and "mission" in r.text
    assert svc.http.post("/api/robots/esp3/commands", json={"kind": "mission", "payload": {}},
                         headers=ING).status_code == 401


@pytest.mark.parametrize("query", ["wait_s=-1", "wait_s=31", "wait_s=1e9", "wait_s=nan", "wait_s=inf", "wait_s=abc",
                                   "after=-1", "after=1.5", "after=99999999999999999999999"])
def test_a_bad_long_poll_query_is_refused_with_the_reason(svc, query):
    _robot(svc, "esp4")
    r = svc.http.get(f"/api/robots/esp4/commands?{query}", headers=ING)
    assert r.status_code == 422, r.text
    assert ("wait_s" if "wait_s" in query else "after") in r.text


def test_hostile_tokens_ids_and_robots(svc):
    _robot(svc, "esp5")
    assert svc.http.get("/api/robots/esp5/commands").status_code == 401
    assert svc.http.get("/api/robots/esp5/commands", headers=CTL).status_code == 401
    assert svc.http.get("/api/robots/esp5/commands", headers={"Authorization": "Bearer nope"}).status_code == 401
    assert svc.http.post("/api/robots/esp5/commands/c1/ack", headers=CTL).status_code == 401
    r = svc.http.post("/api/robots/esp5/commands/c12345/ack", headers=ING)
    assert r.status_code == 404 and "no command" in r.json()["detail"]
    for bad in ("x1", "c", "c1;drop", "c" + "9" * 30):
        assert svc.http.post(f"/api/robots/esp5/commands/{bad}/ack", headers=ING).status_code == 422, bad
    r = svc.http.post("/api/robots/esp5/commands/c1/ack", json={"accepted": "yes"}, headers=ING)
    assert r.status_code == 422
    r = svc.http.post("/api/robots/esp5/commands/c1/ack", json={"accepted": False, "reason": "x" * 501}, headers=ING)
    assert r.status_code == 422
    assert svc.http.get("/api/robots/ghost/commands", headers=ING).status_code == 404


def test_a_flood_of_commands_is_bounded_and_the_mailbox_makes_room_once_acknowledged(svc):
    _robot(svc, "esp6")
    codes = [svc.http.post("/api/robots/esp6/goal", json={"x_m": float(i), "y_m": 0.0}, headers=CTL)
             for i in range(12)]
    assert [c.status_code for c in codes] == [200] * 8 + [429] * 4
    refused = codes[-1]
    assert refused.json()["limit"] == "mailbox" and int(refused.headers["Retry-After"]) >= 1
    assert "full" in refused.json()["detail"]
    assert len(svc.http.get("/api/robots/esp6/mailbox").json()["commands"]) == 8
    # acknowledging them makes room: the finished ones are dropped oldest first
    for c in svc.http.get("/api/robots/esp6/commands", headers=ING).json()["commands"][:3]:
        assert svc.http.post(f"/api/robots/esp6/commands/{c['command_id']}/ack", headers=ING).status_code == 200
    ok = [svc.http.post("/api/robots/esp6/goal", json={"x_m": 9.0, "y_m": 9.0}, headers=CTL).status_code
          for _ in range(4)]
    assert ok == [200, 200, 200, 429]
    rows = svc.http.get("/api/robots/esp6/mailbox").json()["commands"]
    assert len(rows) == 8 and all(r["state"] != "acknowledged" for r in rows)


def test_long_polls_per_robot_are_bounded(svc):
    _robot(svc, "esp7")
    codes: list[int] = []

    def poll():
        codes.append(svc.http.get("/api/robots/esp7/commands", params={"wait_s": 1.5}, headers=ING).status_code)

    threads = [threading.Thread(target=poll) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert sorted(codes) == [200] * 4 + [429] * 2


def test_a_command_nobody_acknowledges_expires(tmp_path):
    s = LiveServer(tmp_path, zenoh_enabled=False, command_ttl_s=0.5)
    try:
        _robot(s, "esp8")
        r = s.http.post("/api/robots/esp8/goal", json={"x_m": 1.0, "y_m": 1.0}, headers=CTL)
        cid = r.json()["detail"]["command_id"]
        expires = r.json()["detail"]["expires_s"]
        assert math.isclose(expires - time.time(), 0.5, abs_tol=0.3)
        # the sweep expires it without any poll; the page hears of it through the events
        wait_for(lambda: any(e["kind"] == "command_expired" for e in _events(s, "esp8")), 5.0, "command_expired")
        [row] = s.http.get("/api/robots/esp8/mailbox").json()["commands"]
        assert row["state"] == "expired"
        assert s.http.get("/api/robots/esp8/commands", headers=ING).json()["commands"] == []
        r = s.http.post(f"/api/robots/esp8/commands/{cid}/ack", headers=ING)
        assert r.status_code == 409 and "expired" in r.json()["detail"]
    finally:
        s.stop()


def test_a_firebase_robot_gets_its_commands_in_its_tree_and_acks_there(svc):
    """The Firebase-ESP-Client way: a stream on robots/<id>/commands receives the goal set by the page; the
    robot's write of .../ack answers it; its capabilities are a write of robots/<id>/capabilities."""
    auth = {"auth": INGEST}
    assert svc.http.put("/robots/fb1/state.json", params=auth, content=b'{"t": 1.0, "v": 0.1}').status_code == 200
    r = svc.http.post("/api/robots/fb1/goal", json={"x_m": 2.0, "y_m": 3.0}, headers=CTL)
    assert r.status_code == 409 and "over the Firebase API and has not said it accepts goals" in r.json()["detail"]
    assert svc.http.put("/robots/fb1/capabilities.json", params=auth, content=b'["goal", "cancel"]').status_code == 200
    wait_for(lambda: "goal" in svc.http.get("/api/robots/fb1/capabilities").json()["can"], 5.0, "declared goal")

    seen: list[str] = []
    opened = threading.Event()

    def stream():
        with svc.http.stream("GET", "/robots/fb1/commands.json", params=auth,
                             headers={"Accept": "text/event-stream"}, timeout=10.0) as resp:
            opened.set()
            for line in resp.iter_lines():
                if line.startswith("data:") and "goal" in line:
                    seen.append(line)
                    return

    th = threading.Thread(target=stream, daemon=True)
    th.start()
    assert opened.wait(5)
    time.sleep(0.2)
    r = svc.http.post("/api/robots/fb1/goal", json={"x_m": 2.0, "y_m": 3.0}, headers=CTL)
    assert r.status_code == 200, r.text
    cid = r.json()["detail"]["command_id"]
    th.join(10)
    assert seen and cid in seen[0] and '"x_m":2.0' in seen[0].replace(" ", "")
    node = svc.http.get(f"/robots/fb1/commands/{cid}.json", params=auth).json()
    assert (node["kind"], node["state"], node["payload"]) == ("goal", "pending", {"x_m": 2.0, "y_m": 3.0})
    r = svc.http.put(f"/robots/fb1/commands/{cid}/ack.json", params=auth,
                     content=b'{"accepted": false, "reason": "battery low"}')
    assert r.status_code == 200, r.text
    wait_for(lambda: svc.http.get(f"/robots/fb1/commands/{cid}/state.json", params=auth).json() == "acknowledged",
             5.0, "state acknowledged in the tree")
    [row] = svc.http.get("/api/robots/fb1/mailbox").json()["commands"]
    assert (row["state"], row["accepted"], row["reason"]) == ("acknowledged", False, "battery low")
    node = svc.http.get(f"/robots/fb1/commands/{cid}.json", params=auth).json()
    assert node["ack"] == {"accepted": False, "reason": "battery low"} and node["accepted"] is False
    # an ack of a command that is not there is refused, and changes nothing
    r = svc.http.put("/robots/fb1/commands/c42/ack.json", params=auth, content=b"true")
    assert r.status_code == 403 and "there is no command 'c42' for robot 'fb1'" in r.json()["error"], r.text
    assert len(svc.http.get("/api/robots/fb1/mailbox").json()["commands"]) == 1
    assert svc.http.get("/robots/fb1/commands/c42.json", params=auth).json() is None


def test_the_ingest_token_cannot_forge_or_change_a_firebase_robots_commands(svc):
    """robots/<id>/commands is the service's mirror of the mailbox: with the ingest token a client may write a
    command's ack, nothing else there, and no write above it that would replace it."""
    auth = {"auth": INGEST}
    assert svc.http.put("/robots/fb2/state.json", params=auth, content=b'{"t": 1.0, "v": 0.1}').status_code == 200
    assert svc.http.put("/robots/fb2/capabilities.json", params=auth, content=b'["goal"]').status_code == 200
    wait_for(lambda: "goal" in svc.http.get("/api/robots/fb2/capabilities").json()["can"], 5.0, "declared goal")
    r = svc.http.post("/api/robots/fb2/goal", json={"x_m": 2.0, "y_m": 2.0}, headers=CTL)
    assert r.status_code == 200, r.text
    cid = r.json()["detail"]["command_id"]
    wait_for(lambda: svc.http.get(f"/robots/fb2/commands/{cid}.json", params=auth).json() is not None, 5.0,
             "the command in the tree")
    node = svc.http.get(f"/robots/fb2/commands/{cid}.json", params=auth).json()
    forged = {"command_id": "c4242", "kind": "goal", "payload": {"x_m": 8, "y_m": 8}, "state": "pending", "seq": 1}
    refused = [
        ("PUT", "/robots/fb2/commands/c4242.json", forged),
        ("PUT", f"/robots/fb2/commands/{cid}/payload.json", {"x_m": 55, "y_m": 55}),
        ("PATCH", f"/robots/fb2/commands/{cid}.json", {"payload": {"x_m": 55}}),
        ("POST", "/robots/fb2/commands.json", forged),
        ("DELETE", f"/robots/fb2/commands/{cid}.json", None),
        ("PATCH", "/.json", {"robots/fb2/commands/c4243": forged}),
        ("PATCH", "/robots.json", {"fb2/commands/c4244": forged}),
        ("PUT", "/robots/fb2.json", {"state": {"t": 2.0}}),  # would delete the commands with the rest
        ("DELETE", "/robots/fb2.json", None),
        ("PUT", "/robots/fb3.json", {"commands": {"c1": forged}}),
        ("POST", "/robots.json", {"commands": {"c1": forged}}),
    ]
    for method, path, body in refused:
        r = svc.http.request(method, path, params=auth, json=body)
        assert r.status_code == 403 and "only the service writes it" in r.json()["error"], (method, path, r.text)
    assert svc.http.get(f"/robots/fb2/commands/{cid}.json", params=auth).json() == node  # unchanged
    assert svc.http.get("/robots/fb2/commands/c4242.json", params=auth).json() is None
    assert svc.http.get("/robots/fb3.json", params=auth).json() is None
    [row] = svc.http.get("/api/robots/fb2/mailbox").json()["commands"]
    assert row["payload"] == {"x_m": 2.0, "y_m": 2.0}
    # what the robot may write: its ack, as a PUT of the ack or a PATCH of the command with only the ack
    r = svc.http.patch(f"/robots/fb2/commands/{cid}.json", params=auth, json={"ack": True})
    assert r.status_code == 200, r.text
    wait_for(lambda: svc.http.get("/api/robots/fb2/mailbox").json()["commands"][0]["state"] == "acknowledged",
             5.0, "acknowledged")


def test_a_zenoh_robots_capabilities_are_inferred_and_it_has_no_mailbox(svc):
    import asyncio

    fut = asyncio.run_coroutine_threadsafe(
        svc.parts.ingest.ingest_telemetry("simz", [{"t_robot_s": 0.5}], "zenoh", "sim"), svc.parts.hub.loop)
    fut.result(5)
    caps = svc.http.get("/api/robots/simz/capabilities").json()
    assert caps["can"] == ["telemetry", "goal", "cancel", "gains", "controller", "obstacles", "map", "mission"]
    assert caps["commands_via"] == "zenoh" and caps["declared"] is False and caps["why_not"] == {}
    r = svc.http.get("/api/robots/simz/commands", headers=ING)
    assert r.status_code == 409 and "zenoh" in r.json()["detail"]
    r = svc.http.put("/api/robots/simz/capabilities", json={"accepts": ["goal"]}, headers=ING)
    assert r.status_code == 409
    # its commands still go over zenoh (the bridge is off here: 503), never into a mailbox
    assert svc.http.post("/api/robots/simz/goal", json={"x_m": 1, "y_m": 1}, headers=CTL).status_code == 503
    assert svc.http.get("/api/robots/simz/mailbox").json()["commands"] == []


def test_the_mailbox_bounds_bytes_and_expires_on_its_clock():
    from backend.core.capabilities import Capabilities
    from backend.core.errors import RateLimited
    from backend.core.mailbox import CommandConflict, Mailbox

    now = [1000.0]
    box = Mailbox(None, ttl_s=10.0, max_commands=100, max_bytes=1024, clock=lambda: now[0])
    payload = {"w": "x" * 292}  # {"w":"<292 x>"} is 8 + 292 = 300 bytes of JSON
    made = [box.post("r", "mission", payload) for _ in range(3)]
    assert [c.size for c in made] == [300, 300, 300]
    with pytest.raises(RateLimited) as full:  # 1200 > 1024 bytes
        box.post("r", "mission", payload)
    assert full.value.retry_after_s == pytest.approx(10.0)
    assert [c.seq for c in made] == [made[0].seq, made[0].seq + 1, made[0].seq + 2]
    now[0] += 4.0
    box.ack("r", made[0].command_id, True)
    assert box.post("r", "mission", payload).state == "pending"  # the acknowledged one made room
    now[0] += 6.0  # made[1] and made[2] reach their expiry (queued at 1000 s, ttl 10 s)
    assert box.sweep() == 2
    assert [c.state for c in box.commands("r")] == ["expired", "expired", "pending"]
    with pytest.raises(CommandConflict):
        box.ack("r", made[1].command_id, True)

    ros = Capabilities().of("nav", "ros2")
    assert ros["can"] == ["telemetry", "goal", "cancel", "map", "mission"]
    assert "Nav2" in ros["why_not"]["gains"]
