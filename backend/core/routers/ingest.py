"""ESP32 HTTP ingest: ``POST /api/robots/{robot_id}/telemetry``.

The body is one telemetry sample (a JSON object) or an array of them, with the
contract's field names (:class:`protocol.messages.Telemetry`) or the ESP32
short aliases (``v, vr, w, wr, ex, ey, etheta, dist, t, x, y, theta``).  Only
the robot time (``t_robot_s`` / ``t``) is required.

* The body is read raw and parsed here, so a request **without any
  Content-Type header** (what ESP32 HTTP libraries send) is accepted; any
  Content-Type is tolerated.
* Validation is strict (no string-to-number coercion): NaN, +/-inf, wrong
  types, out-of-range values and unknown fields give **422** with one error per
  problem, each naming the sample index and the field as the client spelled it.
  A batch is all-or-nothing: if any sample is invalid nothing is stored.
* **2xx only after the rows are committed** to the database; then the samples
  are pushed to live websocket clients.
* Rate limits: per robot (``ingest_rate_hz``, burst ``ingest_burst``) and per ingest token, all robots
  sending with it together (``ingest_token_rate_hz``, burst ``ingest_token_burst``); 429 with
  ``Retry-After`` and ``limit`` naming which one.
* Ingest token required (``?auth=`` or ``Authorization: Bearer``); bodies over
  1 MiB give 413, and so do batches of more samples than the ingest burst (they could never be
  admitted, however long the robot waits); JSON nested deeper than ``max_json_depth`` (32) or an integer literal over 100 digits
  gives 422 (checked before the body costs deep recursion or a long integer conversion).
"""

from __future__ import annotations

import math
import time

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import JSONResponse

from backend.core import fastlane
from backend.core.auth import check_token
from backend.core.deps import RobotId, get_ingest, get_settings
from backend.core.errors import BatchTooLarge, RateLimited
from backend.core.samples import (
    SampleValidationError,
    body_limit,
    parse_body_json,
    parse_samples,
    read_limited_body,
)
from backend.core.schemas import IngestStored
from protocol.messages import Telemetry

# ---------------------------------------------------------------------------- the route

router = APIRouter(tags=["ingest"])

_SAMPLE_SCHEMA = {k: v for k, v in Telemetry.model_json_schema().items() if k != "$defs"}

_INGEST_RESPONSES = {
    200: {"model": IngestStored, "description": "the samples are committed"},
    401: {"description": "missing or wrong ingest token"},
    413: {"description": "body over the size limit (1 MiB), or more samples than the ingest burst (2000)"},
    422: {"description": "invalid sample(s), each error names the field; nothing stored"},
    409: {"description": "the robot id is online over zenoh or ROS 2; its stream comes from there (nothing stored)"},
    429: {"description": "per-robot or per-token ingest rate exceeded (`limit` says which; `Retry-After`)"},
}


async def _ingest_lean(request: Request) -> JSONResponse:
    """The same handler behind a plain Starlette route (no FastAPI dependency solving per request)."""
    try:
        return await ingest_telemetry(request.path_params["robot_id"], request)
    except HTTPException as exc:
        return JSONResponse({"detail": exc.detail}, status_code=exc.status_code, headers=exc.headers)


# registered before the documented route below, so it serves the requests; the APIRoute documents them
# and marked for the fast lane (backend.core.fastlane): found before the rest of the route table is walked
router.add_route("/api/robots/{robot_id}/telemetry", _ingest_lean, methods=["POST"], include_in_schema=False)
fastlane.mark(router.routes[-1])


@router.post(
    "/api/robots/{robot_id}/telemetry",
    status_code=200,
    summary="ESP32 ingest: store one telemetry sample or an array of samples",
    responses=_INGEST_RESPONSES,
    # the token is checked inline (no dependency to read the role from): declared here
    openapi_extra={"x-token-role": "ingest", "requestBody": {"required": True, "content": {"application/json": {"schema": {
        "oneOf": [_SAMPLE_SCHEMA, {"type": "array", "minItems": 1, "items": _SAMPLE_SCHEMA}]}}}}},
)
async def ingest_telemetry(robot_id: RobotId, request: Request) -> JSONResponse:
    """Store samples and answer ``200 {"stored": n, "robot_id": ...}`` once they are committed.

    The body may come with any Content-Type or none (ESP32 ``HTTPClient`` sends none).  Fields are the
    contract's (:class:`protocol.messages.Telemetry`) or the short aliases ``v, vr, w, wr, ex, ey,
    etheta, dist, t, x, y, theta``.  Only ``t_robot_s`` (``t``) is required.
    """
    # the parts are read with the dependency getters, not injected: the lean route above skips FastAPI's
    # dependency solving
    settings = get_settings(request)
    # the ingest token, checked inline (backend.core.auth.check_token): a sync dependency would cost a
    # thread-pool round trip per request
    check_token("ingest", settings, request.headers, request.query_params, request)
    limit = body_limit(request)
    raw = await read_limited_body(request, limit)
    if raw is None:
        return JSONResponse({"detail": f"request body larger than {limit} bytes; split the batch"},
                            status_code=413)
    now = time.time()
    try:
        samples = parse_samples(robot_id, parse_body_json(raw, settings.max_json_depth), now_s=now)
    except SampleValidationError as exc:
        return JSONResponse(exc.body(), status_code=422)
    try:
        n = await get_ingest(request).ingest_telemetry(robot_id, samples, source="http", kind="real")
    except BatchTooLarge as exc:
        return JSONResponse({"detail": f"{exc}; nothing of this request was stored", "burst": exc.burst,
                             "limit": exc.limit}, status_code=413)
    except RateLimited as exc:
        return JSONResponse({"detail": f"{exc}; nothing of this request was stored", "limit": exc.limit},
                            status_code=429,
                            headers={"Retry-After": str(max(1, math.ceil(exc.retry_after_s)))})
    return JSONResponse({"stored": n, "robot_id": robot_id}, status_code=200)
