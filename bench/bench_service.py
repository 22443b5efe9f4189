"""Service benchmark: zenoh telemetry ingest into SQLite, and publish -> websocket latency.

Usage::

    .venv/bin/python bench/bench_service.py            # both parts (about 40 s)
    .venv/bin/python bench/bench_service.py --part ingest --seconds 5 --rate 25000
    .venv/bin/python bench/bench_service.py --part latency --seconds 10
    .venv/bin/python bench/bench_service.py --part encode            # outgoing JSON only (a few seconds)

Part 1 (ingest): the real service (``create_app`` under uvicorn, zenoh bridge in peer mode on a loopback
port, SQLite WAL file) receives telemetry from a publisher in a **separate process** (10 robot keys,
``CongestionControl.BLOCK`` so zenoh itself never drops). Reported: samples sent, samples stored (zero
loss = equal), sustained ingest rate (stored / time from first publish to last commit), the
enqueue-to-commit delay per sample (target p99 <= 100 ms at 25,000 samples/s). Then the capacity: the
same pipeline offered more than it can take (100,000 samples/s, the writer's drop bounds lifted), stored
samples per second against raw SQLite inserting prebuilt rows into the same table (measured just
before and after it in the same run; target >= 0.80 x raw and >= 60,000 samples/s). Peer of the
pipeline: one commit per sample (a zenoh callback that validates and INSERTs + COMMITs each sample).

Part 2 (latency): 10 robots x 50 Hz from a publisher process, 5 websocket "browsers" in another process
subscribed to all robots (default per-client limit 30 Hz per robot). Latency = browser receipt time -
the sample's ``t_wall_s`` stamped just before ``put`` (same host clock). Targets p50 <= 5 ms, p99 <= 30 ms.

Part 3 (encode): the websocket messages' JSON as the hub makes it (pydantic-core ``to_json``,
:mod:`protocol.live`) against its peer, ``json.dumps`` after ``model_dump`` of the same message.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from abhsmc.launcher import free_ports  # noqa: E402

# ----------------------------------------------------------------------------- child: publisher
EXPRESS = os.environ.get("BENCH_EXPRESS", "0") == "1"


def run_publisher(endpoint: str, n_robots: int, rate_hz: float, seconds: float, stamp: bool) -> None:
    import zenoh

    from protocol import keys
    from zenohsec.config import make_config

    session = zenoh.open(make_config("peer", connect=[endpoint]))
    pubs = [session.declare_publisher(keys.telemetry(f"bench{i}"), congestion_control=zenoh.CongestionControl.BLOCK, express=EXPRESS)
            for i in range(n_robots)]
    time.sleep(1.5)  # let the service's subscription reach this peer
    # the payload is what protocol.messages.Telemetry.to_bytes() produces for these values
    tmpl = ('{{"schema_version":1,"seq":{seq},"t_robot_s":{t:.3f},"t_wall_s":{w:.6f},"x_m":1.25,"y_m":-0.5,'
            '"theta_rad":0.785,"v_mps":0.3,"omega_radps":0.05,"x_r_m":1.26,"y_r_m":-0.49,"theta_r_rad":0.78,'
            '"v_r_mps":0.3,"omega_r_radps":0.0,"e_x_m":-0.01,"e_y_m":-0.01,"e_theta_rad":0.005,"e_v_mps":0.0,'
            '"e_omega_radps":0.05,"torque_right_nm":0.15,"torque_left_nm":0.14,"distance_to_goal_m":3.2,'
            '"distance_from_start_m":1.1,"controller_id":"abhsmc","nav_state":"following"}}')
    sent = 0
    seq = [0] * n_robots
    t0 = time.perf_counter()
    period = 1.0 / rate_hz
    total = int(rate_hz * seconds)
    while sent < total:
        due = min(total, int((time.perf_counter() - t0) / period) + 1)
        while sent < due:
            i = sent % n_robots
            payload = tmpl.format(seq=seq[i], t=seq[i] * 0.02, w=time.time() if stamp else 1.7e9 + sent * 1e-6)
            pubs[i].put(payload.encode())
            seq[i] += 1
            sent += 1
        sleep = t0 + sent * period - time.perf_counter()
        if sleep > 0:
            time.sleep(sleep)
    elapsed = time.perf_counter() - t0
    time.sleep(0.5)
    print(json.dumps({"sent": sent, "elapsed_s": elapsed}), flush=True)
    for p in pubs:
        p.undeclare()
    session.close()


# ----------------------------------------------------------------------------- child: browsers
def run_browsers(url: str, n_clients: int, seconds: float, robots: str = "*") -> None:
    import asyncio

    from websockets.asyncio.client import connect

    async def client(lat: list[float], ready: asyncio.Event, counts: list[int]):
        async with connect(f"{url}?robots={robots}", max_queue=None) as ws:
            ready.set()
            end = time.time() + seconds
            while time.time() < end:
                try:
                    text = await asyncio.wait_for(ws.recv(), timeout=max(0.01, end - time.time()))
                except TimeoutError:
                    break
                now = time.time()
                m = json.loads(text)
                if m["type"] == "telemetry":
                    lat.append(now - m["sample"]["t_wall_s"])
                    counts[0] += 1

    async def main():
        lats = [[] for _ in range(n_clients)]
        counts = [[0] for _ in range(n_clients)]
        readies = [asyncio.Event() for _ in range(n_clients)]
        tasks = [asyncio.create_task(client(lats[i], readies[i], counts[i])) for i in range(n_clients)]
        await asyncio.gather(*(r.wait() for r in readies))
        print(json.dumps({"ready": True}), flush=True)
        await asyncio.gather(*tasks)
        print(json.dumps({"latencies": [x for lat in lats for x in lat],
                          "per_client": [c[0] for c in counts]}), flush=True)

    asyncio.run(main())


# ----------------------------------------------------------------------------- parent: service
class Service:
    def __init__(self, tmp: Path, **overrides):
        import uvicorn

        from backend.app import create_app
        from backend.core.settings import Settings

        self.endpoint = f"tcp/127.0.0.1:{free_ports(1)[0]}"
        self.port = free_ports(1)[0]
        self.settings = Settings(data_dir=tmp, port=self.port, zenoh_listen=[self.endpoint], retention_days=0,
                                 **overrides)
        self.app = create_app(self.settings)
        from backend.http11 import build_config

        self.server = uvicorn.Server(build_config(self.app, "127.0.0.1", self.port, log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        while not self.server.started:
            time.sleep(0.02)

    @property
    def svc(self):
        return self.app.state.components

    def stop(self):
        self.server.should_exit = True
        self.thread.join(20)


def _child(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, __file__, *args], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})


def _settle(done, total: int, quiet_s: float = 3.0, limit_s: float = 120.0, busy=lambda: False) -> float:
    """Wait until ``done()`` reaches ``total`` or stops growing for ``quiet_s`` while ``busy()`` is false
    (samples lost on the way, or dropped and counted); the time [perf_counter s] it last grew (or reached
    ``total``)."""
    last, t_last = done(), time.perf_counter()
    end = t_last + limit_s
    while last < total and time.perf_counter() < end and (busy() or time.perf_counter() - t_last < quiet_s):
        time.sleep(0.01)
        now = done()
        if now != last:
            last, t_last = now, time.perf_counter()
    return t_last


def naive_run(rate: float, seconds: float) -> dict:
    """The peer: a zenoh callback that validates each sample and INSERTs + COMMITs it on its own."""
    import zenoh

    from backend.core.storage import SqliteStorage
    from protocol import keys
    from protocol.messages import Telemetry
    from zenohsec.config import make_config

    with tempfile.TemporaryDirectory() as tmp:
        storage = SqliteStorage(Path(tmp) / "naive.sqlite3")
        endpoint = f"tcp/127.0.0.1:{free_ports(1)[0]}"
        session = zenoh.open(make_config("peer", listen=[endpoint]))
        count = [0]

        def on_sample(sample):
            rid, _ = keys.parse(str(sample.key_expr))
            d = Telemetry.model_validate_json(sample.payload.to_bytes()).__dict__
            storage.insert_telemetry(rid, [d], "zenoh", kind="sim")
            count[0] += 1

        sub = session.declare_subscriber(keys.ALL_TELEMETRY, on_sample)
        pub = _child(["--role", "publisher", "--endpoint", endpoint, "--robots", "10", "--rate", str(rate),
                      "--seconds", str(seconds)])
        out, _ = pub.communicate(timeout=seconds * 40 + 60)
        res = json.loads(out.strip().splitlines()[-1])
        t_end = time.perf_counter()
        drain_s = _settle(lambda: count[0], res["sent"]) - t_end
        stored = storage.count_telemetry()
        sub.undeclare()
        session.close()
        storage.close()
    return {"label": "one commit per sample (peer)", "sent": res["sent"], "received": count[0], "stored": stored,
            "publish_s": res["elapsed_s"], "drain_s": drain_s, "rate": stored / (res["elapsed_s"] + drain_s),
            "max_commit_delay_s": float("nan"), "batches": stored, "max_batch": 1}


def raw_sqlite_run(seconds: float, batch: int = 5000) -> dict:
    """The limit: raw SQLite inserting prebuilt rows (``executemany``, one transaction per ``batch``) into
    the service's own telemetry table and indexes (WAL, synchronous=NORMAL), nothing else in the process."""
    from backend.core.storage import SqliteStorage
    from backend.core.storage.sqlite import _INSERT_TELEMETRY, telemetry_row

    sample = {"seq": 0, "t_robot_s": 0.0, "x_m": 1.25, "y_m": -0.5, "theta_rad": 0.785, "v_mps": 0.3,
              "omega_radps": 0.05, "x_r_m": 1.26, "y_r_m": -0.49, "theta_r_rad": 0.78, "v_r_mps": 0.3,
              "omega_r_radps": 0.0, "e_x_m": -0.01, "e_y_m": -0.01, "e_theta_rad": 0.005, "e_v_mps": 0.0,
              "e_omega_radps": 0.05, "torque_right_nm": 0.15, "torque_left_nm": 0.14, "distance_to_goal_m": 3.2,
              "distance_from_start_m": 1.1, "controller_id": "abhsmc", "nav_state": "following"}
    with tempfile.TemporaryDirectory() as tmp:
        storage = SqliteStorage(Path(tmp) / "raw.sqlite3")
        conn = storage._connect()
        n = 0
        insert_s = 0.0  # building the rows is not counted: the limit is the database's
        while insert_s < seconds:
            rows = [telemetry_row("zenoh", 1.7e9, {**sample, "robot_id": f"bench{(n + i) % 10}", "seq": n + i,
                                                  "t_wall_s": 1.7e9 + (n + i) * 1e-6}) for i in range(batch)]
            t_ins = time.perf_counter()
            conn.execute("BEGIN IMMEDIATE")
            conn.executemany(_INSERT_TELEMETRY, rows)
            conn.execute("COMMIT")
            insert_s += time.perf_counter() - t_ins
            n += batch
        conn.close()
        storage.close()
    return {"rate": n / insert_s, "rows": n}


