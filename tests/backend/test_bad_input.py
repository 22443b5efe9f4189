"""Inputs that once answered 500, each against a real service on loopback: lone surrogates (Firebase
writes and reads, REST ingest, websocket messages), deep nesting and long integers in Firebase bodies,
duplicate keys."""

from __future__ import annotations

import json
import sqlite3

import httpx
import pytest
from conftest import CONTROL, INGEST
from support import AppServer
from websockets.sync.client import connect

ING = {"Authorization": f"Bearer {INGEST}"}


def _app(tmp_path, **overrides):
    from backend.app import create_app
    from backend.core.settings import Settings

    values = dict(data_dir=tmp_path, ingest_token=INGEST, control_token=CONTROL, zenoh_enabled=False,
                  foxglove_enabled=False, retention_days=0)
    values.update(overrides)
    return create_app(Settings(**values))


@pytest.fixture
def served(tmp_path):
    with AppServer(_app(tmp_path)) as srv:
        with httpx.Client(base_url=srv.url, timeout=10.0) as http:
            yield srv, http


# a body as a client sends it: the escape \ud800 spelled out, not a character
SURROGATE_BODY = b'{"v":"\\ud800"}'


def test_firebase_write_with_lone_surrogate_is_refused_naming_the_field(served):
    _, http = served
    r = http.put("/x.json", content=SURROGATE_BODY, headers=ING)
    assert r.status_code == 400
    error = r.json()["error"]
    assert "/x/v" in error and "lone UTF-16 surrogate" in error
    # nothing stored, and the tree still reads
    assert http.get("/x.json").json() is None
    assert http.get("/.json").status_code == 200
    # in a key, in an array, in a PATCH and a POST too
    for method, path, body in (("PUT", "/y.json", b'{"\\udc00k": 1}'), ("PUT", "/y.json", b'[1, "a\\udfff"]'),
                               ("PATCH", "/y.json", b'{"a/b": "\\ud83d"}'), ("POST", "/y.json", b'"\\ud800"')):
        r = http.request(method, path, content=body, headers=ING)
        assert r.status_code == 400, (method, body, r.text)
        assert "lone UTF-16 surrogate" in r.json()["error"]
    # a complete pair is a character and is stored
    r = http.put("/x.json", content=b'{"v":"\\ud83d\\ude00"}', headers=ING)
    assert r.status_code == 200 and http.get("/x/v.json").json() == "\U0001F600"


def test_a_tree_that_holds_a_lone_surrogate_is_repaired_at_start_up(tmp_path):
    with AppServer(_app(tmp_path)) as srv:  # creates the database
        assert httpx.put(f"{srv.url}/x.json", content=b'{"w":"ok"}', headers=ING).status_code == 200
    # a row as a service without the write check stored it
    db = sqlite3.connect(tmp_path / "abhsmc.sqlite3")
    with db:
        db.execute("INSERT INTO firebase_nodes (path, value) VALUES ('/x/v', ?)", ('"a\\ud800b"',))
    db.close()
    with AppServer(_app(tmp_path)) as srv, httpx.Client(base_url=srv.url, timeout=10.0) as http:
        for path in ("/x/v.json", "/x.json", "/.json"):
            assert http.get(path).status_code == 200, path
        assert http.get("/x.json").json() == {"v": "a\ufffdb", "w": "ok"}
        # an event stream over it starts with the snapshot, not a cancel
        with http.stream("GET", "/x.json", headers={"Accept": "text/event-stream"}) as r:
            first = next(r.iter_lines())
            assert first == "event: put"
    db = sqlite3.connect(tmp_path / "abhsmc.sqlite3")
    assert db.execute("SELECT value FROM firebase_nodes WHERE path='/x/v'").fetchone()[0] == '"a\\ufffdb"'
    db.close()


def test_rest_ingest_with_a_lone_surrogate_answers_422_naming_the_field(served):
    _, http = served
    r = http.post("/api/robots/r1/telemetry", content=b'{"t":1,"controller_id":"\\ud800"}', headers=ING)
    assert r.status_code == 422
    body = r.json()
    assert body["detail"][0]["loc"] == ["body", "controller_id"]
    assert body["detail"][0]["type"] == "lone_surrogate"
    r = http.post("/api/robots/r1/telemetry", content=b'[{"t":1},{"t":2,"\\ud800":1}]', headers=ING)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"][:2] == ["body", 1]
    assert http.get("/api/robots/r1").status_code == 404  # nothing stored


@pytest.mark.parametrize("text", ['{"type":"\\ud800"}', '{"type":"subscribe","robots":["\\udc00"]}',
                                  '{"type":"ping","id":"\\ud800"}', '{"\\ud800":1}',
                                  '{"type":"ping","type":"subscribe"}'])
def test_websocket_message_with_a_lone_surrogate_gets_an_error_and_the_socket_stays(served, text):
    srv, _ = served
    with connect(f"ws://127.0.0.1:{srv.port}/ws", open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=5))["type"] == "hello"
        ws.send(text)
        reply = json.loads(ws.recv(timeout=5))
        assert reply["type"] == "error", reply
        ws.send('{"type":"ping","id":"after"}')
        pong = json.loads(ws.recv(timeout=5))
        assert (pong["type"], pong["id"]) == ("pong", "after")


