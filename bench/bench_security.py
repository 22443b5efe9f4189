"""Clients that never read or never finish: the service's memory growth and the latency of a normal request.

The server is the real service (``python -m backend.http11``: create_app + uvicorn/h11, SQLite WAL in a
temporary data directory, zenoh off, per-robot ingest limit off) in its own process; its resident set
(``VmRSS`` of ``/proc/<pid>/status``) is read before and while the hostile clients are connected.
This process opens the clients over loopback with asyncio; each hostile socket has a 4 KiB receive
buffer and a 1 KiB stream-reader limit, so after its handshake it stops reading (the kernel's buffers
fill, then the server has to hold or drop what it wants to send).

Scenarios, each printed against the goal and against the same measurement without load in the same run:

1. ``ws``: 200 websockets subscribed to every robot (``snapshot_s`` 3600, sent three times each),
   never reading, while 4 robots post live telemetry over HTTP; server RSS growth [MB].
2. ``sse``: 100 Firebase event streams on the tree's root (2000 pushed samples and ~3.4 MB of other
   data), never
   reading, while pushes flow; server RSS growth [MB] and ``/api/health`` latency during it.
3. ``slow headers``: 2000 connections that send a partial request header and then one byte a second
   (reconnecting when closed); ``/api/health`` p50/p99 latency [ms], on a new connection per request,
   during the load and without it.
4. ``reads``: one telemetry history read over 300,000 rows and four concurrent CSV exports of them;
   wall time and the server's peak RSS growth [MB] (sampled every 20 ms).
5. ``zenoh``: a zenoh peer in this process publishes telemetry of 2 robots as fast as it can
   (``CongestionControl.BLOCK``, 600,000 samples); server RSS growth [MB], the writer's largest commit
   delay [s] (goal <= 1 s) and the samples it dropped at its byte bound.
6. ``heavy``: 8 concurrent history reads and 10 CSV/MCAP exports, 12 of them stalled (never read), over
   300,000 rows, while a robot posts at 50 Hz; server RSS growth [MB], how many reads got 503, the
   robot's posts that got through (goal: all) and ``/api/health`` p99, probed from a process of its own
   (as a monitor would), so that the load's client threads here do not delay the probe.
7. ``rings``: two 15 s floods over 20 new robot ids each (HTTP ingest at the per-robot limit), then
   100 more new ids; server RSS growth [MB] per flood, samples left in the rings once the flooding
   robots are idle, and the new ids refused with 409 past ``ABHSMC_MAX_ROBOTS_PER_TOKEN``.
8. ``slowbody``: 1000 ``POST /goal`` without a token announcing ``Content-Length: 1000000``, half
   sending a byte every 2 s and half nothing; how long they stay open [s], answered with what, and the
   connections per address at the peak.
9. ``wsauth``: 256 websockets that never send ``auth`` (viewer token set), reopened every 10 s; how
   many of 14 viewers connecting meanwhile get in (goal: 14).

    .venv/bin/python bench/bench_security.py [--seconds 8] [--websockets 200] [--streams 128] [--slow 2000]
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import resource
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

from abhsmc.launcher import free_ports

TOKEN = "bench-token"
ROOT = Path(__file__).resolve().parents[1]
GOAL_MB = 50.0
GOAL_MS = 100.0
ROBOTS = [f"bench-r{i}" for i in range(4)]


def raise_fd_limit(need: int) -> int:
    """Raise this process's (and so the server's) open-file limit to at least ``need`` if allowed."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = min(max(soft, need), hard)
    if want > soft:
        resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))
    return want


SERVER_ROOT = ROOT  # the tree the server runs from (--server-root: another checkout, as a peer)


def start_server(data_dir: str, port: int, extra_env: dict[str, str]) -> subprocess.Popen:
    env = {**os.environ, "ABHSMC_INGEST_TOKEN": TOKEN, "ABHSMC_CONTROL_TOKEN": "bench-control",
           "ABHSMC_ZENOH_ENABLED": "false", "ABHSMC_INGEST_RATE_HZ": "0", "ABHSMC_INGEST_TOKEN_RATE_HZ": "0",
           "ABHSMC_RETENTION_DAYS": "0", "PYTHONPATH": str(SERVER_ROOT), **extra_env}
    proc = subprocess.Popen(
        [sys.executable, "-m", "backend.http11", "--host", "127.0.0.1", "--port", str(port), "--data-dir", data_dir],
        cwd=SERVER_ROOT, env=env, stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited with {proc.returncode}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=0.5).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.05)
    proc.kill()
    raise RuntimeError("server did not start")


