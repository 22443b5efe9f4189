"""Limits that keep one client from growing the service's memory or stalling it.

Each test runs the real service (uvicorn with the service's Title-Case HTTP protocol, a real SQLite file, the
zenoh bridge) on loopback and talks to it over real sockets: byte-bounded websocket outboxes, a
second subscribe replacing the unsent snapshot, the caps on websockets and Firebase event streams,
the paginated CSV export streamed from the database cursor, and the request-header time-out.
"""

from __future__ import annotations

import base64
import csv
import io
import json
import os
import socket
import threading
import time
from types import SimpleNamespace

import httpx
import pytest
from service_support import INGEST, LiveServer
from support import wait_for
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

AUTH = {"Authorization": f"Bearer {INGEST}"}


def _raw_websocket(port: int, rcvbuf: int = 4096) -> socket.socket:
    """A websocket opened by hand that, after the handshake, never reads (small receive buffer)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.settimeout(10)
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = s.recv(1)  # byte by byte: nothing after the handshake is read
        assert chunk, "the server closed during the websocket handshake"
        head += chunk
    assert head.startswith(b"HTTP/1.1 101"), head
    return s


def _send_frame(s: socket.socket, text: str) -> None:
    """One masked text frame (client to server, RFC 6455)."""
    payload = text.encode()
    mask = os.urandom(4)
    n = len(payload)
    if n < 126:
        header = bytes([0x81, 0x80 | n])
    elif n < 65536:
        header = bytes([0x81, 0x80 | 126]) + n.to_bytes(2, "big")
    else:
        header = bytes([0x81, 0x80 | 127]) + n.to_bytes(8, "big")
    s.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))


def _ingest(srv: LiveServer, robot_id: str, first_seq: int, n: int) -> None:
    body = [{"t": (first_seq + i) * 0.01, "seq": first_seq + i, "v": 0.5, "w": 0.1, "x": 1.25, "y": -2.5,
             "theta": 0.75, "ex": 0.01, "ey": -0.02, "etheta": 0.003} for i in range(n)]
    r = srv.http.post(f"/api/robots/{robot_id}/telemetry", json=body, headers=AUTH)
    assert r.status_code == 200, r.text


def _client_stats(srv: LiveServer) -> list[dict]:
    return srv.http.get("/api/stats").json()["hub"]["per_client"]


# ------------------------------------------------------------------------------------------ websockets
def test_never_reading_websocket_queue_stays_under_its_byte_bound(tmp_path):
    """A client that never reads while telemetry flows: the server-side queue never holds more than
    ws_queue_bytes (the message count bound is set far away so only the byte bound can hold it), the
    oldest samples are dropped and counted, and the client is still connected."""
    bound = 64 * 1024
    srv = LiveServer(tmp_path, ws_telemetry_hz=0, ws_queue=1_000_000, ws_queue_bytes=bound, ws_overflow_s=600,
                     ingest_rate_hz=0, zenoh_enabled=False)
    s = None
    try:
        _ingest(srv, "q1", 0, 1)
        s = _raw_websocket(srv.port)
        _send_frame(s, json.dumps({"type": "subscribe", "robots": ["*"], "snapshot_s": 0}))
        wait_for(lambda: _client_stats(srv) and _client_stats(srv)[0]["sent"] >= 2, 10, "hello and subscribed")
        peak = 0
        # 50 x 1000 samples of ~200 bytes = 10 MB offered to the client (through the hub's producer
        # entry point, as the zenoh bridge hands them over): more than the kernel's socket buffers on
        # loopback (a few MB) take, so the rest has to wait in the server's queue
        hub = srv.parts.hub
        for k in range(50):
            hub.publish_telemetry_many([("q1", {"robot_id": "q1", "seq": k * 1000 + i, "t_robot_s": i * 0.01,
                                                "v_mps": 0.5, "omega_radps": 0.1, "x_m": 1.25, "y_m": -2.5,
                                                "theta_rad": 0.75, "e_x_m": 0.01, "e_y_m": -0.02})
                                        for i in range(1000)])
            st = _client_stats(srv)[0]
            peak = max(peak, st["queued_bytes"])
            assert st["queued_bytes"] <= bound
        st = _client_stats(srv)[0]
        assert st["dropped"] > 0 and st["queued_bytes"] <= bound
        assert peak > bound // 2  # the bound was reached: it is what held the queue
        assert srv.http.get("/api/stats").json()["hub"]["clients"] == 1
    finally:
        if s is not None:
            s.close()
        srv.stop()


def test_second_subscribe_replaces_the_pending_snapshot():
    """The outbox alone: a snapshot not sent yet is replaced by the next subscribe's, not added to."""
    from backend.core.outbox import Client

    settings = SimpleNamespace(ws_queue=16, ws_queue_bytes=10_000, ws_telemetry_hz=0.0, ws_overflow_s=1.0)
    c = Client(SimpleNamespace(settings=settings, loop=None), send_text=None, client_id=1)
    c.robots.add("r1")
    c.offer_control("hello")
    for i in range(20):
        c.hold("r1")
        c.release("r1", f"snapshot-{i}-" + "x" * 1000, i)
    assert c.replaced_snapshots == 19 and len(c.pending_snapshots) == 1 and not c.closed
    assert c.queued_bytes == len("hello") + len("snapshot-19-") + 1000
    out = []
    while (text := c._next()) is not None:
        out.append(text)
    assert out == ["hello", "snapshot-19-" + "x" * 1000]
    assert c.queued_bytes == 0
    # a snapshot larger than the whole budget is refused with a message saying what to do
    c.hold("r1")
    c.release("r1", "y" * 20_000, 30)
    msg = json.loads(c._next())
    assert msg["type"] == "error" and "20000 bytes" in msg["message"] and "shorter snapshot_s" in msg["message"]
    assert c._next() is None


