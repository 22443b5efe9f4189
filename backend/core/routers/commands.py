"""Command API: goal, mission, gains, controller, cancel, obstacles — forwarded to the robot as zenoh queries.

A ROS 2 robot (``source: ros2``) takes goals (published to Nav2's ``goal_pose``), missions (a goal of
Nav2's ``navigate_through_poses`` action) and cancel (Nav2's ``navigate_to_pose`` cancel service); gains,
controller and obstacles answer 409 with the reason.

Every route hands its command to :func:`dispatch`, the one place that chooses how a command reaches a robot.

Every command answers 200 with the robot's reply when accepted; 409 with the robot's reason when it
refuses; 504 when it does not answer within ``ABHSMC_COMMAND_TIMEOUT_S``; 503 when the zenoh bridge is
not running; 404 for a robot never seen; 422 for invalid input (nothing is forwarded then).

Gains are checked against the gain specification the robot announced with its gains message
(:class:`protocol.messages.GainSpec`: type, finite, range); the error's ``loc`` names the gain. The
robot still checks the conditions that tie gains together and answers 409 with its reason.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException

from backend.core.auth import ControlAuth
from backend.core.deps import GatewayDep, LatestDep, RegistryDep, RobotId
from backend.core.schemas import CommandReplyBody, RefusedCommandBody
from common.hints import did_you_mean
from protocol.messages import (
    CONTROLLER_IDS,
    CancelCommand,
    ControllerCommand,
    Gains,
    GainsCommand,
    GoalCommand,
    MissionCommand,
    ObstacleCommand,
)

router = APIRouter(prefix="/api/robots", tags=["commands"])

_RESPONSES = {
    200: {"model": CommandReplyBody, "description": "the robot's answer"},
    404: {"description": "unknown robot"},
    409: {"model": RefusedCommandBody, "description": "the robot refused the command (body: detail, reason)"},
    503: {"description": "the zenoh bridge is not running"},
    504: {"description": "the robot did not answer within the command timeout"},
}


def _reply(reply) -> dict[str, Any]:
    return {"accepted": reply.accepted, "reason": reply.reason, "detail": reply.detail}


def dispatch(gateway, robot_id: str, topic: str, cmd) -> dict[str, Any]:
    """Send ``cmd`` (``topic`` as in :mod:`protocol.keys`) to ``robot_id`` and answer with its reply: through
    the command gateway (a zenoh query, or the adapter that owns the robot, e.g. ROS 2)."""
    return _reply(gateway.command(robot_id, topic, cmd))


def _invalid(loc: list[str], msg: str, type_: str = "value_error") -> HTTPException:
    return HTTPException(422, [{"loc": ["body", *loc], "type": type_, "msg": msg}])


def gain_errors(announced: Gains, values: dict[str, Any]) -> list[dict[str, Any]]:
    """Problems of ``values`` against the robot's announced gains: one error per gain, ``loc`` naming it.

    With a specification, each value is checked by its :meth:`GainSpec.problem` (type, finite, range);
    without one, only the names are checked against the robot's current gains.
    """
    known = announced.specs if announced.specs is not None else announced.values
    errors = []
    for name, value in values.items():
        if name not in known:
            errors.append({"loc": ["body", "values", name], "type": "value_error",
                           "msg": f"unknown gain {name!r} for controller {announced.controller_id!r}"
                                  f"{did_you_mean(name, known)}; known gains: {', '.join(known)}"})
            continue
        spec = announced.specs.get(name) if announced.specs is not None else None
        problem = spec.problem(value) if spec is not None else None
        if problem is not None:
            errors.append({"loc": ["body", "values", name], "type": "value_error", "msg": problem})
    return errors


@router.post("/{robot_id}/goal", responses=_RESPONSES)
def set_goal(robot_id: RobotId, body: GoalCommand, registry: RegistryDep, gateway: GatewayDep,
             _: ControlAuth) -> dict[str, Any]:
    """Navigate to ``(x_m, y_m)`` [m] with final heading ``theta_rad`` [rad] (omit for any heading)."""
    registry.require(robot_id)
    return dispatch(gateway, robot_id, "cmd/goal", body)


@router.post("/{robot_id}/mission", responses=_RESPONSES)
def set_mission(robot_id: RobotId, body: MissionCommand, registry: RegistryDep, gateway: GatewayDep,
                _: ControlAuth) -> dict[str, Any]:
    """Drive through ``waypoints`` in order (each ``x_m, y_m`` [m], optional ``theta_rad`` [rad] and
    ``wait_s`` [s]), once or with ``loop`` until cancelled; replaces the goal or mission. Stop it with
    ``POST .../cancel``; the status reports the waypoint the robot is on."""
    registry.require(robot_id)
    return dispatch(gateway, robot_id, "cmd/mission", body)


@router.post("/{robot_id}/gains", responses=_RESPONSES)
def set_gains(robot_id: RobotId, body: GainsCommand, registry: RegistryDep, latest: LatestDep,
              gateway: GatewayDep, _: ControlAuth) -> dict[str, Any]:
    """Change controller gains (only those named). Checked against the gain specification the robot
    announced (422 naming the gain, nothing forwarded); the robot may still refuse (409 with its reason)."""
    registry.require(robot_id)
    if gateway.target_of(robot_id) is not None:  # the target answers (a ROS 2 robot refuses with the reason,
        # 409) before checks that need announced gains
        return dispatch(gateway, robot_id, "cmd/gains", body)
    announced = latest.get(robot_id, "gains")
    status = latest.get(robot_id, "status")
    active = (announced.controller_id if announced is not None else None) or (
        status.controller_id if status is not None else None)
    cid = body.controller_id or active
    if cid is None:
        raise _invalid(["controller_id"], "controller_id is required: the robot has not reported its controller yet",
                       "missing")
    if active is not None and cid != active:
        known = f"{did_you_mean(cid, CONTROLLER_IDS)}" if cid not in CONTROLLER_IDS else ""
        raise _invalid(["controller_id"], f"robot {robot_id!r} runs controller {active!r}, not {cid!r}{known}; "
                       "switch the controller first (POST .../controller) or omit controller_id")
    if announced is not None and announced.controller_id == cid:
        errors = gain_errors(announced, body.values)
        if errors:
            raise HTTPException(422, errors)
    cmd = body if body.controller_id else body.model_copy(update={"controller_id": cid})
    return dispatch(gateway, robot_id, "cmd/gains", cmd)


@router.post("/{robot_id}/controller", responses=_RESPONSES)
def set_controller(robot_id: RobotId, body: ControllerCommand, registry: RegistryDep, gateway: GatewayDep,
                   _: ControlAuth) -> dict[str, Any]:
    """Switch the tracking controller (``abhsmc``, ``bhsmc`` or ``rbfn_sosmc``)."""
    registry.require(robot_id)
    if body.controller_id not in CONTROLLER_IDS:
        raise _invalid(["controller_id"], f"unknown controller {body.controller_id!r}"
                       f"{did_you_mean(body.controller_id, CONTROLLER_IDS)}; choose one of {', '.join(CONTROLLER_IDS)}")
    return dispatch(gateway, robot_id, "cmd/controller", body)


@router.post("/{robot_id}/cancel", responses=_RESPONSES)
def cancel(robot_id: RobotId, registry: RegistryDep, gateway: GatewayDep, _: ControlAuth,
           body: CancelCommand | None = None) -> dict[str, Any]:
    """Drop the current goal and stop (body optional)."""
    registry.require(robot_id)
    return dispatch(gateway, robot_id, "cmd/cancel", body or CancelCommand())


@router.post("/{robot_id}/obstacles", responses=_RESPONSES)
def obstacle(robot_id: RobotId, body: ObstacleCommand, registry: RegistryDep, gateway: GatewayDep,
             _: ControlAuth) -> dict[str, Any]:
    """Add, move or remove a dynamic obstacle (simulated robots only; 409 for a real robot)."""
    registry.require(robot_id)
    if registry.info(robot_id).get("kind") == "real":
        raise HTTPException(409, f"robot {robot_id!r} is a real robot; obstacles can only be placed in a simulation")
    return dispatch(gateway, robot_id, "cmd/obstacle", body)