def pipeline_run(n: int = 100_000, rx_batch: int = 2000) -> dict:
    """The service's ingest pipeline without zenoh's transport: the payloads a publisher sends (made
    before the clock starts) handed to ``Ingest.handle_batch`` in receive batches as fast as it takes
    them (validation, live rings, stored rows), until the writer has committed them all."""
    from backend.core.components import Components
    from backend.core.settings import Settings
    from backend.core.storage import SqliteStorage

    tmpl = ('{{"schema_version":1,"seq":{seq},"t_robot_s":{t:.3f},"t_wall_s":{w:.6f},"x_m":1.25,"y_m":-0.5,'
            '"theta_rad":0.785,"v_mps":0.3,"omega_radps":0.05,"x_r_m":1.26,"y_r_m":-0.49,"theta_r_rad":0.78,'
            '"v_r_mps":0.3,"omega_r_radps":0.0,"e_x_m":-0.01,"e_y_m":-0.01,"e_theta_rad":0.005,"e_v_mps":0.0,'
            '"e_omega_radps":0.05,"torque_right_nm":0.15,"torque_left_nm":0.14,"distance_to_goal_m":3.2,'
            '"distance_from_start_m":1.1,"controller_id":"abhsmc","nav_state":"following"}}')
    items = [(f"robots/bench{k % 10}/telemetry", tmpl.format(seq=k, t=k * 0.02, w=1.7e9 + k * 1e-6).encode())
             for k in range(n)]
    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(data_dir=Path(tmp), retention_days=0, zenoh_enabled=False,
                            writer_queue_delay_s=60.0, writer_queue_bytes=1024 ** 3)
        parts = Components.build(settings, SqliteStorage(Path(tmp) / "pipeline.sqlite3"))
        parts.writer.start()
        t0 = time.perf_counter()
        for i in range(0, n, rx_batch):
            parts.ingest.handle_batch(items[i:i + rx_batch], "zenoh")
        t_end = _settle(lambda: parts.writer.committed_telemetry, n, busy=lambda: parts.writer.queued_bytes > 0)
        stored = parts.storage.count_telemetry()
        parts.writer.stop()
        parts.storage.close()
    return {"rate": stored / (t_end - t0), "stored": stored, "sent": n}


