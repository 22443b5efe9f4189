"""Capabilities and the command mailbox of robots that post over HTTP or the Firebase API.

* ``GET /api/robots/{id}/capabilities`` (viewer): what the robot can do and why the rest is absent.
* ``PUT /api/robots/{id}/capabilities`` (ingest token): an HTTP robot says what it accepts.
* ``GET /api/robots/{id}/commands?wait_s=&after=`` (ingest token): the robot's long-poll for its commands.
* ``POST /api/robots/{id}/commands/{command_id}/ack`` (ingest token): the robot acknowledges one, accepted
  or refused with its reason.
* ``POST /api/robots/{id}/commands`` (control token): queue a command of any kind the mailbox carries
  (``goal``, ``cancel``, ``gains``, ``controller``, ``mission``); the page's goal, cancel and gains for such a
  robot go through the usual command routes, which queue them here too.
* ``GET /api/robots/{id}/mailbox`` (viewer): every command kept for the robot with its state.

See :mod:`backend.core.mailbox` for the states, bounds and expiry.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, Query
from pydantic import BaseModel, ConfigDict, Field, StrictBool, ValidationError

from backend.core.auth import ControlAuth, IngestAuth, ViewerAuth
from backend.core.capabilities import MAILBOX_SOURCES, CapabilityError, parse_declaration
from backend.core.deps import (
    CapabilitiesDep,
    EventsDep,
    HubDep,
    MailboxDep,
    RegistryDep,
    RobotId,
    SettingsDep,
)
from backend.core.events import EventLog
from backend.core.mailbox import COMMAND_ID_PATTERN, KIND_CAPABILITY, KINDS
from protocol.live import RobotAdded, RobotInfo
from protocol.messages import CancelCommand, ControllerCommand, GainsCommand, GoalCommand, MissionCommand

#: the protocol's model of each kind's payload (what the robot receives is what its zenoh peer would)
KIND_MODELS = {"goal": GoalCommand, "cancel": CancelCommand, "gains": GainsCommand,
               "controller": ControllerCommand, "mission": MissionCommand}

router = APIRouter(prefix="/api/robots", tags=["mailbox"])

_ROBOT_404 = {404: {"description": "unknown robot"}}
_INGEST_401 = {401: {"description": "missing or wrong ingest token"}}

CommandId = Annotated[str, Path(pattern=COMMAND_ID_PATTERN, max_length=21, description="the command's id",
                                examples=["c1766595000001"])]


class CapabilityDeclaration(BaseModel):
    """What an HTTP or Firebase robot accepts besides telemetry."""

    model_config = ConfigDict(extra="forbid")

    accepts: list[str] | dict[str, bool] = Field(
        description="capability names (goal, cancel, gains, controller, map, mission), or {name: true|false}",
        examples=[["goal", "cancel", "gains"]])


class Ack(BaseModel):
    """The robot's answer to a command (the body is optional: no body means accepted)."""

    model_config = ConfigDict(extra="forbid")

    accepted: StrictBool = True
    reason: str | None = Field(None, max_length=500, description="why the robot refused it (or a note)")


class QueuedCommand(BaseModel):
    """A command of any kind the mailbox carries; the payload is a JSON object (size and depth bounded)."""

    model_config = ConfigDict(extra="forbid")

    kind: str = Field(description=f"one of {', '.join(KINDS)}")
    payload: dict[str, Any] = Field(default_factory=dict)


def declare(registry, capabilities, hub, events: EventLog | None, robot_id: str, accepts: Any) -> dict[str, Any]:
    """Record a robot's declaration (REST or Firebase) and tell the live pages; returns its capabilities.

    Raises
    ------
    CapabilityError
        An unknown name (the message says which and what may be declared).
    """
    names = parse_declaration(accepts)
    if capabilities.declare(robot_id, names):
        info = registry.info(robot_id)
        hub.broadcast(RobotAdded(robot=RobotInfo(**info)))
        if events is not None:
            events.add(robot_id, "capabilities", {"can": info["capabilities"]["can"]}, None, "service")
    return registry.info(robot_id)["capabilities"]


def _mailbox_robot(registry, robot_id: str) -> str:
    registry.require(robot_id)
    source = registry.source_of(robot_id)
    if source not in MAILBOX_SOURCES:
        raise HTTPException(409, f"robot {robot_id!r} is reached over {source}, not through a mailbox; only robots "
                                 "posting over HTTP or the Firebase API read commands here")
    return source


@router.get("/{robot_id}/capabilities", responses=_ROBOT_404)
def get_capabilities(robot_id: RobotId, registry: RegistryDep, _: ViewerAuth) -> dict[str, Any]:
    """What the robot can do: ``can`` (names), ``declared`` (it said so; else inferred from its source),
    ``commands_via`` (``zenoh``, ``ros2`` or ``mailbox``) and ``why_not`` (absent name -> the reason)."""
    registry.require(robot_id)
    return {"robot_id": robot_id, **registry.info(robot_id)["capabilities"]}


@router.put("/{robot_id}/capabilities",
            responses={**_ROBOT_404, **_INGEST_401,
                       409: {"description": "the robot is reached over zenoh or ROS 2; its capabilities follow"},
                       422: {"description": "an unknown capability name"}})
