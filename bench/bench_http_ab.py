"""HTTP ingest, two versions of the service side by side: server CPU per request of each, and the ratio.

A shared machine's load changes from one minute to the next, so two runs of ``bench_http_ingest.py``
minutes apart compare the load as much as the code. Here both versions run at once, each as its own
service process (``python -m backend.http11`` from its own source tree, SQLite in a temporary data
directory, zenoh and Foxglove off, per-robot rate limit off), and the load of ``bench_http_ingest.py``
(16 keep-alive connections from this process, the same requests) goes to one and then the other in
short slices, the order swapped every slice, so both see the same machine. Printed per scenario: the
server CPU time per request of each version (user + system, all threads, /proc), the request rate one
fully available core gives at that cost, and the ratio of the other version's CPU per request to this
tree's.

    git archive <rev> | tar -x -C /tmp/before        # the earlier code, anywhere
    .venv/bin/python bench/bench_http_ab.py --other /tmp/before [--slices 6] [--slice-s 1]
    .venv/bin/python bench/bench_http_ab.py --other-parser h11  # this tree on h11 against httptools
"""

from __future__ import annotations

import argparse
import asyncio
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_http_ingest as b  # noqa: E402

from abhsmc.launcher import free_ports  # noqa: E402

SCENARIOS = {
    "POST /api/robots/{id}/telemetry": b._post_telemetry,
    "Firebase PUT /robots/{id}/state.json": b._firebase_put_state,
    "Firebase POST /robots/{id}/telemetry.json (push)": b._firebase_push,
    "Firebase PUT /bench/... (plain tree)": b._firebase_put_plain,
    "peer: Firebase GET": b._firebase_get,
}


def _serve(root: Path, data_dir: str, parser: str | None = None) -> tuple[subprocess.Popen, int]:
    port = free_ports(1)[0]
    env = {**os.environ, "PYTHONPATH": str(root), "ABHSMC_INGEST_TOKEN": b.TOKEN,
           "ABHSMC_CONTROL_TOKEN": "bench-control", "ABHSMC_ZENOH_ENABLED": "false",
           "ABHSMC_FOXGLOVE_ENABLED": "false", "ABHSMC_INGEST_RATE_HZ": "0", "ABHSMC_RETENTION_DAYS": "0",
           "ABHSMC_MAX_ROBOTS_PER_TOKEN": "100000"}
    proc = subprocess.Popen([sys.executable, "-m", "backend.http11", "--host", "127.0.0.1", "--port", str(port),
                             "--data-dir", data_dir, *(["--parser", parser] if parser else [])], cwd=root, env=env)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the service from {root} exited with {proc.returncode}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return proc, port
        except OSError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError(f"the service from {root} did not start")


def _slice(port: int, make_request, seconds: float, base_idx: int, connections: int) -> int:
    counts = {"ok": 0, "bad": 0}

    async def go() -> None:
        t0 = time.perf_counter()
        await asyncio.gather(*(b._connection(port, make_request, t0 + seconds, counts, base_idx + c)
                               for c in range(connections)))

    asyncio.run(go())
    if counts["bad"]:
        raise RuntimeError(f"{counts['bad']} requests were not answered 2xx ({sorted(counts.get('codes', ()))})")
    return counts["ok"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--other", type=Path, default=None,
                        help="source tree of the version to compare with (default: this tree)")
    parser.add_argument("--parser", choices=("httptools", "h11"), default=None,
                        help="HTTP parser of this tree's service (default: its default)")
    parser.add_argument("--other-parser", choices=("httptools", "h11"), default=None,
                        help="HTTP parser of the other service (a tree that has the option)")
    parser.add_argument("--slices", type=int, default=6, help="slices per version and scenario")
    parser.add_argument("--slice-s", type=float, default=1.0, help="length of one slice [s]")
    parser.add_argument("--connections", type=int, default=16, help="concurrent keep-alive connections")
    args = parser.parse_args(argv)
    other = (args.other or b.ROOT).resolve()
    if not (other / "backend" / "http11.py").is_file():
        parser.error(f"{other} is not a source tree of this project (no backend/http11.py in it)")
    if args.slices < 1 or args.slice_s <= 0 or args.connections < 1:
        parser.error("--slices and --connections need >= 1, --slice-s > 0")
    trees = {"other": other, "this": b.ROOT}
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="abhsmc-ab-") as tmp:
        parsers = {"other": args.other_parser, "this": args.parser}
        servers = {k: _serve(root, os.path.join(tmp, k), parsers[k]) for k, root in trees.items()}
        rows = []
        try:
            for name, fn in SCENARIOS.items():
                for _, port in servers.values():  # warm-up: connections, first-use code paths
                    _slice(port, fn, 0.3, 90_000, args.connections)
                cpu = {k: 0.0 for k in servers}
                done = {k: 0 for k in servers}
                for s in range(args.slices):
                    for k in (list(servers) if s % 2 == 0 else list(servers)[::-1]):
                        proc, port = servers[k]
                        c0 = b.process_cpu_s(proc.pid)
                        done[k] += _slice(port, fn, args.slice_s, 1000 * s, args.connections)
                        cpu[k] += b.process_cpu_s(proc.pid) - c0
                ms = {k: 1000.0 * cpu[k] / max(1, done[k]) for k in servers}
                rows.append((name, ms))
                print(f"{name}: other {ms['other']:.3f} ms/req, this {ms['this']:.3f} ms/req", file=sys.stderr)
        finally:
            for proc, _ in servers.values():
                proc.terminate()
                try:
                    proc.wait(15)
                except subprocess.TimeoutExpired:
                    proc.kill()
    names = {k: f"{trees[k]}{' (' + parsers[k] + ')' if parsers[k] else ''}" for k in trees}
    print(f"\nHTTP ingest, this tree ({names['this']}) against {names['other']}, side by side: {args.slices} slices of "
          f"{args.slice_s:g} s per version and scenario, {args.connections} keep-alive connections")
    print(f"load average at start: {load[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'scenario':50s} {'other ms/req':>12s} {'this ms/req':>11s} {'other/this':>10s} {'1-core req/s this':>17s}")
    for name, ms in rows:
        ratio = ms["other"] / ms["this"] if ms["this"] > 0 else float("inf")
        cap = 1000.0 / ms["this"] if ms["this"] > 0 else float("inf")
        print(f"{name:50s} {ms['other']:12.3f} {ms['this']:11.3f} {ratio:10.2f} {cap:17,.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