def ingest_run(rate: float, seconds: float, max_batch: int, label: str, **overrides) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        svc = Service(Path(tmp), writer_max_batch=max_batch, **overrides)
        try:
            pub = _child(["--role", "publisher", "--endpoint", svc.endpoint, "--robots", "10", "--rate", str(rate),
                          "--seconds", str(seconds)])
            out, _ = pub.communicate(timeout=seconds * 20 + 60)
            res = json.loads(out.strip().splitlines()[-1])
            sent = res["sent"]
            writer = svc.svc.writer
            t_pub_end = time.perf_counter()
            drain_s = _settle(lambda: writer.committed_telemetry + writer.dropped_telemetry, sent,
                              busy=lambda: writer.queued_bytes > 0) - t_pub_end  # a commit may take seconds
            stored = svc.svc.storage.count_telemetry()
            st = writer.stats()
            st["delay_pct"] = writer.commit_delay_percentiles()
            received = svc.svc.gateway.bridge.received
            br = svc.svc.gateway.bridge
            cpu_us = (br.handle_cpu_s + st["write_cpu_s"]) / max(sent, 1) * 1e6
            rx_cpu_s = getattr(br, "thread_cpu_s", br.handle_cpu_s) - br.handle_cpu_s
            print(f"   [{label}] {br.batches} receive batches; validate+route {br.handle_s:.2f} s wall / "
                  f"{br.handle_cpu_s:.2f} s CPU, storage writes {st['write_s']:.2f} s wall / {st['write_cpu_s']:.2f} s "
                  f"CPU -> {cpu_us:.1f} us CPU per sample in these two (= {1e6 / max(cpu_us, 1e-9):,.0f} "
                  f"samples/s per free core); taking the samples from zenoh {rx_cpu_s:.2f} s CPU "
                  f"({rx_cpu_s / max(sent, 1) * 1e6:.1f} us per sample)", file=sys.stderr)
        finally:
            svc.stop()
    total_s = res["elapsed_s"] + max(0.0, drain_s)
    return {"label": label, "sent": sent, "received": received, "stored": stored, "publish_s": res["elapsed_s"],
            "drain_s": drain_s, "rate": stored / total_s, "max_commit_delay_s": st["max_commit_delay_s"],
            "batches": st["batches"], "max_batch": st["max_batch"], "delay_pct": st["delay_pct"]}


