"""The fast lane answers exactly as the full route table; a response head goes out with its body; the
writes of one event-loop turn reach the writer as one batch."""

from __future__ import annotations

import asyncio
import json

import h11
import pytest
from fastapi.testclient import TestClient

from backend.core import fastlane
from backend.http11 import TitleCaseConnection

INGEST = "lane-ingest"
CONTROL = "lane-control"
AUTH = {"Authorization": f"Bearer {INGEST}"}


def _app(tmp_path, name: str, lane: bool):
    from backend.app import create_app
    from backend.core.settings import Settings

    app = create_app(Settings(data_dir=tmp_path / name, ingest_token=INGEST, control_token=CONTROL,
                              zenoh_enabled=False, foxglove_enabled=False, retention_days=0))
    if not lane:
        app.router.routes.remove(app.state.fast_lane)
    return app


GOOD = {"t": 1.5, "v": 0.2, "vr": 0.21, "w": 0.05, "ex": 0.01, "dist": 3.5}
#: (method, path, headers, body): good and bad bodies and tokens, and paths next to the lane's that the
#: table must keep answering (the docs, the API under /api, a core route ending in .json)
REQUESTS = [
    ("POST", "/api/robots/r1/telemetry", AUTH, json.dumps(GOOD)),
    ("POST", "/api/robots/r1/telemetry", AUTH, json.dumps([GOOD, {**GOOD, "t": 1.6}])),
    ("POST", "/api/robots/r1/telemetry", {}, json.dumps(GOOD)),  # no token
    ("POST", "/api/robots/r1/telemetry", {"Authorization": "Bearer wrong"}, json.dumps(GOOD)),
    ("POST", "/api/robots/r1/telemetry", AUTH, '{"t": 1, "t": 2}'),  # duplicate key
    ("POST", "/api/robots/r1/telemetry", AUTH, '{"t": NaN}'),
    ("POST", "/api/robots/r1/telemetry", AUTH, '{"t": 1, "v": 1e108}'),  # out of range
    ("POST", "/api/robots/r1/telemetry", AUTH, '{"t": "1"}'),  # a string is not a number
    ("POST", "/api/robots/r1/telemetry", AUTH, '{"t": 1, "bogus": 2}'),
    ("POST", "/api/robots/r1/telemetry", AUTH, "[" * 40 + "]" * 40),  # too deep
    ("POST", "/api/robots/r1/telemetry", AUTH, "{not json"),
    ("POST", "/api/robots/r1/telemetry", AUTH, ""),
    ("POST", "/api/robots/bad%20id/telemetry", AUTH, json.dumps(GOOD)),
    ("POST", "/api/robots/r1/telemetry?auth=" + INGEST, {}, json.dumps(GOOD)),  # a token in the URL
    ("GET", "/api/robots/r1/telemetry", {}, None),
    ("PUT", "/api/robots/r1/telemetry", AUTH, json.dumps(GOOD)),
    ("POST", "/api/robots/r1/telemetry/", AUTH, json.dumps(GOOD)),
    ("POST", "/api/robots/r1/goal", {"Authorization": f"Bearer {CONTROL}"}, '{"x": 1}'),
    ("GET", "/api/robots/nobody/telemetry.csv", {}, None),
    ("PUT", "/api/robots/r1/state.json", AUTH, json.dumps(GOOD)),
    ("GET", "/openapi.json", {}, None),
    ("PUT", "/openapi.json", AUTH, '{"a": 1}'),
    ("PUT", "/robots/fb1/state.json", AUTH, json.dumps(GOOD)),
    ("PUT", "/robots/fb1/state.json", AUTH, '{"t": 1, "t": 2}'),
    ("PUT", "/robots/fb1/state.json", AUTH, '{"t": 1, "v": 1e108}'),
    ("PUT", "/robots/fb1/state.json", {}, json.dumps(GOOD)),
    ("PATCH", "/robots/fb1/state.json", AUTH, '{"v": 0.3}'),
    ("GET", "/robots/fb1/state.json", AUTH, None),
    ("GET", "/robots.json?shallow=true", AUTH, None),
    ("PUT", "/bench/dev1/3.json?print=silent", AUTH, '{"i": 3}'),
    ("PUT", "/bench/dev1/3.json", AUTH, "[" * 40 + "]" * 40),
    ("DELETE", "/bench/dev1/3.json", AUTH, None),
    ("GET", "/static/docs/nothing.json", {}, None),
    ("GET", "/docs.json", AUTH, None),
]


