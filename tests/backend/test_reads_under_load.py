"""Heavy reads never hold what others need: a download whose client stopped reading gives its read slot
back after the send time-out, and ``/api/health`` answers while reads fill the worker threads and the
storage's write lock is held. Each test asserts answers and counts, none a duration."""

from __future__ import annotations

import asyncio
import random
import socket
import threading

import httpx
import pytest
from service_support import INGEST, LiveServer
from support import wait_for

AUTH = {"Authorization": f"Bearer {INGEST}"}
ROWS = 40_000  # several MB of CSV or MCAP: more than the sockets' buffers hold


def _fill(srv: LiveServer, rid: str) -> None:
    r = srv.http.post(f"/api/robots/{rid}/telemetry", json={"t": 0.0, "v": 0.1}, headers=AUTH)
    assert r.status_code == 200
    rng = random.Random(7)  # random values: a recording that compression cannot shrink below the buffers
    samples = [{"t_robot_s": 1.0 + i * 0.01, "t_wall_s": 1.7e9 + i * 0.01, "seq": i, "x_m": rng.random(),
                "y_m": rng.random(), "theta_rad": rng.random(), "v_mps": rng.random(), "omega_radps": rng.random(),
                "e_x_m": rng.random(), "e_y_m": rng.random(), "controller_id": "abhsmc", "nav_state": "following"}
               for i in range(ROWS)]
    srv.parts.storage.insert_telemetry(rid, samples, "http")


def _running(srv: LiveServer) -> int:
    return srv.http.get("/api/stats").json()["heavy_reads"]["running"]


@pytest.mark.parametrize("path", ["/api/robots/s1/telemetry.csv", "/api/robots/s1/export.mcap"])
def test_a_download_whose_client_stops_reading_gives_its_slot_back(tmp_path, path):
    srv = LiveServer(tmp_path, max_heavy_reads=1, export_send_timeout_s=0.5, ingest_rate_hz=0,
                     ingest_token_rate_hz=0, zenoh_enabled=False)
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        _fill(srv, "s1")
        full = srv.http.get(path)
        assert full.status_code == 200
        assert len(full.content) > 2_000_000
        wait_for(lambda: _running(srv) == 0, 10, "the lease of the complete download")
        # a client with a tiny receive buffer that reads the status line and then nothing, socket open
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.settimeout(10)
        s.connect(("127.0.0.1", srv.port))
        s.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n\r\n".encode())
        assert s.recv(12) == b"HTTP/1.1 200"
        assert _running(srv) == 1  # the stalled download holds the one slot ...
        # ... until it took nothing for the send time-out: then the slot is free for the next download
        wait_for(lambda: _running(srv) == 0, 20, "the slot of the stalled download")
        again = srv.http.get(path)
        assert again.status_code == 200 and again.content == full.content
        # the stalled connection was closed by the service, with the file cut short
        got = b""
        while True:
            part = s.recv(1 << 16)
            if not part:
                break
            got += part
        assert 0 < len(got) < len(full.content)
        assert not got.endswith(b"0\r\n\r\n")  # no last chunk: the client can tell the file is incomplete
    finally:
        s.close()
        srv.stop()


def test_a_slow_but_steady_reader_gets_the_whole_download(tmp_path):
    srv = LiveServer(tmp_path, max_heavy_reads=1, export_send_timeout_s=2.0, ingest_rate_hz=0,
                     ingest_token_rate_hz=0, zenoh_enabled=False)
    try:
        _fill(srv, "s2")
        full = srv.http.get("/api/robots/s2/telemetry.csv").content
        got = b""
        with httpx.Client(timeout=30) as c, c.stream("GET", f"{srv.url}/api/robots/s2/telemetry.csv") as r:
            for part in r.iter_bytes(1 << 16):
                got += part
                threading.Event().wait(0.002)  # a pause per 64 KiB, far below the send time-out
        assert got == full
    finally:
        srv.stop()


def test_health_answers_while_reads_fill_the_worker_threads_and_the_write_lock_is_held(tmp_path):
    srv = LiveServer(tmp_path, ingest_rate_hz=0, ingest_token_rate_hz=0, zenoh_enabled=False)
    gate = threading.Event()
    inside: list[int] = []
    storage = srv.parts.storage
    page = storage.telemetry_page

    def blocked_page(*a, **k):  # a history read that holds its worker thread until the test lets go
        inside.append(1)
        gate.wait(30)
        return page(*a, **k)

    async def pool(tokens: int) -> int:
        import anyio.to_thread

        limiter = anyio.to_thread.current_default_thread_limiter()
        old = limiter.total_tokens
        limiter.total_tokens = tokens
        return old

    loop = srv.parts.hub.loop
    _fill(srv, "h1")
    old = asyncio.run_coroutine_threadsafe(pool(2), loop).result(10)
    storage.telemetry_page = blocked_page
    readers = [threading.Thread(target=httpx.get, args=(f"{srv.url}/api/robots/h1/telemetry.csv",),
                                kwargs={"timeout": 60}) for _ in range(2)]
    try:
        for t in readers:
            t.start()
        wait_for(lambda: len(inside) == 2, 20, "two reads holding both worker threads")
        # a route served from a worker thread waits now (the pool is full) ...
        with pytest.raises(httpx.ReadTimeout):
            httpx.get(f"{srv.url}/api/robots", timeout=1.0)
        # ... health does not: it is answered from memory on the event loop, also while the writer's lock
        # is held (as during a long commit)
        with storage._lock:
            for _ in range(5):
                r = httpx.get(f"{srv.url}/api/health", timeout=10)
                assert r.status_code == 200 and r.json()["status"] == "ok"
    finally:
        gate.set()
        for t in readers:
            t.join(60)
        storage.telemetry_page = page
        asyncio.run_coroutine_threadsafe(pool(old), loop).result(10)
        srv.stop()
