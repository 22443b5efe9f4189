"""REST routes on a real uvicorn server with a real zenoh bridge, fed by a synthetic zenoh robot."""

from __future__ import annotations

import asyncio
import csv
import io
import json
import time

import numpy as np
import pytest
from service_support import CONTROL, HOLD, INGEST, LiveServer, small_grid
from support import wait_for

from protocol.messages import (
    CommandReply,
    Event,
    Gains,
    GainsCommand,
    GoalCommand,
    LaserScan,
    ObstacleCommand,
    Path,
    Pose2D,
    Status,
    Telemetry,
)


def _publish(live, robot, samples):
    before = live.parts.storage.count_telemetry(robot.robot_id)
    for s in samples:
        robot.put("telemetry", s)
    wait_for(lambda: live.parts.storage.count_telemetry(robot.robot_id) >= before + len(samples), 10,
             "samples to be committed")


def test_health_and_unknown_robot(live):
    assert live.http.get("/api/health").json()["zenoh"] is True
    for path in ["", "/telemetry", "/telemetry.csv", "/events", "/map", "/plans", "/scan"]:
        r = live.http.get(f"/api/robots/nosuchrobot{path}")
        assert r.status_code == 404, path
        assert "unknown robot 'nosuchrobot'" in r.json()["detail"]
    r = live.http.get("/api/robots/bad%20id/telemetry")
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["path", "robot_id"]
    r = live.http.post("/api/robots/nosuchrobot/goal", json={"x_m": 1, "y_m": 1}, headers=live.control())
    assert r.status_code == 404


def test_telemetry_round_trip_fields_and_downsampling(live, robot_factory):
    robot = robot_factory("rest1")
    t0 = time.time() - 10.0
    samples = [Telemetry(seq=i, t_robot_s=i * 0.02, t_wall_s=t0 + i * 0.02, v_mps=0.3, v_r_mps=0.3,
                         e_x_m=float(np.sin(i / 50.0)), controller_id="abhsmc", nav_state="following")
               for i in range(400)]
    samples[123] = samples[123].model_copy(update={"e_x_m": 9.5})  # a spike
    _publish(live, robot, samples)
    r = live.http.get("/api/robots/rest1/telemetry", params={"fields": "e_x_m,v_mps", "last_s": 60})
    body = r.json()
    assert r.status_code == 200 and body["rows"] == 400 and set(body["series"]) == {"e_x_m", "v_mps"}
    ex = body["series"]["e_x_m"]
    assert ex["n"] == 400 and not ex["downsampled"]
    assert ex["v"] == [s.e_x_m for s in samples]
    assert ex["t"] == pytest.approx([s.t_wall_s for s in samples])
    # downsampled: at most max_points, spike and minimum kept
    r = live.http.get("/api/robots/rest1/telemetry", params={"fields": "e_x_m", "max_points": 20,
                                                             "start_s": t0 - 1, "end_s": t0 + 100})
    ex = r.json()["series"]["e_x_m"]
    assert ex["downsampled"] and len(ex["v"]) <= 20
    assert max(ex["v"]) == 9.5 and min(ex["v"]) == pytest.approx(min(s.e_x_m for s in samples))
    # robot-time axis
    r = live.http.get("/api/robots/rest1/telemetry", params={"fields": "v_mps", "time": "robot", "last_s": 60})
    assert r.json()["series"]["v_mps"]["t"][:3] == pytest.approx([0.0, 0.02, 0.04])
    # bad queries -> 422 naming the parameter
    r = live.http.get("/api/robots/rest1/telemetry", params={"fields": "v_mpss"})
    assert r.status_code == 422 and "did you mean 'v_mps'" in r.json()["detail"][0]["msg"]
    assert r.json()["detail"][0]["loc"] == ["query", "fields"]
    for blank in (",,,", " , "):  # a list naming nothing (an empty one is the default fields)
        r = live.http.get("/api/robots/rest1/telemetry", params={"fields": blank})
        assert r.status_code == 422 and "names no field" in r.json()["detail"][0]["msg"], r.text
    r = live.http.get("/api/robots/rest1/telemetry.csv", params={"fields": ",,,"})
    assert r.status_code == 422 and "names no field" in r.text
    r = live.http.get("/api/robots/rest1/telemetry", params={"start_s": 10, "end_s": 5})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "end_s"]
    r = live.http.get("/api/robots/rest1/telemetry", params={"start_s": 10, "last_s": 5})
    assert r.status_code == 422
    r = live.http.get("/api/robots/rest1/telemetry", params={"max_points": 1})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "max_points"]
    # latest state
    st = live.http.get("/api/robots/rest1").json()
    assert st["telemetry"]["seq"] == 399 and st["robot"]["online"] and st["robot"]["kind"] == "sim"
    assert st["status"]["nav_state"] == "idle"