def _steady(value: object) -> object:
    """``value`` with wall-clock times (floats past 1e9 s) and the server's dates made comparable."""
    if isinstance(value, dict):
        return {k: _steady(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_steady(v) for v in value]
    if isinstance(value, float) and value > 1e9:
        return "wall time"
    return value


def _answers(app) -> list[tuple[int, object]]:
    out = []
    with TestClient(app, base_url="http://127.0.0.1") as client:
        for method, path, headers, body in REQUESTS:
            r = client.request(method, path, headers=headers, content=body, follow_redirects=False)
            try:
                content: object = r.json()
            except ValueError:
                content = r.content
            out.append((r.status_code, _steady(content), r.headers.get("content-type"), r.headers.get("location")))
        # a push answers a new id: its shape is compared, and the value stored under it
        r = client.post("/robots/p1/telemetry.json", headers=AUTH, content=json.dumps(GOOD))
        name = r.json()["name"]
        stored = client.get(f"/robots/p1/telemetry/{name}.json", headers=AUTH).json()
        out.append((r.status_code, sorted(r.json()), _steady(stored), None))
    return out


def test_the_fast_lane_answers_as_the_route_table(tmp_path):
    fast, slow = _app(tmp_path, "fast", True), _app(tmp_path, "slow", False)
    assert fast.state.fast_lane in fast.router.routes
    assert all(not isinstance(r, fastlane.FastLane) for r in slow.router.routes)
    got, want = _answers(fast), _answers(slow)
    for req, g, w in zip([*REQUESTS, ("POST", "push", None, None)], got, want, strict=True):
        assert g == w, req[:2]
    # both good and bad answers above (not one status for all), and the lane really served requests
    assert {200, 204, 401, 405, 422}.issubset({s for s, *_ in got})
    assert fast.state.fast_lane.taken >= 20


def test_the_lanes_of_the_service(tmp_path):
    lanes = {lane.route.path: lane for lane in _app(tmp_path, "a", True).state.fast_lane.lanes}
    assert set(lanes) == {"/api/robots/{robot_id}/telemetry", "/{path:path}.json"}
    assert lanes["/api/robots/{robot_id}/telemetry"].blocked == frozenset()  # every earlier POST route is disjoint
    # the catch-all leaves to the table every first segment an earlier route uses ("ws" is a websocket route)
    assert lanes["/{path:path}.json"].blocked == {"api", "openapi.json", "static", "docs", "redoc"}


@pytest.mark.parametrize("a,b,expected", [
    ("/api/robots/{robot_id}/goal", "/api/robots/{robot_id}/telemetry", True),
    ("/api/robots/{robot_id}/telemetry", "/api/robots/{robot_id}/telemetry", False),
    ("/api/robots/{robot_id}", "/api/robots/{robot_id}/telemetry", True),  # segment count
    ("/api/robots/{robot_id}/telemetry.csv", "/api/robots/{robot_id}/telemetry", True),
    ("/api/{x}/telemetry", "/api/robots/{robot_id}/telemetry", True),
    ("/api/{x}/{y}/telemetry", "/api/robots/{robot_id}/telemetry", False),
    ("/{path:path}.json", "/api/robots/{robot_id}/telemetry", False),
    ("/static/{p:path}", "/api/robots/{robot_id}/telemetry", True),
    ("/openapi.json", "/{path:path}.json", False),
])
def test_disjoint_templates(a, b, expected):
    assert fastlane.disjoint(a, b) is expected
    assert fastlane.disjoint(b, a) is expected


def test_a_catch_all_before_the_marked_route_keeps_it_out_of_the_lane():
    from fastapi import FastAPI
    from starlette.responses import PlainTextResponse

    app = FastAPI()

    @app.post("/{anything}/telemetry")
    async def first(anything: str):
        return PlainTextResponse("first")

    async def lean(request):
        return PlainTextResponse("lean")

    app.router.add_route("/api/telemetry", lean, methods=["POST"])
    fastlane.mark(app.router.routes[-1])
    assert fastlane.install(app) is None  # the earlier route may match the lane's paths: no lane
    with TestClient(app) as client:
        assert client.post("/api/telemetry").text == "first"


def test_a_response_head_is_sent_with_its_body():
    conn = TitleCaseConnection(h11.SERVER)
    conn.receive_data(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
    assert type(conn.next_event()) is h11.Request
    conn.next_event()  # EndOfMessage
    assert conn.send(h11.Response(status_code=200, headers=[(b"content-length", b"2")])) == b""
    out = conn.send(h11.Data(data=b"ok"))
    assert out.startswith(b"HTTP/1.1 200 ") and b"\r\nContent-Length: 2\r\n" in out and out.endswith(b"\r\n\r\nok")
    assert conn.send(h11.EndOfMessage()) == b""


def test_a_stream_head_is_sent_at_once():
    conn = TitleCaseConnection(h11.SERVER)
    conn.receive_data(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
    conn.next_event()
    conn.next_event()
    head = conn.send(h11.Response(status_code=200, headers=[(b"content-type", b"text/event-stream")]))
    assert head.startswith(b"HTTP/1.1 200 ") and b"Transfer-Encoding: chunked" in head


def test_the_writes_of_one_turn_are_one_batch_and_each_caller_keeps_its_future(tmp_path):
    import sqlite3

    from protocol.messages import Telemetry

    app = _app(tmp_path, "turn", True)
    with TestClient(app, base_url="http://127.0.0.1") as client:
        ingest, writer = app.state.ingest, app.state.writer

        async def burst() -> tuple[int, list]:
            before = writer.batches
            tasks = [asyncio.ensure_future(ingest.ingest_telemetry(f"t{i}", [Telemetry(t_robot_s=float(i))]))
                     for i in range(20)]
            await asyncio.sleep(0)  # every coroutine has handed its batch in, in this one turn
            tasks[3].cancel()  # a caller given up: the commit, and the others' answers, stand
            results = await asyncio.gather(*tasks, return_exceptions=True)
            return writer.batches - before, results

        batches, results = client.portal.call(burst)
    assert batches == 1
    assert isinstance(results[3], asyncio.CancelledError)
    assert [r for i, r in enumerate(results) if i != 3] == [1] * 19
    conn = sqlite3.connect(app.state.settings.db_path)
    try:
        stored = {r[0] for r in conn.execute("SELECT DISTINCT robot_id FROM telemetry WHERE robot_id LIKE 't%'")}
    finally:
        conn.close()
    assert stored == {f"t{i}" for i in range(20)}  # the cancelled caller's sample was committed too


def test_fastapi_telemetry_is_off_unless_the_environment_configures_opentelemetry(tmp_path):
    from backend.core.factory import otel_wanted

    assert otel_wanted({}) is False
    assert otel_wanted({"PATH": "/bin", "OTELLO": "1"}) is False
    assert otel_wanted({"OTEL_SERVICE_NAME": "abhsmc"}) is True
    assert otel_wanted({"FASTAPI_OTEL_AUTO_CONFIGURE": "true"}) is True
    app = _app(tmp_path, "otel", True)
    assert (app._telemetry["tracing"], app._telemetry["metrics"], app._telemetry["logs"]) == (False, False, False)


def test_a_merged_batch_holds_every_field_of_each_batch_it_took():
    """The writes of one turn are merged into one batch: every field of each (plans' changes and scans
    included), so no kind of write is dropped on the way to the commit."""
    from dataclasses import fields

    from backend.core.storage import WriteBatch

    a, b = WriteBatch(), WriteBatch()
    for i, batch in enumerate((a, b)):
        for f in fields(WriteBatch):
            if f.name == "robots":
                batch.touch(f"r{i}", "http", f"src{i}", float(i))
            else:
                getattr(batch, f.name).append((f.name, i))
    merged = WriteBatch()
    merged.absorb(a)
    merged.absorb(b)
    for f in fields(WriteBatch):
        if f.name == "robots":
            assert sorted(merged.robots) == ["r0", "r1"]
        else:
            assert getattr(merged, f.name) == [(f.name, 0), (f.name, 1)], f.name
    merged.absorb(b)  # the same robot again: the newer time kept, listed once
    assert merged.robots["r1"].t_s == 1.0 and len(merged.robots) == 2
