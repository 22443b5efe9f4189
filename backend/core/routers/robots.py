"""Read API: robots, latest state, telemetry history (downsampled), CSV export, events, map, plans."""

from __future__ import annotations

import csv
import io
import time
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.responses import StreamingResponse

from backend.core.auth import ViewerAuth
from backend.core.budget import HISTORY_VALUE_BYTES, STREAM_BYTES, LeasedStreamingResponse, ReadBudget
from backend.core.deps import (
    ComponentsDep,
    LatestDep,
    MapsDep,
    ReadsDep,
    RegistryDep,
    RobotId,
    SettingsDep,
    StorageDep,
    TimeRangeDep,
    TimeSpanDep,
)
from backend.core.downsample import minmax_downsample, row_stride_indices
from backend.core.schemas import (
    Events,
    Health,
    MapBody,
    RobotGains,
    RobotList,
    RobotPlans,
    RobotState,
    Runs,
    Scan,
    TelemetryHistory,
    ok,
)
from backend.core.storage import NUMERIC_COLUMNS, TELEMETRY_COLUMNS, TelemetryCursor
from common.angles import wrap_angle
from common.hints import closest

router = APIRouter(prefix="/api", tags=["read"])

#: most rows one history read or one CSV page covers (a larger range is truncated / paginated)
MAX_ROWS = 1_000_000
#: rows fetched from the database cursor at a time by the history read and the CSV export
CHUNK_ROWS = 5000
#: the stored heading as the robot integrated it (unbounded); ``theta_rad`` is served wrapped
UNWRAPPED = "theta_unwrapped_rad"
#: fields a history may plot: the numeric columns and the unwrapped heading
HISTORY_FIELDS: tuple[str, ...] = (*NUMERIC_COLUMNS, UNWRAPPED)
#: fields of a CSV export: every column and the unwrapped heading
CSV_FIELDS: tuple[str, ...] = (*(c for c in TELEMETRY_COLUMNS if c != "t_wall_s"), UNWRAPPED)


def wrap_heading(a):
    """Angle(s) [rad] wrapped to (-pi, pi] (pi stays pi, -pi becomes pi); NaN stays NaN.

    The mirror image of :func:`common.angles.wrap_angle`'s [-pi, pi): ``pi - ((pi - a) mod 2 pi)``.
    """
    return 0.0 - wrap_angle(-np.asarray(a, dtype=float))  # 0.0 - x, not -x: a heading of 0 stays +0.0


def _column_of(field: str) -> str:
    """The storage column a served field is read from."""
    return "theta_rad" if field == UNWRAPPED else field


def _served(field: str, values: np.ndarray) -> np.ndarray:
    """A column's values as served: ``theta_rad`` wrapped, everything else as stored."""
    return wrap_heading(values) if field == "theta_rad" else values


def served_sample(sample: dict[str, Any] | None) -> dict[str, Any] | None:
    """A telemetry sample as REST serves it: ``theta_rad`` wrapped to (-pi, pi], the stored value as
    ``theta_unwrapped_rad``."""
    if sample is None or sample.get("theta_rad") is None:
        return sample
    out = dict(sample)
    out[UNWRAPPED] = sample["theta_rad"]
    out["theta_rad"] = float(wrap_heading(sample["theta_rad"]))
    return out
_NUM_404 = {404: {"description": "unknown robot"}}


def _parse_fields(fields: str | None, allowed: tuple[str, ...], default: tuple[str, ...]) -> list[str]:
    if fields is None or not fields.strip():
        return list(default)
    out: list[str] = []
    for f in (x.strip() for x in fields.split(",")):
        if not f:
            continue
        if f not in allowed:
            hint = closest(f, allowed)
            raise HTTPException(
                422,
                [{"loc": ["query", "fields"], "type": "value_error",
                  "msg": f"unknown field {f!r}" + (f"; did you mean {hint!r}?" if hint else "")
                  + f"; choose from {', '.join(allowed)}"}],
            )
        if f not in out:
            out.append(f)
    if not out:  # only commas: a list that names nothing is a mistake, not a request for no series
        raise HTTPException(422, [{"loc": ["query", "fields"], "type": "value_error",
                                   "msg": f"fields {fields!r} names no field; give names separated by commas "
                                   f"(e.g. {','.join(default[:2])}), or leave fields out for the default"}])
    return out