def test_history_of_whole_rows_keeps_each_sample_together(live, robot_factory):
    """sampling=rows (the replay's): the i-th points of every series are one stored sample, evenly thinned;
    min/max per series (the plots') would pair one row's x with another row's robot time."""
    robot = robot_factory("rows1")
    t0 = time.time() - 20.0
    samples = [Telemetry(seq=i, t_robot_s=100.0 + i * 0.02, t_wall_s=t0 + i * 0.02,
                         x_m=float(np.sin(i / 7.0)), y_m=float(np.cos(i / 11.0)), controller_id="abhsmc")
               for i in range(500)]
    samples[200] = samples[200].model_copy(update={"y_m": float("nan")})  # a row with a non-finite field
    _publish(live, robot, samples)
    by_t = {round(s.t_wall_s, 6): s for s in samples}
    q = {"fields": "x_m,y_m,t_robot_s", "start_s": t0 - 1, "end_s": t0 + 100, "max_points": 50}
    body = live.http.get("/api/robots/rows1/telemetry", params={**q, "sampling": "rows"}).json()
    sx, sy, sr = (body["series"][f] for f in ("x_m", "y_m", "t_robot_s"))
    assert sx["n"] == 499 and sx["downsampled"] and len(sx["t"]) == 50  # the NaN row left out of all three
    assert sx["t"] == sy["t"] == sr["t"]
    assert sx["t"][0] == pytest.approx(t0) and sx["t"][-1] == pytest.approx(samples[-1].t_wall_s)
    for t, x, y, tr in zip(sx["t"], sx["v"], sy["v"], sr["v"], strict=True):
        s = by_t[round(t, 6)]
        assert (x, y, tr) == (s.x_m, s.y_m, s.t_robot_s)
    gaps = np.diff(sx["t"])
    assert gaps.max() < 1.2 * gaps.min() + 0.021  # evenly spread (one sample's period of rounding)
    # the plots' min/max sampling does mix rows here: the series' times differ
    mm = live.http.get("/api/robots/rows1/telemetry", params=q).json()["series"]
    assert mm["x_m"]["t"] != mm["t_robot_s"]["t"]
    # full rate below max_points: every finite row, in order
    body = live.http.get("/api/robots/rows1/telemetry", params={**q, "sampling": "rows", "max_points": 1000}).json()
    assert not body["series"]["x_m"]["downsampled"] and len(body["series"]["x_m"]["t"]) == 499
    r = live.http.get("/api/robots/rows1/telemetry", params={**q, "sampling": "every"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "sampling"]


def test_csv_export(live, robot_factory):
    robot = robot_factory("csv1")
    t0 = time.time() - 5
    samples = [Telemetry(seq=i, t_robot_s=i * 0.5, t_wall_s=t0 + i, x_m=0.1 * i, nav_state="following")
               for i in range(5)]
    _publish(live, robot, samples)
    r = live.http.get("/api/robots/csv1/telemetry.csv", params={"fields": "seq,x_m,nav_state,y_m", "last_s": 60})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert r.headers["x-rows"] == "5"
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0] == ["t_wall_s", "seq", "x_m", "nav_state", "y_m"]
    assert [float(x[2]) for x in rows[1:]] == [s.x_m for s in samples]
    assert [float(x[0]) for x in rows[1:]] == [s.t_wall_s for s in samples]
    assert rows[1][3] == "following" and rows[1][4] == ""
    r = live.http.get("/api/robots/csv1/telemetry.csv", params={"last_s": 60})
    header = next(csv.reader(io.StringIO(r.text)))
    assert header[0] == "t_wall_s" and "torque_left_nm" in header and "nav_state" in header