def put_capabilities(robot_id: RobotId, body: CapabilityDeclaration, registry: RegistryDep,
                     capabilities: CapabilitiesDep, hub: HubDep, events: EventsDep, _: IngestAuth) -> dict[str, Any]:
    """An HTTP or Firebase robot says what it accepts besides telemetry (replacing what it said before).

    The robot must have posted telemetry once (404 before). Commands it accepts are queued in its mailbox;
    the page shows their controls."""
    _mailbox_robot(registry, robot_id)
    try:
        got = declare(registry, capabilities, hub, events, robot_id, body.accepts)
    except CapabilityError as exc:
        raise HTTPException(422, [{"loc": ["body", "accepts"], "type": "value_error", "msg": str(exc)}]) from None
    return {"robot_id": robot_id, **got}


@router.get("/{robot_id}/commands",
            responses={**_ROBOT_404, **_INGEST_401,
                       409: {"description": "the robot is reached over zenoh or ROS 2, not through a mailbox"},
                       422: {"description": "wait_s or after out of range"},
                       429: {"description": "too many long-polls wait on this robot at once"}})
async def read_commands(
    robot_id: RobotId,
    registry: RegistryDep,
    mailbox: MailboxDep,
    settings: SettingsDep,
    _: IngestAuth,
    wait_s: Annotated[float, Query(ge=0.0, le=600.0, allow_inf_nan=False,
                                   description="wait up to this long for a command [s] (at most "
                                               "ABHSMC_COMMANDS_MAX_WAIT_S, 30 s by default)")] = 0.0,
    after: Annotated[int, Query(ge=0, le=2**62, description="only commands with a larger seq (the largest one "
                                                            "handled; 0 after a restart)")] = 0,
) -> dict[str, Any]:
    """The robot's unfinished commands (oldest first) with ``seq > after``, waiting up to ``wait_s`` for one.

    Each is ``{command_id, seq, kind, payload, state, created_s, expires_s}``; the pending ones become
    ``delivered``. Acknowledge each with ``POST .../commands/{command_id}/ack``. ``after`` in the answer is
    the largest ``seq`` returned (or the one given), to pass on the next call."""
    if wait_s > settings.commands_max_wait_s:
        raise HTTPException(422, [{"loc": ["query", "wait_s"], "type": "less_than_equal",
                                   "msg": f"wait_s must be at most {settings.commands_max_wait_s:g} s "
                                          "(ABHSMC_COMMANDS_MAX_WAIT_S); poll again after it"}])
    _mailbox_robot(registry, robot_id)
    got = await mailbox.wait(robot_id, after, wait_s)
    return {"robot_id": robot_id, "commands": [c.for_robot() for c in got],
            "after": max([after, *(c.seq for c in got)])}


@router.post("/{robot_id}/commands/{command_id}/ack",
             responses={404: {"description": "unknown robot, or no such command in its mailbox"}, **_INGEST_401,
                        409: {"description": "the command expired, or was acknowledged with the other answer"}})
def ack_command(robot_id: RobotId, command_id: CommandId, registry: RegistryDep, mailbox: MailboxDep,
                _: IngestAuth, body: Ack | None = None) -> dict[str, Any]:
    """The robot acknowledges a command: accepted (no body, or ``{"accepted": true}``) or refused
    (``{"accepted": false, "reason": "..."}``); the page shows which. Repeating an ack is harmless."""
    _mailbox_robot(registry, robot_id)
    body = body or Ack()
    return mailbox.ack(robot_id, command_id, body.accepted, body.reason).view()


@router.post("/{robot_id}/commands",
             responses={**_ROBOT_404, 401: {"description": "missing or wrong control token"},
                        409: {"description": "the robot does not take this kind (reason), or is not reached "
                                             "through a mailbox"},
                        422: {"description": "unknown kind, or a payload too large or too deep"},
                        429: {"description": "the robot's mailbox is full of unacknowledged commands"}})
def queue_command(robot_id: RobotId, body: QueuedCommand, registry: RegistryDep, mailbox: MailboxDep,
                  capabilities: CapabilitiesDep, _: ControlAuth) -> dict[str, Any]:
    """Queue a command of any kind for an HTTP or Firebase robot, its payload checked as the command's own
    route checks it (:data:`KIND_MODELS`: a mission's waypoints, a goal's coordinates, ...) and for size
    and depth. Answers the queued command (state ``pending``)."""
    source = _mailbox_robot(registry, robot_id)
    if body.kind not in KINDS:
        raise HTTPException(422, [{"loc": ["body", "kind"], "type": "value_error",
                                   "msg": f"unknown command kind {body.kind[:64]!r}; choose one of {', '.join(KINDS)}"}])
    if isinstance(body.payload, dict):  # its size and depth are the mailbox's check; its fields the model's
        try:
            KIND_MODELS[body.kind].model_validate(body.payload)
        except ValidationError as exc:
            raise HTTPException(422, [{"loc": ["body", "payload", *map(str, e["loc"])], "type": e["type"],
                                       "msg": e["msg"]} for e in exc.errors()[:20]]) from None
    why = capabilities.allows(robot_id, source, KIND_CAPABILITY[body.kind], "real")
    if why is not None:
        raise HTTPException(409, why)
    return mailbox.post(robot_id, body.kind, body.payload).view()


@router.get("/{robot_id}/mailbox", responses=_ROBOT_404)
def list_mailbox(robot_id: RobotId, registry: RegistryDep, mailbox: MailboxDep, _: ViewerAuth) -> dict[str, Any]:
    """Every command kept for the robot, oldest first, with its state (pending, delivered, acknowledged with
    ``accepted`` and ``reason``, or expired)."""
    registry.require(robot_id)
    return {"robot_id": robot_id, "commands": [c.view() for c in mailbox.commands(robot_id)]}
