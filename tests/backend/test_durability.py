"""Durability: SIGKILL the real server during HTTP ingest, restart it, every acknowledged write is there.

The server is a separate process (``abhsmc serve``: the real app over ``backend.http11``, SQLite WAL
file in a temporary data directory).  Three kinds of writers run concurrently on keep-alive connections:
ESP32 ingest posts (single samples and batches), Firebase pushes under ``robots/<id>/telemetry``
(each also a telemetry sample), and plain Firebase PUTs.  Each records what got a 2xx.  The server
is killed with SIGKILL while they run; after a restart on the same data directory every
acknowledged sample must be in the telemetry table and every acknowledged Firebase value must be
readable through the REST API.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
from support import free_port, terminate, wait_for

TOKEN = "durability-token"
REPO = Path(__file__).resolve().parents[2]


def _start(data_dir: Path, port: int) -> subprocess.Popen:
    env = {**os.environ, "ABHSMC_INGEST_TOKEN": TOKEN, "ABHSMC_CONTROL_TOKEN": "control",
           "ABHSMC_ZENOH_ENABLED": "false", "ABHSMC_INGEST_RATE_HZ": "0", "ABHSMC_INGEST_TOKEN_RATE_HZ": "0",
           "ABHSMC_RETENTION_DAYS": "0"}
    proc = subprocess.Popen([sys.executable, "-m", "abhsmc.cli", "serve", "--host", "127.0.0.1", "--port", str(port),
                             "--data-dir", str(data_dir)], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    def up() -> bool:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited: {proc.stderr.read().decode(errors='replace')}")
        try:
            return httpx.get(f"http://127.0.0.1:{port}/probe.json", timeout=0.5).status_code == 200
        except httpx.HTTPError:
            return False

    try:
        wait_for(up, 30, "the server to answer", interval_s=0.05)
    except AssertionError:
        proc.kill()
        raise
    return proc


def _writer(kind: str, port: int, stop: threading.Event, acked: list, writer: int, errors: list) -> None:
    base = f"http://127.0.0.1:{port}"
    n = 0
    with httpx.Client(base_url=base, timeout=5, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        while not stop.is_set():
            try:
                if kind == "ingest":
                    seqs = [writer * 1_000_000 + n + i for i in range(1 + n % 3)]  # 1..3 samples per request
                    body = [{"t": s * 0.001, "seq": s, "v": 0.1} for s in seqs]
                    r = c.post("/api/robots/dur-http/telemetry", json=body if len(body) > 1 else body[0])
                    n += len(seqs)
                elif kind == "push":
                    seqs = [writer * 1_000_000 + n]
                    r = c.post("/robots/dur-fb/telemetry.json", params={"auth": TOKEN},
                               json={"t": n * 0.001, "seq": seqs[0], "w": 0.2})
                    n += 1
                else:
                    seqs = [n]
                    r = c.put(f"/acked/w{writer}/k{n}.json", params={"auth": TOKEN}, json={"n": n})
                    n += 1
            except httpx.HTTPError:
                if stop.is_set():
                    return
                time.sleep(0.01)  # server gone: keep trying until told to stop (nothing acknowledged)
                continue
            if 200 <= r.status_code < 300:
                acked.extend((kind, writer, s) for s in seqs)
            else:  # an exception raised here would end the thread without failing the test
                errors.append(f"{kind} writer {writer}: unexpected {r.status_code} {r.text}")
                return


@pytest.mark.slow
def test_sigkill_during_ingest_loses_nothing_acknowledged(tmp_path):
    port = free_port()
    proc = _start(tmp_path, port)
    acked: list = []
    errors: list = []
    stop = threading.Event()
    threads = [threading.Thread(target=_writer, args=(kind, port, stop, acked, w, errors), daemon=True)
               for w, kind in enumerate(["ingest", "ingest", "push", "push", "put", "put"])]
    try:
        for t in threads:
            t.start()
        deadline = time.monotonic() + 20
        while len(acked) < 600 and time.monotonic() < deadline:  # let real load build up
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)  # mid-ingest, no chance to flush anything
        proc.wait(10)
        time.sleep(0.3)
    finally:
        stop.set()
        for t in threads:
            t.join(10)
        if proc.poll() is None:
            proc.kill()
    assert not errors, errors
    kinds = {k for k, _, _ in acked}
    assert kinds == {"ingest", "push", "put"}, f"not every writer got acknowledgements: {kinds}"

    proc = _start(tmp_path, port)  # restart on the same data directory
    try:
        db = sqlite3.connect(tmp_path / "abhsmc.sqlite3")
        try:
            assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
            stored_http = {r[0] for r in db.execute("SELECT seq FROM telemetry WHERE robot_id = 'dur-http'")}
            stored_fb = {r[0] for r in db.execute(
                "SELECT seq FROM telemetry WHERE robot_id = 'dur-fb' AND source = 'firebase'")}
        finally:
            db.close()
        acked_http = {s for k, _, s in acked if k == "ingest"}
        acked_fb = {s for k, _, s in acked if k == "push"}
        assert acked_http and acked_http <= stored_http, f"lost {len(acked_http - stored_http)} ingest samples"
        assert acked_fb and acked_fb <= stored_fb, f"lost {len(acked_fb - stored_fb)} Firebase samples"
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", params={"auth": TOKEN}, timeout=10) as c:
            tree = c.get("/acked.json").json()
            pushes = c.get("/robots/dur-fb/telemetry.json").json()
        for kind, w, n in acked:
            if kind == "put":
                assert tree[f"w{w}"][f"k{n}"] == {"n": n}
        assert acked_fb <= {v["seq"] for v in pushes.values()}  # the tree nodes of the pushes survived too
    finally:
        terminate(proc)