def _read_columns(storage, robot_id: str, start: float | None, end: float | None, qcols: list[str],
                  run_id: str | None, budget: ReadBudget | None = None) -> tuple[np.ndarray, bool]:
    """``(t_wall_s, *qcols)`` of at most :data:`MAX_ROWS` rows as one float array (None -> NaN) and
    whether the range held more.

    The rows come from the database cursor in chunks of :data:`CHUNK_ROWS` straight into an array
    allocated once: memory is 8 bytes per value, not a Python tuple per row. With a ``budget`` the read
    takes its lease once the rows are counted, before any is read (503 past the budget).
    """
    if budget is not None:
        budget.precheck()  # refused before the rows are counted when no slot is free
    page = storage.telemetry_page(robot_id, start, end, MAX_ROWS, run_id=run_id)
    lease = None
    if budget is not None:
        lease = budget.take(page.rows * (1 + len(qcols)) * HISTORY_VALUE_BYTES, "history read")
    try:
        arr = np.empty((page.rows, 1 + len(qcols)), dtype=float)
        filled = 0
        for chunk in storage.iter_telemetry(robot_id, start, end, qcols, run_id=run_id, through=page.through,
                                            chunk_rows=CHUNK_ROWS):
            take = min(len(chunk), page.rows - filled)  # rows added to the range since the count are left out
            if take <= 0:
                break
            arr[filled:filled + take] = np.array(chunk[:take], dtype=float)
            filled += take
        return arr[:filled], page.through is not None
    finally:
        if lease is not None:
            lease.release()


def _cursor(after: str | None) -> TelemetryCursor | None:
    if after is None:
        return None
    try:
        return TelemetryCursor.parse(after)
    except ValueError as exc:
        raise HTTPException(422, [{"loc": ["query", "after"], "type": "value_error", "msg": str(exc)}]) from None


RunIdQuery = Annotated[str | None, Query(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.:-]+$",
                                         description="only the samples of this run (see /runs)")]


@router.get("/health", tags=["meta"], responses=ok(Health))
async def health(request: Request) -> dict[str, Any]:
    """Liveness (no token needed): ``status`` (``ok``, or ``degraded`` while the database cannot store or
    serve: ``storage`` says why, e.g. a full disk), and whether the zenoh bridge runs.

    Answered on the event loop from what the service holds in memory (the storage's last condition, the
    bridge's state): it neither reads the database nor waits for a worker thread, so it answers at once
    while history reads and exports fill the thread pool or hold the database."""
    state = request.app.state  # not through the (synchronous, thread-pool) dependencies: no thread needed
    gateway, storage = state.gateway, state.storage
    condition = storage.condition()
    return {"status": "ok" if condition is None else "degraded", "storage": condition, "zenoh": gateway.running,
            "zenoh_error": gateway.error, "time_s": time.time()}


@router.get("/stats", tags=["meta"])
def stats(parts: ComponentsDep, _: ViewerAuth) -> dict[str, Any]:
    """Writer, websocket hub and bridge counters."""
    return parts.stats()


@router.get("/robots", responses=ok(RobotList))
def list_robots(registry: RegistryDep, _: ViewerAuth) -> dict[str, Any]:
    """Every robot seen: id, kind (sim|real), source (zenoh|http|firebase|ros2), first/last seen, online."""
    return {"robots": registry.list()}


def _latest_json(latest, robot_id: str, topic: str, exclude: set[str] | None = None) -> dict[str, Any] | None:
    """The newest message of a robot's topic as JSON-ready data, or None if none arrived yet."""
    m = latest.get(robot_id, topic)
    return None if m is None else m.model_dump(mode="json", exclude_none=True, exclude=exclude)


@router.get("/robots/{robot_id}", responses={**_NUM_404, **ok(RobotState)})
def robot_state(robot_id: RobotId, registry: RegistryDep, latest: LatestDep, _: ViewerAuth) -> dict[str, Any]:
    """Latest state: robot info, newest telemetry sample, status, gains, plans, whether a map is known.

    The gains' specification is left out here; ``GET /api/robots/{robot_id}/gains`` serves it.
    """
    registry.require(robot_id)
    return {
        "robot": registry.info(robot_id),
        "telemetry": served_sample(latest.telemetry(robot_id)),
        "status": _latest_json(latest, robot_id, "status"),
        "gains": _latest_json(latest, robot_id, "gains", exclude={"specs"}),
        "plans": {"global": _latest_json(latest, robot_id, "plan/global"),
                  "local": _latest_json(latest, robot_id, "plan/local")},
        "has_map": latest.get(robot_id, "map") is not None,
    }