def rss_mb(pid: int) -> float:
    """Resident set of a process [MB] (``VmRSS`` in /proc)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


def health_latencies_ms(port: int, n: int, pause_s: float = 0.01) -> list[float]:
    """``GET /api/health`` ``n`` times, each on a new connection; wall time per request [ms]."""
    out = []
    req = b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
    for _ in range(n):
        t0 = time.perf_counter()
        with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
            s.sendall(req)
            data = b""
            while True:
                chunk = s.recv(65536)
                if not chunk:
                    break
                data += chunk
        dt = (time.perf_counter() - t0) * 1000.0
        if not data.startswith(b"HTTP/1.1 200 "):
            raise RuntimeError(f"/api/health answered {data[:60]!r}")
        out.append(dt)
        time.sleep(pause_s)
    return out


def health_prober():
    """A separate interpreter that runs :func:`health_latencies_ms`, warmed up.

    The heavy scenario's own client threads (18 readers and a robot, all in this process) hold this
    process's GIL for long stretches while they parse answers; a prober among them measures their
    scheduling as much as the server. A monitoring client is its own process, so the prober is too.
    """
    import concurrent.futures
    import multiprocessing

    pool = concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    pool.submit(time.sleep, 0).result()
    return pool


def pct(values: list[float], q: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q / 100.0 * (len(v) - 1))))]


# ------------------------------------------------------------------------------------------ hostile clients
async def _open(port: int) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.setblocking(False)
    await asyncio.get_running_loop().sock_connect(s, ("127.0.0.1", port))
    return await asyncio.open_connection(sock=s, limit=1024)


def _frame(text: str) -> bytes:
    payload = text.encode()
    mask = os.urandom(4)
    n = len(payload)
    head = bytes([0x81, 0x80 | n]) if n < 126 else bytes([0x81, 0x80 | 126]) + n.to_bytes(2, "big")
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


async def never_reading_websocket(port: int, held: list, subscribes: int) -> None:
    r, w = await _open(port)
    key = base64.b64encode(os.urandom(16)).decode()
    w.write((f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
             f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    head = await r.readuntil(b"\r\n\r\n")
    if not head.startswith(b"HTTP/1.1 101"):
        raise RuntimeError(f"websocket refused: {head[:80]!r}")
    for _ in range(subscribes):
        w.write(_frame(json.dumps({"type": "subscribe", "robots": ["*"], "snapshot_s": 3600})))
    await w.drain()
    held.append(w)  # never read again


async def never_reading_stream(port: int, held: list) -> None:
    r, w = await _open(port)
    w.write(b"GET /.json HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: text/event-stream\r\n\r\n")
    head = await r.readuntil(b"\r\n\r\n")
    if not head.startswith(b"HTTP/1.1 200"):
        raise RuntimeError(f"stream refused: {head[:80]!r}")
    held.append(w)


async def slow_header_client(port: int, stop: asyncio.Event, counts: dict) -> None:
    """Send a partial request header, then one byte a second; reconnect when the server closes."""
    while not stop.is_set():
        try:
            r, w = await asyncio.open_connection("127.0.0.1", port)
        except OSError:
            counts["connect_errors"] += 1
            await asyncio.sleep(0.5)
            continue
        counts["open"] += 1
        try:
            w.write(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
            while not stop.is_set():
                await asyncio.sleep(1.0)
                if r.at_eof() or w.is_closing():
                    break
                w.write(b"a")
                await w.drain()
        except (ConnectionError, OSError):
            pass
        finally:
            counts["open"] -= 1
            counts["closed_by_server"] += 0 if stop.is_set() else 1
            w.close()


class Loop:
    """An asyncio loop on a thread, for the hostile clients."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()

    def run(self, coro, timeout_s: float = 120.0):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout_s)

    def gather(self, coros, timeout_s: float = 120.0):
        async def all_of():
            return await asyncio.gather(*coros)

        return self.run(all_of(), timeout_s)

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)


# ------------------------------------------------------------------------------------------ load
class Feeder(threading.Thread):
    """Live telemetry: every 20 ms each robot posts one sample over HTTP (4 robots x 50 Hz)."""

    def __init__(self, port: int, firebase: bool = False) -> None:
        super().__init__(daemon=True)
        self.port, self.firebase = port, firebase
        self.stop = threading.Event()
        self.posted = 0

    def run(self) -> None:
        seq = 0
        with httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=30,
                          headers={"Authorization": f"Bearer {TOKEN}"}) as c:
            while not self.stop.wait(0.02):
                for rid in ROBOTS:
                    seq += 1
                    body = {"t": seq * 0.02, "seq": seq, "v": 0.5, "w": 0.1, "x": 1.0, "y": 2.0, "theta": 0.3,
                            "ex": 0.01, "ey": -0.02, "etheta": 0.003}
                    if self.firebase:
                        c.post(f"/robots/{rid}/telemetry.json", json=body)
                    else:
                        c.post(f"/api/robots/{rid}/telemetry", json=body)
                    self.posted += 1