def test_runs_listed_filtered_and_exported(live, robot_factory):
    """Two starts of one robot process on the same data: robot time and seq restart, the run id tells
    them apart in the run list, the history and the CSV."""
    robot = robot_factory("runs1")
    t0 = time.time() - 30
    first = [Telemetry(seq=i, t_robot_s=i * 0.5, t_wall_s=t0 + i, x_m=1.0, run_id="20261216T100000Z-aaaaaa")
             for i in range(4)]
    second = [Telemetry(seq=i, t_robot_s=i * 0.5, t_wall_s=t0 + 10 + i, x_m=2.0, run_id="20261216T100010Z-bbbbbb")
              for i in range(6)]
    _publish(live, robot, first + second)
    r = live.http.get("/api/robots/runs1/runs")
    assert r.status_code == 200
    assert r.json()["runs"] == [
        {"run_id": "20261216T100000Z-aaaaaa", "first_s": pytest.approx(t0), "last_s": pytest.approx(t0 + 3),
         "samples": 4},
        {"run_id": "20261216T100010Z-bbbbbb", "first_s": pytest.approx(t0 + 10), "last_s": pytest.approx(t0 + 15),
         "samples": 6},
    ]
    # a run's whole history, with no range given
    r = live.http.get("/api/robots/runs1/telemetry", params={"run_id": "20261216T100010Z-bbbbbb", "fields": "x_m",
                                                             "time": "robot"})
    body = r.json()
    assert body["rows"] == 6 and body["run_id"] == "20261216T100010Z-bbbbbb"
    assert body["series"]["x_m"]["v"] == [2.0] * 6 and body["series"]["x_m"]["t"] == [i * 0.5 for i in range(6)]
    # CSV: a run_id column; filtered to one run
    r = live.http.get("/api/robots/runs1/telemetry.csv", params={"last_s": 120})
    rows = list(csv.reader(io.StringIO(r.text)))
    col = rows[0].index("run_id")
    assert [x[col] for x in rows[1:]] == ["20261216T100000Z-aaaaaa"] * 4 + ["20261216T100010Z-bbbbbb"] * 6
    r = live.http.get("/api/robots/runs1/telemetry.csv", params={"run_id": "20261216T100000Z-aaaaaa",
                                                                 "fields": "seq,run_id"})
    assert list(csv.reader(io.StringIO(r.text)))[1:] == [[repr(t0 + i), str(i), "20261216T100000Z-aaaaaa"]
                                                         for i in range(4)]
    # hostile run ids and limits: 422, nothing read
    for bad in ("a b", "x" * 65, "", "';DROP"):
        r = live.http.get("/api/robots/runs1/telemetry", params={"run_id": bad})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "run_id"], bad
    assert live.http.get("/api/robots/runs1/runs", params={"limit": 0}).status_code == 422
    assert live.http.get("/api/robots/nosuchrobot/runs").status_code == 404
    assert live.http.get("/api/robots/runs1/telemetry", params={"run_id": "nosuchrun"}).json()["rows"] == 0


