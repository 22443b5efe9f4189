"""The service's websocket messages (``/ws``): one pydantic model per ``type``, in both directions.

Every message is a JSON object whose ``type`` names its model. Server to browser: :class:`Hello`,
:class:`Subscribed`, :class:`Snapshot`, the live updates, :class:`Pong`, :class:`Error`. Browser to
server: :class:`AuthRequest`, :class:`SubscribeRequest`, :class:`UnsubscribeRequest` and
:class:`PingRequest`, read by :func:`parse_client_message`, which refuses a bad message with a
:class:`ClientMessageError` whose text says what is wrong and how to fix it. Robot messages (``status``, ``gains``,
``plan``, ``scan``, ``map``) embed the wire model of :mod:`protocol.messages` in its compact form
(fields that are ``None`` left out, as on zenoh); the envelope itself always has all its keys.

:func:`dumps` serialises a model to compact JSON text in one call into pydantic-core (no
``model_dump`` + ``json.dumps``); NaN and infinity become ``null`` (they are refused at ingest, this is
the last line of defence).
"""

from __future__ import annotations

import json
import math
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainSerializer,
    TypeAdapter,
    ValidationError,
    field_validator,
)
from pydantic_core import PydanticCustomError

from protocol.keys import is_valid_robot_id
from protocol.messages import Gains, LaserScan, OccupancyGrid, Path, Status


def _compact(m: BaseModel | None) -> dict[str, Any] | None:
    return None if m is None else m.model_dump(mode="json", exclude_none=True)


def _compact_gains(m: Gains | None) -> dict[str, Any] | None:
    # the gain specification is served by GET /api/robots/{id}/gains; live messages carry the values
    return None if m is None else m.model_dump(mode="json", exclude_none=True, exclude={"specs"})


#: a robot message embedded compactly (``None`` fields omitted, as on zenoh)
CompactStatus = Annotated[Status, PlainSerializer(_compact, return_type=dict | None)]
CompactGains = Annotated[Gains, PlainSerializer(_compact_gains, return_type=dict | None)]
CompactPath = Annotated[Path, PlainSerializer(_compact, return_type=dict | None)]
CompactScan = Annotated[LaserScan, PlainSerializer(_compact, return_type=dict | None)]
CompactGrid = Annotated[OccupancyGrid, PlainSerializer(_compact, return_type=dict | None)]


class LiveMessage(BaseModel):
    """Base of the websocket messages."""

    model_config = ConfigDict(extra="forbid", ser_json_inf_nan="null")


class RobotInfo(BaseModel):
    """A robot as the service knows it (also ``GET /api/robots``)."""

    model_config = ConfigDict(extra="forbid")

    robot_id: str
    kind: Literal["sim", "real"]
    source: Literal["zenoh", "http", "firebase", "ros2"]
    first_seen_s: float
    last_seen_s: float
    online: bool
    nav_state: str | None = None
    controller_id: str | None = None
    capabilities: dict[str, Any] | None = Field(
        None, description="what the robot can do: can (names), declared, commands_via, why_not (name -> reason)")


class Hello(LiveMessage):
    """First message on every connection."""

    type: Literal["hello"] = "hello"
    server_time_s: float
    robots: list[RobotInfo]
    telemetry_hz: float = Field(description="per-client, per-robot telemetry limit (0 = unlimited)")
    snapshot_s: float = Field(description="default seconds of telemetry in a snapshot")


class Subscribed(LiveMessage):
    """Answer to ``subscribe`` (with ``snapshots`` and ``unknown``) and ``unsubscribe`` (without)."""

    type: Literal["subscribed"] = "subscribed"
    robots: list[str]
    snapshots: list[str] | None = Field(None, description="robots whose snapshot follows")
    unknown: list[str] | None = Field(None, description="robots never heard from (their messages follow)")


class Pong(LiveMessage):
    type: Literal["pong"] = "pong"
    server_time_s: float
    id: Any = Field(None, description="the ping's id, echoed")


class Error(LiveMessage):
    type: Literal["error"] = "error"
    message: str


class Dropped(LiveMessage):
    """Telemetry samples dropped for this client so far (its queue overflowed)."""

    type: Literal["dropped"] = "dropped"
    telemetry_dropped: int


class TelemetryUpdate(LiveMessage):
    """One telemetry sample (contract field names, ``None`` fields omitted)."""

    type: Literal["telemetry"] = "telemetry"
    robot_id: str
    source: Literal["zenoh", "http", "firebase", "ros2"]
    sample: dict[str, Any]


class PlanUpdate(LiveMessage):
    type: Literal["plan"] = "plan"
    robot_id: str
    kind: Literal["global", "local"]
    path: CompactPath


