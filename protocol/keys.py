"""Zenoh key expressions of the wire contract (``robots/<robot_id>/...``).

Every robot publishes under its own prefix ``robots/<robot_id>/``:

========================  ===================  =============================================
key (after the prefix)    kind                 payload model (:mod:`protocol.messages`)
========================  ===================  =============================================
``telemetry``             put, about 50 Hz     :class:`~protocol.messages.Telemetry`
``plan/global``           put, on change       :class:`~protocol.messages.Path`
``plan/local``            put, about 10 Hz     :class:`~protocol.messages.Path` (with ``times_s``)
``scan``                  put, sensor rate     :class:`~protocol.messages.LaserScan`
``status``                put, change + 1 Hz   :class:`~protocol.messages.Status`
``gains``                 put, on change       :class:`~protocol.messages.Gains`
``map``                   queryable            :class:`~protocol.messages.OccupancyGrid`
``cmd/goal``              queryable            :class:`~protocol.messages.GoalCommand`
``cmd/gains``             queryable            :class:`~protocol.messages.GainsCommand`
``cmd/controller``        queryable            :class:`~protocol.messages.ControllerCommand`
``cmd/cancel``            queryable            :class:`~protocol.messages.CancelCommand`
``cmd/obstacle``          queryable (sim)      :class:`~protocol.messages.ObstacleCommand`
``cmd/mission``           queryable            :class:`~protocol.messages.MissionCommand`
========================  ===================  =============================================

Commands are zenoh *queries* whose payload is the command JSON; the robot answers each with exactly
one :class:`~protocol.messages.CommandReply` (accepted, or refused with a reason).

Robot ids are restricted to ``[A-Za-z0-9_-]``, 1..64 characters, starting with a letter or digit, so
that they are safe in key expressions (no ``* $ ? # /``), URLs, file names and SQL.
"""

from __future__ import annotations

import re

PREFIX = "robots"
ROBOT_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$"
_ROBOT_ID_RE = re.compile(ROBOT_ID_PATTERN)

TELEMETRY = "telemetry"
PLAN_GLOBAL = "plan/global"
PLAN_LOCAL = "plan/local"
SCAN = "scan"
STATUS = "status"
GAINS = "gains"
MAP = "map"
CMD_GOAL = "cmd/goal"
CMD_GAINS = "cmd/gains"
CMD_CONTROLLER = "cmd/controller"
CMD_CANCEL = "cmd/cancel"
CMD_OBSTACLE = "cmd/obstacle"
CMD_MISSION = "cmd/mission"

#: topics a robot publishes (puts)
PUBLISHED_TOPICS: tuple[str, ...] = (TELEMETRY, PLAN_GLOBAL, PLAN_LOCAL, SCAN, STATUS, GAINS)
#: command topics a robot answers as a queryable
COMMAND_TOPICS: tuple[str, ...] = (CMD_GOAL, CMD_GAINS, CMD_CONTROLLER, CMD_CANCEL, CMD_OBSTACLE, CMD_MISSION)
#: every topic of the contract
ALL_TOPICS: tuple[str, ...] = PUBLISHED_TOPICS + (MAP,) + COMMAND_TOPICS


class InvalidRobotId(ValueError):
    """A robot id that is not safe in key expressions, URLs or file names."""


def validate_robot_id(robot_id: str) -> str:
    """Return ``robot_id`` unchanged if it is safe, else raise :class:`InvalidRobotId`.

    Parameters
    ----------
    robot_id : str
        1..64 characters of ``A-Z a-z 0-9 _ -``, starting with a letter or a digit.
    """
    if not isinstance(robot_id, str) or not _ROBOT_ID_RE.fullmatch(robot_id):
        raise InvalidRobotId(
            f"invalid robot id {robot_id!r}: use 1 to 64 characters of letters, digits, '_' or '-', "
            "starting with a letter or digit (e.g. 'robot1')"
        )
    return robot_id


def is_valid_robot_id(robot_id: object) -> bool:
    """True if ``robot_id`` passes :func:`validate_robot_id`."""
    return isinstance(robot_id, str) and bool(_ROBOT_ID_RE.fullmatch(robot_id))


def key(robot_id: str, topic: str) -> str:
    """``robots/<robot_id>/<topic>`` after validating both parts."""
    if topic not in ALL_TOPICS:
        raise ValueError(f"unknown topic {topic!r}; known topics: {', '.join(ALL_TOPICS)}")
    return f"{PREFIX}/{validate_robot_id(robot_id)}/{topic}"


def wildcard(topic: str) -> str:
    """Key expression matching ``topic`` of every robot, e.g. ``robots/*/telemetry``."""
    if topic not in ALL_TOPICS:
        raise ValueError(f"unknown topic {topic!r}; known topics: {', '.join(ALL_TOPICS)}")
    return f"{PREFIX}/*/{topic}"


def telemetry(robot_id: str) -> str:
    return key(robot_id, TELEMETRY)


def plan_global(robot_id: str) -> str:
    return key(robot_id, PLAN_GLOBAL)


def plan_local(robot_id: str) -> str:
    return key(robot_id, PLAN_LOCAL)


def scan(robot_id: str) -> str:
    return key(robot_id, SCAN)


def status(robot_id: str) -> str:
    return key(robot_id, STATUS)


def gains(robot_id: str) -> str:
    return key(robot_id, GAINS)


def map(robot_id: str) -> str:  # noqa: A001 - the contract's name for the key
    return key(robot_id, MAP)


def cmd_goal(robot_id: str) -> str:
    return key(robot_id, CMD_GOAL)


def cmd_gains(robot_id: str) -> str:
    return key(robot_id, CMD_GAINS)


def cmd_controller(robot_id: str) -> str:
    return key(robot_id, CMD_CONTROLLER)


def cmd_cancel(robot_id: str) -> str:
    return key(robot_id, CMD_CANCEL)


def cmd_obstacle(robot_id: str) -> str:
    return key(robot_id, CMD_OBSTACLE)


def cmd_mission(robot_id: str) -> str:
    return key(robot_id, CMD_MISSION)


def robot_prefix(robot_id: str) -> str:
    """``robots/<robot_id>/**`` — everything of one robot."""
    return f"{PREFIX}/{validate_robot_id(robot_id)}/**"


#: everything of every robot
ALL = f"{PREFIX}/**"
ALL_TELEMETRY = wildcard(TELEMETRY)
ALL_PLAN_GLOBAL = wildcard(PLAN_GLOBAL)
ALL_PLAN_LOCAL = wildcard(PLAN_LOCAL)
ALL_SCAN = wildcard(SCAN)
ALL_STATUS = wildcard(STATUS)
ALL_GAINS = wildcard(GAINS)


def parse(key_expr: str) -> tuple[str, str]:
    """Split ``robots/<robot_id>/<topic>`` into ``(robot_id, topic)``.

    Raises
    ------
    ValueError
        If the key is not under ``robots/``, the robot id is invalid or the topic unknown.
    """
    parts = str(key_expr).split("/", 2)
    if len(parts) != 3 or parts[0] != PREFIX:
        raise ValueError(f"key {key_expr!r} is not of the form '{PREFIX}/<robot_id>/<topic>'")
    robot_id, topic = parts[1], parts[2]
    validate_robot_id(robot_id)
    if topic not in ALL_TOPICS:
        raise ValueError(f"key {key_expr!r}: unknown topic {topic!r}; known topics: {', '.join(ALL_TOPICS)}")
    return robot_id, topic