def test_firebase_deep_nesting_and_long_integers_are_refused_before_parsing(served):
    srv, http = served
    limit = srv.app.state.settings.max_json_depth
    deep = b"[" * 1000 + b"]" * 1000
    for body in (deep, b'{"a":' * 5000 + b"1" + b"}" * 5000, ("[" * (limit + 1) + "]" * (limit + 1)).encode()):
        r = http.put("/deep.json", content=body, headers=ING)
        assert r.status_code == 422, r.text
        assert f"at most {limit} levels" in r.json()["error"]
    r = http.put("/big.json", content=b'{"v":' + b"1" * 5000 + b"}", headers=ING)
    assert r.status_code == 422 and "5000 digits" in r.json()["error"]
    r = http.put("/big.json", content=b'{"v":-' + b"9" * 101 + b"}", headers=ING)
    assert r.status_code == 422 and "101 digits" in r.json()["error"]
    # the same limits as the REST ingest
    r = http.post("/api/robots/r1/telemetry", content=b'{"t":' + b"1" * 101 + b"}", headers=ING)
    assert r.status_code == 422 and r.json()["detail"][0]["type"] == "int_too_long"
    r = http.post("/api/robots/r1/telemetry", content=deep, headers=ING)
    assert r.status_code == 422 and r.json()["detail"][0]["type"] == "json_too_deep"
    # within the limit (one level is the path /deep) it is a write like any other
    ok = "[" * (limit - 1) + "1" + "]" * (limit - 1)
    assert http.put("/deep.json", content=ok.encode(), headers=ING).status_code == 200
    assert http.get("/big.json").json() is None


def test_duplicate_keys_are_refused_on_ingest_and_firebase_writes(served):
    _, http = served
    r = http.post("/api/robots/r1/telemetry", content=b'{"t":1,"t":2}', headers=ING)
    assert r.status_code == 422
    assert r.json()["detail"][0] == {"loc": ["body", "t"], "type": "duplicate_key",
                                     "msg": r.json()["detail"][0]["msg"]}
    assert "appears twice" in r.json()["detail"][0]["msg"]
    r = http.put("/z.json", content=b'{"a":{"b":1,"b":2}}', headers=ING)
    assert r.status_code == 400 and "'b' appears twice" in r.json()["error"]
    r = http.patch("/z.json", content=b'{"a":1,"a":2}', headers=ING)
    assert r.status_code == 400
    assert http.get("/z.json").json() is None
    assert http.get("/api/robots/r1").status_code == 404


def test_csv_text_cells_a_spreadsheet_would_evaluate_are_escaped_numbers_are_not(served):
    _, http = served
    body = {"t": 1.0, "t_wall_s": 1000.0, "x": -1.5, "controller_id": "-A1", "run_id": "-A1:A9"}
    assert http.post("/api/robots/r1/telemetry", json=body, headers=ING).status_code == 200
    r = http.get("/api/robots/r1/telemetry.csv?fields=x_m,controller_id,run_id&start_s=0",
                 headers={"Authorization": f"Bearer {CONTROL}"})
    assert r.status_code == 200
    assert r.text.splitlines() == ["t_wall_s,x_m,controller_id,run_id", "1000.0,-1.5,'-A1,'-A1:A9"]


def test_values_outside_a_fields_physical_range_are_refused_naming_field_and_range(served):
    from protocol.messages import MAX_POSITION_M, MAX_TIME_S

    _, http = served
    r = http.post("/api/robots/r1/telemetry", json={"t": 1e300, "x": 1e308, "v": -1e5, "dist": 1e10}, headers=ING)
    assert r.status_code == 422
    msgs = {e["field"]: e["msg"] for e in r.json()["detail"]}
    assert set(msgs) == {"t_robot_s", "x_m", "v_mps", "distance_to_goal_m"}
    assert f"physical range [0, {MAX_TIME_S:g}] of t_robot_s" in msgs["t_robot_s"]
    assert f"physical range [{-MAX_POSITION_M:g}, {MAX_POSITION_M:g}] of x_m" in msgs["x_m"]
    assert "[-100, 100] of v_mps" in msgs["v_mps"]
    assert http.get("/api/robots/r1").status_code == 404
    # the largest accepted values are stored and served as they are
    top = {"t": MAX_TIME_S, "t_wall_s": MAX_TIME_S, "x": MAX_POSITION_M, "y": -MAX_POSITION_M, "v": 100.0,
           "vr": -100.0, "ev": 200.0, "dist": 1e9}
    body = {k: v for k, v in top.items() if k != "ev"} | {"e_v_mps": 200.0}
    assert http.post("/api/robots/r1/telemetry", json=body, headers=ING).status_code == 200
    r = http.get("/api/robots/r1", headers={"Authorization": f"Bearer {CONTROL}"}).json()["telemetry"]
    assert (r["x_m"], r["y_m"], r["v_mps"], r["v_r_mps"], r["e_v_mps"]) == (1e6, -1e6, 100.0, -100.0, 200.0)
    # firebase writes under robots/<id>/telemetry obey the same ranges
    r = http.post("/robots/r2/telemetry.json", json={"t": 1, "x": 1e308}, headers=ING)
    assert r.status_code == 422 and "x_m" in r.text