class ScanUpdate(LiveMessage):
    type: Literal["scan"] = "scan"
    robot_id: str
    scan: CompactScan


class GainsUpdate(LiveMessage):
    type: Literal["gains"] = "gains"
    robot_id: str
    gains: CompactGains


class StatusUpdate(LiveMessage):
    type: Literal["status"] = "status"
    robot_id: str
    status: CompactStatus


class EventRecord(BaseModel):
    """An event as stored and streamed (robot events, command results, navigator transitions)."""

    model_config = ConfigDict(extra="forbid")

    t_wall_s: float
    t_robot_s: float | None
    kind: str
    detail: dict[str, Any]
    source: Literal["robot", "service"]


class EventUpdate(LiveMessage):
    type: Literal["event"] = "event"
    robot_id: str
    event: EventRecord


class RobotAdded(LiveMessage):
    """A robot was heard from for the first time (sent to every client)."""

    type: Literal["robot"] = "robot"
    robot: RobotInfo


class MapUpdate(LiveMessage):
    """The robot's map in the client's encoding (``list``: ``data``; ``zlib_b64``: ``data_zlib_b64``)."""

    type: Literal["map"] = "map"
    robot_id: str
    encoding: Literal["list", "zlib_b64"]
    map: CompactGrid


class Plans(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    global_: CompactPath | None = Field(None, alias="global", serialization_alias="global")
    local: CompactPath | None = None


class Snapshot(LiveMessage):
    """Everything known of one robot, sent after ``subscribe``; live messages continue after it."""

    type: Literal["snapshot"] = "snapshot"
    robot_id: str
    robot: RobotInfo
    status: CompactStatus | None
    gains: CompactGains | None
    plans: Plans
    scan: CompactScan | None
    map_encoding: Literal["list", "zlib_b64"]
    map: CompactGrid | None
    telemetry_s: float
    telemetry: list[dict[str, Any]]


def dumps(message: LiveMessage, exclude_none: bool = False) -> str:
    """Compact JSON text of a websocket message (one pydantic-core call).

    ``exclude_none`` leaves out the envelope's optional keys that are ``None`` (e.g. the ``subscribed``
    answer to ``unsubscribe`` has no ``snapshots``).
    """
    return message.__pydantic_serializer__.to_json(message, by_alias=True, exclude_none=exclude_none).decode()


def telemetry_text(robot_id: str, source: str, sample: dict[str, Any]) -> str:
    """:class:`TelemetryUpdate` text of a validated sample (the hot path: no re-validation)."""
    m = TelemetryUpdate.model_construct(type="telemetry", robot_id=robot_id, source=source, sample=sample)
    return _TELEMETRY_SERIALIZER.to_json(m).decode()


_TELEMETRY_SERIALIZER = TelemetryUpdate.__pydantic_serializer__


# ---- browser to server ------------------------------------------------------------------------------

#: the most robot ids one ``subscribe`` may name
MAX_SUBSCRIBE_ROBOTS = 1000
#: the longest telemetry snapshot a ``subscribe`` may ask for [s]
MAX_SNAPSHOT_S = 3600.0
#: the longest token an ``auth`` message may carry [characters]
MAX_TOKEN_CHARS = 4096
#: the ``type`` of every message a browser may send
CLIENT_TYPES = ("auth", "subscribe", "unsubscribe", "ping")

_ROBOT_ID_RULE = "1 to 64 characters of letters, digits, '_' or '-', starting with a letter or digit (e.g. 'robot1')"


class ClientMessageError(ValueError):
    """A browser's message refused; ``str(exc)`` says what is wrong and how to fix it (sent as :class:`Error`).

    Attributes
    ----------
    message_type : str or None
        The message's ``type`` when it is one of :data:`CLIENT_TYPES` (a field was wrong), else None.
    """

    def __init__(self, text: str, message_type: str | None = None) -> None:
        super().__init__(text)
        self.message_type = message_type


def _not_null(value: Any) -> Any:
    """Refuse an explicit ``null`` for a field whose absence means "the default" (leave the key out instead)."""
    if value is None:
        raise PydanticCustomError("not_null", "null is not allowed here; leave the key out for the default")
    return value


def _robot_id_or_all(value: str) -> str:
    """``"*"`` or a robot id by the rule of :func:`protocol.keys.validate_robot_id`."""
    if value != "*" and not is_valid_robot_id(value):
        raise PydanticCustomError("robot_id", "invalid robot id {robot_id}", {"robot_id": value})
    return value


def _split_commas(value: Any) -> Any:
    """``"r1,r2"`` -> ``["r1", "r2"]`` (empty parts dropped); any other value unchanged."""
    if isinstance(value, str):
        return [r for r in value.split(",") if r]
    return value


def _star_as_list(value: Any) -> Any:
    """``"*"`` -> ``["*"]``; any other value unchanged."""
    return ["*"] if value == "*" else value


#: one entry of a ``subscribe``'s ``robots``: ``"*"`` (every robot) or a valid robot id
RobotSelector = Annotated[str, Field(strict=True), AfterValidator(_robot_id_or_all)]
#: seconds of telemetry in a snapshot [s], finite, in [0, :data:`MAX_SNAPSHOT_S`]
SnapshotSeconds = Annotated[float, Field(strict=True, ge=0.0, le=MAX_SNAPSHOT_S, allow_inf_nan=False)]
#: a viewer or control token, 1 to :data:`MAX_TOKEN_CHARS` characters
Token = Annotated[str, Field(strict=True, min_length=1, max_length=MAX_TOKEN_CHARS)]


class ClientMessage(BaseModel):
    """Base of the messages a browser sends. Keys a model does not name are ignored (an older service
    reads a newer page's messages); values are never coerced (``"5"`` is not a number, ``true`` is not
    a number)."""

    model_config = ConfigDict(extra="ignore", frozen=True)


class AuthRequest(ClientMessage):
    """``{"type": "auth", "token": "..."}``: the first message when reading needs the viewer token.

    Sent later, or when reading is open, it is accepted and changes nothing (a page sends the token it
    holds whether or not it is needed).
    """

    type: Literal["auth"]
    token: Token | None = Field(None, description="the viewer or control token (1 to 4096 characters)")


class SubscribeRequest(ClientMessage):
    """``{"type": "subscribe", ...}``: add robots to the subscription; a ``snapshot`` of each follows.

    Answered by :class:`Subscribed` (with ``snapshots`` and ``unknown``), then one :class:`Snapshot` per
    known robot.
    """

    type: Literal["subscribe"]
    robots: Annotated[list[RobotSelector], Field(strict=True, max_length=MAX_SUBSCRIBE_ROBOTS),
                      BeforeValidator(_split_commas)] = Field(
        default_factory=lambda: ["*"],
        description='robot ids (at most 1000), or ["*"] for every robot including those that appear later; '
                    'a string "r1,r2" is read as ["r1", "r2"]; default ["*"]')
    snapshot_s: Annotated[SnapshotSeconds | None, BeforeValidator(_not_null)] = Field(
        None, description="seconds of telemetry in each snapshot [s], in [0, 3600]; left out: the service's "
                          "default (ABHSMC_WS_SNAPSHOT_S)")
    map_encoding: Annotated[Literal["list", "zlib_b64"] | None, BeforeValidator(_not_null)] = Field(
        None, description="how maps are sent to this connection from now on: 'list' (cells as a JSON list) or "
                          "'zlib_b64' (zlib-compressed int8 cells in base64); left out: unchanged ('list' at first)")


class UnsubscribeRequest(ClientMessage):
    """``{"type": "unsubscribe", "robots": [...]}``: remove robots; ``["*"]`` (or ``"*"``) removes all.

    Answered by :class:`Subscribed` without ``snapshots`` and ``unknown``.
    """

    type: Literal["unsubscribe"]
    robots: Annotated[list[Annotated[str, Field(strict=True)]], Field(strict=True),
                      BeforeValidator(_star_as_list)] = Field(
        default_factory=list,
        description='robot ids to remove, or ["*"] for all (which also ends a subscription to every robot); '
                    "default: none")


class PingRequest(ClientMessage):
    """``{"type": "ping", "id": ...}``: answered by :class:`Pong` carrying the same ``id``."""

    type: Literal["ping"]
    id: Any = Field(None, description="any JSON value, echoed in the pong (no NaN or Infinity: JSON has none)")

    @field_validator("id")
    @classmethod
    def _finite(cls, value: Any) -> Any:
        if not _finite_json(value):
            raise ValueError("the id holds NaN or Infinity, which a pong cannot echo in JSON; use a finite "
                             "number or a string")
        return value


def _finite_json(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite_json(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite_json(v) for v in value)
    return True


#: a message from the browser, told apart by ``type``
AnyClientMessage = Annotated[AuthRequest | SubscribeRequest | UnsubscribeRequest | PingRequest,
                             Field(discriminator="type")]
_CLIENT_ADAPTER: TypeAdapter[AnyClientMessage] = TypeAdapter(AnyClientMessage)
_CLIENT_MODELS: dict[str, type[ClientMessage]] = {
    "auth": AuthRequest, "subscribe": SubscribeRequest, "unsubscribe": UnsubscribeRequest, "ping": PingRequest}
_TYPES_HINT = "use auth, subscribe, unsubscribe or ping"

#: the refusal text of each (type, field), ``{got}`` replaced by the value sent
_FIELD_REFUSALS: dict[tuple[str, str], str] = {
    ("auth", "token"): "auth: token must be a string of 1 to 4096 characters (the viewer or control token), "
                       "got {got}",
    ("subscribe", "robots"): "subscribe: 'robots' must be a list of at most 1000 robot ids, or [\"*\"] for all, "
                             "got {got}",
    ("subscribe", "snapshot_s"): "subscribe: snapshot_s must be a number in [0, 3600] (seconds of telemetry in "
                                 "the snapshot; leave it out for the default), got {got}",
    ("subscribe", "map_encoding"): "subscribe: map_encoding must be 'list' or 'zlib_b64', got {got}",
    ("unsubscribe", "robots"): "unsubscribe: 'robots' must be a list of robot ids or [\"*\"] for all, got {got}",
    ("ping", "id"): "ping: 'id' holds NaN or Infinity, which the pong cannot echo in JSON; use a finite number or "
                    "a string, got {got}",
}


def _show(value: Any, limit: int = 40) -> str:
    """A short JSON rendering of a value a client sent, for a refusal text."""
    try:
        text = json.dumps(value, ensure_ascii=True)
    except (TypeError, ValueError, RecursionError):
        text = f"a value of type {type(value).__name__}"
    return text if len(text) <= limit else text[:limit] + "..."


def _refusal(data: dict[str, Any], exc: ValidationError) -> str:
    """The text of a refused message: the first failing field in the model's field order."""
    errors = exc.errors(include_url=False)
    kind = errors[0]["type"]
    if kind == "union_tag_not_found":
        return f"a message needs a \"type\": {_TYPES_HINT}"
    if kind == "union_tag_invalid":
        return f"unknown message type {_show(data.get('type'))}; {_TYPES_HINT}"
    tag = str(errors[0]["loc"][0])
    by_field: dict[str, list[Any]] = {}
    for e in errors:
        if len(e["loc"]) > 1:
            by_field.setdefault(str(e["loc"][1]), []).append(e)
    for field in _CLIENT_MODELS[tag].model_fields:
        failed = by_field.get(field)
        if not failed:
            continue
        if (tag, field) == ("subscribe", "robots") and all(e["type"] == "robot_id" for e in failed):
            bad = [_show(e["input"], 24) for e in failed[:5]]
            return f"subscribe: invalid robot id(s) [{', '.join(bad)}]: use {_ROBOT_ID_RULE}, or \"*\" for all"
        text = _FIELD_REFUSALS.get((tag, field), f"{tag}: '{field}' is not valid, got {{got}}")
        value = data.get(field)
        # a token is never echoed back, only its shape
        got = (f"{len(value)} characters" if isinstance(value, str) else _show(value)) if field == "token" \
            else _show(value)
        return text.format(got=got)
    return f"{tag}: the message is not valid; {_TYPES_HINT} with the fields listed for each"


def parse_client_message(data: Any) -> AuthRequest | SubscribeRequest | UnsubscribeRequest | PingRequest:
    """Validate one decoded JSON message from the browser into its model.

    Parameters
    ----------
    data : Any
        The message as decoded from JSON (``json.loads`` of one text frame).

    Returns
    -------
    AuthRequest | SubscribeRequest | UnsubscribeRequest | PingRequest
        The model named by ``data["type"]``.

    Raises
    ------
    ClientMessageError
        When ``data`` is not an object, has no known ``type`` or a field is wrong; the text names the
        first wrong field (in the model's field order), what it must be and the value sent.
    """
    if not isinstance(data, dict):
        raise ClientMessageError(f"messages must be JSON objects with a \"type\", got {_show(data)}; {_TYPES_HINT}")
    try:
        return _CLIENT_ADAPTER.validate_python(data)
    except ValidationError as exc:
        t = data.get("type")
        raise ClientMessageError(_refusal(data, exc), t if isinstance(t, str) and t in _CLIENT_MODELS else None) from None

__all__ = [
    "CLIENT_TYPES", "MAX_SNAPSHOT_S", "MAX_SUBSCRIBE_ROBOTS", "MAX_TOKEN_CHARS", "AnyClientMessage", "AuthRequest",
    "ClientMessage", "ClientMessageError", "PingRequest", "RobotSelector", "SnapshotSeconds", "SubscribeRequest",
    "Token", "UnsubscribeRequest", "parse_client_message",
    "Dropped", "Error", "EventRecord", "EventUpdate", "GainsUpdate", "Hello", "LiveMessage", "MapUpdate",
    "PlanUpdate", "Plans", "Pong", "RobotAdded", "RobotInfo", "ScanUpdate", "Snapshot", "StatusUpdate",
    "Subscribed", "TelemetryUpdate", "dumps", "telemetry_text",
]