def part_ingest(rate: float, seconds: float, capacity_rate: float = 100_000.0) -> bool:
    print(f"   (machine load average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)", file=sys.stderr)
    print(f"== zenoh ingest: publisher process, 10 robot keys, offered {rate:,.0f} samples/s for {seconds:g} s",
          file=sys.stderr)
    ours = ingest_run(rate, seconds, 5000, "batched writer")
    raw1 = raw_sqlite_run(2.0)
    # capacity: offered faster than the service can take, nothing dropped at the writer's bounds
    cap = ingest_run(capacity_rate, min(seconds, 3.0), 5000, "capacity", writer_queue_delay_s=60.0,
                     writer_queue_bytes=1024 ** 3)
    raw2 = raw_sqlite_run(2.0)
    pipe = pipeline_run()
    raw3 = raw_sqlite_run(2.0)
    naive_seconds = min(seconds, 1.0)
    naive = naive_run(rate, naive_seconds)
    raw = (raw1["rate"] + raw2["rate"]) / 2
    for r in (ours, cap, naive):
        print(f"  {r['label']:<30} sent {r['sent']:>8,}  received {r['received']:>8,}  stored {r['stored']:>8,}  "
              f"loss {r['sent'] - r['stored']:>6,}  sustained {r['rate']:>9,.0f} samples/s  "
              f"(publish {r['publish_s']:.2f} s + drain {r['drain_s']:.2f} s; {r['batches']:,} commits, "
              f"largest {r['max_batch']:,} rows" + (f", max enqueue->commit {r['max_commit_delay_s'] * 1e3:.1f} ms)"
                  if r["max_commit_delay_s"] == r["max_commit_delay_s"] else ")"))
    ok = ours["rate"] >= 20_000 and ours["sent"] == ours["stored"]
    print(f"  target >= 20,000 samples/s with zero loss: {'MET' if ok else 'NOT MET'} "
          f"({ours['rate']:,.0f}/s, loss {ours['sent'] - ours['stored']}); "
          f"ratio vs one-commit-per-sample: {ours['rate'] / max(naive['rate'], 1e-9):.1f}x")
    dp = ours["delay_pct"]
    print(f"  commit delay p99 <= 100 ms at {rate:,.0f}/s: {'MET' if dp[99] <= 0.1 else 'NOT MET'} "
          f"(enqueue->commit per sample: p50 {dp[50] * 1e3:.1f} ms, p99 {dp[99] * 1e3:.1f} ms, "
          f"max {dp[100] * 1e3:.1f} ms)")
    cap_ok = cap["sent"] == cap["stored"]
    print(f"  raw SQLite into the same table (prebuilt rows, executemany, 5,000 per commit, before and after the "
          f"capacity run): {raw1['rate']:,.0f} and {raw2['rate']:,.0f} rows/s")
    print(f"  capacity (offered {capacity_rate:,.0f}/s): {cap['rate']:,.0f} samples/s stored, loss "
          f"{cap['sent'] - cap['stored']} = {cap['rate'] / raw:.2f} x raw SQLite (target >= 0.80 and >= 60,000/s: "
          f"{'MET' if cap_ok and cap['rate'] >= 0.8 * raw and cap['rate'] >= 60_000 else 'NOT MET'})")
    raw_p = (raw2["rate"] + raw3["rate"]) / 2
    print(f"  pipeline without zenoh's transport (100,000 payloads into Ingest.handle_batch, validated, stored): "
          f"{pipe['rate']:,.0f} samples/s, loss {pipe['sent'] - pipe['stored']} = {pipe['rate'] / raw_p:.2f} x raw "
          f"SQLite measured around it ({raw2['rate']:,.0f} and {raw3['rate']:,.0f} rows/s)")
    return ok