@router.get("/robots/{robot_id}/gains", responses={404: {"description": "unknown robot or no gains yet"},
                                                   **ok(RobotGains)})
def gains(robot_id: RobotId, registry: RegistryDep, latest: LatestDep, _: ViewerAuth) -> dict[str, Any]:
    """The robot's current gains and, when the robot announced it, its controller's gain specification:
    ``specs[name]`` = type, unit, description, default, ``minimum``/``maximum`` with
    ``exclusive_minimum``/``exclusive_maximum`` (or ``choices`` for an option string)."""
    registry.require(robot_id)
    m = latest.get(robot_id, "gains")
    if m is None:
        raise HTTPException(404, f"robot {robot_id!r} has not reported its gains yet")
    return {"robot_id": robot_id, "controller_id": m.controller_id, "t_robot_s": m.t_robot_s,
            "values": m.values,
            "specs": None if m.specs is None else {k: v.model_dump(mode="json") for k, v in m.specs.items()}}


@router.get("/robots/{robot_id}/telemetry", responses={**_NUM_404, **ok(TelemetryHistory)})
def telemetry(
    robot_id: RobotId,
    registry: RegistryDep,
    storage: StorageDep,
    reads: ReadsDep,
    _: ViewerAuth,
    span: TimeRangeDep,
    fields: Annotated[str | None, Query(max_length=2000, description="comma-separated field names")] = None,
    max_points: Annotated[int, Query(ge=2, le=100_000, description="at most this many points per series")] = 2000,
    time_axis: Annotated[Literal["wall", "robot"], Query(alias="time")] = "wall",
    run_id: RunIdQuery = None,
    sampling: Annotated[Literal["minmax", "rows"], Query(
        description="minmax: each series keeps its own per-bucket min and max (for plots); rows: whole "
                    "samples evenly spread, the same for every field (for a replay)")] = "minmax",
) -> dict[str, Any]:
    """Telemetry over a time range (``t_wall_s``, unix s), one series per field, each downsampled to at
    most ``max_points`` points keeping every bucket's min and max (spikes survive).

    ``sampling=rows`` keeps whole samples instead: the rows where every field asked for is finite,
    evenly thinned to ``max_points`` (the first and last kept), so the i-th points of all series are the
    same sample.

    Default range: the last 60 s, or the whole run when ``run_id`` is given (``run_id`` with a range:
    that run's samples in the range). ``time=robot`` uses ``t_robot_s`` as the x values of the series.
    ``theta_rad`` is served wrapped to (-pi, pi]; ``theta_unwrapped_rad`` (asked for by name) is the
    heading as the robot integrated it.
    """
    registry.require(robot_id)
    start, end = span.bounds(default_last_s=60.0 if run_id is None else None)
    cols = _parse_fields(fields, HISTORY_FIELDS, tuple(c for c in NUMERIC_COLUMNS if c != "t_wall_s"))
    qcols = ["t_robot_s"]
    for c in cols:
        if _column_of(c) not in qcols:
            qcols.append(_column_of(c))
    arr, truncated = reads.run(_read_columns, storage, robot_id, start, end, qcols, run_id, reads)
    series: dict[str, Any] = {}
    if arr.shape[0] and sampling == "rows":
        x = arr[:, 0] if time_axis == "wall" else arr[:, 1]
        values = [_served(c, arr[:, 1 + qcols.index(_column_of(c))]) for c in cols]
        ok = np.isfinite(x)
        for v in values:
            ok &= np.isfinite(v)
        idx = np.flatnonzero(ok)
        if time_axis == "robot" and idx.size > 1 and np.any(np.diff(x[idx]) < 0):
            idx = idx[np.argsort(x[idx], kind="stable")]
        n = idx.size
        idx = idx[row_stride_indices(n, max_points)]
        tx = x[idx].tolist()
        series = {c: {"t": tx, "v": v[idx].tolist(), "n": int(n), "downsampled": bool(idx.size < n)}
                  for c, v in zip(cols, values, strict=True)}
    elif arr.shape[0]:
        x = arr[:, 0] if time_axis == "wall" else arr[:, 1]
        for c in cols:
            v = _served(c, arr[:, 1 + qcols.index(_column_of(c))])
            ok = np.isfinite(v) & np.isfinite(x)
            tx, vv = x[ok], v[ok]
            if time_axis == "robot" and tx.size > 1 and np.any(np.diff(tx) < 0):
                o = np.argsort(tx, kind="stable")
                tx, vv = tx[o], vv[o]
            n = tx.size
            tx, vv = minmax_downsample(tx, vv, max_points)
            series[c] = {"t": tx.tolist(), "v": vv.tolist(), "n": int(n), "downsampled": bool(tx.size < n)}
    else:
        series = {c: {"t": [], "v": [], "n": 0, "downsampled": False} for c in cols}
    return {
        "robot_id": robot_id, "run_id": run_id, "start_s": start, "end_s": end, "time": time_axis,
        "max_points": max_points,
        "rows": int(arr.shape[0]), "truncated": truncated, "series": series,
    }


