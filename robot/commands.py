"""The robot's commands: one handler per command key, applied to the simulation between two steps.

:data:`COMMANDS` maps a command key of :mod:`protocol.keys` (``cmd/goal``, ``cmd/gains``,
``cmd/controller``, ``cmd/cancel``, ``cmd/obstacle``, ``cmd/mission``) to its handler ``handler(sim, payload) ->
Outcome``. A handler parses the JSON payload, applies it to the :class:`robot.simulation.RobotSimulation`
atomically (all or nothing) and says what happened: the :class:`protocol.messages.CommandReply`, the
events to report, and which topics to publish again. A handler refuses bad input with a reply, never
raises for it. No zenoh here: the robot process (:mod:`robot.node`) serves the queries, carries out
the outcome and replies.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from protocol import keys
from protocol.messages import (
    CancelCommand,
    CommandReply,
    ControllerCommand,
    GainsCommand,
    GoalCommand,
    MissionCommand,
    ObstacleCommand,
)
from robot.messages import error_text, gain_values, obstacle_list
from robot.simulation import RobotSimulation


@dataclass
class Outcome:
    """What applying one command did.

    Attributes
    ----------
    reply : CommandReply
        The answer to the query (accepted, or refused with the reason).
    events : list of (kind, detail)
        Events to report in the next status.
    publish : tuple of str
        Topics (:mod:`protocol.keys`: ``plan/global``, ``gains``, ``status``) to publish again, in order.
    user_command : bool
        A user took over (stops the automatic goals of the demo).
    obstacles : list of dict or None
        The obstacles after an obstacle edit (the process then knows the set it last reported).
    """

    reply: CommandReply
    events: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    publish: tuple[str, ...] = ()
    user_command: bool = False
    obstacles: list[dict[str, Any]] | None = None


def _parse(model, data: bytes):
    if not data:
        raise ValueError(f"empty payload: send the {model.__name__} JSON (see docs/protocol.md)")
    return model.from_bytes(data)


def _refused(exc: BaseException, error: str | None = None) -> Outcome:
    return Outcome(CommandReply.refuse(error_text(exc), error=error or type(exc).__name__))


def goal_command(sim: RobotSimulation, data: bytes) -> Outcome:
    """``cmd/goal``: plan to a new goal (a planner failure refuses it and keeps the old one); a running
    mission ends as cancelled, replaced by the goal."""
    try:
        cmd = _parse(GoalCommand, data)
        sim.set_goal(cmd.x_m, cmd.y_m, cmd.theta_rad)
    except Exception as exc:  # noqa: BLE001 - planner errors, ValueError, validation
        return _refused(exc)
    sim.mission.cancel("a new goal replaced it")
    return Outcome(CommandReply.ok(goal=[cmd.x_m, cmd.y_m, cmd.theta_rad]),
                   events=[("goal", {"x_m": cmd.x_m, "y_m": cmd.y_m, "theta_rad": cmd.theta_rad, "source": "command"})],
                   publish=(keys.PLAN_GLOBAL, keys.STATUS), user_command=True)


def mission_command(sim: RobotSimulation, data: bytes) -> Outcome:
    """``cmd/mission``: drive the waypoints in order (once, or in a loop); the first waypoint is planned at
    once, and a planner failure refuses the mission and keeps what the robot was doing."""
    try:
        cmd = _parse(MissionCommand, data)
        mission_id = sim.mission.start([w.model_dump() for w in cmd.waypoints], cmd.loop, cmd.mission_id)
    except Exception as exc:  # noqa: BLE001 - planner errors, ValueError, validation
        return _refused(exc)
    return Outcome(CommandReply.ok(mission_id=mission_id, count=len(cmd.waypoints), loop=cmd.loop),
                   publish=(keys.PLAN_GLOBAL, keys.STATUS), user_command=True)


def gains_command(sim: RobotSimulation, data: bytes) -> Outcome:
    """``cmd/gains``: replace some gains of the active controller, all or none (gains for another
    controller than the active one are refused)."""
    try:
        cmd = _parse(GainsCommand, data)
    except Exception as exc:  # noqa: BLE001
        return _refused(exc)
    active = sim.status().get("controller_id")
    if cmd.controller_id is not None and cmd.controller_id != active:
        return Outcome(CommandReply.refuse(
            f"these gains are for controller {cmd.controller_id!r} but the active controller is "
            f"{active!r}; switch the controller first (cmd/controller) or omit controller_id",
            error="ControllerMismatch"))
    before = gain_values(sim.current_gains())
    try:
        sim.set_gains(dict(cmd.values))  # atomic: all applied or none
    except Exception as exc:  # noqa: BLE001
        return _refused(exc)
    after = gain_values(sim.current_gains())
    previous = {k: before[k] for k in cmd.values if k in before}
    return Outcome(CommandReply.ok(controller_id=active, values=after),
                   events=[("gains_changed", {"controller_id": active, "values": dict(cmd.values),
                                              "previous": previous})],
                   publish=(keys.GAINS, keys.STATUS))


def controller_command(sim: RobotSimulation, data: bytes) -> Outcome:
    """``cmd/controller``: switch the tracking controller."""
    try:
        cmd = _parse(ControllerCommand, data)
        previous = sim.status().get("controller_id")
        sim.set_controller(cmd.controller_id)
    except Exception as exc:  # noqa: BLE001
        return _refused(exc)
    return Outcome(CommandReply.ok(controller_id=cmd.controller_id, values=gain_values(sim.current_gains())),
                   events=[("controller_switched", {"controller_id": cmd.controller_id, "previous": previous})],
                   publish=(keys.GAINS, keys.STATUS))


def cancel_command(sim: RobotSimulation, data: bytes) -> Outcome:
    """``cmd/cancel``: drop the goal and brake (an empty payload is a cancel too)."""
    try:
        if data:
            _parse(CancelCommand, data)
        sim.cancel()
    except Exception as exc:  # noqa: BLE001
        return _refused(exc)
    return Outcome(CommandReply.ok(), events=[("cancel", {})], publish=(keys.STATUS,), user_command=True)


def obstacle_command(sim: RobotSimulation, data: bytes) -> Outcome:
    """``cmd/obstacle``: add, move or remove an obstacle."""
    try:
        cmd = _parse(ObstacleCommand, data)
        if cmd.action == "add":
            oid = sim.add_obstacle(cmd.spec())
        elif cmd.action == "move":
            oid = cmd.obstacle_id
            sim.move_obstacle(oid, cmd.x_m, cmd.y_m)
        else:
            oid = cmd.obstacle_id
            sim.remove_obstacle(oid)
    except KeyError as exc:
        return Outcome(CommandReply.refuse(f"no obstacle with id {exc.args[0]!r}" if exc.args else str(exc),
                                           error="KeyError"))
    except Exception as exc:  # noqa: BLE001
        return _refused(exc)
    obstacles = obstacle_list(sim)
    return Outcome(CommandReply.ok(obstacle_id=oid, obstacles=obstacles),
                   events=[("obstacles", {"action": cmd.action, "obstacle_id": oid, "obstacles": obstacles})],
                   publish=(keys.STATUS,), obstacles=obstacles)


#: command key -> handler ``(sim, payload bytes) -> Outcome``
COMMANDS: Mapping[str, Callable[[RobotSimulation, bytes], Outcome]] = MappingProxyType({
    keys.CMD_GOAL: goal_command,
    keys.CMD_GAINS: gains_command,
    keys.CMD_CONTROLLER: controller_command,
    keys.CMD_CANCEL: cancel_command,
    keys.CMD_OBSTACLE: obstacle_command,
    keys.CMD_MISSION: mission_command,
})


__all__ = ["COMMANDS", "Outcome", "cancel_command", "controller_command", "gains_command",
           "goal_command", "mission_command", "obstacle_command"]