def bare_zenoh_latency(seconds: float):
    """The peer: the same publisher into a bare zenoh subscriber in this process (no service, no websocket)."""
    import numpy as np
    import zenoh

    from protocol import keys
    from zenohsec.config import make_config

    endpoint = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    session = zenoh.open(make_config("peer", listen=[endpoint]))
    sub = session.declare_subscriber(keys.ALL_TELEMETRY, zenoh.handlers.FifoChannel(65536))
    lat: list[float] = []

    def drain():
        while True:
            try:
                smp = sub.recv()
            except Exception:
                return
            lat.append(time.time() - json.loads(smp.payload.to_bytes())["t_wall_s"])

    th = threading.Thread(target=drain, daemon=True)
    th.start()
    pub = _child(["--role", "publisher", "--endpoint", endpoint, "--robots", "10", "--rate", "500",
                  "--seconds", str(seconds), "--stamp"])
    pub.communicate(timeout=seconds + 60)
    time.sleep(0.2)
    session.close()
    return np.array(lat) * 1e3


def part_latency(seconds: float, ws_hz: float = 30.0) -> bool:
    import numpy as np

    print(f"== latency zenoh publish -> websocket: 10 robots x 50 Hz, 5 browsers, {seconds:g} s, "
          f"per-client telemetry limit {ws_hz:g} Hz per robot", file=sys.stderr)
    with tempfile.TemporaryDirectory() as tmp:
        svc = Service(Path(tmp), ws_telemetry_hz=ws_hz)
        try:
            browsers = _child(["--role", "browsers", "--url", f"ws://127.0.0.1:{svc.port}/ws", "--clients", "5",
                               "--seconds", str(seconds + 4)])
            line = browsers.stdout.readline()
            assert json.loads(line).get("ready"), line
            pub = _child(["--role", "publisher", "--endpoint", svc.endpoint, "--robots", "10", "--rate", "500",
                          "--seconds", str(seconds), "--stamp"])
            pub_out, _ = pub.communicate(timeout=seconds + 60)
            out, _ = browsers.communicate(timeout=seconds + 60)
            res = json.loads(out.strip().splitlines()[-1])
            sent = json.loads(pub_out.strip().splitlines()[-1])["sent"]
            hub = svc.svc.hub.stats()
        finally:
            svc.stop()
    lat = np.array(res["latencies"]) * 1e3
    if lat.size == 0:
        print("  no telemetry received by the browsers: NOT MET")
        return False
    p50, p90, p99, mx = (float(np.percentile(lat, q)) for q in (50, 90, 99, 100))
    dropped = sum(c["dropped"] for c in hub["per_client"])
    print(f"  published {sent:,} samples; browsers received {lat.size:,} "
          f"(per client {res['per_client']}; the 30 Hz/robot per-client limit coalesces 50 Hz to <= 30 Hz); "
          f"queue drops {dropped}")
    print(f"  latency ms: p50 {p50:.2f}  p90 {p90:.2f}  p99 {p99:.2f}  max {mx:.2f}")
    bare = bare_zenoh_latency(seconds)
    b50, b99 = (float(np.percentile(bare, q)) for q in (50, 99))
    print(f"  peer, bare zenoh publish -> subscriber (same publisher, no service): p50 {b50:.2f}  p99 {b99:.2f} ms "
          f"-> service+websocket adds p50 {p50 - b50:+.2f} ms, p99 {p99 - b99:+.2f} ms")
    ok = p50 <= 5.0 and p99 <= 30.0
    print(f"  targets p50 <= 5 ms, p99 <= 30 ms: {'MET' if ok else 'NOT MET'} "
          f"(ratio to target: p50 {p50 / 5.0:.2f}, p99 {p99 / 30.0:.2f})")
    return ok