def test_repeated_full_subscribes_from_a_never_reading_client_keep_one_snapshot(tmp_path):
    """Twenty subscribes to everything with an hour of snapshot, never read: the server queues at
    most one snapshot per robot (each new one replaces the unsent one) and stays under the bound."""
    bound = 4 * 1024 * 1024
    srv = LiveServer(tmp_path, ws_telemetry_hz=0, ws_queue_bytes=bound, zenoh_enabled=False, ingest_rate_hz=0)
    s = None
    try:
        for r in range(3):
            for k in range(5):
                _ingest(srv, f"snap{r}", k * 400, 400)
        s = _raw_websocket(srv.port)
        for _ in range(20):
            _send_frame(s, json.dumps({"type": "subscribe", "robots": ["*"], "snapshot_s": 3600}))

        def handled():
            st = _client_stats(srv)
            return st and sum(st[0]["snapshots"].values()) == 20 * 3 and st[0]

        st = wait_for(handled, 60, "the 20 subscribes to be handled")
        snaps = st["snapshots"]
        # each of the 60 snapshots was sent (the kernel's socket buffers took a few MB) or replaced
        # by a newer one of its robot; at most one per robot is left waiting
        assert snaps["pending"] <= 3 and snaps["replaced"] >= 20, st
        assert 0 < st["queued_bytes"] <= bound
        assert srv.http.get("/api/health").json()["status"] == "ok"
    finally:
        if s is not None:
            s.close()
        srv.stop()


def test_websocket_over_the_cap_is_closed_with_1013_and_the_reason(tmp_path):
    srv = LiveServer(tmp_path, max_websockets=2, zenoh_enabled=False)
    try:
        with connect(srv.ws_url, open_timeout=5) as a, connect(srv.ws_url, open_timeout=5) as b:
            assert json.loads(a.recv(5))["type"] == "hello" and json.loads(b.recv(5))["type"] == "hello"
            for s in (a, b):  # subscribed: they count against the cap (waiting ones have their own quota)
                s.send(json.dumps({"type": "subscribe", "robots": ["*"]}))
                assert json.loads(s.recv(5))["type"] == "subscribed"
            wait_for(lambda: srv.http.get("/api/stats").json()["hub"]["sockets_unauthenticated"] == 0, 10,
                     "the two sockets to leave the waiting quota")
            with connect(srv.ws_url, open_timeout=5) as c, pytest.raises(ConnectionClosed) as info:
                c.recv(5)
            assert info.value.rcvd.code == 1013
            assert info.value.rcvd.reason == "try again later: 2 connections open, limit 2 (ABHSMC_MAX_WEBSOCKETS)"
        # the two closed: a new connection is admitted again
        wait_for(lambda: srv.http.get("/api/stats").json()["hub"]["sockets"] == 0, 10, "the sockets to close")
        with connect(srv.ws_url, open_timeout=5) as d:
            assert json.loads(d.recv(5))["type"] == "hello"
    finally:
        srv.stop()