def preload(port: int, samples_per_robot: int, firebase: bool) -> None:
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60,
                      headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        for rid in ROBOTS:
            if firebase:
                for i in range(samples_per_robot):
                    c.post(f"/robots/{rid}/telemetry.json", json={"t": i * 0.02, "seq": i, "v": 0.5})
            else:
                for k in range(0, samples_per_robot, 500):
                    body = [{"t": (k + i) * 0.02, "seq": k + i, "v": 0.5, "w": 0.1, "x": 1.0, "y": 2.0,
                             "theta": 0.3, "ex": 0.01, "ey": -0.02, "etheta": 0.003}
                            for i in range(min(500, samples_per_robot - k))]
                    r = c.post(f"/api/robots/{rid}/telemetry", json=body)
                    r.raise_for_status()


def preload_tree(port: int, nodes: int) -> None:
    """``nodes`` PUTs of ~800 kB objects under ``/bulk`` (plain Firebase data, not telemetry)."""
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60,
                      headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        for k in range(nodes):
            body = {f"item{i:05d}": {"label": f"node {k} item {i}", "value": i * 0.5} for i in range(14_000)}
            r = c.put(f"/bulk/n{k}.json", json=body)
            r.raise_for_status()


def sample_rss(pid: int, seconds: float) -> float:
    """The largest RSS seen over ``seconds`` [MB] (sampled every 0.2 s)."""
    peak = rss_mb(pid)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(0.2)
        peak = max(peak, rss_mb(pid))
    return peak


def run_ws(args, loop: Loop) -> None:
    port = free_ports(1)[0]
    with tempfile.TemporaryDirectory() as d:
        proc = start_server(d, port, {"ABHSMC_MAX_WEBSOCKETS": str(args.websockets + 10),
                                      "ABHSMC_WS_UNAUTHENTICATED": str(args.websockets + 10),
                                      "ABHSMC_WS_QUEUE_BYTES": str(args.ws_queue_bytes)})
        try:
            preload(port, 3000, firebase=False)  # 60 s at 50 Hz per robot: the snapshot ring holds them
            held: list = []
            loop.run(never_reading_websocket(port, held, 1))  # warm-up (imports, first snapshot)
            time.sleep(1.0)
            base = rss_mb(proc.pid)
            t0 = time.perf_counter()
            loop.gather([never_reading_websocket(port, held, 3) for _ in range(args.websockets)])
            opened_s = time.perf_counter() - t0
            feeder = Feeder(port)
            feeder.start()
            peak = sample_rss(proc.pid, args.seconds)
            lat = health_latencies_ms(port, 50)
            feeder.stop.set()
            feeder.join()
            end = rss_mb(proc.pid)
            stats = httpx.get(f"http://127.0.0.1:{port}/api/stats", timeout=30).json()["hub"]
            per = stats["per_client"]
            qb = [c.get("queued_bytes", 0) for c in per] or [0]
            growth = peak - base
            print(f"ws: {args.websockets} never-reading websockets (opened in {opened_s:.1f} s), "
                  f"{feeder.posted} samples posted in {args.seconds:g} s")
            print(f"    server RSS {base:.1f} MB before, peak {peak:.1f} MB, end {end:.1f} MB: growth "
                  f"{growth:.1f} MB = {growth / GOAL_MB:.2f} x the goal of {GOAL_MB:g} MB "
                  f"({growth * 1024 / args.websockets:.0f} KB per client)")
            print(f"    per-client queue: max {max(qb) / 1024:.0f} KiB, mean {statistics.mean(qb) / 1024:.0f} KiB "
                  f"(bound {args.ws_queue_bytes // 1024} KiB); dropped samples total {sum(c['dropped'] for c in per)}; snapshots "
                  f"replaced {sum(c.get('snapshots', {}).get('replaced', 0) for c in per)}; clients {stats['clients']}")
            print(f"    /api/health during it: p50 {pct(lat, 50):.1f} ms, p99 {pct(lat, 99):.1f} ms")
        finally:
            proc.kill()
            proc.wait()