def test_theta_served_wrapped_and_unwrapped_on_request(live, robot_factory):
    """The stored heading grows without bound (the robot integrates it); REST serves theta_rad wrapped
    to (-pi, pi] and the stored value as theta_unwrapped_rad."""
    import math

    robot = robot_factory("theta1")
    t0 = time.time() - 5
    thetas = [-4.96, math.pi, -math.pi, 7.0, 0.5, None]
    wrapped = [-4.96 + 2 * math.pi, math.pi, math.pi, 7.0 - 2 * math.pi, 0.5]
    _publish(live, robot, [Telemetry(seq=i, t_robot_s=i * 0.1, t_wall_s=t0 + i * 0.1, theta_rad=th)
                           for i, th in enumerate(thetas)])
    r = live.http.get("/api/robots/theta1/telemetry", params={"fields": "theta_rad,theta_unwrapped_rad",
                                                              "last_s": 60})
    series = r.json()["series"]
    assert series["theta_rad"]["v"] == pytest.approx(wrapped)
    assert all(-math.pi < v <= math.pi for v in series["theta_rad"]["v"])
    assert series["theta_unwrapped_rad"]["v"] == thetas[:5]
    r = live.http.get("/api/robots/theta1/telemetry.csv", params={"fields": "theta_rad,theta_unwrapped_rad",
                                                                  "last_s": 60})
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0] == ["t_wall_s", "theta_rad", "theta_unwrapped_rad"]
    assert [float(x[1]) for x in rows[1:6]] == pytest.approx(wrapped)
    assert [float(x[2]) for x in rows[1:6]] == thetas[:5] and rows[6][1:] == ["", ""]
    assert "theta_unwrapped_rad" in next(csv.reader(io.StringIO(
        live.http.get("/api/robots/theta1/telemetry.csv", params={"last_s": 60}).text)))
    # the newest sample (theta None) and one with a heading
    _publish(live, robot, [Telemetry(seq=9, t_robot_s=1.0, t_wall_s=t0 + 1.0, theta_rad=-4.96)])
    tel = live.http.get("/api/robots/theta1").json()["telemetry"]
    assert tel["theta_rad"] == pytest.approx(-4.96 + 2 * math.pi) and tel["theta_unwrapped_rad"] == -4.96


def test_map_plans_scan_status_gains(live, robot_factory):
    grid = small_grid()
    robot = robot_factory("maps1", grid)
    # the bridge fetched the map from the robot's queryable on first contact
    r = wait_for(lambda: live.http.get("/api/robots/maps1/map").status_code == 200, 10, "map fetch")
    assert r
    m = live.http.get("/api/robots/maps1/map").json()
    assert m["info"]["width"] == 8 and m["info"]["height"] == 6
    assert np.array_equal(np.array(m["data"]).reshape(6, 8), grid.cells())
    mz = live.http.get("/api/robots/maps1/map", params={"encoding": "zlib_b64"}).json()
    assert "data" not in mz and mz["data_zlib_b64"]
    gplan = Path(kind="global", poses=[Pose2D(x=0, y=0), Pose2D(x=1, y=1, theta=0.7)])
    lplan = Path(kind="local", poses=[Pose2D(x=0, y=0), Pose2D(x=0.2, y=0.1)], times_s=[0.0, 0.5])
    scan = LaserScan(angle_min=-0.5, angle_max=0.5, angle_increment=0.5, range_min=0.1, range_max=5.0,
                     ranges=[1.0, None, 2.0], pose=Pose2D(x=1, y=2, theta=0.1))
    gains = Gains(controller_id="abhsmc", values={"c1": 50.0, "k2": 25.0})
    robot.put("plan/global", gplan)
    robot.put("plan/local", lplan)
    robot.put("scan", scan)
    robot.put("gains", gains)
    robot.put("status", Status(nav_state="following", goal=[1.0, 1.0, None], controller_id="abhsmc",
                               events=[Event(t_s=1.0, kind="goal_set", detail={"x_m": 1.0})]))
    wait_for(lambda: live.http.get("/api/robots/maps1/plans").json()["local"] is not None, 5, "plans")
    wait_for(lambda: live.http.get("/api/robots/maps1").json()["status"]["nav_state"] == "following", 5, "status")
    p = live.http.get("/api/robots/maps1/plans").json()
    assert Path.model_validate(p["global"]).poses == gplan.poses
    assert p["local"]["times_s"] == [0.0, 0.5]
    s = wait_for(lambda: live.http.get("/api/robots/maps1/scan"), 5, "scan")
    assert LaserScan.model_validate(s.json()).ranges == [1.0, None, 2.0]
    st = live.http.get("/api/robots/maps1").json()
    assert st["gains"]["values"] == {"c1": 50.0, "k2": 25.0} and st["has_map"]
    assert st["status"]["goal"] == {"x_m": 1.0, "y_m": 1.0}
    live.parts.writer.flush()
    kinds = [e["kind"] for e in live.http.get("/api/robots/maps1/events").json()["events"]]
    assert "goal_set" in kinds and "gains" in kinds and "nav_state" in kinds
    # an invalid message is not stored; an event says why
    robot.put("plan/global", b'{"poses": [{"x": 1, "y": NaN}]}')
    wait_for(lambda: any(e["kind"] == "invalid_message" for e in
                         live.http.get("/api/robots/maps1/events", params={"kind": "invalid_message"}).json()["events"]),
             5, "invalid_message event")
    assert Path.model_validate(live.http.get("/api/robots/maps1/plans").json()["global"]).poses == gplan.poses


