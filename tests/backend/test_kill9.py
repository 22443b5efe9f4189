"""kill -9 of a real ``abhsmc serve`` while it streams: no acknowledged sample is lost, the pages after
the restart are exactly the stored rows.

The service is killed while it holds everything the limits are about at once: a CSV export streamed
from an open database cursor that its client stopped reading (a read transaction held on its own
connection), a never-reading websocket subscribed to every robot, a never-reading Firebase event
stream, and HTTP ingest on keep-alive connections recording every 2xx. After a restart on the same
data directory the file is intact, every acknowledged sample is stored, and the cursor-paginated CSV
export returns each stored row exactly once.
"""

from __future__ import annotations

import base64
import csv
import io
import os
import signal
import socket
import sqlite3
import threading
import time

import httpx
import pytest
from support import free_port, terminate, wait_for
from test_durability import TOKEN, _start

AUTH = {"Authorization": f"Bearer {TOKEN}"}
ROBOT = "k9"


def _post(c: httpx.Client, seqs: list[int]) -> httpx.Response:
    body = [{"t": s * 0.001, "seq": s, "v": 0.25, "w": 0.5, "x": 1.0, "y": 2.0} for s in seqs]
    return c.post(f"/api/robots/{ROBOT}/telemetry", json=body)


def _never_reading(port: int, request: bytes) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.settimeout(10)
    s.connect(("127.0.0.1", port))
    s.sendall(request)
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = s.recv(1)
        assert chunk, "closed before answering"
        head += chunk
    assert head.startswith((b"HTTP/1.1 101", b"HTTP/1.1 200")), head
    return s


def _writer(port: int, stop: threading.Event, acked: list, errors: list, w: int) -> None:
    n = 0
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=5, headers=AUTH) as c:
        while not stop.is_set():
            seqs = [1_000_000 * (w + 1) + n + i for i in range(1 + n % 4)]
            try:
                r = _post(c, seqs)
            except httpx.HTTPError:
                if stop.is_set():
                    return
                time.sleep(0.01)
                continue
            n += len(seqs)
            if r.status_code == 200:
                acked.extend(seqs)
            else:
                errors.append(f"writer {w}: unexpected {r.status_code} {r.text[:200]}")
                return


def _pages(port: int, limit: int) -> tuple[list[int], list[int]]:
    """Every stored seq of the robot through the CSV pages, and each page's X-Rows."""
    seqs, sizes, after = [], [], None
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30, headers=AUTH) as c:
        while True:
            params = {"fields": "seq", "limit": limit, "start_s": 0}
            if after is not None:
                params["after"] = after
            r = c.get(f"/api/robots/{ROBOT}/telemetry.csv", params=params)
            assert r.status_code == 200, r.text
            rows = list(csv.reader(io.StringIO(r.text)))[1:]
            assert len(rows) == int(r.headers["x-rows"])
            sizes.append(len(rows))
            seqs += [int(x[1]) for x in rows]
            after = r.headers.get("x-next-cursor")
            if after is None:
                return seqs, sizes


@pytest.mark.slow
def test_kill9_while_streaming_loses_no_acknowledged_sample(tmp_path):
    port = free_port()
    proc = _start(tmp_path, port)
    acked: list[int] = []
    errors: list[str] = []
    stop = threading.Event()
    held: list = []
    threads: list[threading.Thread] = []
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30, headers=AUTH) as c:
            for k in range(0, 20_000, 1000):  # a history long enough that its export is still streaming
                seqs = list(range(k, k + 1000))
                r = _post(c, seqs)
                assert r.status_code == 200, r.text
                acked.extend(seqs)
        export_client = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30, headers=AUTH)
        held.append(export_client)
        export = export_client.stream("GET", f"/api/robots/{ROBOT}/telemetry.csv", params={"start_s": 0})
        resp = export.__enter__()
        assert resp.status_code == 200 and int(resp.headers["x-rows"]) == 20_000
        first = next(resp.iter_raw(4096))  # then stop reading: the server's cursor stays open
        assert first.startswith(b"t_wall_s,")
        key = base64.b64encode(os.urandom(16)).decode()
        held.append(_never_reading(port, (
            f"GET /ws HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode()))
        held.append(_never_reading(port, f"GET /.json?auth={TOKEN} HTTP/1.1\r\nHost: localhost\r\n"
                                         "Accept: text/event-stream\r\n\r\n".encode()))
        base = len(acked)
        threads = [threading.Thread(target=_writer, args=(port, stop, acked, errors, w), daemon=True)
                   for w in range(3)]
        for t in threads:
            t.start()
        wait_for(lambda: len(acked) >= base + 600 or errors, 30, "live ingest to build up")
        os.kill(proc.pid, signal.SIGKILL)  # mid-stream: nothing gets flushed or closed
        proc.wait(10)
    finally:
        stop.set()
        for t in threads:
            t.join(10)
        for h in held:
            h.close()
        if proc.poll() is None:
            proc.kill()
    assert not errors, errors
    assert len(acked) > 20_600

    proc = _start(tmp_path, port)  # restart on the same data directory
    try:
        db = sqlite3.connect(tmp_path / "abhsmc.sqlite3")
        try:
            assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
            stored = [r[0] for r in db.execute("SELECT seq FROM telemetry WHERE robot_id = ?", (ROBOT,))]
        finally:
            db.close()
        lost = set(acked) - set(stored)
        assert not lost, f"{len(lost)} acknowledged samples lost, e.g. {sorted(lost)[:5]}"
        seqs, sizes = _pages(port, 7000)
        assert sorted(seqs) == sorted(stored) and len(seqs) == len(set(seqs))
        assert sizes[:-1] == [7000] * (len(sizes) - 1) and 0 < sizes[-1] <= 7000
    finally:
        terminate(proc)