def run_sse(args, loop: Loop) -> None:
    port = free_ports(1)[0]
    with tempfile.TemporaryDirectory() as d:
        proc = start_server(d, port, {"ABHSMC_MAX_STREAMS": str(args.streams + 10)})
        try:
            preload(port, 500, firebase=True)  # 2000 pushes in the tree
            preload_tree(port, 4)  # and 4 nodes of ~800 kB: the root's snapshot is ~3.4 MB
            quiet = health_latencies_ms(port, 50)
            held: list = []
            loop.run(never_reading_stream(port, held))  # warm-up
            time.sleep(1.0)
            base = rss_mb(proc.pid)
            loop.gather([never_reading_stream(port, held) for _ in range(args.streams)])
            feeder = Feeder(port, firebase=True)
            feeder.start()
            peak = sample_rss(proc.pid, args.seconds)
            lat = health_latencies_ms(port, 50)
            feeder.stop.set()
            feeder.join()
            growth = peak - base
            print(f"sse: {args.streams} never-reading event streams on the root, {feeder.posted} pushes in "
                  f"{args.seconds:g} s")
            print(f"    server RSS {base:.1f} MB before, peak {peak:.1f} MB: growth {growth:.1f} MB = "
                  f"{growth / GOAL_MB:.2f} x the goal of {GOAL_MB:g} MB")
            print(f"    /api/health: p50 {pct(lat, 50):.1f} ms, p99 {pct(lat, 99):.1f} ms during it; "
                  f"p50 {pct(quiet, 50):.1f} ms, p99 {pct(quiet, 99):.1f} ms without it "
                  f"(p99 ratio {pct(lat, 99) / pct(quiet, 99):.1f})")
        finally:
            proc.kill()
            proc.wait()


def run_slow(args, loop: Loop) -> None:
    port = free_ports(1)[0]
    with tempfile.TemporaryDirectory() as d:
        # every client here shares 127.0.0.1: the per-address cap (measured in ``slowbody``) is lifted so
        # this measures the header time-out alone
        proc = start_server(d, port, {"ABHSMC_MAX_CONNECTIONS_PER_CLIENT": "100000"})
        try:
            quiet = health_latencies_ms(port, 200)
            base = rss_mb(proc.pid)
            stop = asyncio.Event()
            counts = {"open": 0, "closed_by_server": 0, "connect_errors": 0}
            tasks = []

            async def launch():
                for _ in range(args.slow):
                    tasks.append(asyncio.ensure_future(slow_header_client(port, stop, counts)))
                    await asyncio.sleep(0)

            loop.run(launch())
            deadline = time.monotonic() + 30
            while counts["open"] < args.slow * 0.95 and time.monotonic() < deadline:
                time.sleep(0.1)
            open_at_start = counts["open"]
            loaded = health_latencies_ms(port, 200, pause_s=max(0.0, args.seconds / 200 - 0.005))
            rss = rss_mb(proc.pid)
            loop.loop.call_soon_threadsafe(stop.set)
            time.sleep(1.5)
            print(f"slow headers: {args.slow} connections dribbling their headers ({open_at_start} open when "
                  f"measuring started; {counts['closed_by_server']} closed by the server's header time-out and "
                  f"reopened; {counts['connect_errors']} connect errors)")
            print(f"    /api/health under load: p50 {pct(loaded, 50):.1f} ms, p99 {pct(loaded, 99):.1f} ms "
                  f"(goal p99 <= {GOAL_MS:g} ms: {pct(loaded, 99) / GOAL_MS:.2f} x)")
            print(f"    /api/health without load: p50 {pct(quiet, 50):.1f} ms, p99 {pct(quiet, 99):.1f} ms "
                  f"(p99 ratio loaded/quiet {pct(loaded, 99) / pct(quiet, 99):.1f})")
            print(f"    server RSS {base:.1f} MB before, {rss:.1f} MB under load")
        finally:
            proc.kill()
            proc.wait()


class RssSampler(threading.Thread):
    """The peak RSS of a process [MB] while running (sampled every 20 ms)."""

    def __init__(self, pid: int) -> None:
        super().__init__(daemon=True)
        self.pid, self.peak, self.stop = pid, rss_mb(pid), threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.02):
            self.peak = max(self.peak, rss_mb(self.pid))


