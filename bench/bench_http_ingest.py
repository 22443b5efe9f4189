"""HTTP ingest throughput: ESP32 route and Firebase PUT, one server process, keep-alive, loopback.

The server is the real service (``python -m backend.http11``: create_app + uvicorn with the service's
Title-Case HTTP protocol on httptools, or on h11 with ``--parser h11``; SQLite WAL in a temporary data directory, zenoh off, per-robot rate limit off)
in its own process.  This process generates the load with asyncio over raw keep-alive sockets
(``--connections`` concurrent connections, each sending its next request as soon as the previous
answer arrived), so the client is cheap and the measurement is of the server.  Every counted request
got a 2xx; afterwards the stored telemetry row count is compared with the acknowledged count.

Printed: requests/s per scenario, the ratio to the target of 3,000 req/s and to the anchor
Firebase documents for a Realtime Database (about 1,000 writes/s per database).  Because the
machine may be shared, the server's CPU time per request (user + system, all its threads, from
/proc) is printed too, with the request rate one fully available core would give at that cost
(``1-core req/s`` = 1000 / CPU ms per request): wall-clock req/s falls when other processes take the
CPU, CPU per request does not.

    .venv/bin/python bench/bench_http_ingest.py [--seconds 5] [--connections 16] [--parser h11]

Both parsers of this tree side by side, CPU per request of each and the ratio: ``bench_http_ab.py --other-parser h11``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from abhsmc.launcher import free_ports

TARGET_RPS = 3000.0
FIREBASE_ANCHOR_WPS = 1000.0
TOKEN = "bench-token"
ROOT = Path(__file__).resolve().parents[1]


def start_server(data_dir: str, port: int, extra_env: dict[str, str] | None = None,
                 parser: str | None = None) -> subprocess.Popen:
    """The service (``python -m backend.http11``) in its own process, once it accepts connections;
    ``extra_env`` overrides the ``ABHSMC_*`` settings below, ``parser`` is its HTTP parser (default: the
    service's)."""
    env = {**os.environ, "ABHSMC_INGEST_TOKEN": TOKEN, "ABHSMC_CONTROL_TOKEN": "bench-control",
           "ABHSMC_ZENOH_ENABLED": "false", "ABHSMC_FOXGLOVE_ENABLED": "false", "ABHSMC_INGEST_RATE_HZ": "0", "ABHSMC_RETENTION_DAYS": "0",
           # every scenario sends under its own robot ids (warm-up ones included): more than the default cap
           "ABHSMC_MAX_ROBOTS_PER_TOKEN": "10000", **(extra_env or {})}
    proc = subprocess.Popen(
        [sys.executable, "-m", "backend.http11", "--host", "127.0.0.1", "--port", str(port), "--data-dir", data_dir,
         *(["--parser", parser] if parser else [])],
        cwd=ROOT, env=env,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited with {proc.returncode}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return proc
        except OSError:
            time.sleep(0.05)
    proc.kill()
    raise RuntimeError("server did not start")


async def _read_response(reader: asyncio.StreamReader) -> int:
    head = await reader.readuntil(b"\r\n\r\n")
    status = int(head[9:12])
    pos = head.find(b"Content-Length: ")
    length = int(head[pos + 16: head.find(b"\r\n", pos)]) if pos >= 0 else 0
    if length:
        await reader.readexactly(length)
    return status


async def _connection(port: int, make_request, stop_at: float, counts: dict, idx: int) -> None:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    i = 0
    try:
        while time.perf_counter() < stop_at:
            writer.write(make_request(idx, i))
            status = await _read_response(reader)
            if 200 <= status < 300:
                counts["ok"] += 1
            else:
                counts["bad"] += 1
                counts.setdefault("codes", set()).add(status)
            i += 1
    finally:
        writer.close()


def _post_telemetry(idx: int, i: int) -> bytes:
    body = json.dumps({"t": i * 0.02, "v": 0.2, "vr": 0.21, "w": 0.05, "wr": 0.04, "ex": 0.01, "ey": -0.004,
                       "etheta": 0.002, "dist": 3.5}).encode()
    return (f"POST /api/robots/esp{idx}/telemetry HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: keep-alive\r\n"
            f"Authorization: Bearer {TOKEN}\r\nContent-Length: {len(body)}\r\n\r\n").encode() + body


def _firebase_put_state(idx: int, i: int) -> bytes:
    body = json.dumps({"t": i * 0.02, "v": 0.2, "w": 0.05, "ex": 0.01, "dist": 3.5}).encode()
    return (f"PUT /robots/fb{idx}/state.json?auth={TOKEN} HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            f"Connection: keep-alive\r\nContent-Length: {len(body)}\r\n\r\n").encode() + body


def _firebase_push(idx: int, i: int) -> bytes:
    body = json.dumps({"t": i * 0.02, "v": 0.2, "vr": 0.21, "ex": 0.01, "dist": 3.5}).encode()
    return (f"POST /robots/push{idx}/telemetry.json?auth={TOKEN} HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            f"Connection: keep-alive\r\nContent-Length: {len(body)}\r\n\r\n").encode() + body


def _firebase_put_plain(idx: int, i: int) -> bytes:
    body = json.dumps({"i": i, "v": 0.2, "label": "x"}).encode()
    return (f"PUT /bench/dev{idx}/{i % 100}.json?auth={TOKEN}&print=silent HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            f"Connection: keep-alive\r\nContent-Length: {len(body)}\r\n\r\n").encode() + body


def _firebase_get(idx: int, i: int) -> bytes:
    return (f"GET /bench/dev{idx}/{i % 100}.json?auth={TOKEN} HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            "Connection: keep-alive\r\n\r\n").encode()


async def _run(port: int, make_request, seconds: float, connections: int) -> tuple[float, dict]:
    counts = {"ok": 0, "bad": 0}
    # warm-up (connections, first-use code paths), not counted
    await asyncio.gather(*(_connection(port, make_request, time.perf_counter() + 0.5, {"ok": 0, "bad": 0}, c + 1000)
                           for c in range(connections)))
    t0 = time.perf_counter()
    await asyncio.gather(*(_connection(port, make_request, t0 + seconds, counts, c) for c in range(connections)))
    return counts["ok"] / (time.perf_counter() - t0), counts


def process_cpu_s(pid: int) -> float:
    """User + system CPU time of a process, all threads [s] (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def stored_rows(db: Path, source: str, prefix: str) -> int:
    conn = sqlite3.connect(db)
    try:
        return int(conn.execute("SELECT COUNT(*) FROM telemetry WHERE source = ? AND robot_id LIKE ?",
                                (source, prefix + "%")).fetchone()[0])
    finally:
        conn.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=5.0, help="measured duration per scenario [s]")
    parser.add_argument("--connections", type=int, default=16, help="concurrent keep-alive connections")
    parser.add_argument("--parser", choices=("httptools", "h11"), default=None,
                        help="the service's HTTP parser (default: its default, httptools)")
    args = parser.parse_args(argv)
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="abhsmc-bench-") as data_dir:
        port = free_ports(1)[0]
        proc = start_server(data_dir, port, parser=args.parser)
        try:
            results = []
            for name, fn, source, prefix in (
                ("POST /api/robots/{id}/telemetry", _post_telemetry, "http", "esp"),
                ("Firebase PUT /robots/{id}/state.json (-> telemetry)", _firebase_put_state, "firebase", "fb"),
                ("Firebase POST /robots/{id}/telemetry.json (push)", _firebase_push, "firebase", "push"),
                ("Firebase PUT /bench/... (plain tree)", _firebase_put_plain, None, None),
                ("peer: Firebase GET (same stack, no write)", _firebase_get, None, None),
            ):
                cpu0 = process_cpu_s(proc.pid)
                rps, counts = asyncio.run(_run(port, fn, args.seconds, args.connections))
                cpu_ms = (process_cpu_s(proc.pid) - cpu0) * 1000.0 / max(1, counts["ok"] + 2 * args.connections)
                results.append((name, rps, counts, source, prefix, cpu_ms))
                print(f"{name}: {rps:,.0f} req/s ({counts['ok']} ok, {counts['bad']} not 2xx"
                      f"{' ' + str(sorted(counts['codes'])) if counts.get('codes') else ''})", file=sys.stderr)
        finally:
            proc.terminate()
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
        db = Path(data_dir) / "abhsmc.sqlite3"
        print(f"\nHTTP ingest, one server process (uvicorn, Title-Case protocol on {args.parser or 'the default parser'}), "
              f"{args.connections} keep-alive "
              f"connections, {args.seconds:g} s per scenario, load from a separate process on loopback")
        print(f"load average at start: {load[0]:.2f} on {os.cpu_count()} CPUs (a shared machine makes req/s noisy; "
              "the server CPU time per request is the steadier figure)")
        print(f"{'scenario':54s} {'req/s':>7s} {'/3000':>6s} {'/1000 FB':>8s} {'srv CPU ms/req':>14s} "
              f"{'1-core req/s':>12s} {'/3000':>6s}  stored check")
        for name, rps, counts, source, prefix, cpu_ms in results:
            check = ""
            if source is not None:
                n = stored_rows(db, source, prefix)  # includes the warm-up requests' samples
                check = f"{n} rows >= {counts['ok']} acked: {'OK' if n >= counts['ok'] else 'LOSS'}"
            cap = 1000.0 / cpu_ms if cpu_ms > 0 else float("inf")
            print(f"{name:54s} {rps:7,.0f} {rps / TARGET_RPS:6.2f} {rps / FIREBASE_ANCHOR_WPS:8.2f} {cpu_ms:14.3f} "
                  f"{cap:12,.0f} {cap / TARGET_RPS:6.2f}  {check}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