def test_commands_accepted_refused_timeout_bad_reply(live, robot_factory):
    robot = robot_factory("cmd1")
    h = live.control()
    r = live.http.post("/api/robots/cmd1/goal", json={"x_m": 1.5, "y_m": -2.0, "theta_rad": 0.5}, headers=h)
    assert r.status_code == 200 and r.json() == {"accepted": True, "reason": None, "detail": None}
    topic, payload = robot.requests[-1]
    assert topic == "cmd/goal" and GoalCommand.from_bytes(payload) == GoalCommand(x_m=1.5, y_m=-2.0, theta_rad=0.5)

    robot.handlers["cmd/goal"] = lambda p: CommandReply.refuse("goal (9.0, 9.0) is outside the map")
    r = live.http.post("/api/robots/cmd1/goal", json={"x_m": 9, "y_m": 9}, headers=h)
    assert r.status_code == 409
    assert r.json()["reason"] == "goal (9.0, 9.0) is outside the map" and "refused" in r.json()["detail"]

    robot.handlers["cmd/goal"] = lambda p: HOLD  # hung robot: query never answered
    t0 = time.monotonic()
    r = live.http.post("/api/robots/cmd1/goal", json={"x_m": 1, "y_m": 1}, headers=h)
    assert r.status_code == 504 and time.monotonic() - t0 >= 1.9
    assert r.json()["detail"] == "robot cmd1 did not answer cmd/goal within 2 s"

    robot.handlers["cmd/goal"] = lambda p: None  # robot drops the query without answering
    r = live.http.post("/api/robots/cmd1/goal", json={"x_m": 1, "y_m": 1}, headers=h)
    assert r.status_code == 504 and "did not answer cmd/goal" in r.json()["detail"]

    robot.handlers["cmd/goal"] = lambda p: b"not json"
    r = live.http.post("/api/robots/cmd1/goal", json={"x_m": 1, "y_m": 1}, headers=h)
    assert r.status_code == 502 and "not a CommandReply" in r.json()["detail"]

    robot.handlers["cmd/obstacle"] = lambda p: CommandReply.ok(obstacle_id="obs7")
    r = live.http.post("/api/robots/cmd1/obstacles", headers=h,
                       json={"action": "add", "shape": "circle", "x_m": 1, "y_m": 2, "radius_m": 0.3})
    assert r.status_code == 200 and r.json()["detail"] == {"obstacle_id": "obs7"}
    assert ObstacleCommand.from_bytes(robot.requests[-1][1]).radius_m == 0.3

    r = live.http.post("/api/robots/cmd1/cancel", headers=h)
    assert r.status_code == 200 and robot.requests[-1][0] == "cmd/cancel"
    r = live.http.post("/api/robots/cmd1/controller", json={"controller_id": "bhsmc"}, headers=h)
    assert r.status_code == 200 and json.loads(robot.requests[-1][1])["controller_id"] == "bhsmc"

    live.parts.writer.flush()
    ev = live.http.get("/api/robots/cmd1/events").json()["events"]
    assert ev[0]["kind"] == "gains" and ev[0]["source"] == "robot"  # the gains it announced on connecting
    ev = ev[1:]
    assert [e["kind"] for e in ev] == ["command", "command_refused", "command_failed", "command_failed",
                                       "command_failed", "command", "command", "command"]
    assert ev[1]["detail"]["reason"] == "goal (9.0, 9.0) is outside the map"


