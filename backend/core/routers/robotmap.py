"""Maps of robots that serve none themselves: posted by the robot, or attached from the page.

* ``PUT /api/robots/{id}/map`` (ingest token): the robot posts its map.
* ``PUT /api/robots/{id}/map/attach`` (control token): the page (or an operator) attaches a map file to a
  robot the service already knows.

Both take one JSON body, in either of two forms:

* an OccupancyGrid (:class:`protocol.messages.OccupancyGrid`, the message zenoh robots serve: ``info`` with
  ``resolution``, ``width``, ``height``, ``origin``, and ``data`` or ``data_zlib_b64``);
* a ROS map_server map: ``{"yaml": "<the map YAML text>", "pgm_base64": "<the PGM file, base64>"}``; the
  YAML's ``image`` key is not read (the image is the one sent), every other key means what map_server
  reads it as (:func:`planner.maps.parse_map_yaml`, :func:`planner.maps.parse_pgm`).

Limits: the body is at most ``ABHSMC_MAX_BODY_BYTES`` (1 MiB; 413 past it, before anything is parsed), the
YAML text at most :data:`MAX_YAML_CHARS` characters, and the map at most the cells and dimensions a zenoh
robot's map may have (:data:`protocol.messages.MAX_GRID_CELLS`, 65 536 cells a side); resolution and origin
must be finite. A bad body is answered 422 with one error per problem, each naming its field. Only robots that
post over HTTP or the Firebase API take a map here (409 for one reached over zenoh or ROS 2: its map comes from
there). The map is stored as a zenoh robot's is (:meth:`backend.core.maps.MapCache.offer`, at most one
stored map a second per robot, a newer one waiting for its turn), so ``GET /api/robots/{id}/map`` serves it,
the live pages receive it, and the robot's capabilities gain ``map``.
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import time
from typing import Any

import numpy as np
from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field, ValidationError

from backend.core.auth import ControlAuth, IngestAuth
from backend.core.capabilities import MAILBOX_SOURCES
from backend.core.deps import (
    RobotId,
    get_capabilities,
    get_hub,
    get_ingest,
    get_maps,
    get_registry,
    get_settings,
)
from backend.core.samples import SampleValidationError, body_limit, parse_body_json, read_limited_body
from planner.maps import MapFormatError, map_from_image, parse_map_yaml, parse_pgm
from protocol.live import RobotAdded, RobotInfo
from protocol.messages import MAX_GRID_CELLS, OccupancyGrid, Pose2D

router = APIRouter(prefix="/api/robots", tags=["maps"])

#: the longest map YAML text taken [characters] (a map_server YAML is a few lines)
MAX_YAML_CHARS = 16_384
#: the most cells along either side (the OccupancyGrid's own bound)
MAX_SIDE_CELLS = 65_536


class RosMapBody(BaseModel):
    """A ROS map_server map: its YAML text and its PGM image (P5 or P2), base64 encoded."""

    yaml: str = Field(max_length=MAX_YAML_CHARS, description="the map YAML (resolution, origin, negate, "
                      "occupied_thresh, free_thresh, mode; `image` is not read)",
                      examples=["image: map.pgm\nresolution: 0.05\norigin: [-1.0, -1.0, 0.0]\n"])
    pgm_base64: str = Field(description="the PGM file, base64 encoded")


class MapStored(BaseModel):
    """The map was taken."""

    robot_id: str
    width: int = Field(description="cells along x")
    height: int = Field(description="cells along y")
    resolution: float = Field(description="cell edge [m/cell]")
    pending: bool = Field(description="true: a map of this robot was stored less than a second ago; this one is "
                                      "stored when that second ends (a newer one replaces it)")


def _inline(model: type[BaseModel]) -> dict[str, Any]:
    """The model's JSON schema with its ``$defs`` written in place (the request body's schema stands alone)."""
    schema = model.model_json_schema()
    defs = schema.pop("$defs", {})

    def walk(node: Any) -> Any:
        if isinstance(node, dict):
            ref = node.get("$ref", "")
            if ref.startswith("#/$defs/"):
                return walk(defs[ref.removeprefix("#/$defs/")])
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v) for v in node]
        return node

    return walk(schema)


_BODY_SCHEMA = {"oneOf": [_inline(OccupancyGrid), _inline(RosMapBody)]}
_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"model": MapStored, "description": "the map is stored (or waits its turn: `pending`)"},
    404: {"description": "unknown robot (attach only: the robot must have been heard from)"},
    409: {"description": "the robot is reached over zenoh or ROS 2 (its map comes from there), or it is new and "
                         "the ingest token has created ABHSMC_MAX_ROBOTS_PER_TOKEN robots (`limit: \"robots\"`)"},
    413: {"description": "body over the size limit (1 MiB)"},
    422: {"description": "not a map: each error names the field"},
}


class MapBodyError(ValueError):
    """A map body was refused; ``errors`` lists FastAPI-shaped error dicts (``loc`` starts with ``body``)."""

    def __init__(self, errors: list[dict[str, Any]]) -> None:
        self.errors = errors
        super().__init__("; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in errors))


def _error(loc: list[Any], msg: str, kind: str = "value_error") -> MapBodyError:
    return MapBodyError([{"loc": ["body", *loc], "msg": msg, "type": kind}])


def _pydantic_errors(exc: ValidationError, prefix: tuple[Any, ...] = ()) -> MapBodyError:
    return MapBodyError([{"loc": ["body", *prefix, *e["loc"]], "msg": e["msg"], "type": e["type"]}
                         for e in exc.errors(include_url=False, include_input=False)])


def _ros_map(body: dict[str, Any], robot_id: str) -> OccupancyGrid:
    try:
        ros = RosMapBody.model_validate(body, strict=True)
    except ValidationError as exc:
        raise _pydantic_errors(exc) from None
    try:
        meta = parse_map_yaml(ros.yaml, "yaml")
    except MapFormatError as exc:
        raise _error(["yaml"], str(exc)) from None
    # base64 is 4 characters per 3 bytes: the image's size is known before it is decoded
    if len(ros.pgm_base64) // 4 * 3 > 2 * MAX_GRID_CELLS:
        raise _error(["pgm_base64"], "the image is larger than any map the service takes")
    try:
        data = base64.b64decode(ros.pgm_base64, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise _error(["pgm_base64"], f"not valid base64: {exc}") from None
    try:
        img = parse_pgm(data, "pgm_base64", max_pixels=MAX_GRID_CELLS)
    except MapFormatError as exc:
        raise _error(["pgm_base64"], str(exc)) from None
    if max(img.shape) > MAX_SIDE_CELLS:
        raise _error(["pgm_base64"], f"the image is {img.shape[1]}x{img.shape[0]} pixels; at most "
                                     f"{MAX_SIDE_CELLS} a side")
    try:
        occ = map_from_image(meta, img)
        x, y, yaw = occ.origin
        return OccupancyGrid.from_cells(np.asarray(occ.grid), occ.resolution_m, Pose2D(x=x, y=y, theta=yaw),
                                        compress=True, robot_id=robot_id)
    except ValidationError as exc:
        raise _pydantic_errors(exc, ("yaml",)) from None
    except ValueError as exc:
        raise _error(["yaml"], str(exc)) from None


def parse_map_body(raw: bytes, robot_id: str, max_depth: int) -> OccupancyGrid:
    """The map of a request body: an OccupancyGrid object, or ``{"yaml": ..., "pgm_base64": ...}``.

    Raises
    ------
    MapBodyError
        Not JSON, neither form, or a form with a bad field (each error names it).
    """
    try:
        body = parse_body_json(raw, max_depth)
    except SampleValidationError as exc:
        raise MapBodyError([{**e, "msg": e["msg"].replace("one sample) or an array of samples", "a map)")}
                            for e in exc.errors]) from None
    if not isinstance(body, dict):
        raise _error([], "send a JSON object: an OccupancyGrid, or {\"yaml\": ..., \"pgm_base64\": ...}", "type_error")
    if "yaml" in body or "pgm_base64" in body:
        return _ros_map(body, robot_id)
    if "info" not in body:
        raise _error([], "neither an OccupancyGrid (no `info`) nor a ROS map (no `yaml` and `pgm_base64`)", "missing")
    body = {k: v for k, v in body.items() if k != "robot_id"}  # the robot is the one in the path
    try:
        return OccupancyGrid.model_validate({**body, "robot_id": robot_id})
    except ValidationError as exc:
        raise _pydantic_errors(exc) from None


async def _take(request: Request, robot_id: str, source: str) -> JSONResponse:
    limit = body_limit(request)
    raw = await read_limited_body(request, limit)
    if raw is None:
        return JSONResponse({"detail": f"request body larger than {limit} bytes; send the OccupancyGrid with "
                                       "`data_zlib_b64` (about 50 times smaller)"}, status_code=413)
    settings = get_settings(request)
    try:
        grid = await asyncio.to_thread(parse_map_body, raw, robot_id, settings.max_json_depth)
    except MapBodyError as exc:
        return JSONResponse({"detail": exc.errors}, status_code=422)
    registry = get_registry(request)
    registry.seen(robot_id, source, None, time.time())
    maps = get_maps(request)
    stored = await asyncio.to_thread(maps.offer, robot_id, grid, source, time.time())
    if get_capabilities(request).mark_map(robot_id):
        get_hub(request).broadcast(RobotAdded(robot=RobotInfo(**registry.info(robot_id))))
    info = grid.info
    return JSONResponse(MapStored(robot_id=robot_id, width=info.width, height=info.height,
                                  resolution=info.resolution, pending=not stored).model_dump())


def _refuse_other_transport(registry, robot_id: str) -> str | None:
    source = registry.source_of(robot_id)
    if source is not None and source not in MAILBOX_SOURCES:
        raise HTTPException(409, f"robot {robot_id!r} is reached over {source}; its map comes from there "
                                 "(a map is posted here only for robots that post over HTTP or the Firebase API)")
    return source


_OPENAPI = {"requestBody": {"required": True, "content": {"application/json": {"schema": _BODY_SCHEMA}}}}


@router.put("/{robot_id}/map", responses=_RESPONSES, openapi_extra=_OPENAPI,
            summary="A robot posts its map (an OccupancyGrid, or a ROS map YAML + PGM)")
async def put_map(robot_id: RobotId, request: Request, _: IngestAuth) -> JSONResponse:
    """The robot's own map (ingest token): an OccupancyGrid body, or ``{"yaml": ..., "pgm_base64": ...}``;
    a robot not heard from yet is registered as posting over HTTP."""
    registry = get_registry(request)
    source = _refuse_other_transport(registry, robot_id)
    # a new robot counts against the ingest token's robots, as its first telemetry would (409 past them)
    get_ingest(request).check_new_robot(robot_id)
    return await _take(request, robot_id, source or "http")


@router.put("/{robot_id}/map/attach", responses=_RESPONSES, openapi_extra=_OPENAPI,
            summary="Attach a map file to a robot that serves none (the page's \"attach map\")")
async def attach_map(robot_id: RobotId, request: Request, _: ControlAuth) -> JSONResponse:
    """A map for a known robot that posts over HTTP or Firebase (control token), in the same two forms."""
    registry = get_registry(request)
    registry.require(robot_id)
    source = _refuse_other_transport(registry, robot_id)
    return await _take(request, robot_id, source or "http")
