"""Hostile inputs against the real service: a catalogue of known-bad inputs sent to every route of the
OpenAPI schema (and the routes outside it: the websocket, the dashboard, the docs), answered without a
single 5xx, and nothing already accepted lost.

What is sent (each category over every operation it applies to):

* bodies: malformed JSON, invalid UTF-8, NaN/Infinity literals, huge numbers, 5000-digit integers,
  deep nesting, long strings, duplicate keys, arrays for objects, each field of a valid body replaced by
  each wrong type (or removed, or joined by an unknown field), odd Content-Types;
* path parameters: long, empty, traversal, percent-encoded separators, NUL, invalid UTF-8, unicode;
* query strings: every query parameter of the schema with out-of-range, non-numeric, NaN/inf, huge,
  long, NUL and repeated values; malformed query strings; unknown parameters;
* headers: bad Host and Origin, bad Authorization, bad Content-Length and Transfer-Encoding, a Firebase
  method override, If-Match, Accept, header-size limits (raw sockets where a client library would refuse);
* methods and paths: unknown methods, traversal, encoded slashes, long paths, Firebase-path oddities;
* websocket: bad handshakes and bad messages (non-JSON, binary, oversized, deep, wrong types).

The schemathesis fuzzer (test_service_fuzz.py) draws random inputs from the schema; this suite is the
deterministic catalogue of the inputs attackers try first. It prints how many inputs were tried and how
many were answered with a 5xx; both numbers are the "bad inputs" row of docs/security.md.
"""

from __future__ import annotations

import collections
import json
import socket
import time
from urllib.parse import quote

import httpx
import pytest
from service_support import CONTROL, INGEST, LiveServer, connect_robot
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

pytestmark = pytest.mark.slow

ROBOT = "robot1"

#: a valid body of every operation that takes one, by (method, path template)
BASE_BODIES: dict[tuple[str, str], object] = {
    ("POST", "/api/robots/{robot_id}/goal"): {"x_m": 1.0, "y_m": 2.0, "theta_rad": 0.5},
    ("POST", "/api/robots/{robot_id}/mission"): {"waypoints": [{"x_m": 1.0, "y_m": 2.0, "theta_rad": 0.5, "wait_s": 1.0},
                                                                {"x_m": 2.0, "y_m": 2.0}], "loop": True},
    ("POST", "/api/robots/{robot_id}/gains"): {"controller_id": "abhsmc", "values": {"c1": 40.0}},
    ("POST", "/api/robots/{robot_id}/controller"): {"controller_id": "bhsmc"},
    ("POST", "/api/robots/{robot_id}/cancel"): {},
    ("POST", "/api/robots/{robot_id}/obstacles"): {"action": "add", "shape": "circle", "x_m": 1.0, "y_m": 1.0,
                                                   "radius_m": 0.2},
    ("POST", "/api/robots/{robot_id}/telemetry"): {"t_robot_s": 1.0, "v_mps": 0.1, "seq": 3},
    ("PUT", "/api/robots/{robot_id}/capabilities"): {"accepts": ["goal", "cancel"]},
    ("PUT", "/api/robots/{robot_id}/map"): {"info": {"resolution": 0.1, "width": 2, "height": 2,
                                                      "origin": {"x": 0.0, "y": 0.0, "theta": 0.0}},
                                             "data": [0, 100, -1, 0]},
    ("PUT", "/api/robots/{robot_id}/map/attach"): {"yaml": "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n",
                                                    "pgm_base64": "UDUKMiAxCjI1NQr+AA=="},
    ("POST", "/api/robots/{robot_id}/commands"): {"kind": "mission", "payload": {"waypoints": [{"x_m": 1.0}]}},
    ("POST", "/api/robots/{robot_id}/commands/{command_id}/ack"): {"accepted": False, "reason": "busy"},
    ("PUT", "/{path}.json"): {"a": 1, "b": {"c": "d"}},
    ("PATCH", "/{path}.json"): {"a": 2, "b/c": "e"},
    ("POST", "/{path}.json"): {"t_robot_s": 2.0, "v_mps": 0.2},
}

WRONG_VALUES: list[object] = [None, True, "x", "", [], {}, -1, 0, 1e308, -1e308, 10**30, "NaN", "1e999",
                              "A" * 10_000, [1.0] * 5000, {"$ref": "#/"}, "\u0000", "\ud83e\udd16" * 100]