def test_command_validation_never_reaches_robot(live, robot_factory):
    robot = robot_factory("val1")
    h = live.control()
    n = len(robot.requests)
    cases = [
        ("goal", b'{"x_m": NaN, "y_m": 1}', ["body", "x_m"]),
        ("goal", b'{"x_m": 1}', ["body", "y_m"]),
        ("goal", b'{"x_m": "left", "y_m": 1}', ["body", "x_m"]),
        ("goal", b'{"x_m": 1, "y_m": 1, "speed": 3}', ["body", "speed"]),
        ("goal", b'{"x_m": 1e999, "y_m": 1}', ["body", "x_m"]),
        ("goal", b'[1, 2]', ["body"]),
        ("goal", b'{"x_m": 1,', ["body"]),
        ("gains", b'{"values": {"c1": -5.0}}', ["body", "values", "c1"]),
        ("gains", b'{"values": {"c1": Infinity}}', ["body", "values", "c1"]),
        ("gains", b'{"values": {"not_a_gain": 1.0}}', ["body", "values"]),
        ("gains", b'{"controller_id": "pid", "values": {"c1": 1.0}}', ["body", "controller_id"]),
        ("controller", b'{"controller_id": "pid"}', ["body", "controller_id"]),
        ("obstacles", b'{"action": "add", "shape": "circle", "x_m": 1, "y_m": 1}', ["body"]),
        ("obstacles", b'{"action": "explode"}', ["body", "action"]),
    ]
    for route, body, loc in cases:
        r = live.http.post(f"/api/robots/val1/{route}", content=body, headers={**h, "Content-Type": "application/json"})
        assert r.status_code == 422, (route, body, r.text)
        d = r.json()["detail"]
        assert d[0]["loc"][:len(loc)] == loc, (route, body, d)
        assert r.json().get("message", "x")  # a readable one-liner
    assert len(robot.requests) == n  # nothing forwarded
    # a valid partial gains update is forwarded with the active controller filled in
    r = live.http.post("/api/robots/val1/gains", json={"values": {"c1": 40.0}}, headers=h)
    assert r.status_code == 200
    assert GainsCommand.from_bytes(robot.requests[-1][1]) == GainsCommand(controller_id="abhsmc", values={"c1": 40.0})


def test_auth_and_body_limit(live, robot_factory):
    robot_factory("auth1")
    for headers, word in [({}, "missing"), ({"Authorization": "Bearer nope"}, "wrong"),
                          ({"Authorization": f"Basic {CONTROL}"}, "missing"),
                          ({"Authorization": "Bearer ingest-secret"}, "wrong")]:
        r = live.http.post("/api/robots/auth1/goal", json={"x_m": 1, "y_m": 1}, headers=headers)
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
        assert r.json()["detail"].startswith(f"{word} control token") and "ABHSMC_CONTROL_TOKEN" in r.json()["detail"]
    big = b'{"x_m": 1, "y_m": 1, "pad": "' + b"x" * (1024 * 1024) + b'"}'
    r = live.http.post("/api/robots/auth1/goal", content=big, headers=live.control())
    assert r.status_code == 413 and "larger than the limit" in r.json()["detail"]

    def chunks():
        for _ in range(20):
            yield b"x" * 65536

    r = live.http.post("/api/robots/auth1/goal", content=chunks(), headers=live.control())
    assert r.status_code == 413


def test_real_robot_obstacle_refused_and_http_ingest_publishes(live):
    from protocol.messages import Telemetry

    fut = asyncio.run_coroutine_threadsafe(
        live.parts.ingest.ingest_telemetry("esp1", [Telemetry(t_robot_s=1.0, v_mps=0.2)], "http"), live.parts.hub.loop)
    assert fut.result(5) == 1
    info = live.http.get("/api/robots/esp1").json()
    assert info["robot"]["kind"] == "real" and info["robot"]["source"] == "http"
    assert info["telemetry"]["v_mps"] == 0.2
    r = live.http.post("/api/robots/esp1/obstacles", headers=live.control(),
                       json={"action": "remove", "obstacle_id": "o1"})
    assert r.status_code == 409 and "real robot" in r.json()["detail"]