# ------------------------------------------------------------------------------------- Firebase streams
def test_event_stream_over_the_cap_gets_503_with_retry_after(tmp_path):
    srv = LiveServer(tmp_path, max_streams=2, zenoh_enabled=False)
    try:
        with httpx.Client(base_url=srv.url, timeout=10) as h:
            hdr = {"Accept": "text/event-stream"}
            with h.stream("GET", "/a.json", headers=hdr) as s1, h.stream("GET", "/b.json", headers=hdr) as s2:
                assert s1.status_code == 200 and s2.status_code == 200
                it1, it2 = s1.iter_bytes(), s2.iter_bytes()  # kept: a dropped iterator closes its stream
                assert next(it1).startswith(b"event: put") and next(it2).startswith(b"event: put")
                r = h.get("/c.json", headers=hdr)
                assert r.status_code == 503 and r.headers["retry-after"] == "5"
                assert r.json() == {"error": "too many event streams: 2 open, limit 2 (ABHSMC_MAX_STREAMS); "
                                             "try again later"}
                assert h.get("/c.json").status_code == 200  # plain reads are not streams
            # both closed: a stream is admitted again
            wait_for(lambda: not srv.app.state.firebase.listeners, 10, "the streams to close")
            with h.stream("GET", "/d.json", headers=hdr) as s3:
                assert s3.status_code == 200
    finally:
        srv.stop()


def test_event_stream_queue_is_bounded_in_bytes_then_cancelled():
    """The listener alone: events beyond stream_queue_bytes cancel the stream with the reason; the
    first snapshot is never counted against the bound."""
    from backend.adapters.firebase.service import Listener, sse_event

    lst = Listener(("x",), max_bytes=64 * 1024)
    lst.first = sse_event("put", {"path": "/", "data": "s" * 100_000})
    lst.queue.put_nowait(lst.first)
    ev = sse_event("put", {"path": "/k", "data": "v" * 1000})
    n = 0
    while not lst.overflowed:
        lst.offer(ev)
        n += 1
        assert lst.queued_bytes <= 64 * 1024
    assert n == 64 * 1024 // len(ev) + 1
    assert lst.queue.qsize() == 1
    last = lst.queue.get_nowait()
    assert last.startswith(b"event: cancel") and b"ABHSMC_STREAM_QUEUE_BYTES" in last


# --------------------------------------------------------------------------------------- paginated reads
def test_csv_pages_return_exactly_the_stored_rows(tmp_path):
    """2503 samples, 7 of them sharing one t_wall_s across a page boundary: pages of 1000 rows joined
    by their cursors are exactly the stored rows, in order, none repeated or missed."""
    srv = LiveServer(tmp_path, zenoh_enabled=False, ingest_rate_hz=0)
    try:
        t0 = time.time() - 100
        samples = [{"t": i * 0.01, "seq": i, "t_wall_s": t0 + (996 if 995 <= i <= 1001 else i) * 0.01}
                   for i in range(2503)]
        for i in range(0, len(samples), 500):
            r = srv.http.post("/api/robots/pg1/telemetry", json=samples[i:i + 500], headers=AUTH)
            assert r.status_code == 200, r.text
        stored = srv.parts.storage.query("SELECT seq FROM telemetry WHERE robot_id = 'pg1' ORDER BY t_wall_s, rowid")
        got, after, pages = [], None, []
        while True:
            params = {"fields": "seq", "limit": 1000, "start_s": t0 - 1}
            if after is not None:
                params["after"] = after
            r = srv.http.get("/api/robots/pg1/telemetry.csv", params=params)
            assert r.status_code == 200, r.text
            rows = list(csv.reader(io.StringIO(r.text)))
            assert rows[0] == ["t_wall_s", "seq"]
            pages.append((int(r.headers["x-rows"]), r.headers["x-truncated"]))
            assert len(rows) - 1 == int(r.headers["x-rows"])
            got += [int(x[1]) for x in rows[1:]]
            after = r.headers.get("x-next-cursor")
            if after is None:
                break
        assert pages == [(1000, "true"), (1000, "true"), (503, "false")]
        assert got == [s for (s,) in stored] and sorted(got) == list(range(2503))
        # the history read sees the same rows
        h = srv.http.get("/api/robots/pg1/telemetry", params={"fields": "seq", "start_s": t0 - 1,
                                                              "max_points": 100_000}).json()
        assert h["rows"] == 2503 and not h["truncated"] and sorted(h["series"]["seq"]["v"]) == list(range(2503))
    finally:
        srv.stop()