RAW_BODIES: list[bytes] = [
    b"", b" ", b"{", b"[", b"}", b"nul", b"tru", b'{"a":}', b'{"a" 1}', b"{'a': 1}", b'{"a":1,}', b"[1,]",
    b"\xff\xfe\xfd", b"\xef\xbb\xbf{}", b"\x00" * 16, b'"\\ud800"', b'{"\\u0000": 1}',
    b"NaN", b"Infinity", b"-Infinity", b'{"x_m": NaN, "y_m": 1}', b'{"x_m": Infinity, "y_m": 1}',
    b'{"t_robot_s": -Infinity}', b'{"t_robot_s": 1e400}', b'{"t_robot_s": -1e400}',
    b'{"t_robot_s": 1' + b"0" * 5000 + b"}", b'{"seq": ' + b"9" * 5000 + b', "t_robot_s": 1}',
    b'{"x_m": 1, "x_m": "two", "y_m": 1}', b"[" * 20_000 + b"]" * 20_000, b'{"a":' * 5000 + b"1" + b"}" * 5000,
    b'{"a": "' + b"A" * 900_000 + b'"}', b'{"' + b"k" * 100_000 + b'": 1}', b"[]", b"[{}]", b"[1, 2, 3]",
    b"[" + b",".join([b'{"t_robot_s": 1}'] * 3000) + b"]", b"1", b"-0", b'"text"', b"true", b"null",
    b'{"t_robot_s": true}', b'{"t_robot_s": "1"}', b'{"t": 1, "t_robot_s": 2}', b'{"t_robot_s": 1, "robot_id": "x"}',
    b'{".sv": "timestamp"}', b'{"a": {".sv": {"increment": "x"}}}', b'{"a.b": 1}', b'{"a$": 1}', b'{"": 1}',
]

CONTENT_TYPES = ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data",
                 "multipart/form-data; boundary=", "application/json; charset=bogus", "application/xml",
                 "application/json\x7f", "*/*"]

ROBOT_IDS = ["", "a" * 65, "a" * 5000, "..", "%2e%2e", "a%2Fb", "a%00b", "%ff", "%", "robot1;drop", "r%20 1",
             "%E3%83%AD%E3%83%9C", "robot1%0d%0aX-Evil:%201", "*", "-", "robot1.json"]

QUERY_VALUES = ["", "NaN", "nan", "inf", "-inf", "Infinity", "-1", "0", "1e309", "-1e309", "9" * 400, "a" * 5000,
                "%00", "%ff", "1,2,3", "true", "null", "[]", "{}", "0x10", "1_000", " 1", "\u00e9"]

RAW_QUERIES = ["a=%zz", "&&&", "=", "==", "a[b]=c", "a=1&a=2&a=3", "%", "?", "x=" + "y" * 60_000,
               "&".join(f"k{i}=v" for i in range(5000)), "fields=" + ",".join(["v_mps"] * 2000),
               "auth=", "token=abc", "access_token=abc", "callback=alert", "print=bogus", "shallow=maybe",
               "orderBy=%22$key%22&limitToFirst=-1", "orderBy=%22$key%22&startAt=%7B", "orderBy=bogus",
               "orderBy=%22$value%22&equalTo=" + "9" * 400, "limitToFirst=abc", "limitToLast=1e9",
               "format=export&download=x", "timeout=forever", "x-http-method-override=TRACE"]

BAD_PATHS = ["/%", "/%zz", "/..%2f..%2fetc/passwd", "/../../etc/passwd", "//api//robots", "/api/robots/",
             "/api/robots//telemetry", "/api/%ff", "/.json", "/a.json.json", "/$.json", "/a#b.json", "/a[1].json",
             "/a%2Fb.json", "/a%00.json", "/" + "a/" * 2000 + "x.json", "/" + "b" * 8000, "/api/" + "c/" * 3000,
             "/static/../backend/app.py", "/static/%2e%2e/%2e%2e/pyproject.toml", "/static/docs/../../x",
             "/ws/extra", "/docs/x", "/openapi.json/x", "/api/robots/robot1/telemetry.csv/..",
             "/robots/robot1/telemetry.json", "/robots/robot1/telemetry/-Nabc.json", "/.settings/rules.json",
             "/%E2%80%AE.json", "/a/.json", "/\x7f"]