def run_reads(args, loop: Loop) -> None:
    port = free_ports(1)[0]
    with tempfile.TemporaryDirectory() as d:
        proc = start_server(d, port, {})
        try:
            rid = ROBOTS[0]
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=120,
                              headers={"Authorization": f"Bearer {TOKEN}"}) as c:
                t0 = time.time() - args.rows * 0.001 - 10
                for k in range(0, args.rows, 2000):
                    body = [{"t": (k + i) * 0.001, "seq": k + i, "t_wall_s": t0 + (k + i) * 0.001, "v": 0.5,
                             "w": 0.1, "x": 1.0, "y": 2.0, "theta": 0.3, "ex": 0.01, "ey": -0.02, "etheta": 0.003}
                            for i in range(min(2000, args.rows - k))]
                    c.post(f"/api/robots/{rid}/telemetry", json=body).raise_for_status()
                q = {"start_s": t0 - 1}
                c.get(f"/api/robots/{rid}/telemetry", params={**q, "max_points": 100}).raise_for_status()  # warm
                base = rss_mb(proc.pid)
                mon = RssSampler(proc.pid)
                mon.start()
                t = time.perf_counter()
                h = c.get(f"/api/robots/{rid}/telemetry", params=q).json()
                hist_s = time.perf_counter() - t
                mon.stop.set()
                mon.join()
                hist_mb = mon.peak - base

                def export(out: list) -> None:
                    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=300,
                                      headers={"Authorization": f"Bearer {TOKEN}"}) as e:
                        n = 0
                        with e.stream("GET", f"/api/robots/{rid}/telemetry.csv", params=q) as r:
                            for chunk in r.iter_bytes():
                                n += len(chunk)
                        out.append(n)

                base2 = rss_mb(proc.pid)
                mon = RssSampler(proc.pid)
                mon.start()
                sizes: list = []
                t = time.perf_counter()
                ths = [threading.Thread(target=export, args=(sizes,)) for _ in range(4)]
                for th in ths:
                    th.start()
                for th in ths:
                    th.join()
                csv_s = time.perf_counter() - t
                mon.stop.set()
                mon.join()
            print(f"reads: one history read of {h['rows']} rows: {hist_s:.2f} s, server RSS +{hist_mb:.0f} MB; "
                  f"4 concurrent CSV exports ({sizes[0] / 1e6:.0f} MB each): {csv_s:.2f} s, server RSS "
                  f"+{mon.peak - base2:.0f} MB")
        finally:
            proc.kill()
            proc.wait()




# ------------------------------------------------------------------------------------------ floods
def _stats(port: int, headers: dict | None = None) -> dict:
    return httpx.get(f"http://127.0.0.1:{port}/api/stats", timeout=30, headers=headers or {}).json()


def run_zenoh(args) -> None:
    """Telemetry over zenoh faster than the disk takes it: the writer's queue holds its byte bound."""
    import zenoh

    from protocol import keys
    from zenohsec.config import make_config

    port, zport = free_ports(2)
    endpoint = f"tcp/127.0.0.1:{zport}"
    with tempfile.TemporaryDirectory() as d:
        proc = start_server(d, port, {"ABHSMC_ZENOH_ENABLED": "true", "ABHSMC_ZENOH_LISTEN": endpoint,
                                      **({"ABHSMC_WRITER_MAX_BATCH": str(args.writer_max_batch)}
                                         if args.writer_max_batch else {})})
        session = zenoh.open(make_config("peer", connect=[endpoint]))
        try:
            pubs = [session.declare_publisher(keys.telemetry(f"flood{i}"),
                                              congestion_control=zenoh.CongestionControl.BLOCK) for i in range(2)]
            time.sleep(2.0)
            tmpl = ('{{"schema_version":1,"seq":{seq},"t_robot_s":{t:.3f},"t_wall_s":{w:.6f},"x_m":1.25,"y_m":-0.5,'
                    '"theta_rad":0.785,"v_mps":0.3,"omega_radps":0.05,"x_r_m":1.26,"y_r_m":-0.49,"theta_r_rad":0.78,'
                    '"v_r_mps":0.3,"omega_r_radps":0.0,"e_x_m":-0.01,"e_y_m":-0.01,"e_theta_rad":0.005,'
                    '"controller_id":"abhsmc","nav_state":"following"}}')
            base = rss_mb(proc.pid)
            mon = RssSampler(proc.pid)
            mon.start()
            t0 = time.perf_counter()
            n = args.zenoh_samples
            for k in range(n):
                pubs[k & 1].put(tmpl.format(seq=k, t=k * 0.001, w=time.time()).encode())
            pub_s = time.perf_counter() - t0
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                w = _stats(port)["writer"]
                if w["queued_items"] == 0 and w["committed_telemetry"] + w.get("dropped_telemetry", 0) >= n * 0.99:
                    break
                time.sleep(0.5)
            time.sleep(2.0)
            mon.stop.set()
            mon.join()
            st = _stats(port)
            w = st["writer"]
            end = rss_mb(proc.pid)
            growth = mon.peak - base
            p50, p99 = w.get("commit_delay_p50_s") or float("nan"), w.get("commit_delay_p99_s") or float("nan")
            print(f"zenoh: {n} samples of 2 robots published in {pub_s:.1f} s ({n / pub_s:,.0f}/s offered)")
            print(f"    writer: committed {w['committed_telemetry']}, dropped at its bounds {w.get('dropped_telemetry', 0)} "
                  f"(bound {w.get('max_queue_bytes', 0) // 2**20} MiB, {w.get('max_queue_delay_s', 0):g} s), commit delay "
                  f"p50 {p50:.3f} s, p99 {p99:.3f} s, largest {w['max_commit_delay_s']:.3f} s "
                  f"(goal <= 1 s: p99 {p99 / 1.0:.2f} x, largest {w['max_commit_delay_s']:.2f} x)")
            print(f"    {w['batches']} commits, largest {w['max_batch']} samples, {w['write_s']:.1f} s writing "
                  f"({w['write_s'] / max(1, w['batches']) * 1000:.0f} ms per commit)")
            print(f"    server RSS {base:.1f} MB before, peak {mon.peak:.1f} MB, end {end:.1f} MB: growth "
                  f"{growth:.1f} MB; samples in the live rings {st['hub'].get('ring_samples', '?')}")
        finally:
            session.close()
            proc.kill()
            proc.wait()