#: a text cell starting with one of these is a formula to a spreadsheet (CSV injection): it gets a leading '
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def csv_text(text: str) -> str:
    """A text cell as exported: ``'`` before a leading ``= + - @``, tab or carriage return, so a spreadsheet
    shows the text instead of evaluating it (numbers are written as numbers and never escaped)."""
    return "'" + text if text.startswith(FORMULA_STARTS) else text


@router.get("/robots/{robot_id}/telemetry.csv", responses={**_NUM_404, 200: {"content": {"text/csv": {}}}})
def telemetry_csv(
    robot_id: RobotId,
    registry: RegistryDep,
    storage: StorageDep,
    reads: ReadsDep,
    settings: SettingsDep,
    _: ViewerAuth,
    span: TimeRangeDep,
    fields: Annotated[str | None, Query(max_length=2000, description="comma-separated; default all")] = None,
    run_id: RunIdQuery = None,
    limit: Annotated[int, Query(ge=1, le=MAX_ROWS, description=f"rows in this page (at most {MAX_ROWS})")] = MAX_ROWS,
    after: Annotated[str | None, Query(max_length=64, description="the X-Next-Cursor of the previous page")] = None,
) -> StreamingResponse:
    """CSV export of raw samples in a range (header row = field names; all fields by default, the
    ``run_id`` column among them); ``run_id`` keeps one run's samples only. ``theta_rad`` is wrapped
    to (-pi, pi], ``theta_unwrapped_rad`` the heading as stored.

    Paginated: one response holds at most ``limit`` rows (default and maximum 1,000,000), oldest first.
    ``X-Rows`` is the number of rows in it; when the range holds more, ``X-Truncated: true`` and
    ``X-Next-Cursor`` is the cursor to pass as ``after`` for the next page (same range and filters).
    The rows are streamed from the database cursor in chunks, so the memory a download takes does not
    grow with its size. Past the heavy-read budget (backend/core/budget.py): 503 with ``Retry-After``."""
    registry.require(robot_id)
    start, end = span.bounds()
    cols = _parse_fields(fields, CSV_FIELDS, CSV_FIELDS)
    cursor = _cursor(after)
    lease = reads.take(STREAM_BYTES, "CSV export")
    qcols: list[str] = []
    for c in cols:
        if _column_of(c) not in qcols:
            qcols.append(_column_of(c))
    page = storage.telemetry_page(robot_id, start, end, limit, run_id=run_id, after=cursor)
    storage.check_readable(robot_id, start, end, run_id)  # a corrupt page answers 503 here, not mid-file
    chunks = storage.iter_telemetry(robot_id, start, end, qcols, run_id=run_id, after=cursor, through=page.through,
                                    chunk_rows=CHUNK_ROWS)
    # per output column: its index in a row and whether it is the wrapped heading
    picks = [(1 + qcols.index(_column_of(c)), c == "theta_rad") for c in cols]

    def cell(v, wrap: bool):
        if v is None:
            return ""
        if wrap:
            v = float(wrap_heading(v))
        if isinstance(v, str):
            return csv_text(v)
        return repr(v) if isinstance(v, float) else v

    def gen():
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["t_wall_s", *cols])
        left = page.rows  # rows added to the range since the count are left to a later export
        try:
            for rows in chunks:
                for r in rows[:left]:
                    w.writerow([cell(r[0], False), *(cell(r[j], wrap) for j, wrap in picks)])
                left -= len(rows)
                yield buf.getvalue()
                buf.seek(0)
                buf.truncate()
                if left <= 0:
                    break
        finally:
            chunks.close()
        if buf.getvalue():
            yield buf.getvalue()

    headers = {"Content-Disposition": f'attachment; filename="{robot_id}-telemetry.csv"',
               "X-Rows": str(page.rows), "X-Truncated": "true" if page.through is not None else "false"}
    if page.through is not None:
        headers["X-Next-Cursor"] = page.through.text()
    return LeasedStreamingResponse(lease.stream(gen()), media_type="text/csv; charset=utf-8", headers=headers,
                                   send_timeout_s=settings.export_send_timeout_s)