WS_MESSAGES: list[str | bytes] = [
    "", "x", "{", "null", "[]", "1", '"subscribe"', b"\x00\x01binary", b"{}", "{}", '{"type": 1}',
    '{"type": null}', '{"type": "' + "t" * 10_000 + '"}', '{"type": "subscribe", "robots": 5}',
    '{"type": "subscribe", "robots": [1, 2]}', '{"type": "subscribe", "robots": ["../x"]}',
    '{"type": "subscribe", "robots": ' + json.dumps(["r"] * 1001) + "}",
    '{"type": "subscribe", "robots": "*", "snapshot_s": NaN}', '{"type": "subscribe", "snapshot_s": Infinity}',
    '{"type": "subscribe", "snapshot_s": -1}', '{"type": "subscribe", "snapshot_s": 1e400}',
    '{"type": "subscribe", "snapshot_s": true}', '{"type": "subscribe", "map_encoding": "gzip"}',
    '{"type": "subscribe", "robots": ["robot1"], "snapshot_s": 3600}', '{"type": "unsubscribe", "robots": 7}',
    '{"type": "unsubscribe", "robots": [{}]}', '{"type": "auth", "token": ' + json.dumps("x" * 100_000) + "}",
    '{"type": "ping", "id": ' + json.dumps("i" * 50_000) + "}", '{"type": "ping", "id": {"deep": [[[]]]}}',
    "[" * 50_000 + "]" * 50_000, '{"a":' * 10_000 + "1" + "}" * 10_000, "A" * 70_000, "\u202e",
    '{"type": "goal", "x_m": 1}', '{"type": "subscribe", "robots": ["*"], "extra": ' + "1" * 5000 + "}",
]


class Tally:
    """How many inputs were tried per category, and every answer of 500 or more."""

    def __init__(self) -> None:
        self.tried: collections.Counter[str] = collections.Counter()
        self.codes: collections.Counter[int] = collections.Counter()
        self.server_errors: list[str] = []
        self.unanswered: list[str] = []

    def record(self, category: str, what: str, status: int | None, framing_ok: bool = True) -> None:
        self.tried[category] += 1
        if status is None:
            if framing_ok:  # a well-formed request must be answered
                self.unanswered.append(f"{category}: {what[:200]}")
            return
        self.codes[status] += 1
        if status >= 500:
            self.server_errors.append(f"{category}: {what[:200]} -> {status}")


