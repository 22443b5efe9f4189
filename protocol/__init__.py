"""The wire contract between robots and the telemetry service (imports neither ``backend`` nor ``sim``).

* :mod:`protocol.keys` — zenoh key expressions ``robots/<robot_id>/...`` and robot-id validation:
  ``keys.telemetry(robot_id)``, ``keys.cmd_goal(robot_id)``, ``keys.ALL_TELEMETRY`` (=
  ``robots/*/telemetry``), ``keys.parse(key) -> (robot_id, topic)``, ``keys.validate_robot_id``.
* :mod:`protocol.messages` — pydantic v2 models, JSON on the wire, ``schema_version`` =
  :data:`SCHEMA_VERSION`: ``Telemetry``, ``Pose2D``, ``Twist``, ``Path``, ``OccupancyGrid``,
  ``LaserScan``, ``Status`` (+ ``Event``, ``Goal``, ``ObstacleState``), ``Gains`` (+ ``GainSpec``), commands ``GoalCommand``,
  ``GainsCommand``, ``ControllerCommand``, ``CancelCommand``, ``ObstacleCommand``, ``MissionCommand`` (+ ``Waypoint``; the robot reports it as ``MissionState``) and the
  ``CommandReply`` answering each. ``msg.to_bytes()`` / ``Model.from_bytes(payload)``;
  ``messages.decode(topic, payload)``; ``messages.TOPIC_MODELS``.
* :mod:`protocol.examples` — one valid example of each message (docs/protocol.md shows them).

See docs/protocol.md for the full contract. The zenoh session's configuration and security (users, TLS,
access control) are not part of the contract: they live in :mod:`zenohsec`.
"""

from protocol import keys
from protocol.messages import (
    NAV_STATES,
    SCHEMA_VERSION,
    TELEMETRY_ALIASES,
    TELEMETRY_FIELDS,
    TOPIC_MODELS,
    CancelCommand,
    CommandReply,
    ControllerCommand,
    Event,
    Gains,
    GainsCommand,
    GainSpec,
    Goal,
    GoalCommand,
    LaserScan,
    MapMetaData,
    Message,
    MissionCommand,
    MissionState,
    ObstacleCommand,
    ObstacleState,
    OccupancyGrid,
    Path,
    Pose2D,
    Status,
    Telemetry,
    Twist,
    Vector3,
    Waypoint,
    decode,
)

__all__ = [
    "keys", "NAV_STATES", "SCHEMA_VERSION", "TELEMETRY_ALIASES", "TELEMETRY_FIELDS", "TOPIC_MODELS",
    "CancelCommand", "CommandReply", "ControllerCommand", "Event", "Gains", "GainsCommand", "GainSpec", "Goal",
    "GoalCommand", "LaserScan", "MapMetaData", "Message", "MissionCommand", "MissionState", "ObstacleCommand", "ObstacleState", "OccupancyGrid", "Path",
    "Pose2D", "Status", "Telemetry", "Twist", "Vector3", "Waypoint", "decode",
]
