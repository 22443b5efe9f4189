"""Recordings for the ROS 2 / Foxglove world: the MCAP export (docs/ecosystem.md)."""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import StreamingResponse

from backend.core.auth import ViewerAuth
from backend.core.budget import STREAM_BYTES, LeasedStreamingResponse
from backend.core.deps import ReadsDep, RegistryDep, RobotId, SettingsDep, StorageDep, TimeSpanDep
from backend.core.recording import NothingToRecord, stored_recording
from backend.core.routers.robots import RunIdQuery

router = APIRouter(prefix="/api", tags=["interop"])

MCAP_MEDIA_TYPE = "application/x-mcap"
#: plan changes and scans a replay answer holds at most (past it: ``truncated``, the earliest kept)
MAX_REPLAY_ITEMS = 4000
#: the memory a replay answer is counted for in the heavy-read budget [bytes]
REPLAY_BYTES = 32 * 1024 * 1024


@router.get("/robots/{robot_id}/replay", responses={404: {"description": "unknown robot, or no telemetry in the range"}})
def replay(
    robot_id: RobotId,
    registry: RegistryDep,
    storage: StorageDep,
    reads: ReadsDep,
    _: ViewerAuth,
    span: TimeSpanDep,
    run_id: RunIdQuery = None,
) -> dict[str, Any]:
    """What the page replays on the map besides the telemetry: every stored change of the global and local
    plans (the one in force at the start first, at the start) and every stored scan of a range
    (``t_wall_s``, unix s) or run, each with its receive time ``t_s``; the same messages the MCAP export
    holds. At most :data:`MAX_REPLAY_ITEMS` of them (``truncated`` says when more were stored)."""
    registry.require(robot_id)
    start, end = span.bounds()
    reads.precheck()  # refused before the range is counted when no slot is free
    try:
        rec = stored_recording(storage, robot_id, start, end, run_id)
    except NothingToRecord as exc:
        raise HTTPException(404, str(exc)) from None

    def collect() -> tuple[dict[str, list[dict[str, Any]]], bool]:
        out: dict[str, list[dict[str, Any]]] = {"plan/global": [], "plan/local": [], "scan": []}
        n = 0
        for t_s, topic, m in rec.messages():
            if topic not in out or isinstance(m, dict):
                continue
            if n >= MAX_REPLAY_ITEMS:
                return out, True
            out[topic].append({"t_s": t_s, **m.model_dump(mode="json", exclude_none=True)})
            n += 1
        return out, False

    with reads.take(REPLAY_BYTES, "replay"):  # 503 with Retry-After past the heavy-read budget
        out, truncated = reads.run(collect)  # on a reader thread, below the event loop's priority
    return {"robot_id": robot_id, "run_id": run_id, "first_s": rec.first_s, "last_s": rec.last_s,
            "samples": rec.samples, "global": out["plan/global"], "local": out["plan/local"],
            "scans": out["scan"], "truncated": truncated}


@router.get("/robots/{robot_id}/export.mcap",
            responses={404: {"description": "unknown robot, or no telemetry in the range"},
                       200: {"content": {MCAP_MEDIA_TYPE: {}}}})
def export_mcap(
    robot_id: RobotId,
    registry: RegistryDep,
    storage: StorageDep,
    reads: ReadsDep,
    settings: SettingsDep,
    _: ViewerAuth,
    span: TimeSpanDep,
    run_id: RunIdQuery = None,
    records: Annotated[Literal["cdr", "json"], Query(
        description="telemetry, events, status and gains as CDR (plays with ros2 bag) or as JSON")] = "cdr",
) -> StreamingResponse:
    """Every stored stream of the robot in a range (``t_wall_s``, unix s; both bounds optional) or of one
    run, as one MCAP file (profile ``ros2``): ``/odom``, ``/tf``, ``/cmd_vel``, ``/reference``, ``/map``,
    ``/plan``, ``/local_plan`` as ROS 2 messages in CDR; ``/telemetry``, ``/events``, ``/status``,
    ``/gains`` in CDR too (``records=cdr``, the default: ``abhsmc_msgs/msg/Telemetry``,
    ``rcl_interfaces/msg/Log``, ``std_msgs/msg/String``), so that ``ros2 bag play`` opens the file, or as
    JSON with their JSON Schema (``records=json``; Foxglove only). Streamed while it is written (bounded
    memory for any range); see docs/ecosystem.md."""
    from interop.mcap_export import iter_recording

    registry.require(robot_id)
    start, end = span.bounds()
    # 503 with Retry-After past the heavy-read budget, before the range is checked or counted
    lease = reads.take(STREAM_BYTES, "MCAP export")
    try:
        storage.check_readable(robot_id, start, end, run_id)  # a corrupt page answers 503 here, not mid-file
        rec = stored_recording(storage, robot_id, start, end, run_id)
    except NothingToRecord as exc:
        lease.release()
        raise HTTPException(404, str(exc)) from None
    except BaseException:
        lease.release()
        raise
    meta = {"first_s": repr(rec.first_s), "last_s": repr(rec.last_s), "samples": str(rec.samples),
            **({"run_id": run_id} if run_id else {})}
    body = iter_recording(robot_id, rec.telemetry(), rec.events(), rec.messages(), metadata=meta, records=records)
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", f"{robot_id}-{run_id}" if run_id else robot_id)
    headers = {"Content-Disposition": f'attachment; filename="{name}.mcap"', "X-Rows": str(rec.samples)}
    return LeasedStreamingResponse(lease.stream(body), media_type=MCAP_MEDIA_TYPE, headers=headers,
                                   send_timeout_s=settings.export_send_timeout_s)