def raw_request(port: int, data: bytes, timeout_s: float = 5.0, half_close: bool = False) -> int | None:
    """Send bytes as they are on a new connection; the status of the answer, None if none came."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout_s) as s:
        try:
            s.sendall(data)
            if half_close:
                s.shutdown(socket.SHUT_WR)
        except OSError:
            pass  # the server may close early (a refused oversized request); read what it said
        buf = b""
        try:
            while b"\r\n" not in buf:
                chunk = s.recv(65536)
                if not chunk:
                    break
                buf += chunk
        except (TimeoutError, OSError):
            pass
    if not buf.startswith(b"HTTP/1."):
        return None
    try:
        return int(buf.split(b" ", 2)[1])
    except (IndexError, ValueError):
        return None


@pytest.fixture(scope="module")
def target(tmp_path_factory):
    # the heavy-read budget is lifted: one connection after another leaves exports mid-stream faster than
    # a loaded machine notices, and a 503 "busy" past the budget is load shedding, not a bad input's fault
    srv = LiveServer(tmp_path_factory.mktemp("hostile"), ingest_rate_hz=0, ingest_token_rate_hz=0,
                     command_timeout_s=1.0, max_heavy_reads=1000)
    robot = connect_robot(srv, ROBOT)
    yield srv
    robot.close()
    srv.stop()


def _operations(srv: LiveServer) -> list[tuple[str, str, list[dict], bool]]:
    schema = srv.http.get("/openapi.json").json()
    ops = []
    for path, item in schema["paths"].items():
        for method, op in item.items():
            ops.append((method.upper(), path, op.get("parameters", []), "requestBody" in op))
    return ops


def _fill(path: str, robot_id: str = ROBOT, fb_path: str = "hostile/node") -> str:
    return path.replace("{robot_id}", robot_id).replace("{path}", fb_path).replace("{command_id}", "c1")


def _auth_for(method: str, path: str) -> dict[str, str]:
    if (path.endswith(".json") and method != "GET" or path.endswith("/telemetry") and method == "POST"
            or path.endswith("/map") and method == "PUT"):
        return {"Authorization": f"Bearer {INGEST}"}
    return {"Authorization": f"Bearer {CONTROL}"}  # commands; reads accept it too


def test_hostile_inputs_get_no_server_error(target, capsys):
    srv = target
    port = srv.port
    tally = Tally()
    ops = _operations(srv)
    body_ops = [(m, p) for m, p, _, has_body in ops if has_body]
    missing = [op for op in body_ops if op not in BASE_BODIES]
    assert not missing, f"add a valid base body for {missing} to BASE_BODIES"

    # what was accepted before the barrage must be there, unchanged, after it
    keep = [{"t_robot_s": float(i), "v_mps": 0.01 * i, "seq": i} for i in range(50)]
    r = srv.http.post("/api/robots/keeper/telemetry", json=keep, headers={"Authorization": f"Bearer {INGEST}"})
    assert r.status_code == 200
    srv.http.put("/kept.json", json={"x": [1, 2, 3]}, headers={"Authorization": f"Bearer {INGEST}"})
    window = "/api/robots/keeper/telemetry?fields=v_mps,seq&start_s=0&end_s=1e11"
    before = srv.http.get(window, headers=srv.control()).json()

    http = httpx.Client(base_url=srv.url, timeout=15.0)

    def send(category: str, method: str, url: str, **kw) -> None:
        try:
            resp = http.request(method, url, **kw)
            status = resp.status_code
        except httpx.HTTPError:
            status = None
        tally.record(category, f"{method} {url} {str(kw)[:120]}", status)

    # ---- bodies
    for method, path in body_ops:
        url = _fill(path)
        auth = _auth_for(method, url)
        for raw in RAW_BODIES:
            send("body", method, url, content=raw, headers=auth)
        for ctype in CONTENT_TYPES:
            send("content-type", method, url, content=json.dumps(BASE_BODIES[(method, path)]).encode(),
                 headers={**auth, "Content-Type": ctype})
        base = BASE_BODIES[(method, path)]
        if isinstance(base, dict):
            variants: list[object] = [{**base, "unknown_field": 1}]
            for key in base:
                variants.append({k: v for k, v in base.items() if k != key})
                variants.extend({**base, key: w} for w in WRONG_VALUES)
            variants.extend(w for w in WRONG_VALUES)  # the whole body of a wrong type
            for v in variants:
                send("field-type", method, url, content=json.dumps(v).encode(), headers=auth)

    # ---- path parameters
    for method, path, _params, has_body in ops:
        if "{robot_id}" not in path:
            continue
        auth = _auth_for(method, path)
        body = json.dumps(BASE_BODIES.get((method, path), {})).encode() if has_body else None
        for rid in ROBOT_IDS:
            target_path = _fill(path, robot_id=rid)
            req = f"{method} {target_path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
            req += f"Authorization: {auth['Authorization']}\r\nConnection: close\r\n"
            if body is not None:
                req += f"Content-Length: {len(body)}\r\n"
            data = req.encode("utf-8") + b"\r\n" + (body or b"")
            tally.record("path-param", f"{method} {target_path}", raw_request(port, data))

    # ---- query strings
    for method, path, params, _has_body in ops:
        if method != "GET":
            continue
        url = _fill(path)
        auth = _auth_for(method, url)
        for p in (q for q in params if q["in"] == "query"):
            for value in QUERY_VALUES:
                send("query", method, url + "?" + quote(p["name"]) + "=" + quote(value, safe="%"), headers=auth)
            send("query", method, url, params=[(p["name"], "1"), (p["name"], "2")], headers=auth)
        for q in RAW_QUERIES:
            data = (f"GET {url}?{q} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nAuthorization: {auth['Authorization']}"
                    "\r\nConnection: close\r\n\r\n").encode()
            tally.record("query-raw", f"GET {url}?{q[:80]}", raw_request(port, data))

    # ---- headers (through the client where it allows them, raw bytes where it would refuse)
    header_sets = [
        {"Host": "evil.example"}, {"Host": "127.0.0.1:99999999"}, {"Host": "[::1"}, {"Host": "a" * 3000},
        {"Origin": "http://evil.example"}, {"Origin": "null"}, {"Origin": "x" * 3000},
        {"Authorization": "Bearer"}, {"Authorization": "Bearer " + "x" * 10_000}, {"Authorization": "Basic Og=="},
        {"Authorization": "bearer " + CONTROL.upper()}, {"Authorization": "Bearer \u00e9\u00e9"},
        {"Accept": "text/event-stream"}, {"Accept": "*/*;q=x"}, {"X-HTTP-Method-Override": "TRACE"},
        {"X-HTTP-Method-Override": "GET"}, {"If-Match": "*"}, {"If-Match": '"' + "e" * 5000 + '"'},
        {"X-Firebase-ETag": "true"}, {"Content-Encoding": "gzip"}, {"Range": "bytes=0-1,2-3"},
        {"Cookie": "a=" + "b" * 8000}, {"X-Forwarded-For": "1.2.3.4"}, {"Forwarded": "host=evil.example"},
    ]
    for method, path, _params, has_body in ops:
        url = _fill(path, fb_path="hostile/h")
        auth = _auth_for(method, url)
        body = json.dumps(BASE_BODIES.get((method, path), {})).encode() if has_body else None
        for h in header_sets:
            headers = {**auth, **h}
            if headers.get("Accept") == "text/event-stream" and method == "GET" and url.endswith(".json"):
                # a stream: read the status only
                try:
                    with http.stream(method, url, headers=headers, timeout=5.0) as resp:
                        status = resp.status_code
                except httpx.HTTPError:
                    status = None
                tally.record("header", f"{method} {url} stream", status)
                continue
            try:
                raw_headers = {k: v.encode("utf-8") for k, v in headers.items()}
                status = http.request(method, url, headers=raw_headers, content=body).status_code
            except httpx.HTTPError:
                status = None
            tally.record("header", f"{method} {url} {list(h)}", status)
    framing = [
        b"POST /api/robots/robot1/telemetry HTTP/1.1\r\nHost: localhost\r\nContent-Length: -5\r\n\r\n",
        b"POST /api/robots/robot1/telemetry HTTP/1.1\r\nHost: localhost\r\nContent-Length: abc\r\n\r\n",
        b"POST /api/robots/robot1/telemetry HTTP/1.1\r\nHost: localhost\r\nContent-Length: 5\r\nContent-Length: 7"
        b"\r\n\r\n12345",
        b"POST /api/robots/robot1/telemetry HTTP/1.1\r\nHost: localhost\r\nContent-Length: 100\r\n\r\n{}",
        b"POST /api/robots/robot1/telemetry HTTP/1.1\r\nHost: localhost\r\nContent-Length: 99999999999999999999"
        b"\r\n\r\n{}",
        b"POST /api/robots/robot1/telemetry HTTP/1.1\r\nHost: localhost\r\nContent-Length: 2000000\r\n\r\n{}",
        b"POST /hostile.json HTTP/1.1\r\nHost: localhost\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n{}\r\n0\r\n\r\n",
        b"POST /hostile.json HTTP/1.1\r\nHost: localhost\r\nTransfer-Encoding: chunked\r\n\r\n"
        b"fffffffffffffff\r\n{}",
        b"POST /hostile.json HTTP/1.1\r\nHost: localhost\r\nTransfer-Encoding: gzip, chunked\r\n\r\n0\r\n\r\n",
        b"POST /hostile.json HTTP/1.1\r\nHost: localhost\r\nTransfer-Encoding: chunked\r\nContent-Length: 3\r\n\r\n"
        b"0\r\n\r\n",
        b"GET /api/health HTTP/1.1\r\nHost: localhost\r\nX-Big: " + b"a" * 100_000 + b"\r\n\r\n",
        b"GET /api/health HTTP/1.1\r\nHost: localhost\r\n" + b"".join(b"X-%d: 1\r\n" % i for i in range(5000))
        + b"\r\n",
        b"GET /api/health HTTP/1.1\r\nHost: local\x00host\r\n\r\n", b"GET /api/health HTTP/1.1\r\nHost:\r\n\r\n",
        b"GET /api/health HTTP/1.1\r\nHost: a\r\nHost: b\r\n\r\n", b"GET /api/health HTTP/1.1\r\n Host: a\r\n\r\n",
        b"GET /api/health HTTP/1.1\r\nHost: localhost\r\nBad Header: x\r\n\r\n",
        b"GET /api/health HTTP/1.1\r\nHost: localhost\r\nX: \xff\xfe\r\n\r\n",
        b"GET /api/health HTTP/9.9\r\nHost: localhost\r\n\r\n", b"GET /api/health\r\n\r\n", b"\r\n\r\n",
        b"GET " + b"/a" * 40_000 + b" HTTP/1.1\r\nHost: localhost\r\n\r\n", b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc",
        b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n", b"GET /api/health HTTP/1.1\nHost: localhost\n\n",
        b"GET http://evil.example/api/health HTTP/1.1\r\nHost: localhost\r\n\r\n",
        b"GET * HTTP/1.1\r\nHost: localhost\r\n\r\n", b"CONNECT localhost:22 HTTP/1.1\r\nHost: localhost\r\n\r\n",
        b"GET /ws HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\r\n",
        b"GET /ws HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        b"Sec-WebSocket-Key: short\r\nSec-WebSocket-Version: 99\r\n\r\n",
        b"GET /ws HTTP/1.1\r\nHost: localhost\r\nUpgrade: h2c\r\nConnection: Upgrade\r\n\r\n",
    ]
    for data in framing:
        tally.record("framing", repr(data[:100]), raw_request(port, data, timeout_s=2.0), framing_ok=False)

    # ---- methods and paths
    for _method, path, _params, _has_body in ops:
        url = _fill(path, fb_path="hostile/m")
        for other in ("OPTIONS", "TRACE", "PROPFIND", "GARBAGE", "HEAD", "PUT", "DELETE"):
            data = f"{other} {url} HTTP/1.1\r\nHost: localhost\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
            tally.record("method", f"{other} {url}", raw_request(port, data.encode()))
    for bad in BAD_PATHS:
        for method in ("GET", "PUT", "POST"):
            data = (f"{method} {bad} HTTP/1.1\r\nHost: localhost\r\nAuthorization: Bearer {INGEST}\r\n"
                    "Content-Length: 2\r\nConnection: close\r\n\r\n{{}}").encode()
            tally.record("path", f"{method} {bad[:80]}", raw_request(port, data))

    # ---- websocket messages: each followed by a ping; a close by the server is an answer, but 1011
    # (the websocket's "internal error") or a dropped connection counts as a server error
    ws_url = f"ws://127.0.0.1:{port}/ws"
    i = 0
    while i < len(WS_MESSAGES):
        with connect(ws_url, open_timeout=10, max_size=None) as ws:
            ws.recv(timeout=10)  # hello
            while i < len(WS_MESSAGES):
                msg, i = WS_MESSAGES[i], i + 1
                closed_with = None
                try:
                    ws.send(msg)
                    ws.send(json.dumps({"type": "ping", "id": i}))
                    deadline = time.monotonic() + 10
                    while time.monotonic() < deadline:
                        got = json.loads(ws.recv(timeout=10))
                        if got.get("type") == "pong" and got.get("id") == i:
                            break
                except ConnectionClosed as exc:
                    closed_with = exc.rcvd.code if exc.rcvd else 1006
                tally.record("websocket", repr(msg)[:100], 500 if closed_with in (1011, 1006) else 200)
                if closed_with is not None:
                    break
    http.close()

    # ---- still serving, nothing lost
    assert srv.http.get("/api/health").status_code == 200
    after = srv.http.get(window, headers=srv.control()).json()
    assert after["series"] == before["series"], "the samples accepted before the barrage are unchanged"
    assert srv.http.get("/kept.json", headers={"Authorization": f"Bearer {INGEST}"}).json() == {"x": [1, 2, 3]}

    total = sum(tally.tried.values())
    with capsys.disabled():
        print(f"\nhostile inputs: {total} tried, {len(tally.server_errors)} answered 5xx, "
              f"{len(tally.unanswered)} well-formed left unanswered; by category {dict(sorted(tally.tried.items()))}; "
              f"status codes {dict(sorted(tally.codes.items()))}")
    assert total >= 2000, "the catalogue shrank"
    assert not tally.server_errors, "\n".join(tally.server_errors[:50])
    assert not tally.unanswered, "\n".join(tally.unanswered[:50])
    assert {400, 401, 404, 405, 413, 422} <= set(tally.codes), "the catalogue reaches every kind of refusal"