def test_csv_limit_over_the_maximum_and_a_bad_cursor_get_422(tmp_path):
    srv = LiveServer(tmp_path, zenoh_enabled=False)
    try:
        _ingest(srv, "pg2", 0, 3)
        r = srv.http.get("/api/robots/pg2/telemetry.csv", params={"limit": 1_000_001})
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"] == ["query", "limit"]
        assert "1000000" in r.json()["detail"][0]["msg"]
        r = srv.http.get("/api/robots/pg2/telemetry.csv", params={"after": "yesterday"})
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"] == ["query", "after"]
        assert "expected '<t_wall_s>:<row id>'" in r.json()["detail"][0]["msg"]
        r = srv.http.get("/api/robots/pg2/telemetry.csv", params={"limit": 2, "last_s": 3600})
        assert r.status_code == 200 and r.headers["x-rows"] == "2" and r.headers["x-truncated"] == "true"
    finally:
        srv.stop()


# ------------------------------------------------------------------------------------ slow headers
def _read_all(s: socket.socket, timeout_s: float) -> tuple[bytes, float]:
    """Everything until the server closes, and how long that took [s]."""
    t0 = time.monotonic()
    s.settimeout(timeout_s)
    data = b""
    while True:
        chunk = s.recv(4096)
        if not chunk:
            return data, time.monotonic() - t0
        data += chunk


def test_slow_header_connection_is_closed_while_a_normal_request_works(tmp_path):
    srv = LiveServer(tmp_path, header_timeout_s=0.5, zenoh_enabled=False)
    socks = []
    try:
        dribbler = socket.create_connection(("127.0.0.1", srv.port))
        silent = socket.create_connection(("127.0.0.1", srv.port))
        socks += [dribbler, silent]
        dribbler.sendall(b"GET /api/health HTTP/1.1\r\nHo")
        stop = threading.Event()

        def dribble():
            for ch in b"st: x\r\nX-Slow: ":
                if stop.wait(0.1):
                    return
                try:
                    dribbler.sendall(bytes([ch]))
                except OSError:
                    return

        th = threading.Thread(target=dribble, daemon=True)
        th.start()
        # meanwhile a normal request is answered
        assert srv.http.get("/api/health").json()["status"] == "ok"
        data, took = _read_all(dribbler, 10)
        stop.set()
        assert data.startswith(b"HTTP/1.1 408 Request Timeout\r\n"), data
        assert b"not complete within 0.5 s" in data
        assert took < 5
        data, _ = _read_all(silent, 10)
        assert data == b""  # nothing sent: closed without an answer
        # headers sent in two parts inside the time-out are served
        ok = socket.create_connection(("127.0.0.1", srv.port))
        socks.append(ok)
        ok.sendall(b"GET /api/health HTTP/1.1\r\n")
        time.sleep(0.2)  # the client's pause between the parts (what is tested), not a wait for the server
        ok.sendall(b"Host: localhost\r\nConnection: close\r\n\r\n")
        data, _ = _read_all(ok, 10)
        assert data.startswith(b"HTTP/1.1 200 ")
        # on a kept-alive connection, the next request's headers are timed from its first byte
        ka = socket.create_connection(("127.0.0.1", srv.port))
        socks.append(ka)
        ka.sendall(b"GET /api/health HTTP/1.1\r\nHost: localhost\r\n\r\n")
        ka.settimeout(5)
        first = b""
        while not (b"\r\n\r\n" in first and first.endswith(b"}")):  # the whole first response
            first += ka.recv(65536)
        assert first.startswith(b"HTTP/1.1 200 ")
        # the client idles (what is tested): longer than the header time-out, shorter than uvicorn's keep-alive
        time.sleep(0.8)
        ka.sendall(b"GET /api/health HTTP/1.1\r\nHo")
        data, took = _read_all(ka, 10)
        assert data.startswith(b"HTTP/1.1 408 ") and took < 5
    finally:
        for s in socks:
            s.close()
        srv.stop()


