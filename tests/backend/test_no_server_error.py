"""Property test: no input gets a 5xx. Requests generated from the app's own OpenAPI schema (every operation,
so a new route is covered without touching this file), Firebase paths and websocket messages, filled with
what broke the service before: lone surrogates, nesting 30 to 3000 deep, integers of 90 to 6000 digits,
duplicate keys, non-finite constants, huge finite numbers. Bounded: a fixed number of examples, a few
hundred requests to a real server on loopback."""

from __future__ import annotations

import json
import re
from urllib.parse import quote

import httpx
import pytest
from conftest import CONTROL, INGEST
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import AppServer
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

ROBOT = "r1"

# ------------------------------------------------------------------ hostile JSON text

surrogates = st.integers(0xD800, 0xDFFF).map(lambda c: f"\\u{c:04x}")
plain_text = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=8)


def _json_string(parts: list[str]) -> str:
    return '"' + "".join(parts) + '"'


strings = st.lists(st.one_of(plain_text.map(lambda s: json.dumps(s)[1:-1]), surrogates), max_size=4).map(_json_string)
numbers = st.one_of(
    st.integers(-10**6, 10**6).map(str),
    st.integers(90, 6000).map(lambda n: "-" * (n % 2) + "9" * n),           # long integer literals
    st.sampled_from(["1e300", "-1e308", "1e999", "NaN", "Infinity", "-Infinity", "0.5", "-0.0", "1e-320"]),
)
names = st.sampled_from(["t", "x", "v", "controller_id", "run_id", "type", "robots", "x_m", "token", "a", ""])


def _obj(pairs: list[tuple[str, str]]) -> str:
    return "{" + ",".join(f"{k}:{v}" for k, v in pairs) + "}"


scalars = st.one_of(strings, numbers, st.sampled_from(["true", "false", "null"]))
values = st.recursive(
    scalars,
    lambda kids: st.one_of(
        st.lists(kids, max_size=4).map(lambda xs: "[" + ",".join(xs) + "]"),
        st.lists(st.tuples(st.one_of(names.map(json.dumps), strings), kids), max_size=4).map(_obj),
    ),
    max_leaves=10,
)
deep = st.tuples(st.integers(30, 3000), st.sampled_from(["[]", "{}"]), scalars).map(
    lambda a: ("[" * a[0] + a[2] + "]" * a[0]) if a[1] == "[]" else ('{"a":' * a[0] + a[2] + "}" * a[0]))
duplicates = st.tuples(names, scalars, scalars).map(lambda a: _obj([(json.dumps(a[0]), a[1]), (json.dumps(a[0]), a[2])]))
samples = st.lists(st.tuples(st.sampled_from(['"t"', '"x"', '"controller_id"', '"run_id"', '"theta"', '"v"']),
                             scalars), min_size=1, max_size=5).map(lambda p: _obj([('"t"', "1"), *p]))
bodies = st.one_of(values, deep, duplicates, samples, st.binary(max_size=40).map(lambda b: b.decode("latin-1")))

ENCODED = ("%ED%A0%80", "%2F", "%00", "%FF")  # sent as they are: an encoded surrogate, a slash, NUL, no UTF-8
path_texts = st.one_of(st.just(ROBOT), plain_text, surrogates, st.sampled_from([*ENCODED, "..", "a" * 80]))
query_values = st.one_of(plain_text, numbers, surrogates, st.sampled_from([*ENCODED, "-1", "0", "1e308", ""]))


# ------------------------------------------------------------------ the server

@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from backend.app import create_app
    from backend.core.settings import Settings

    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("nose"), ingest_token=INGEST, control_token=CONTROL,
                              zenoh_enabled=False, foxglove_enabled=False, retention_days=0, ingest_rate_hz=0,
                              auth_failure_burst=1_000_000))
    with AppServer(app) as srv, httpx.Client(base_url=srv.url, timeout=30.0) as http:
        assert http.post(f"/api/robots/{ROBOT}/telemetry", json=[{"t": i * 0.1} for i in range(20)],
                         headers={"Authorization": f"Bearer {INGEST}"}).status_code == 200
        srv.http = http
        srv.operations = [(m.upper(), p, op) for p, ops in app.openapi()["paths"].items() for m, op in ops.items()]
        yield srv