@router.get("/robots/{robot_id}/runs", responses={**_NUM_404, **ok(Runs)})
def runs(
    robot_id: RobotId,
    registry: RegistryDep,
    storage: StorageDep,
    _: ViewerAuth,
    limit: Annotated[int, Query(ge=1, le=10_000, description="the newest this many runs")] = 200,
) -> dict[str, Any]:
    """The robot's runs (each start of its process), oldest first: ``run_id``, ``first_s`` and
    ``last_s`` (``t_wall_s`` of the first and last sample, unix s) and ``samples``. Samples that
    carried no run id (older firmware, HTTP clients that send none) form one entry with ``run_id``
    null."""
    registry.require(robot_id)
    return {"robot_id": robot_id, "runs": storage.runs(robot_id, limit)}


@router.get("/robots/{robot_id}/events", responses={**_NUM_404, **ok(Events)})
def events(
    robot_id: RobotId,
    registry: RegistryDep,
    storage: StorageDep,
    _: ViewerAuth,
    span: TimeSpanDep,
    kind: Annotated[str | None, Query(max_length=64, pattern=r"^[A-Za-z0-9_.:-]+$")] = None,
    limit: Annotated[int, Query(ge=1, le=10_000)] = 500,
) -> dict[str, Any]:
    """Events (goals, gain changes, controller switches, navigator transitions, refusals), oldest first;
    the newest ``limit`` of the range."""
    registry.require(robot_id)
    start, end = span.bounds()
    return {"robot_id": robot_id, "events": storage.events(robot_id, start, end, limit, kind)}


@router.get("/robots/{robot_id}/map", responses={404: {"description": "unknown robot or no map"}, **ok(MapBody)})
def robot_map(
    robot_id: RobotId,
    registry: RegistryDep,
    maps: MapsDep,
    _: ViewerAuth,
    encoding: Annotated[Literal["list", "zlib_b64"], Query(description="cells as a JSON list or compressed")] = "list",
) -> Response:
    """Latest OccupancyGrid (docs/protocol.md). If none is stored, the robot is asked for it (zenoh)."""
    registry.require(robot_id)
    text = maps.json(robot_id, encoding)
    if text is None and maps.gateway.running:
        maps.fetch(robot_id)
        text = maps.json(robot_id, encoding)
    if text is None:
        raise HTTPException(404, f"no map of robot {robot_id!r} is known and the robot did not serve one")
    return Response(text, media_type="application/json")


@router.get("/robots/{robot_id}/plans", responses={**_NUM_404, **ok(RobotPlans)})
def plans(robot_id: RobotId, registry: RegistryDep, latest: LatestDep, _: ViewerAuth) -> dict[str, Any]:
    """Latest global and local plans (``null`` if none yet)."""
    registry.require(robot_id)
    return {"robot_id": robot_id, "global": _latest_json(latest, robot_id, "plan/global"),
            "local": _latest_json(latest, robot_id, "plan/local")}


@router.get("/robots/{robot_id}/scan", responses={404: {"description": "unknown robot or no scan"}, **ok(Scan)})
def scan(robot_id: RobotId, registry: RegistryDep, latest: LatestDep, _: ViewerAuth) -> dict[str, Any]:
    """Latest laser scan (kept in memory only)."""
    registry.require(robot_id)
    m = latest.get(robot_id, "scan")
    if m is None:
        raise HTTPException(404, f"no scan of robot {robot_id!r} received since the service started")
    return m.model_dump(mode="json", exclude_none=True)

