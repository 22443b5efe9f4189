"""``abhsmc export --data-dir D --robot ID [--start-s S --end-s E] [--run-id RUN] --out FILE.mcap``: a
robot's stored streams as one MCAP recording (profile ``ros2``; ``ros2 bag play`` and Foxglove open it).

The file holds what ``GET /api/robots/{id}/export.mcap`` serves (topics in :mod:`interop.mcap_export`,
what the storage keeps in :mod:`backend.core.recording`). It is written to ``FILE.mcap.part`` and renamed
when complete, so an interrupted export never leaves a truncated recording under the asked name.

This module also turns a simulated run into the same recording (:func:`write_nav_mcap` for ``abhsmc nav
--mcap``, :func:`write_run_mcap` for ``abhsmc run --mcap``).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path
from typing import Any

from abhsmc.errors import UserError

_RUN_ID = re.compile(r"^[A-Za-z0-9_.:-]{1,64}\Z")


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a time in seconds (unix epoch), got {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"must be a finite time >= 0 [s, unix epoch], got {text}")
    return v


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data-dir", type=Path, default=Path("abhsmc-data"),
                        help="the service's data directory (holds abhsmc.sqlite3; default ./abhsmc-data)")
    parser.add_argument("--robot", required=True, metavar="ID", help="robot id")
    parser.add_argument("--start-s", type=_seconds, default=None, metavar="S",
                        help="first sample time (t_wall_s, unix epoch [s]); default: the first stored")
    parser.add_argument("--end-s", type=_seconds, default=None, metavar="S",
                        help="last sample time (t_wall_s, unix epoch [s]); default: the last stored")
    parser.add_argument("--run-id", default=None, metavar="RUN",
                        help="only the samples of this run (GET /api/robots/ID/runs lists them)")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE.mcap", help="the recording to write")
    parser.add_argument("--records", choices=("cdr", "json"), default="cdr",
                        help="telemetry, events, status and gains as CDR (default: the file plays with ros2 bag) "
                             "or as JSON with JSON Schemas (Foxglove only)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from abhsmc.commands._output import ensure_output_file
    from backend.core.settings import DB_FILENAME
    from protocol.keys import ROBOT_ID_PATTERN

    if not re.match(ROBOT_ID_PATTERN, args.robot):
        raise UserError(f"--robot {args.robot!r}: a robot id has letters, digits, '_' and '-' (at most 64)")
    if args.run_id is not None and not _RUN_ID.match(args.run_id):
        raise UserError(f"--run-id {args.run_id!r}: a run id has letters, digits and '_.:-' (at most 64)")
    if args.start_s is not None and args.end_s is not None and args.end_s < args.start_s:
        raise UserError(f"--end-s {args.end_s} is before --start-s {args.start_s}")
    db = args.data_dir.expanduser() / DB_FILENAME
    if not db.is_file():
        raise UserError(f"--data-dir {args.data_dir}: no {DB_FILENAME} there; give the directory the service "
                        "stores its data in (abhsmc serve --data-dir, default ./abhsmc-data)")
    if args.out.suffix != ".mcap":
        raise UserError(f"--out {args.out}: give a file name ending in .mcap (what ros2 bag and Foxglove expect)")
    ensure_output_file(args.out)

    from backend.core.recording import NothingToRecord, stored_recording
    from backend.core.storage import SqliteStorage
    from interop.mcap_export import RecordingStats, iter_recording

    storage = SqliteStorage(db, read_only=True)  # an export changes nothing in the data it reads
    try:
        if storage.get_robot(args.robot) is None:
            known = [r["robot_id"] for r in storage.list_robots()]
            from common.hints import closest

            hint = closest(args.robot, known)
            raise UserError(f"--robot {args.robot!r}: no such robot in {db}"
                            + (f"; did you mean {hint!r}?" if hint else "")
                            + (f" (known: {', '.join(known[:20])})" if known else " (it holds no robot)"))
        try:
            rec = stored_recording(storage, args.robot, args.start_s, args.end_s, args.run_id)
        except NothingToRecord as exc:
            raise UserError(str(exc).replace("see GET /api/robots", "the service lists them at GET /api/robots")) from None
        meta = {"first_s": repr(rec.first_s), "last_s": repr(rec.last_s), "samples": str(rec.samples),
                **({"run_id": args.run_id} if args.run_id else {})}
        stats = RecordingStats()
        from tqdm import tqdm

        part = args.out.with_name(args.out.name + ".part")
        with tqdm(total=rec.samples, unit="sample", desc=f"export {args.robot}", file=sys.stderr,
                  disable=args.quiet) as bar:
            try:
                with open(part, "wb") as f:
                    for chunk in iter_recording(args.robot, rec.telemetry(), rec.events(), rec.messages(),
                                                metadata=meta, progress=bar.update, stats=stats,
                                                records=args.records):
                        f.write(chunk)
                part.replace(args.out)
            except BaseException:
                part.unlink(missing_ok=True)
                raise
    finally:
        storage.close()
    _summary(args.out, stats)
    return 0


def _summary(path: Path, stats) -> None:
    topics = ", ".join(f"{t} {n}" for t, n in sorted(stats.messages.items()))
    span = "" if stats.first_s is None else f", {stats.last_s - stats.first_s:.1f} s"
    print(f"wrote {path}: {sum(stats.messages.values())} messages ({topics}){span}, {stats.bytes} bytes")


# --------------------------------------------------------------------------- simulated runs


def _samples(t_s, state, ref_pose, ref_vel, torque, nav_state=None, controller_id=None):
    """Telemetry dicts of a simulated run (contract names): state ``[x, y, theta, v, omega]``, reference
    pose ``[x_r, y_r, theta_r]`` and velocity ``[dx_r, dy_r, dtheta_r]`` (world frame), torques
    ``[right, left]``; rows holding a non-finite value (after a divergence) are left out."""
    import numpy as np

    from common.angles import wrap_angle

    t_s = np.asarray(t_s, dtype=float)
    x = np.asarray(state, dtype=float).reshape(-1, 5)
    rp = np.asarray(ref_pose, dtype=float).reshape(-1, 3)
    rv = np.asarray(ref_vel, dtype=float).reshape(-1, 3)
    tq = np.asarray(torque, dtype=float).reshape(-1, 2)
    v_r = rv[:, 0] * np.cos(rp[:, 2]) + rv[:, 1] * np.sin(rp[:, 2])
    omega_r = rv[:, 2]
    e_th = wrap_angle(x[:, 2] - rp[:, 2])
    cols = np.column_stack([t_s, x, rp, v_r, omega_r, x[:, 0] - rp[:, 0], x[:, 1] - rp[:, 1], e_th,
                            x[:, 3] - v_r, x[:, 4] - omega_r, tq])
    ok = np.all(np.isfinite(cols), axis=1)
    names = ("t_robot_s", "x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "x_r_m", "y_r_m", "theta_r_rad",
             "v_r_mps", "omega_r_radps", "e_x_m", "e_y_m", "e_theta_rad", "e_v_mps", "e_omega_radps",
             "torque_right_nm", "torque_left_nm")
    for k in np.flatnonzero(ok):
        d = dict(zip(names, cols[k].tolist(), strict=True))
        d["seq"] = int(k)
        d["t_robot_s"] = max(0.0, d["t_robot_s"])
        if nav_state is not None:
            d["nav_state"] = str(nav_state[k])
        if controller_id is not None:
            d["controller_id"] = controller_id
        yield d


def _write(path: Path, robot_id: str, telemetry, events=(), messages=(), metadata=None, time_origin_s=0.0):
    from interop.mcap_export import write_recording

    part = path.with_name(path.name + ".part")
    try:
        with open(part, "wb") as f:
            stats = write_recording(f, robot_id, telemetry, events, messages, time_origin_s=time_origin_s,
                                    metadata=metadata)
        part.replace(path)
    except BaseException:
        part.unlink(missing_ok=True)
        raise
    return stats


def nav_messages(result, time_origin_s: float) -> list[tuple[float, str, Any]]:
    """The map (at the start) and every global and local plan of a navigation run, in time order."""
    from protocol.messages import OccupancyGrid, Path, Pose2D

    sim = result.sim
    occ = sim.occupancy_map
    out: list[tuple[float, int, str, Any]] = [(time_origin_s, 0, "map", OccupancyGrid.from_cells(
        occ.grid, occ.resolution_m, Pose2D(x=float(occ.origin[0]), y=float(occ.origin[1]), theta=float(occ.origin[2]))))]
    for t, poses in result.record.global_paths:
        out.append((time_origin_s + float(t), 1, "plan/global", Path.from_array(poses, kind="global", stamp_s=float(t))))
    for t, poses in result.record.local_plans:
        out.append((time_origin_s + float(t), 2, "plan/local", Path.from_array(poses, kind="local", stamp_s=float(t))))
    out.sort(key=lambda x: (x[0], x[1]))
    return [(t, topic, m) for t, _i, topic, m in out]


def write_nav_mcap(result, path: Path, time_origin_s: float, robot_id: str = "sim"):
    """``abhsmc nav --mcap``: a navigation run (:class:`nav.navsim.NavResult`) as an MCAP recording.

    Telemetry at the control rate (state, reference, errors, torques, navigator state), the map, every
    global and local plan, every event; times are ``time_origin_s`` + simulated time [s]. The simulated
    lidar keeps hit points, not ranges, so the recording has no ``/scan``.
    """
    from common.jsonsafe import json_safe

    r = result.record
    events = sorted(({"t_robot_s": max(0.0, float(e["t_s"])), "kind": str(e["kind"]),
                      "detail": json_safe(e.get("detail") or {}), "source": "robot"} for e in r.events),
                    key=lambda e: e["t_robot_s"])
    tel = _samples(r.t_s, r.state, r.ref, r.ref_vel, r.torque, r.nav_state, result.sim.controller_id)
    meta = {"world": result.world.name, "controller_id": result.sim.controller_id, "simulated": "true"}
    return _write(path, robot_id, tel, events, nav_messages(result, time_origin_s), meta, time_origin_s)


def write_run_mcap(result, path: Path, time_origin_s: float, name: str, robot_id: str = "sim"):
    """``abhsmc run --mcap``: a tracking run (:class:`sim.engine.SimResult`) as an MCAP recording
    (telemetry at the recording rate; reference velocity from ``dq_r``); times are ``time_origin_s`` +
    simulated time [s]."""
    ref = result.reference
    tel = _samples(result.t_s, result.state, ref[:, :3], ref[:, 3:6], result.torque)
    meta = {"scenario": name, "simulated": "true"}
    return _write(path, robot_id, tel, (), (), meta, time_origin_s)
