"""Floods hold within their bounds: every test fills a bound exactly and checks what happens past it.

The zenoh writer's queue in bytes, the budget of heavy reads (history, CSV, MCAP), the telemetry rings
of robots that stopped, the robots one ingest token may create, the body time-out, the token checked
before the body, the connections per client address, and the quota of websockets that have not yet
authenticated and subscribed. None of them asserts a duration: each asserts a count or an answer.
The memory these bounds give is measured in bench/bench_security.py.
"""

from __future__ import annotations

import json
import socket
import time

import pytest
from service_support import CONTROL, INGEST, LiveServer
from support import wait_for
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from backend.core.budget import ReadBudget
from backend.core.hub import Hub
from backend.core.settings import Settings
from backend.core.storage import SqliteStorage
from backend.core.writer import DELAY_BOUND_FROM_BYTES, ITEM_BYTES, SAMPLE_BYTES, BatchWriter

AUTH = {"Authorization": f"Bearer {INGEST}"}


def _sample(rid: str, i: int) -> dict:
    return {"robot_id": rid, "t_robot_s": i * 0.01, "t_wall_s": 1e9 + i, "seq": i}


# ------------------------------------------------------------------------------------------ the writer
def test_writer_queue_never_holds_more_than_its_bytes_and_counts_what_it_drops(tmp_path):
    storage = SqliteStorage(tmp_path / "w.sqlite3")
    per_item = ITEM_BYTES + 100 * SAMPLE_BYTES
    bound = 7 * per_item + per_item // 2  # room for 7 items of 100 samples, not 8
    w = BatchWriter(storage, max_batch=1000, max_queue_bytes=bound)  # not started: nothing drains
    accepted = [w.put_telemetry_many([("f", _sample("f", 100 * k + i)) for i in range(100)], "zenoh", 1e9)
                for k in range(20)]
    assert accepted == [True] * 7 + [False] * 13
    st = w.stats()
    assert st["queued_bytes"] == 7 * per_item <= bound
    assert (st["dropped_items"], st["dropped_telemetry"], st["enqueued_telemetry"]) == (13, 1300, 700)
    w.start()
    try:
        assert w.flush(10)
        assert storage.count_telemetry() == 700 == w.stats()["committed_telemetry"]
        assert w.stats()["queued_bytes"] == 0  # drained: new puts are admitted again
        assert w.put_telemetry("f", _sample("f", 5000), "zenoh")
        assert w.flush(10) and storage.count_telemetry() == 701
    finally:
        w.stop()
        storage.close()