def test_shared_snapshot_plus_live_is_every_sample_once_for_each_subscriber(tmp_path):
    """Two clients subscribing within the sharing window get the same snapshot (built once); the
    samples that arrived after it was built reach each client live: snapshot + live is every sample
    exactly once, in order, for both."""
    srv = LiveServer(tmp_path, ws_telemetry_hz=0, ws_queue=100_000, zenoh_enabled=False)
    hub = srv.parts.hub
    n_total = 400
    stop = threading.Event()
    started = threading.Event()

    def publish():
        for i in range(n_total):
            hub.publish_telemetry("sh1", {"robot_id": "sh1", "seq": i, "t_robot_s": i * 0.005}, "http")
            if i == 100:
                started.set()
            if stop.wait(0.005):
                return

    try:
        _ingest(srv, "sh1", 10_000, 1)  # registers the robot (its stored sample is older than the ring's)
        th = threading.Thread(target=publish)
        th.start()
        started.wait(10)
        with connect(srv.ws_url, open_timeout=5, max_queue=None) as a, \
                connect(srv.ws_url, open_timeout=5, max_queue=None) as b:
            built = hub.snapshots_built
            a.send(json.dumps({"type": "subscribe", "robots": ["sh1"], "snapshot_s": 60}))
            # b subscribes once a's snapshot is built: well inside the one-second window
            wait_for(lambda: hub.snapshots_built > built, 10, "the first subscriber's snapshot")
            b.send(json.dumps({"type": "subscribe", "robots": ["sh1"], "snapshot_s": 60}))
            got = {}
            for name, ws in (("a", a), ("b", b)):
                msgs, deadline = [], time.monotonic() + 30
                while time.monotonic() < deadline:
                    m = json.loads(ws.recv(10))
                    msgs.append(m)
                    if m["type"] == "telemetry" and m["sample"]["seq"] == n_total - 1:
                        break
                got[name] = msgs
        th.join()
        texts = {}
        for name, msgs in got.items():
            snap = [m for m in msgs if m["type"] == "snapshot"][0]
            texts[name] = json.dumps(snap, sort_keys=True)
            seqs = [s["seq"] for s in snap["telemetry"] if s["seq"] < 10_000]
            seqs += [m["sample"]["seq"] for m in msgs if m["type"] == "telemetry"]
            assert seqs == list(range(n_total)), name
        assert texts["a"] == texts["b"]  # one snapshot, shared
        assert hub.snapshots_shared >= 1
    finally:
        stop.set()
        srv.stop()


def test_a_sample_in_the_catch_up_and_in_a_queued_fan_out_is_sent_once():
    """A shared snapshot's catch-up is read from the ring; the newest of those samples may still have their
    fan-out queued on the loop, delivered after the release: each must reach the client once."""
    import asyncio

    from backend.core.hub import Hub
    from backend.core.outbox import Client
    from backend.core.settings import Settings

    loop = asyncio.new_event_loop()
    try:
        hub = Hub(Settings(ws_telemetry_hz=0, zenoh_enabled=False), loop=loop)
        c = Client(hub, lambda text: None, 1)
        c.robots.add("r1")
        c.hold("r1")
        c.offer_telemetry("r1", 11, "t11", 0.0)  # fanned out while the snapshot was built: held
        c.release("r1", '{"type": "snapshot"}', 10, catch_up=[(11, "t11"), (12, "t12"), (13, "t13")])
        for n in (12, 13, 14):  # fan-outs queued before the release run after it
            c.offer_telemetry("r1", n, f"t{n}", 0.0)
        assert list(c.telemetry) == ["t11", "t12", "t13", "t14"]
    finally:
        loop.close()