def part_encode(n: int = 50_000, repeats: int = 5) -> bool:
    """Outgoing websocket JSON: pydantic-core's one-call serialisation (protocol.live, what the hub sends)
    against ``json.dumps`` after ``model_dump`` of the same message, in the same process; best of
    ``repeats`` runs of ``n`` messages each. Both texts must parse to the same object."""
    from protocol.live import StatusUpdate, TelemetryUpdate, dumps, telemetry_text
    from protocol.messages import Status, Telemetry

    sample = Telemetry(seq=12, t_robot_s=3.25, t_wall_s=1.8e9, x_m=1.25, y_m=-0.5, theta_rad=0.785, v_mps=0.3,
                       omega_radps=0.05, x_r_m=1.26, y_r_m=-0.49, theta_r_rad=0.78, v_r_mps=0.31,
                       omega_r_radps=0.04, e_x_m=-0.01, e_y_m=-0.01, e_theta_rad=0.005, e_v_mps=-0.01,
                       e_omega_radps=0.01, distance_to_goal_m=2.5, nav_state="following",
                       controller_id="abhsmc").model_dump(exclude_none=True)
    status = StatusUpdate(robot_id="bench0", status=Status(nav_state="following", controller_id="abhsmc"))

    def fast_telemetry():
        return telemetry_text("bench0", "zenoh", sample)

    def dumps_telemetry():
        m = TelemetryUpdate.model_construct(type="telemetry", robot_id="bench0", source="zenoh", sample=sample)
        return json.dumps(m.model_dump(mode="json"), separators=(",", ":"))

    def fast_status():
        return dumps(status)

    def dumps_status():
        return json.dumps(status.model_dump(mode="json"), separators=(",", ":"))

    ok = True
    print(f"== outgoing JSON: best of {repeats} x {n} messages")
    for label, fast, peer in (("telemetry", fast_telemetry, dumps_telemetry), ("status", fast_status, dumps_status)):
        same = json.loads(fast()) == json.loads(peer())
        ok &= same
        best = {fast: math.inf, peer: math.inf}
        for _ in range(repeats):  # interleaved, so a busy moment of the machine hits both alike
            for fn in best:
                t0 = time.perf_counter()
                for _ in range(n):
                    fn()
                best[fn] = min(best[fn], (time.perf_counter() - t0) / n)
        f, p = best[fast], best[peer]
        print(f"  {label:9s}: to_json {f * 1e6:.2f} us, model_dump + json.dumps {p * 1e6:.2f} us per message "
              f"-> peer / to_json = {p / f:.2f}; same JSON: {same}")
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", choices=["all", "ingest", "latency", "encode"], default="all")
    ap.add_argument("--rate", type=float, default=25_000.0, help="offered ingest rate [samples/s]")
    ap.add_argument("--capacity-rate", type=float, default=100_000.0,
                    help="offered rate of the capacity run [samples/s]")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--ws-hz", type=float, default=30.0, help="per-client websocket telemetry limit (0 = off)")
    ap.add_argument("--role", choices=["publisher", "browsers"], help=argparse.SUPPRESS)
    ap.add_argument("--endpoint", help=argparse.SUPPRESS)
    ap.add_argument("--robots", type=int, default=10, help=argparse.SUPPRESS)
    ap.add_argument("--stamp", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--url", help=argparse.SUPPRESS)
    ap.add_argument("--clients", type=int, default=5, help=argparse.SUPPRESS)
    ap.add_argument("--subscribe", default="*", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.role == "publisher":
        run_publisher(a.endpoint, a.robots, a.rate, a.seconds, a.stamp)
        return 0
    if a.role == "browsers":
        run_browsers(a.url, a.clients, a.seconds, a.subscribe)
        return 0
    ok = True
    if a.part in ("all", "ingest"):
        ok &= part_ingest(a.rate, a.seconds or 5.0, a.capacity_rate)
    if a.part in ("all", "latency"):
        ok &= part_latency(a.seconds or 10.0, a.ws_hz)
    if a.part in ("all", "encode"):
        ok &= part_encode()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