def test_viewer_token_and_disabled_bridge(tmp_path):
    srv = LiveServer(tmp_path, viewer_token="view-secret", zenoh_enabled=False)
    try:
        assert srv.http.get("/api/health").status_code == 200
        r = srv.http.get("/api/robots")
        assert r.status_code == 401 and "viewer token" in r.json()["detail"]
        for name in ("token", "access_token"):  # tokens in URLs end up in logs: refused even when right
            r = srv.http.get("/api/robots", params={name: "view-secret"})
            assert r.status_code == 401 and "tokens in URLs are refused" in r.json()["detail"], name
            assert r.headers["www-authenticate"] == "Bearer"
        assert srv.http.get("/api/robots", headers={"Authorization": "Bearer view-secret"}).status_code == 200
        assert srv.http.get("/api/robots", headers=srv.control()).status_code == 200  # control implies read
        for rid, source in (("esp2", "http"), ("sim2", "zenoh")):
            fut = asyncio.run_coroutine_threadsafe(
                srv.parts.ingest.ingest_telemetry(rid, [{"t_robot_s": 0.5}], source), srv.parts.hub.loop)
            fut.result(5)
        # a robot commanded over zenoh: the bridge is off
        r = srv.http.post("/api/robots/sim2/goal", json={"x_m": 1, "y_m": 1}, headers=srv.control())
        assert r.status_code == 503 and "disabled" in r.json()["detail"]
        # a robot posting over HTTP needs no zenoh: it has not said it takes goals (its mailbox would carry them)
        r = srv.http.post("/api/robots/esp2/goal", json={"x_m": 1, "y_m": 1}, headers=srv.control())
        assert r.status_code == 409 and "has not said it accepts goals" in r.json()["detail"]
    finally:
        srv.stop()


def test_token_in_url_refused_on_every_route(live):
    """Reads, CSV, commands, docs and the Firebase tree: a ?token= is a 401 naming the header to use, and
    nothing behind it runs (no command reaches a robot)."""
    for method, path in (("GET", "/api/robots"), ("GET", "/api/robots/x/telemetry.csv"), ("GET", "/api/health"),
                         ("POST", "/api/robots/x/goal"), ("GET", "/docs"), ("GET", "/x.json"), ("GET", "/")):
        r = live.http.request(method, path, params={"token": CONTROL}, headers=live.control())
        assert r.status_code == 401, (method, path, r.status_code)
        assert "Authorization: Bearer" in r.json()["detail"], path
    assert live.http.get("/api/health", params={"tokens": "x"}).status_code == 200  # only the exact names


def test_ingest_rate_limit(tmp_path):
    from backend.core.errors import RateLimited

    srv = LiveServer(tmp_path, zenoh_enabled=False, ingest_rate_hz=10, ingest_burst=5)
    try:
        loop = srv.parts.hub.loop

        def ingest(n):
            return asyncio.run_coroutine_threadsafe(
                srv.parts.ingest.ingest_telemetry("esp3", [{"t_robot_s": float(i)} for i in range(n)], "http"), loop)

        assert ingest(5).result(5) == 5
        with pytest.raises(RateLimited, match="faster than 10 samples/s"):
            ingest(3).result(5)
        assert srv.parts.storage.count_telemetry("esp3") == 5  # nothing of the refused batch stored
    finally:
        srv.stop()


