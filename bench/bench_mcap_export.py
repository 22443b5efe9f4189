"""MCAP export: memory stays flat with the length of the range; speed in samples/s.

Each case runs in its own process (its peak resident memory, ``ru_maxrss``, is the figure) on a SQLite
file holding ``N`` samples of one robot:

* ``stream``: what the route and ``abhsmc export`` do: :func:`backend.core.recording.stored_recording` pages
  through the storage, :func:`interop.mcap_export.iter_recording` yields the file a chunk at a time (the
  bytes are counted and dropped, as a socket would take them);
* ``peer``: the same file built the obvious way: every row read with ``Storage.telemetry`` into a list
  and the recording written into memory (``io.BytesIO``) before it is sent.

Printed: peak memory per case, its growth from the small to the large range, and the ratio of the two
growths; throughput of each. Run::

    PYTHONPATH=. .venv/bin/python bench/bench_mcap_export.py [--small 10000] [--large 40000]
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _sample(i: int) -> dict:
    return {"seq": i, "t_robot_s": 0.02 * i, "t_wall_s": 1.8e9 + 0.02 * i, "x_m": 0.001 * i,
            "y_m": math.cos(0.003 * i), "theta_rad": 0.5 * math.sin(0.01 * i), "v_mps": 0.25, "omega_radps": -0.1,
            "x_r_m": 0.001 * i + 0.01, "y_r_m": 1.0, "theta_r_rad": 0.49, "v_r_mps": 0.25, "omega_r_radps": -0.09,
            "e_x_m": -0.01, "e_y_m": 0.002, "e_theta_rad": 0.01, "e_v_mps": 0.0, "e_omega_radps": -0.01,
            "torque_right_nm": 0.4, "torque_left_nm": 0.38, "nav_state": "following", "controller_id": "abhsmc"}


def child(mode: str, db: str) -> None:
    from backend.core.recording import stored_recording
    from backend.core.storage import TELEMETRY_COLUMNS, SqliteStorage
    from interop.mcap_export import iter_recording, write_recording

    st = SqliteStorage(db)
    t0 = time.perf_counter()
    rec = stored_recording(st, "r1")
    if mode == "stream":
        size = sum(len(chunk) for chunk in iter_recording("r1", rec.telemetry(), rec.events(), rec.messages()))
    else:
        import io

        rows = [dict(zip(TELEMETRY_COLUMNS, r[1:], strict=True))
                for r in st.telemetry("r1", None, None, TELEMETRY_COLUMNS)]
        buf = io.BytesIO()
        write_recording(buf, "r1", rows, list(rec.events()), rec.messages())
        size = len(buf.getvalue())
    dt = time.perf_counter() - t0
    st.close()
    print(json.dumps({"samples": rec.samples, "bytes": size, "time_s": dt,
                      "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", type=int, default=10_000, help="samples of the short range")
    ap.add_argument("--large", type=int, default=40_000, help="samples of the long range")
    ap.add_argument("--child", nargs=2, metavar=("MODE", "DB"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(*args.child)
        return
    from backend.core.storage import SqliteStorage

    results: dict[tuple[str, int], dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in (args.small, args.large):
            db = Path(tmp) / f"n{n}.sqlite3"
            st = SqliteStorage(db)
            for i in range(0, n, 10_000):
                st.insert_telemetry("r1", [_sample(k) for k in range(i, min(n, i + 10_000))], "http")
            st.close()
            for mode in ("stream", "peer"):
                out = subprocess.run([sys.executable, __file__, "--child", mode, str(db)], capture_output=True,
                                     text=True, check=True)
                results[(mode, n)] = r = json.loads(out.stdout.strip().splitlines()[-1])
                print(f"{mode:6s} {n:7d} samples: {r['bytes'] / 1e6:7.1f} MB file, peak RSS {r['maxrss_mb']:7.1f} MB, "
                      f"{r['time_s']:6.1f} s ({n / r['time_s']:,.0f} samples/s)", flush=True)
    grow = {m: results[(m, args.large)]["maxrss_mb"] - results[(m, args.small)]["maxrss_mb"] for m in ("stream", "peer")}
    per = (args.large - args.small) / 10_000
    print(f"peak-memory growth from {args.small} to {args.large} samples: stream {grow['stream']:+.1f} MB "
          f"({grow['stream'] / per:+.2f} MB per 10k samples), peer {grow['peer']:+.1f} MB "
          f"({grow['peer'] / per:+.2f} MB per 10k samples)")
    speed = results[("stream", args.large)]["time_s"] / results[("peer", args.large)]["time_s"]
    print(f"stream / peer time at {args.large} samples: {speed:.2f}")


if __name__ == "__main__":
    main()