def _token(method: str, path: str) -> str:
    ingest = path.endswith(".json") and method != "GET" or path.endswith("/telemetry") and method == "POST"
    return INGEST if ingest else CONTROL


def _allowed_5xx(method: str, path: str, response: httpx.Response) -> bool:
    # commands go to robots over zenoh, which this server runs without: the documented 503 saying so
    return (response.status_code == 503 and method == "POST" and path.startswith("/api/robots/")
            and not path.endswith("/telemetry") and "zenoh" in response.text)


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(data=st.data())
def test_no_request_from_the_schema_gets_a_5xx(server, data):
    method, template, op = data.draw(st.sampled_from(server.operations))
    path = template
    for name in re.findall(r"{(\w+)}", template):
        # Firebase's path: a few keys; a robot id: one. Percent-encoded samples are sent as they are
        parts = data.draw(st.lists(path_texts, min_size=0, max_size=3)) if name == "path" else [data.draw(path_texts)]
        segment = "/".join(p if p in ENCODED else quote(p, safe="") for p in parts)
        path = path.replace("{" + name + "}", segment)
    query = {}
    for p in op.get("parameters", []):
        if p["in"] == "query" and data.draw(st.booleans()):
            query[p["name"]] = data.draw(query_values)
    body = data.draw(bodies).encode("utf-8", "surrogatepass") if method in ("POST", "PUT", "PATCH") else None
    url = server.url + path + ("?" + "&".join(f"{quote(k)}={v if v in ENCODED else quote(v, safe='')}"
                                              for k, v in query.items()) if query else "")
    r = server.http.request(method, url, content=body, headers={"Authorization": f"Bearer {_token(method, path)}",
                                                               "Content-Type": "application/json"})
    assert r.status_code < 500 or _allowed_5xx(method, template, r), (method, url, body and body[:200], r.text[:300])
    if r.status_code >= 400 and r.headers.get("content-type", "").startswith("application/json"):
        json.loads(r.content)  # every error body is JSON that decodes


# client messages of the right shape whose fields hold the hostile values
robot_lists = st.lists(st.one_of(strings, values), min_size=1, max_size=3).map(lambda xs: "[" + ",".join(xs) + "]")
ws_requests = st.one_of(
    strings.map(lambda v: _obj([('"type"', '"ping"'), ('"id"', v)])),
    strings.map(lambda v: _obj([('"type"', '"auth"'), ('"token"', v)])),
    st.tuples(st.sampled_from(['"subscribe"', '"unsubscribe"']), robot_lists).map(
        lambda a: _obj([('"type"', a[0]), ('"robots"', a[1])])),
    st.tuples(robot_lists, numbers, strings).map(
        lambda a: _obj([('"type"', '"subscribe"'), ('"robots"', a[0]), ('"snapshot_s"', a[1]),
                        ('"map_encoding"', a[2])])),
    strings.map(lambda v: _obj([('"type"', v)])),
)


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(messages=st.lists(st.one_of(bodies, ws_requests, ws_requests), min_size=1, max_size=4))
def test_no_websocket_message_closes_the_socket(server, messages):
    with connect(f"ws://127.0.0.1:{server.port}/ws", open_timeout=5, max_size=None) as ws:
        ws.send(json.dumps({"type": "auth", "token": CONTROL}))
        assert json.loads(ws.recv(timeout=5))["type"] == "hello"
        for text in messages:
            ws.send(text.encode("utf-8", "surrogatepass").decode("utf-8", "replace"))
        ws.send('{"type":"ping","id":"end"}')
        try:
            while True:
                reply = json.loads(ws.recv(timeout=10))
                if reply.get("type") == "pong" and reply.get("id") == "end":
                    break
        except ConnectionClosed as exc:
            pytest.fail(f"socket closed ({exc.rcvd and exc.rcvd.code}) after {messages!r}")