def _load_rows(port: int, rid: str, rows: int) -> float:
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=120,
                      headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        t0 = time.time() - rows * 0.001 - 10
        for k in range(0, rows, 2000):
            body = [{"t": (k + i) * 0.001, "seq": k + i, "t_wall_s": t0 + (k + i) * 0.001, "v": 0.5, "w": 0.1,
                     "x": 1.0, "y": 2.0, "theta": 0.3, "ex": 0.01, "ey": -0.02, "etheta": 0.003}
                    for i in range(min(2000, rows - k))]
            c.post(f"/api/robots/{rid}/telemetry", json=body).raise_for_status()
    return t0


async def _stalled_get(port: int, path: str, held: list) -> None:
    r, w = await _open(port)
    w.write(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode())
    await w.drain()
    held.append(w)  # never read


def run_heavy(args, loop: Loop) -> None:
    """Concurrent history reads and exports, stalled ones among them, while a robot posts at 50 Hz."""
    port = free_ports(1)[0]
    with tempfile.TemporaryDirectory() as d:
        proc = start_server(d, port, {})
        try:
            rid = ROBOTS[0]
            t0 = _load_rows(port, rid, args.rows)
            q = f"start_s={t0 - 1}"
            httpx.get(f"http://127.0.0.1:{port}/api/robots/{rid}/telemetry?{q}&max_points=100", timeout=60)
            prober = health_prober()
            quiet = prober.submit(health_latencies_ms, port, 50).result()
            base = rss_mb(proc.pid)
            mon = RssSampler(proc.pid)
            mon.start()
            held: list = []
            loop.gather([_stalled_get(port, f"/api/robots/{rid}/telemetry.csv?{q}" if i % 2 else
                                      f"/api/robots/{rid}/export.mcap?{q}", held) for i in range(args.stalled)])
            codes: list[int] = []

            go = threading.Event()
            ready = threading.Semaphore(0)

            def reader(path: str) -> None:
                # the client is made (its TLS context, tens of ms of CPU each) before the readers go, so the
                # burst the server meets is the requests, not this process setting up 18 clients
                with httpx.Client(timeout=300) as c:
                    ready.release()
                    go.wait()
                    with c.stream("GET", f"http://127.0.0.1:{port}{path}") as r:
                        for _ in r.iter_bytes():
                            pass
                        codes.append(r.status_code)

            posts = {"ok": 0, "tried": 0}
            stop = threading.Event()

            def robot() -> None:
                with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30,
                                  headers={"Authorization": f"Bearer {TOKEN}"}) as c:
                    seq = 0
                    next_t = time.perf_counter()
                    while not stop.is_set():
                        seq += 1
                        posts["tried"] += 1
                        try:
                            r = c.post("/api/robots/live50/telemetry", json={"t": seq * 0.02, "v": 0.1})
                            posts["ok"] += r.status_code == 200
                        except httpx.HTTPError:
                            pass
                        next_t += 0.02
                        time.sleep(max(0.0, next_t - time.perf_counter()))

            rb = threading.Thread(target=robot, daemon=True)
            rb.start()
            paths = ([f"/api/robots/{rid}/telemetry?{q}"] * 8 + [f"/api/robots/{rid}/telemetry.csv?{q}"] * 5
                     + [f"/api/robots/{rid}/export.mcap?{q}"] * 5)
            ths = [threading.Thread(target=reader, args=(p,)) for p in paths]
            t = time.perf_counter()
            for th in ths:
                th.start()
            for _ in ths:
                ready.acquire()
            t = time.perf_counter()
            go.set()
            lat = prober.submit(health_latencies_ms, port, 50).result()
            prober.shutdown()
            for th in ths:
                th.join()
            took = time.perf_counter() - t
            stop.set()
            rb.join()
            mon.stop.set()
            mon.join()
            hr = _stats(port)["heavy_reads"]
            print(f"heavy: {args.stalled} stalled exports held, then 8 history reads + 10 exports of {args.rows} rows at once "
                  f"({took:.1f} s); answers {sorted(set(codes))}: {codes.count(200)} served, {codes.count(503)} "
                  f"got 503 (budget: {hr['max_reads']} reads, {hr['max_bytes'] // 2**20} MiB; refused {hr['refused']})")
            print(f"    server RSS {base:.1f} MB before, peak {mon.peak:.1f} MB: growth {mon.peak - base:.1f} MB")
            print(f"    a 50 Hz robot meanwhile: {posts['ok']} of {posts['tried']} posts stored "
                  f"({posts['ok'] / max(1, posts['tried']):.2f} of the goal of all)")
            print(f"    /api/health: p99 {pct(lat, 99):.1f} ms during it, {pct(quiet, 99):.1f} ms without "
                  f"(goal p99 <= {GOAL_MS:g} ms: {pct(lat, 99) / GOAL_MS:.2f} x)")
            for w in held:
                w.close()
        finally:
            proc.kill()
            proc.wait()