def test_cors_off_by_default_and_on_for_listed_origins(tmp_path):
    """Defaults: no CORS headers, so another site's page cannot read the API or send commands from a
    browser; ABHSMC_CORS_ORIGINS opens it for the listed origins only."""
    from fastapi.testclient import TestClient

    from backend.app import create_app
    from backend.core.settings import Settings

    def preflight(client, origin):
        return client.options("/api/robots/r1/goal", headers={
            "Origin": origin, "Access-Control-Request-Method": "POST",
            "Access-Control-Request-Headers": "authorization,content-type"})

    base = dict(zenoh_enabled=False, ingest_token="i", control_token="c", retention_days=0)
    with TestClient(create_app(Settings(data_dir=tmp_path / "a", **base)), base_url="http://localhost") as client:
        r = client.get("/api/robots", headers={"Origin": "http://evil.example"})
        assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
        assert "access-control-allow-origin" not in preflight(client, "http://evil.example").headers
    with TestClient(create_app(Settings(data_dir=tmp_path / "b", cors_origins="http://lab.example", **base)),
                    base_url="http://localhost") as client:
        r = client.get("/api/robots", headers={"Origin": "http://lab.example"})
        assert r.headers["access-control-allow-origin"] == "http://lab.example"
        assert preflight(client, "http://lab.example").headers["access-control-allow-origin"] == "http://lab.example"
        assert "access-control-allow-origin" not in preflight(client, "http://evil.example").headers


def test_secure_defaults(monkeypatch):
    """The secure defaults: loopback only, CORS off, 1 MiB bodies, 30 Hz websocket telemetry,
    zenoh peer on an explicit loopback endpoint without multicast scouting, data in ./abhsmc-data."""
    import os
    from pathlib import Path

    from backend.core.settings import Settings

    for k in list(os.environ):
        if k.startswith("ABHSMC_"):
            monkeypatch.delenv(k)
    s = Settings()
    assert (s.host, s.port, s.data_dir) == ("127.0.0.1", 8000, Path("abhsmc-data"))
    assert s.cors_origins == [] and s.max_body_bytes == 1024 * 1024 and s.ws_telemetry_hz == 30.0
    assert s.ingest_rate_hz > 0 and s.retention_days > 0
    assert (s.zenoh_mode, s.zenoh_listen, s.zenoh_connect) == ("peer", ["tcp/127.0.0.1:7447"], [])
    from zenohsec.config import make_config_dict

    assert make_config_dict(s.zenoh_mode, s.zenoh_listen, s.zenoh_connect)["scouting/multicast/enabled"] is False


def test_a_bad_body_without_the_token_is_401_and_a_body_without_json_type_says_so(live, robot_factory):
    robot = robot_factory("val2")
    n = len(robot.requests)
    # the token is checked first: a wrong or missing token never learns what is wrong with the body
    for headers in ({"Authorization": "Bearer wrong"}, {}):
        r = live.http.post("/api/robots/val2/goal", content=b"garbage",
                           headers={**headers, "Content-Type": "application/json"})
        assert r.status_code == 401, r.text
        assert "control token" in r.json()["detail"]
    # a valid body sent without Content-Type: the message names the header to send
    r = live.http.post("/api/robots/val2/goal", content=b'{"x_m": 1, "y_m": 5}', headers=live.control())
    assert r.status_code == 422
    assert "Content-Type: application/json" in r.json()["message"], r.json()
    # a refused read says nothing was done (not that nothing was stored)
    r = live.http.get("/api/robots/val2/telemetry", params={"max_points": "lots"})
    assert r.status_code == 422 and r.json()["message"].startswith("invalid request, nothing done:")
    assert len(robot.requests) == n


def test_http_samples_for_a_robot_online_over_zenoh_are_refused(live, robot_factory):
    robot = robot_factory("sim9")
    robot.put("telemetry", Telemetry(t_robot_s=1.0, v_mps=0.1))
    wait_for(lambda: live.http.get("/api/robots/sim9").status_code == 200, 10, "the zenoh robot")
    r = live.http.post("/api/robots/sim9/telemetry", json={"t": 2.0, "v": 5.0}, headers={"Authorization": f"Bearer {INGEST}"})
    assert r.status_code == 409, r.text
    assert "online over zenoh" in r.json()["detail"] and "another robot id" in r.json()["detail"]
    hist = live.http.get("/api/robots/sim9/telemetry", params={"last_s": 600, "fields": "v_mps"}).json()
    assert 5.0 not in hist["series"]["v_mps"]["v"]
    # a device under its own id is stored as before
    assert live.http.post("/api/robots/esp9/telemetry", json={"t": 2.0, "v": 0.3}, headers={"Authorization": f"Bearer {INGEST}"}).status_code == 200