def test_writer_drops_while_the_queue_head_waited_longer_than_its_delay(tmp_path):
    storage = SqliteStorage(tmp_path / "w.sqlite3")
    w = BatchWriter(storage, max_queue_delay_s=0.5)  # not started: the head of the queue only ages
    try:
        many = [("d", _sample("d", i)) for i in range(1 + DELAY_BOUND_FROM_BYTES // SAMPLE_BYTES)]
        assert w.put_telemetry("d", _sample("d", -1), "zenoh")
        w._taken_t -= 0.6  # the head has now waited 0.6 s, but the queue is small: still admitted
        assert w.put_telemetry_many(many, "zenoh", 1e9)
        assert not w.put_telemetry("d", _sample("d", 10**6), "zenoh")  # now it holds over 1 MiB
        assert w.stats()["dropped_telemetry"] == 1
        w.start()
        assert w.flush(10) and storage.count_telemetry() == 1 + len(many)
        assert w.put_telemetry("d", _sample("d", 10**6), "zenoh")  # drained: a new head, fresh again
    finally:
        w.stop()
        storage.close()


def test_http_batches_wait_for_the_writer_instead_of_being_dropped(tmp_path):
    """A full queue drops best-effort zenoh puts, never an HTTP batch (its client waits for the commit)."""
    from backend.core.storage import WriteBatch

    storage = SqliteStorage(tmp_path / "w.sqlite3")
    w = BatchWriter(storage, max_queue_bytes=ITEM_BYTES + SAMPLE_BYTES)
    w.start()
    try:
        w._started = True
        batch = WriteBatch()
        for i in range(50):
            batch.telemetry.append(("http", 1e9, _sample("h", i)))
        batch.touch("h", "real", "http", 1e9)
        w.submit(batch).result(10)
        assert storage.count_telemetry() == 50 and w.stats()["dropped_telemetry"] == 0
    finally:
        w.stop()
        storage.close()


# ------------------------------------------------------------------------------------- the read budget
def test_read_budget_counts_reads_and_bytes_and_gives_back_once():
    from fastapi import HTTPException

    b = ReadBudget(max_reads=2, max_bytes=100)
    t1 = b.take(60, "history read")
    with pytest.raises(HTTPException) as info:  # 60 + 50 > 100 while one runs
        b.take(50, "history read")
    assert info.value.status_code == 503 and info.value.headers["Retry-After"] == "2"
    assert "ABHSMC_HEAVY_READ_BYTES" in info.value.detail
    t2 = b.take(40, "CSV export")
    with pytest.raises(HTTPException) as info:
        b.take(0, "CSV export")
    assert "ABHSMC_MAX_HEAVY_READS" in info.value.detail
    t1.release()
    t1.release()  # once only
    assert b.stats() == {"running": 1, "bytes": 40, "max_reads": 2, "max_bytes": 100, "admitted": 2,
                         "refused": 2}
    t2.release()
    big = b.take(1000, "history read")  # alone, a read over the budget is still served
    big.release()
    assert b.stats()["running"] == 0 and b.stats()["bytes"] == 0


def test_past_the_read_budget_reads_get_503_and_ingest_is_still_served(tmp_path):
    srv = LiveServer(tmp_path, max_heavy_reads=1, ingest_rate_hz=0, ingest_token_rate_hz=0, zenoh_enabled=False)
    try:
        r = srv.http.post("/api/robots/b1/telemetry", json=[{"t": i * 0.01, "v": 0.1} for i in range(100)],
                          headers=AUTH)
        assert r.status_code == 200
        held = srv.app.state.reads.take(0, "test")  # the one slot, held as a stalled download would
        for path in ("/api/robots/b1/telemetry.csv", "/api/robots/b1/telemetry?last_s=3600",
                     "/api/robots/b1/export.mcap"):
            r = srv.http.get(path)
            assert r.status_code == 503, (path, r.text)
            assert r.headers["Retry-After"] == "2" and "ABHSMC_MAX_HEAVY_READS" in r.json()["detail"]
        r = srv.http.post("/api/robots/b1/telemetry", json={"t": 5.0, "v": 0.2}, headers=AUTH)
        assert r.status_code == 200  # ingest takes no lease
        held.release()
        r = srv.http.get("/api/robots/b1/telemetry.csv")
        assert r.status_code == 200 and r.headers["X-Rows"] == "101"
        r = srv.http.get("/api/robots/b1/export.mcap")
        assert r.status_code == 200 and r.content[:8] == b"\x89MCAP0\r\n"
        # the streamed exports gave their leases back once sent
        wait_for(lambda: srv.http.get("/api/stats").json()["heavy_reads"]["running"] == 0, 10, "leases back")
        assert srv.http.get("/api/stats").json()["heavy_reads"]["refused"] == 3
        # clients that read the status line and leave a download larger than the sockets' buffers: each
        # lease comes back (no garbage collection needed), so the one slot serves them all in turn
        import gc

        for k in range(20):  # 40,000 rows more: megabytes of CSV and MCAP
            r = srv.http.post("/api/robots/b1/telemetry", json=[{"t": 10 + k * 20 + i * 0.01, "v": 0.1, "x": 1.0}
                                                                 for i in range(2000)], headers=AUTH)
            assert r.status_code == 200

        gc.disable()
        try:
            for path in ("/api/robots/b1/export.mcap", "/api/robots/b1/telemetry.csv") * 3:
                s = _raw(srv.port)
                s.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n\r\n".encode())
                assert s.recv(12) == b"HTTP/1.1 200"
                s.close()
                wait_for(lambda: srv.http.get("/api/stats").json()["heavy_reads"]["running"] == 0, 10,
                         "the lease of a download whose client left")
        finally:
            gc.enable()
    finally:
        srv.stop()


# ------------------------------------------------------------------------------ rings and robot count
def test_rings_of_robots_that_stopped_are_emptied_and_keep_their_sequence():
    hub = Hub(Settings(ws_ring_s=10.0, zenoh_enabled=False))
    t0 = time.time()  # the rings are also trimmed on publish, against the clock
    hub._pruned_at = float("inf")  # no sweep on publish here: the test calls it
    for rid in ("gone", "live"):
        hub.publish_telemetry_many([(rid, {"t_wall_s": t0 + i * 0.01, "t_robot_s": i * 0.01}) for i in range(500)])
    hub.publish_telemetry_many([("live", {"t_wall_s": t0 + 20.0, "t_robot_s": 20.0})])
    assert hub.ring_samples() == 1001
    assert hub.prune_rings(now=t0 + 25.0) == 1000  # everything older than 10 s, the idle robot's too
    assert hub.ring_samples() == 1
    assert hub.recent_telemetry("gone", 0.0) == ([], 500)  # empty, its sequence kept for catch-ups
    assert hub.stats()["ring_samples_pruned"] == 1000


def test_rings_together_keep_at_most_their_total_in_equal_shares():
    hub = Hub(Settings(ws_ring_s=3600.0, zenoh_enabled=False))
    hub.MAX_RING_SAMPLES = 1000
    hub._pruned_at = float("inf")
    t0 = time.time()
    for k in range(8):
        hub.publish_telemetry_many([(f"r{k}", {"t_wall_s": t0 + i * 1e-3, "t_robot_s": i * 1e-3}) for i in range(400)])
    hub.publish_telemetry_many([("small", {"t_wall_s": t0, "t_robot_s": 0.0})])
    assert hub.ring_samples() == 3201
    assert hub.prune_rings(now=t0 + 1.0) == 3201 - (8 * 111 + 1)  # nine rings, a share of 111 each
    samples, n = hub.recent_telemetry("r3", 0.0)
    assert n == 400 and [d["t_robot_s"] for d in samples] == [i * 1e-3 for i in range(289, 400)]  # the newest kept


def test_one_ingest_token_creates_at_most_max_robots_per_token(tmp_path):
    srv = LiveServer(tmp_path, max_robots_per_token=2, zenoh_enabled=False)
    try:
        for rid in ("c1", "c2"):
            assert srv.http.post(f"/api/robots/{rid}/telemetry", json={"t": 1.0}, headers=AUTH).status_code == 200
        r = srv.http.post("/api/robots/c3/telemetry", json={"t": 1.0}, headers=AUTH)
        assert r.status_code == 409, r.text
        body = r.json()
        assert body["limit"] == "robots" and body["max_robots"] == 2 and "ABHSMC_MAX_ROBOTS_PER_TOKEN" in body["detail"]
        r = srv.http.put("/robots/c4/telemetry/a.json", json={"t": 1.0}, headers=AUTH)  # Firebase ingest
        assert r.status_code == 409, r.text
        # a map of a new robot creates that robot as its telemetry would: refused the same way
        grid = {"info": {"resolution": 0.05, "width": 2, "height": 2, "origin": {"x": 0.0, "y": 0.0, "theta": 0.0}},
                "data": [0, 0, 0, 100]}
        r = srv.http.put("/api/robots/c5/map", json=grid, headers=AUTH)
        assert r.status_code == 409 and r.json()["limit"] == "robots", r.text
        assert srv.http.put("/api/robots/c1/map", json=grid, headers=AUTH).status_code == 200  # a known robot's
        assert srv.http.post("/api/robots/c1/telemetry", json={"t": 2.0}, headers=AUTH).status_code == 200
        ids = {x["robot_id"] for x in srv.http.get("/api/robots").json()["robots"]}
        assert ids == {"c1", "c2"}
    finally:
        srv.stop()


# ------------------------------------------------------------------------------------ slow bodies
def _raw(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    return s


def _read_response(s: socket.socket) -> bytes:
    data = b""
    while True:
        try:
            chunk = s.recv(65536)
        except (ConnectionResetError, TimeoutError):
            break
        if not chunk:
            break
        data += chunk
    return data


def test_a_command_without_token_is_refused_before_its_body_is_sent(tmp_path):
    srv = LiveServer(tmp_path, zenoh_enabled=False)
    try:
        s = _raw(srv.port)
        s.sendall(f"POST /api/robots/r1/goal HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n"
                  "Content-Type: application/json\r\nContent-Length: 1000000\r\n\r\n".encode())
        s.settimeout(5)  # not one byte of the body is sent: the answer comes anyway
        head = _read_response(s)  # answered, then closed: the unread body cannot be skipped
        assert head.startswith(b"HTTP/1.1 401"), head
        assert b"missing control token" in head
        s.close()
        # with the token the route is reached (and waits for its body)
        s = _raw(srv.port)
        body = json.dumps({"x_m": 1.0, "y_m": 2.0}).encode()
        s.sendall(f"POST /api/robots/r1/goal HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\nAuthorization: Bearer {CONTROL}\r\n"
                  f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n".encode() + body)
        assert s.recv(65536).startswith(b"HTTP/1.1 404")  # unknown robot: past the token and the body
        s.close()
    finally:
        srv.stop()


def test_a_body_not_sent_within_the_body_timeout_gets_408_and_is_closed(tmp_path):
    srv = LiveServer(tmp_path, body_timeout_s=0.5, zenoh_enabled=False)
    try:
        s = _raw(srv.port)
        s.sendall(f"POST /api/robots/r1/goal HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\nAuthorization: Bearer {CONTROL}\r\n"
                  "Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n{\"x".encode())
        data = _read_response(s)
        assert data.startswith(b"HTTP/1.1 408"), data
        assert b"request body not complete within 0.5 s" in data
        s.close()
    finally:
        srv.stop()


def test_connections_per_client_address_are_capped(tmp_path):
    srv = LiveServer(tmp_path, max_connections_per_client=3, zenoh_enabled=False)
    held = []
    try:
        for _ in range(3):
            s = _raw(srv.port)
            s.sendall(f"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n\r\n".encode())
            assert s.recv(65536).startswith(b"HTTP/1.1 200")  # kept alive, open
            held.append(s)
        s = _raw(srv.port)
        data = _read_response(s)
        assert data.startswith(b"HTTP/1.1 503"), data
        assert b"3 connections are open from 127.0.0.1, the limit is 3" in data
        s.close()
        held.pop().close()

        def admitted() -> bool:
            c = _raw(srv.port)
            c.sendall(f"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\nConnection: close\r\n\r\n".encode())
            ok = _read_response(c).startswith(b"HTTP/1.1 200")
            c.close()
            return ok

        wait_for(admitted, 10, "a connection to be admitted after one closed")
    finally:
        for s in held:
            s.close()
        srv.stop()


# ------------------------------------------------------------------------------------ websockets
def test_sockets_that_never_authenticate_give_way_to_a_viewer(tmp_path):
    """With the waiting quota full of silent sockets, a viewer still gets in; the oldest silent socket
    gives way (1013, with the reason); the cap of subscribed sockets does not count waiting ones."""
    viewer = "viewer-secret"
    srv = LiveServer(tmp_path, viewer_token=viewer, ws_unauthenticated=3, max_websockets=2,
                     ws_unauthenticated_timeout_s=60, zenoh_enabled=False)
    silent = []
    try:
        for _ in range(3):
            silent.append(connect(srv.ws_url, open_timeout=5))
        wait_for(lambda: srv.http.get("/api/stats", headers={"Authorization": f"Bearer {viewer}"}).json()["hub"]
                 ["sockets_unauthenticated"] == 3, 10, "three waiting sockets")
        viewers = []
        for k in range(2):  # two viewers, each one past a full quota
            v = connect(srv.ws_url, open_timeout=5)
            viewers.append(v)
            v.send(json.dumps({"type": "auth", "token": viewer}))
            assert json.loads(v.recv(5))["type"] == "hello"
            v.send(json.dumps({"type": "subscribe", "robots": ["*"]}))
            assert json.loads(v.recv(5))["type"] == "subscribed"
            with pytest.raises(ConnectionClosed) as info:
                silent[k].recv(5)
            assert info.value.rcvd.code == 1013 and "gave way to a newer connection" in info.value.rcvd.reason
            silent.append(connect(srv.ws_url, open_timeout=5))  # the quota full again
        # the two subscribed viewers fill max_websockets=2 although three more sockets wait
        with connect(srv.ws_url, open_timeout=5) as late, pytest.raises(ConnectionClosed) as info:
            late.recv(5)
        assert info.value.rcvd.code == 1013 and "ABHSMC_MAX_WEBSOCKETS" in info.value.rcvd.reason
        for v in viewers:
            v.close()
    finally:
        for s in silent:
            s.close()
        srv.stop()


def test_a_socket_that_does_not_subscribe_in_time_is_closed(tmp_path):
    srv = LiveServer(tmp_path, ws_unauthenticated_timeout_s=0.5, zenoh_enabled=False)
    try:
        with connect(srv.ws_url, open_timeout=5) as ws:
            assert json.loads(ws.recv(5))["type"] == "hello"
            with pytest.raises(ConnectionClosed) as info:
                while True:
                    ws.recv(5)
            assert info.value.rcvd.code == 1008 and "no subscribe within 0.5 s" in info.value.rcvd.reason
        with connect(srv.ws_url, open_timeout=5) as ws:  # one that subscribes stays
            ws.recv(5)
            ws.send(json.dumps({"type": "subscribe", "robots": ["*"]}))
            assert json.loads(ws.recv(5))["type"] == "subscribed"
            time.sleep(1.0)  # past the time-out: a subscribed socket is no longer timed
            ws.send(json.dumps({"type": "ping", "id": 7}))
            while (msg := json.loads(ws.recv(5)))["type"] != "pong":
                pass
            assert msg["id"] == 7
    finally:
        srv.stop()


@pytest.mark.parametrize("path, token", [("/api/robots/cut1/telemetry", INGEST), ("/robots/cut1/state.json", INGEST),
                                         ("/api/robots/cut1/map", INGEST)])
def test_a_body_cut_short_is_logged_in_no_traceback_and_stores_nothing(tmp_path, caplog, path, token):
    """A client that sends part of a body and leaves, one whose body the time-out ends, and one whose chunk
    size is malformed: no 'Exception in ASGI application' with its traceback in the log, nothing stored."""
    import logging

    srv = LiveServer(tmp_path, body_timeout_s=0.5, zenoh_enabled=False)
    caplog.set_level(logging.WARNING)
    uvicorn_log = logging.getLogger("uvicorn.error")  # uvicorn's loggers do not propagate to the root
    uvicorn_log.addHandler(caplog.handler)
    head = (f"{'PUT' if path.endswith(('.json', '/map')) else 'POST'} {path} HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n"
            f"Authorization: Bearer {token}\r\n")
    try:
        s = _raw(srv.port)  # part of the body, then gone
        s.sendall((head + "Content-Length: 100\r\n\r\n{\"t\": 1").encode())
        time.sleep(0.1)
        s.close()
        s = _raw(srv.port)  # part of the body, then the body time-out
        s.sendall((head + "Content-Length: 100\r\n\r\n[").encode())
        assert _read_response(s).startswith(b"HTTP/1.1 408")
        s.close()
        s = _raw(srv.port)  # a malformed chunk size
        s.sendall((head + "Transfer-Encoding: chunked\r\n\r\n-1\r\n").encode())
        _read_response(s)
        s.close()
        wait_for(lambda: srv.http.get("/api/health").status_code == 200, 5, "health")
        assert srv.http.get("/api/robots/cut1/telemetry", headers=AUTH).status_code == 404  # nothing stored
    finally:
        srv.stop()
        uvicorn_log.removeHandler(caplog.handler)
    bad = [r for r in caplog.records if r.levelno >= logging.ERROR or r.exc_info]
    assert not bad, [(r.name, r.getMessage()) for r in bad]


def test_a_ping_flood_from_a_client_that_never_reads_holds_a_bounded_buffer(tmp_path):
    """Every ping is answered with a pong; a client that sends pings and never reads once grew the service
    by 15 MB/s. Once WS_PONG_BUFFER_BYTES of pongs wait, the service stops reading that socket until they
    drain: the client's sends block instead."""
    import base64
    import os
    import struct

    from backend.http11 import WS_PONG_BUFFER_BYTES

    srv = LiveServer(tmp_path, zenoh_enabled=False)
    s = _raw(srv.port)
    try:
        key = base64.b64encode(os.urandom(16)).decode()
        s.sendall(f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += s.recv(4096)
        assert head.startswith(b"HTTP/1.1 101"), head
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # and never read again
        payload = b"p" * 125
        mask = b"\x01\x02\x03\x04"
        frame = struct.pack("!BB", 0x89, 0x80 | len(payload)) + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        s.settimeout(0.2)
        sent = 0
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            try:
                sent += s.send(frame * 200)
            except (TimeoutError, BlockingIOError):
                pass  # the service stopped reading: the flood is held back here
        conns = [c for c in srv.server.server_state.connections if hasattr(c, "handle_ping")]  # the websocket
        assert len(conns) == 1
        held = conns[0].transport.get_write_buffer_size()
        # each ping read gets a pong of about its size, and one read takes at most 256 KiB (asyncio's
        # read size) before the pause: the bound plus one read, where the client pushed many times more
        assert held <= WS_PONG_BUFFER_BYTES + 256 * 1024, (held, sent)
        assert sent > 4 * WS_PONG_BUFFER_BYTES, sent
        assert srv.http.get("/api/health").status_code == 200
    finally:
        s.close()
        srv.stop()
