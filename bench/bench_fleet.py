"""A fleet of HTTP robots on one service: where one core ends.

Each simulated robot keeps **one keep-alive connection** and posts a batch of ``--batch`` (5) telemetry
samples every ``--period`` (100 ms) to ``POST /api/robots/{id}/telemetry`` — 50 samples/s per robot, the
ESP32 firmware's default — for ``--duration`` seconds (60). The fleet sizes ``--robots`` (1, 10, 50, 100,
200) run one after another, each against a fresh service (``python -m backend.http11``, the real app with
SQLite WAL, started by :func:`bench_http_ingest.start_server`) in its own process; the robots run as
asyncio tasks over raw sockets in this process.

Per fleet size, printed:

* posts due and posts sent (a robot still waiting for an answer when the run ends sends no more), samples
  sent, 2xx and not (429s counted apart), the telemetry rows in the database at the
  end (every acknowledged sample must be there: ``stored == acked``);
* post latency p50/p99 [ms], measured from the time the post was *due* (not when it was sent), so a
  service that falls behind shows it instead of hiding it by sending later;
* the service process's CPU [% of one core] over the run (user + system, all threads, psutil), its CPU
  per stored sample [us] (the zenoh robot's of ``--live`` counted), and its RSS [MiB] sampled every second: at the start, at half time and at the
  end, with the growth over the second half [MiB/min] (flat = the memory a run needs is taken in its first
  half; the live view's recent-sample ring, ``ABHSMC_WS_RING_S`` = 60 s by default, fills over its first
  minute, so a run longer than two minutes shows whether anything grows past it);
* the live path while the fleet runs (``--live``, the default): one more robot publishes its telemetry
  over zenoh at 50 Hz (``bench_service.py``'s publisher, stamping ``t_wall_s`` just before each put) and
  a websocket client of the service subscribed to that robot takes its time of receipt; p50/p99 of
  receipt - ``t_wall_s`` (same host clock) [ms], target p99 <= 30 ms.

The machine's own speed moves (on the shared two-core machine the same command measured 105 and 222 us
per sample twenty minutes apart), so a peer is measured just before each fleet size, in this process:
raw SQLite inserting prebuilt rows into the service's own telemetry table, ``--batch`` rows per commit
(what one post stores), printed as its time per row (inserts and commits, the rows built beforehand) and
as the ratio of the service's CPU per sample to it.

A fleet size "fits" one core when every sample is stored, p99 <= 50 ms and the service's CPU stays below
70 %; the last line states the largest size that fits and the ceiling the CPU per sample implies
(samples/s of one fully available core). The client shares the machine (two cores here) with the
service; on a noisy machine repeat and compare the CPU per sample, which moves less than latency.

    .venv/bin/python bench/bench_fleet.py [--duration 60] [--robots 1,10,50,100,200]
    .venv/bin/python bench/bench_fleet.py --duration 5          # a quick run (about a minute)

The per-token ingest limit (``ABHSMC_INGEST_TOKEN_RATE_HZ``, 5,000 samples/s by default) is raised to
``--token-rate`` (default 20,000 samples/s) so the fleet measures the service rather than that limit; the
per-robot limit stays at its default (1,000 samples/s, far above 50).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_http_ingest import TOKEN, start_server  # noqa: E402
from bench_service import _child, raw_sqlite_run  # noqa: E402 - _child: its publisher or websocket role

from abhsmc.launcher import free_ports  # noqa: E402

#: a fleet size fits one core below these
P99_LIMIT_MS = 50.0
CPU_LIMIT_PCT = 70.0
#: target of the live path (zenoh publish -> websocket receipt) while the fleet runs [ms]
LIVE_P99_LIMIT_MS = 30.0


def _request(robot_id: str, k: int, batch: int, period_s: float) -> bytes:
    samples = [{"t": round((k * batch + j) * period_s / batch, 4), "v": 0.2, "vr": 0.21, "w": 0.05, "wr": 0.04,
                "ex": 0.01, "ey": -0.004, "etheta": 0.002, "dist": 3.5} for j in range(batch)]
    body = json.dumps(samples, separators=(",", ":")).encode()
    return (f"POST /api/robots/{robot_id}/telemetry HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            f"Authorization: Bearer {TOKEN}\r\nContent-Length: {len(body)}\r\n\r\n").encode() + body


async def _read_status(reader: asyncio.StreamReader) -> int:
    head = await reader.readuntil(b"\r\n\r\n")
    status = int(head[9:12])
    pos = head.lower().find(b"content-length: ")
    length = int(head[pos + 16: head.find(b"\r\n", pos)]) if pos >= 0 else 0
    if length:
        await reader.readexactly(length)
    return status


async def _robot(port: int, robot_id: str, t0: float, stop: float, period_s: float, batch: int,
                 out: dict) -> None:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.get_extra_info("socket").setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    k = 0
    try:
        while True:
            due = t0 + k * period_s
            if due >= stop or time.perf_counter() >= stop:  # a robot behind schedule drops what is left
                break
            wait = due - time.perf_counter()
            if wait > 0:
                await asyncio.sleep(wait)
            writer.write(_request(robot_id, k, batch, period_s))
            status = await _read_status(reader)
            out["lat"].append(time.perf_counter() - due)
            out["posts"] += 1
            if 200 <= status < 300:
                out["ok"] += 1
            elif status == 429:
                out["r429"] += 1
            else:
                out["bad"] += 1
            k += 1
    finally:
        writer.close()


def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(q / 100.0 * (len(s) - 1))))]


def run_fleet(n: int, duration_s: float, period_s: float, batch: int, token_rate: float, live: bool = True) -> dict:
    """One fleet size against a fresh service; the figures of the module documentation."""
    with tempfile.TemporaryDirectory(prefix="abhsmc-fleet-") as data_dir:
        port, zport = free_ports(2)
        endpoint = f"tcp/127.0.0.1:{zport}"
        env = {"ABHSMC_INGEST_RATE_HZ": "1000", "ABHSMC_FOXGLOVE_ENABLED": "false",
               "ABHSMC_INGEST_TOKEN_RATE_HZ": f"{token_rate:g}",
               "ABHSMC_INGEST_TOKEN_BURST": str(max(10_000, int(token_rate)))}
        if live:
            env |= {"ABHSMC_ZENOH_ENABLED": "true", "ABHSMC_ZENOH_LISTEN": endpoint}
        proc = start_server(data_dir, port, env)
        children: list[subprocess.Popen] = []
        live_lat: list[float] = []
        try:
            ps = psutil.Process(proc.pid)
            out = {"lat": [], "posts": 0, "ok": 0, "r429": 0, "bad": 0}
            if live:
                # the websocket client first (it says when it is subscribed), then the zenoh robot
                viewer = _child(["--role", "browsers", "--url", f"ws://127.0.0.1:{port}/ws", "--clients", "1",
                                 "--subscribe", "bench0", "--seconds", f"{duration_s + 3:g}"])
                children.append(viewer)
                line = viewer.stdout.readline()
                if not line or not json.loads(line).get("ready"):
                    raise RuntimeError(f"the websocket client did not subscribe: {line!r}")
                children.append(_child(["--role", "publisher", "--endpoint", endpoint, "--robots", "1", "--rate", "50",
                                        "--seconds", f"{max(1.0, duration_s - 1.5):g}", "--stamp"]))
            rss: list[tuple[float, float]] = []

            async def sample_rss(t0: float, stop: float) -> None:
                while time.perf_counter() < stop:
                    rss.append((time.perf_counter() - t0, ps.memory_info().rss / 2**20))
                    await asyncio.sleep(1.0)

            async def main() -> tuple[float, float]:
                t_start = time.perf_counter() + 0.5
                stop = t_start + duration_s
                cpu0 = sum(ps.cpu_times()[:2])
                w0 = time.perf_counter()
                sampler = asyncio.create_task(sample_rss(w0, stop))
                # the robots start spread over one period, as real ones would
                await asyncio.gather(*(_robot(port, f"fleet{n}r{i}", t_start + period_s * i / n, stop, period_s,
                                              batch, out) for i in range(n)))
                cpu = sum(ps.cpu_times()[:2]) - cpu0
                await sampler
                rss.append((time.perf_counter() - w0, ps.memory_info().rss / 2**20))
                return cpu, time.perf_counter() - w0

            cpu_s, wall_s = asyncio.run(main())
            for child in children:
                text, _ = child.communicate(timeout=duration_s + 60)
                last = json.loads(text.strip().splitlines()[-1]) if text.strip() else {}
                live_lat.extend(last.get("latencies", []))
        finally:
            for child in children:
                if child.poll() is None:
                    child.kill()
                    child.wait()
            proc.terminate()
            try:
                proc.wait(15)
            except Exception:
                proc.kill()
        conn = sqlite3.connect(Path(data_dir) / "abhsmc.sqlite3")
        try:
            stored = int(conn.execute("SELECT COUNT(*) FROM telemetry WHERE robot_id LIKE ?",
                                      (f"fleet{n}r%",)).fetchone()[0])
            stored_live = int(conn.execute("SELECT COUNT(*) FROM telemetry WHERE robot_id = 'bench0'").fetchone()[0])
        finally:
            conn.close()
    # posts due in the run (robot i starts i/n of a period late); fewer sent = the fleet fell behind
    scheduled = sum(max(0, int((duration_s - period_s * i / n) / period_s - 1e-9) + 1) for i in range(n))
    return {"n": n, "scheduled": scheduled, "posts": out["posts"], "sent": out["posts"] * batch, "acked": out["ok"] * batch,
            "r429": out["r429"], "bad": out["bad"], "stored": stored,
            "p50_ms": _pct(out["lat"], 50) * 1e3, "p99_ms": _pct(out["lat"], 99) * 1e3,
            # the zenoh robot's samples are stored too: the CPU per sample counts them
            "cpu_pct": 100.0 * cpu_s / wall_s, "us_per_sample": 1e6 * cpu_s / max(1, stored + stored_live),
            **_rss_figures(rss), "rate": out["posts"] * batch / wall_s,
            "live": live, "live_n": len(live_lat), "live_stored": stored_live, "live_p50_ms": _pct(live_lat, 50) * 1e3,
            "live_p99_ms": _pct(live_lat, 99) * 1e3}


def _rss_figures(rss: list[tuple[float, float]]) -> dict:
    """RSS at the start, at half time and at the end [MiB] and its growth over the second half [MiB/min]
    (a least-squares slope of the samples taken there)."""
    t_end = rss[-1][0]
    mid = min(rss, key=lambda p: abs(p[0] - t_end / 2))
    late = [p for p in rss if p[0] >= t_end / 2]
    slope = (60.0 * statistics.linear_regression([t for t, _ in late], [r for _, r in late]).slope
             if len(late) >= 2 else float("nan"))
    return {"rss0_mib": rss[0][1], "rss_mid_mib": mid[1], "rss1_mib": rss[-1][1], "rss_slope_mib_min": slope}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=60.0, help="seconds each fleet size runs [s]")
    parser.add_argument("--robots", default="1,10,50,100,200", help="fleet sizes, comma-separated")
    parser.add_argument("--period", type=float, default=0.1, help="time between a robot's posts [s]")
    parser.add_argument("--batch", type=int, default=5, help="samples per post")
    parser.add_argument("--token-rate", type=float, default=20_000.0,
                        help="per-token ingest limit for the run [samples/s]")
    parser.add_argument("--live", action=argparse.BooleanOptionalAction, default=True,
                        help="measure the live path (zenoh publish -> websocket) while the fleet runs")
    args = parser.parse_args(argv)
    try:
        sizes = [int(x) for x in args.robots.split(",") if x.strip()]
    except ValueError:
        parser.error(f"--robots takes comma-separated whole numbers, got {args.robots!r}")
    if not sizes or min(sizes) < 1 or args.duration <= 0 or args.period <= 0 or args.batch < 1:
        parser.error("--robots needs sizes >= 1, --duration and --period > 0, --batch >= 1")
    load = os.getloadavg()
    rows = []
    for n in sizes:
        print(f"{n} robots for {args.duration:g} s ...", file=sys.stderr, flush=True)
        peer_us = 1e6 / raw_sqlite_run(1.0, batch=args.batch)["rate"]  # the inserts and commits alone
        r = run_fleet(n, args.duration, args.period, args.batch, args.token_rate, args.live)
        r["peer_us"] = peer_us
        rows.append(r)
        print(f"{n} robots: {r['rate']:,.0f} samples/s sent, stored {r['stored']} of {r['acked']} acked, "
              f"p99 {r['p99_ms']:.1f} ms, service CPU {r['cpu_pct']:.0f} %", file=sys.stderr)
    rate = args.batch / args.period
    print(f"\nHTTP fleet: each robot posts {args.batch} samples every {args.period * 1e3:g} ms ({rate:g} samples/s) on "
          f"one keep-alive connection, {args.duration:g} s per fleet size, a fresh service each")
    print(f"load average at start: {load[0]:.2f} on {os.cpu_count()} CPUs (the client shares the machine)")
    print(f"{'robots':>6s} {'samples/s':>9s} {'posts':>7s} {'acked':>8s} {'stored':>8s} {'429':>5s} {'other':>5s} "
          f"{'due':>7s} {'p50 ms':>7s} {'p99 ms':>8s} {'CPU %':>6s} {'us/sample':>9s} "
          f"{'x peer':>6s} {'RSS MiB start/half/end':>23s} {'MiB/min':>7s} {'live p50/p99 ms':>16s}  fits")
    fits_n = None
    for r in rows:
        ok = (r["stored"] == r["acked"] == r["sent"] and r["posts"] == r["scheduled"] and r["p99_ms"] <= P99_LIMIT_MS
              and r["cpu_pct"] < CPU_LIMIT_PCT)
        if ok:
            fits_n = r["n"]
        live = f"{r['live_p50_ms']:6.1f} /{r['live_p99_ms']:7.1f}" if r["live"] else "-"
        print(f"{r['n']:6d} {r['rate']:9,.0f} {r['posts']:7d} {r['acked']:8d} {r['stored']:8d} {r['r429']:5d} "
              f"{r['bad']:5d} {r['scheduled']:7d} {r['p50_ms']:7.1f} {r['p99_ms']:8.1f} {r['cpu_pct']:6.0f} {r['us_per_sample']:9.1f} "
              f"{r['us_per_sample'] / r['peer_us']:6.1f} {r['rss0_mib']:7.1f}/{r['rss_mid_mib']:6.1f}/{r['rss1_mib']:7.1f} {r['rss_slope_mib_min']:+7.1f} "
              f"{live:>16s}  {'yes' if ok else 'no'}")
    print("peer, raw SQLite into the same table, " + str(args.batch) + " rows per commit, just before each size: "
          + ", ".join(f"{r['peer_us']:.1f}" for r in rows) + " us per row")
    busiest = max(rows, key=lambda r: r["n"])
    ceiling = 1e6 / busiest["us_per_sample"] if busiest["us_per_sample"] > 0 else float("inf")
    print(f"\nfits one core (every sample stored, p99 <= {P99_LIMIT_MS:g} ms, CPU < {CPU_LIMIT_PCT:g} %): "
          f"{'up to ' + str(fits_n) + ' robots' if fits_n else 'no size tried'}; at {busiest['n']} robots the "
          f"service spends {busiest['us_per_sample']:.1f} us of CPU per sample, so one fully available core "
          f"ends near {ceiling:,.0f} samples/s = {ceiling / rate:,.0f} robots at {rate:g} samples/s "
          f"({ceiling / args.batch:,.0f} posts/s)")
    if args.live:
        for r in rows:
            if r["live_n"] == 0:
                print(f"live path at {r['n']} robots: no sample of the zenoh robot reached the websocket client")
            else:
                met = "MET" if r["live_p99_ms"] <= LIVE_P99_LIMIT_MS else "NOT MET"
                print(f"live path at {r['n']} robots: the zenoh robot's {r['live_stored']} samples stored, "
                      f"{r['live_n']} streamed to the websocket client (the service's default websocket limit: at most 30 a second), "
                      f"p99 {r['live_p99_ms']:.1f} ms (target <= {LIVE_P99_LIMIT_MS:g} ms: {met})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
