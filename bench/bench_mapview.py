"""The map built while driving, on the wire: its size and what serving it costs the robot's control loop.

Run::

    .venv/bin/python bench/bench_mapview.py [--world examples/worlds/paper_experiment_mapping.yaml]
        [--duration 60]

The robot process (:class:`robot.node.RobotNode`, on a real zenoh peer session on loopback) drives the
mapping world's route with Hector-style SLAM for ``--duration`` s of robot time, stepping as fast as it
can. Each time the built map's revision changes, the reply of the ``map`` queryable is made as the node
makes it (:meth:`RobotNode.map_message`, then ``to_bytes``), once per revision.

Reported, per revision and summed:

* the reply's size (zlib + base64, what zenoh carries) and the size of the same map as a JSON ``data``
  list (what a page asking ``encoding=list`` would get), against the few-hundred-kB budget of a map;
* the thread CPU time of making one reply, against the peer measured in the same run: the mean thread CPU
  time of one control step of the same drive (``sim.step``: plant, navigator, TEB, scan matching). The
  ratio says how many control steps one map reply costs; it is paid once per revision, i.e. at most once
  per ``mapping.costmap_period_s`` of robot time (50 control steps at the default 1 s and 50 Hz);
* revisions per robot second, beside the service's fetch limit (``backend.core.maps.REFRESH_S``: at most one
  fetch a second of wall time per robot, whatever the robot's speed).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default=str(REPO / "examples/worlds/paper_experiment_mapping.yaml"))
    ap.add_argument("--duration", type=float, default=60.0, help="robot time to drive [s]")
    args = ap.parse_args(argv)

    import zenoh

    from backend.core.maps import REFRESH_S
    from nav.navsim import NavSimulation
    from protocol.messages import OccupancyGrid
    from robot.node import RobotNode
    from zenohsec.config import make_config

    sim = NavSimulation.from_file(args.world, record=False)
    if not sim.mapping:
        print(f"{args.world}: not a mapping world (no 'mapping:' section)", file=sys.stderr)
        return 2
    route = [(float(x), float(y), None) for x, y in sim.world.mapping.route]
    session = zenoh.open(make_config("peer"))
    node = RobotNode(sim, "bench", session, speed=math.inf, auto_goals=route, auto_goal_pause_s=0.5,
                     log=lambda m: None)
    try:
        sim.step()  # compiles the kernels (not timed)
        step_cpu: list[float] = []
        rows = []
        last = sim.map_revision
        while sim.t_s < args.duration:
            node._auto_goal()  # the loop of RobotNode.run without its pacing and publishing
            c0 = time.thread_time()
            sim.step()
            step_cpu.append(time.thread_time() - c0)
            if sim.map_revision != last:
                last = sim.map_revision
                c0 = time.thread_time()
                payload = node.map_message().to_bytes()
                make_s = time.thread_time() - c0
                grid = OccupancyGrid.from_bytes(payload)
                cells = grid.cells()
                listed = grid.model_copy(update={"data": [int(v) for v in cells.ravel()], "data_zlib_b64": None})
                rows.append((grid.revision, sim.t_s, len(payload), len(listed.to_bytes()), make_s,
                             int((cells >= 65).sum()), int((cells >= 0).sum())))
    finally:
        node.close()
        session.close()
    if not rows:
        print("no map revision within the drive; give a longer --duration", file=sys.stderr)
        return 1
    step_s = float(np.mean(step_cpu))
    print(f"world {Path(args.world).name}: {args.duration:g} s of robot time, {len(step_cpu)} control steps, "
          f"{len(rows)} map revisions; map {cells.shape[1]} x {cells.shape[0]} cells at {grid.info.resolution:g} m")
    print(f"{'revision':>8} {'t_s':>7} {'zlib_kB':>8} {'list_kB':>8} {'make_ms':>8} {'x_step':>7} "
          f"{'occupied':>8} {'known':>7}")
    shown = rows[:: max(1, len(rows) // 12)]
    if shown[-1] is not rows[-1]:
        shown.append(rows[-1])
    for rev, t, zb, lb, mk, occ, known in shown:
        print(f"{rev:>8} {t:>7.2f} {zb / 1e3:>8.1f} {lb / 1e3:>8.1f} {mk * 1e3:>8.2f} {mk / step_s:>7.2f} "
              f"{occ:>8} {known:>7}")
    zb = np.array([r[2] for r in rows], dtype=float)
    lb = np.array([r[3] for r in rows], dtype=float)
    mk = np.array([r[4] for r in rows], dtype=float)
    print(f"reply (zlib): largest {zb.max() / 1e3:.1f} kB, mean {zb.mean() / 1e3:.1f} kB; as a JSON list: largest "
          f"{lb.max() / 1e3:.1f} kB ({lb.max() / zb.max():.0f}x the compressed reply)")
    print(f"making one reply: median {np.median(mk) * 1e3:.2f} ms CPU = {np.median(mk) / step_s:.2f} control steps "
          f"(one control step: {step_s * 1e3:.2f} ms CPU, the peer in this run); once per revision, so "
          f"{np.median(mk) / step_s / 50 * 100:.1f} % of the loop's CPU at one revision per 50 steps")
    rate = len(rows) / (rows[-1][1] - 0.0)
    print(f"revisions per robot second: {rate:.2f}; the service fetches at most {1 / REFRESH_S:g} per wall second "
          f"per robot, so at --speed K a page gets min(K x {rate:.2f}, {1 / REFRESH_S:g}) maps a second")
    print(f"occupied cells: {rows[0][5]} at revision {rows[0][0]} -> {rows[-1][5]} at revision {rows[-1][0]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