def run_rings(args) -> None:
    """Floods over new robot ids: idle rings emptied, robots per token capped."""
    port = free_ports(1)[0]
    with tempfile.TemporaryDirectory() as d:
        proc = start_server(d, port, {"ABHSMC_INGEST_RATE_HZ": "1000", "ABHSMC_WS_RING_S": "10"})
        try:
            def flood(prefix: str, seconds: float) -> int:
                sent = 0
                end = time.monotonic() + seconds
                with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30,
                                  headers={"Authorization": f"Bearer {TOKEN}"}) as c:
                    seq = 0
                    while time.monotonic() < end:
                        for i in range(20):
                            body = [{"t": (seq + j) * 0.001, "v": 0.5, "x": 1.0, "y": 2.0, "theta": 0.3}
                                    for j in range(200)]
                            if c.post(f"/api/robots/{prefix}{i}/telemetry", json=body).status_code == 200:
                                sent += 200
                        seq += 200
                return sent

            base = rss_mb(proc.pid)
            growth = []
            for k in range(2):
                before = rss_mb(proc.pid)
                n = flood(f"flood{k}-", args.seconds * 2)
                growth.append((rss_mb(proc.pid) - before, n))
                time.sleep(17.0)  # idle longer than the ring keeps samples (10 s) and one sweep (5 s)
            left = _stats(port)["hub"]["ring_samples"]
            refused = 0
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30,
                              headers={"Authorization": f"Bearer {TOKEN}"}) as c:
                for i in range(100):
                    r = c.post(f"/api/robots/extra{i}/telemetry", json={"t": 1.0})
                    refused += r.status_code == 409
            robots = len(httpx.get(f"http://127.0.0.1:{port}/api/robots", timeout=30).json()["robots"])
            print(f"rings: two {args.seconds * 2:g} s floods over 20 new robot ids each "
                  f"({growth[0][1]} and {growth[1][1]} samples): server RSS +{growth[0][0]:.0f} MB, then "
                  f"+{growth[1][0]:.0f} MB (the second reuses what the emptied rings gave back); "
                  f"{rss_mb(proc.pid) - base:.0f} MB over the start at the end")
            print(f"    samples left in the rings after 17 s idle: {left} (goal 0); then 100 more new ids: "
                  f"{refused} refused with 409, {robots} robots in all (cap 64 per token)")
        finally:
            proc.kill()
            proc.wait()


async def _slow_body(port: int, dribble: bool, out: list) -> None:
    try:
        r, w = await asyncio.open_connection("127.0.0.1", port)
    except OSError:
        out.append(("connect error", 0.0))
        return
    t0 = time.monotonic()
    w.write(b"POST /api/robots/r1/goal HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: 1000000\r\n\r\n")
    status = "closed without an answer"
    try:
        while True:
            try:
                line = await asyncio.wait_for(r.readline(), 2.0)
            except TimeoutError:
                if dribble:
                    w.write(b"a")
                continue
            if not line:
                break
            if line.startswith(b"HTTP/1.1 ") and status.startswith("closed"):
                status = line[9:12].decode()
    except (ConnectionError, OSError):
        pass
    out.append((status, time.monotonic() - t0))
    w.close()


def run_slowbody(args, loop: Loop) -> None:
    port = free_ports(1)[0]
    with tempfile.TemporaryDirectory() as d:
        proc = start_server(d, port, {})
        try:
            out: list = []
            peak = {"open": 0}

            async def watch(stop: asyncio.Event):
                while not stop.is_set():
                    peak["open"] = max(peak["open"], sum(1 for line in open(f"/proc/{proc.pid}/net/tcp")
                                                         if line.split()[1].endswith(f":{port:04X}") and
                                                         line.split()[3] == "01"))
                    await asyncio.sleep(0.5)

            async def all_of():
                stop = asyncio.Event()
                wt = asyncio.ensure_future(watch(stop))
                await asyncio.gather(*[_slow_body(port, i % 2 == 0, out) for i in range(1000)])
                stop.set()
                await wt

            loop.run(all_of(), timeout_s=300)
            by: dict = {}
            for status, dt in out:
                by.setdefault(status, []).append(dt)
            print("slowbody: 1000 POST /goal without a token, Content-Length 1000000, half dribbling a byte "
                  "every 2 s, half sending nothing:")
            for status, dts in sorted(by.items()):
                print(f"    {len(dts)} answered {status}: open {statistics.median(dts):.1f} s median, "
                      f"{max(dts):.1f} s at most (goal: closed within the body time-out of 10 s)")
            print(f"    connections open at once at the peak: {peak['open']} (cap per address 512)")
        finally:
            proc.kill()
            proc.wait()


