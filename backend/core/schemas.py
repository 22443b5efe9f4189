"""The REST answers as pydantic models, for the OpenAPI document (``/docs``, ``/redoc``).

The routes build their answers as plain dicts (the hot paths stay free of a second validation); these
models only describe them (``responses={200: {"model": ...}}``), so ``/docs`` shows each field with its
unit instead of ``{"additionalProp1": {}}``. The tests validate real answers against them, so the two
cannot drift apart. Models allow extra fields where the robot's messages may carry more than is listed.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from protocol.messages import Gains, LaserScan, OccupancyGrid, Status
from protocol.messages import Path as PathMessage


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


# ---------------------------------------------------------------------------------------- errors
class ErrorBody(_Open):
    """A refusal: ``detail`` says what is wrong and how to fix it."""

    detail: str | list[dict[str, Any]] = Field(description="what is wrong and how to fix it")


class ValidationItem(_Open):
    loc: list[str | int] = Field(description="where: 'body', 'query' or 'path', then the field")
    msg: str = Field(description="what is wrong with it")
    type: str = Field(description="the kind of error, e.g. value_error, missing")


class ValidationErrorBody(_Open):
    """422: one error per problem, each naming the field; nothing was stored or done."""

    detail: list[ValidationItem]
    message: str | None = Field(None, description="the errors in one sentence")


class RateLimitedBody(_Open):
    """429: too many requests (``Retry-After`` says when to try again)."""

    detail: str
    limit: str | None = Field(None, description="which limit was hit")


# ---------------------------------------------------------------------------------------- commands
class CommandReplyBody(_Open):
    """The robot's answer to a command."""

    accepted: bool = Field(description="true: the robot took the command")
    reason: str | None = Field(None, description="why it was refused (null if accepted)")
    detail: dict[str, Any] | None = Field(None, description="extra result, e.g. {'obstacle_id': 'obs1'}")


class RefusedCommandBody(_Open):
    """409: the robot refused the command (or it does not apply to this robot)."""

    detail: Any = Field(description="the robot's reason")
    reason: str | None = None


# ---------------------------------------------------------------------------------------- ingest
class IngestStored(BaseModel):
    """The samples are committed to the database."""

    stored: int = Field(description="samples stored by this request")
    robot_id: str


# ---------------------------------------------------------------------------------------- tokens
Scope = Literal["read", "control", "ingest"]


class TokenInfo(BaseModel):
    """What the token sent as ``Authorization: Bearer`` is good for (the token itself is never echoed)."""

    presented: bool = Field(description="a Bearer token was sent")
    valid: bool = Field(description="it is one of the service's tokens (ingest, control or viewer)")
    roles: list[Literal["viewer", "control", "ingest"]] = Field(
        description="whose token it is; the control token is also good for reading (viewer)")
    scopes: list[Scope] = Field(description="what a request with this token may do: its roles' and the open ones")
    open: list[Scope] = Field(description="what needs no token on this service (that role's token is unset)")
    robots: Literal["all"] = Field(description="tokens are service-wide: they cover every robot")


# ---------------------------------------------------------------------------------------- read
class Health(_Open):
    status: Literal["ok", "degraded"] = Field(description="degraded while the database cannot store or serve")
    storage: str | None = Field(description="why the storage is degraded (null when ok)")
    zenoh: bool = Field(description="whether the zenoh bridge runs")
    zenoh_error: str | None = Field(description="why the zenoh bridge does not run")
    time_s: float = Field(description="the service's clock [unix s]")


class RobotInfo(_Open):
    robot_id: str
    kind: str = Field(description="sim or real")
    source: str = Field(description="zenoh, http, firebase or ros2: how it was last heard from")
    first_seen_s: float = Field(description="[unix s]")
    last_seen_s: float = Field(description="[unix s]")
    online: bool
    nav_state: str | None = Field(None, description="the navigator's state (status message)")
    controller_id: str | None = Field(None, description="the tracking controller it runs")


class RobotList(BaseModel):
    robots: list[RobotInfo]


class Plans(_Open):
    global_: PathMessage | None = Field(None, alias="global", description="the global plan (null: none yet)")
    local: PathMessage | None = Field(None, description="the local plan (null: none yet)")


class RobotState(_Open):
    robot: RobotInfo
    telemetry: dict[str, Any] | None = Field(description="the newest sample (Telemetry; theta_rad wrapped)")
    status: Status | None = Field(description="the newest Status message")
    gains: Gains | None = Field(description="the newest Gains message, without its specification")
    plans: Plans
    has_map: bool


class RobotGains(_Open):
    robot_id: str
    controller_id: str
    t_robot_s: float | None = Field(None, description="[s], robot clock")
    values: dict[str, Any] = Field(description="gain name -> value")
    specs: dict[str, dict[str, Any]] | None = Field(
        None, description="gain name -> type, unit, description, default, range (or choices)")


class Series(BaseModel):
    t: list[float] = Field(description="x values: t_wall_s [unix s] or t_robot_s [s] (time=robot)")
    v: list[float] = Field(description="the field's values, in its unit")
    n: int = Field(description="points in the range before downsampling")
    downsampled: bool


class TelemetryHistory(BaseModel):
    robot_id: str
    run_id: str | None
    start_s: float | None = Field(description="[unix s]")
    end_s: float | None = Field(description="[unix s]")
    time: Literal["wall", "robot"]
    max_points: int
    rows: int = Field(description="samples read")
    truncated: bool = Field(description="the range held more samples than one read covers")
    series: dict[str, Series] = Field(description="field name -> series")


class RunInfo(_Open):
    run_id: str | None
    first_s: float | None = Field(description="t_wall_s of the first sample [unix s]")
    last_s: float | None = Field(description="t_wall_s of the last sample [unix s]")
    samples: int


class Runs(BaseModel):
    robot_id: str
    runs: list[RunInfo]


class EventRow(_Open):
    t_wall_s: float | None = Field(None, description="[unix s]")
    kind: str | None = None


class Events(BaseModel):
    robot_id: str
    events: list[EventRow]


class RobotPlans(_Open):
    robot_id: str
    global_: PathMessage | None = Field(None, alias="global", description="the global plan (null: none yet)")
    local: PathMessage | None = Field(None, description="the local plan (null: none yet)")


#: the latest laser scan and map are served as their messages
Scan = LaserScan
MapBody = OccupancyGrid


def ok(model: type[BaseModel], description: str = "OK") -> dict[int, dict[str, Any]]:
    """``responses`` entry documenting a 200 answer with ``model``."""
    return {200: {"model": model, "description": description}}


__all__ = ["CommandReplyBody", "ErrorBody", "Events", "Health", "IngestStored", "MapBody", "Plans",
           "RateLimitedBody", "RefusedCommandBody", "RobotGains", "RobotInfo", "RobotList", "RobotPlans",
           "RobotState", "Runs", "Scan", "Series", "TelemetryHistory", "TokenInfo", "ValidationErrorBody", "ok"]