async def _silent_ws(port: int, stop: asyncio.Event, counts: dict) -> None:
    """A websocket that never sends auth, reopened 10 s after it opened (or when closed)."""
    while not stop.is_set():
        try:
            r, w = await _open(port)
            key = base64.b64encode(os.urandom(16)).decode()
            w.write((f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                     f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
            await w.drain()
            counts["opened"] += 1
            try:
                await asyncio.wait_for(stop.wait(), 10.0)
            except TimeoutError:
                pass
            w.close()
        except (OSError, ConnectionError):
            await asyncio.sleep(0.5)


def run_wsauth(args, loop: Loop) -> None:
    from websockets.sync.client import connect

    port = free_ports(1)[0]
    viewer = "bench-viewer"
    with tempfile.TemporaryDirectory() as d:
        proc = start_server(d, port, {"ABHSMC_VIEWER_TOKEN": viewer})
        try:
            stop = asyncio.Event()
            counts = {"opened": 0}

            async def launch():
                for _ in range(256):
                    asyncio.ensure_future(_silent_ws(port, stop, counts))

            loop.run(launch())
            time.sleep(3.0)
            got_in = 0
            for _ in range(14):
                try:
                    with connect(f"ws://127.0.0.1:{port}/ws", open_timeout=5) as v:
                        v.send(json.dumps({"type": "auth", "token": viewer}))
                        if json.loads(v.recv(5))["type"] == "hello":
                            v.send(json.dumps({"type": "subscribe", "robots": ["*"]}))
                            got_in += json.loads(v.recv(5))["type"] == "subscribed"
                except Exception:
                    pass
                time.sleep(1.0)
            loop.loop.call_soon_threadsafe(stop.set)
            hub = _stats(port, {"Authorization": f"Bearer {viewer}"})["hub"]
            print(f"wsauth: 256 websockets never sending auth, reopened every 10 s ({counts['opened']} opened): "
                  f"{got_in} of 14 viewers got in (goal 14: {got_in / 14:.2f}); waiting sockets at the end "
                  f"{hub['sockets_unauthenticated']} (quota 16)")
        finally:
            proc.kill()
            proc.wait()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--websockets", type=int, default=200)
    ap.add_argument("--streams", type=int, default=128)
    ap.add_argument("--slow", type=int, default=2000)
    ap.add_argument("--rows", type=int, default=300_000, help="rows behind the history read and CSV exports")
    ap.add_argument("--stalled", type=int, default=12,
                    help="heavy: exports whose client never reads, held before the reads (0: the reads take the slots)")
    ap.add_argument("--ws-queue-bytes", type=int, default=4 * 1024 * 1024, help="ABHSMC_WS_QUEUE_BYTES")
    ap.add_argument("--only", choices=["ws", "sse", "slow", "reads", "zenoh", "heavy", "rings", "slowbody",
                                       "wsauth"], default=None)
    ap.add_argument("--zenoh-samples", type=int, default=600_000)
    ap.add_argument("--writer-max-batch", type=int, default=None, help="ABHSMC_WRITER_MAX_BATCH (zenoh)")
    ap.add_argument("--server-root", default=None, help="run the server from this checkout instead (a peer)")
    args = ap.parse_args()
    if args.server_root:
        global SERVER_ROOT
        SERVER_ROOT = Path(args.server_root).resolve()
    print(f"server from {SERVER_ROOT}")
    limit = raise_fd_limit(2 * args.slow + 2 * args.websockets + 1000)
    print(f"open-file limit {limit}")
    loop = Loop()
    try:
        if args.only in (None, "ws"):
            run_ws(args, loop)
        if args.only in (None, "sse"):
            run_sse(args, loop)
        if args.only in (None, "slow"):
            run_slow(args, loop)
        if args.only in (None, "reads"):
            run_reads(args, loop)
        if args.only in (None, "zenoh"):
            run_zenoh(args)
        if args.only in (None, "heavy"):
            run_heavy(args, loop)
        if args.only in (None, "rings"):
            run_rings(args)
        if args.only in (None, "slowbody"):
            run_slowbody(args, loop)
        if args.only in (None, "wsauth"):
            run_wsauth(args, loop)
    finally:
        loop.close()


if __name__ == "__main__":
    main()
