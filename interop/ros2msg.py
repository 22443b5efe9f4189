"""The standard ROS 2 messages the product reads and writes, in CDR, without a ROS installation.

The codec is the pure-Python CDR serializer of ``rosbags`` with its bundled message definitions of
**ROS 2 Jazzy** (:data:`STORE`, ``Stores.ROS2_JAZZY``). Jazzy is the distribution rmw_zenoh ships
with as a supported middleware, and its definitions carry the RIHS01 type hashes that rmw_zenoh puts
in every key expression (Humble predates type hashes).

Message types (:data:`TYPES`, ROS names in the ``pkg/msg/Name`` form):

=============================  =====================================================================
type                           used for
=============================  =====================================================================
``nav_msgs/msg/Odometry``      pose (x, y, yaw from the quaternion) and twist (v, omega) of a robot
``sensor_msgs/msg/LaserScan``  a planar scan
``nav_msgs/msg/OccupancyGrid`` a map
``nav_msgs/msg/Path``          a global or local plan
``geometry_msgs/msg/Twist``    a velocity command (the reference v_r, omega_r)
``geometry_msgs/msg/PoseStamped``  a navigation goal
``tf2_msgs/msg/TFMessage``     frame transforms (map -> odom, base -> laser)
``action_msgs/msg/GoalStatusArray``  the goals of an action and their states (Nav2's navigate_to_pose)
=============================  =====================================================================

Nav2's ``navigate_to_pose`` and ``navigate_through_poses`` feedback,
``nav2_msgs/action/NavigateToPose_FeedbackMessage`` (:data:`NAV_TO_POSE_FEEDBACK`) and
``nav2_msgs/action/NavigateThroughPoses_FeedbackMessage`` (:data:`NAV_THROUGH_POSES_FEEDBACK`), are decoded
from their definitions written here (rosbags ships no ``nav2_msgs``), like the ``action_msgs/srv/CancelGoal``
service; none has a type hash here.

Every function here is pure: encoders take our shapes (:mod:`protocol.messages` or plain floats) and
return CDR bytes; decoders take bytes and return our shapes. A payload that is not a valid CDR
message of the named type raises :class:`CdrError` (a :class:`ValueError`) that says what is wrong;
nothing else escapes.

Angles are radians, lengths metres, times seconds (ROS ``builtin_interfaces/Time`` is split into
``sec`` and ``nanosec``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from protocol.messages import LaserScan, MapMetaData, OccupancyGrid, Path, Pose2D

#: the rosbags type store whose definitions (and type hashes) are used
STORE = Stores.ROS2_JAZZY

ODOMETRY = "nav_msgs/msg/Odometry"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
PATH = "nav_msgs/msg/Path"
TWIST = "geometry_msgs/msg/Twist"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
GOAL_STATUS_ARRAY = "action_msgs/msg/GoalStatusArray"

#: the message types this module encodes and decodes
TYPES: tuple[str, ...] = (ODOMETRY, LASER_SCAN, OCCUPANCY_GRID, PATH, TWIST, POSE_STAMPED, TF_MESSAGE,
                          GOAL_STATUS_ARRAY)

#: ``action_msgs/msg/GoalStatus.status`` values, by name as the constants of the message have them
GOAL_STATUS_NAMES = {0: "UNKNOWN", 1: "ACCEPTED", 2: "EXECUTING", 3: "CANCELING", 4: "SUCCEEDED",
                     5: "CANCELED", 6: "ABORTED"}
#: the states of a goal that is still running (the action server works on it)
GOAL_ACTIVE = (1, 2, 3)
#: the states a goal ends in
GOAL_TERMINAL = (4, 5, 6)

#: the feedback message of Nav2's navigate_to_pose action (``<action>/_action/feedback``)
NAV_TO_POSE_FEEDBACK = "nav2_msgs/action/NavigateToPose_FeedbackMessage"
_NAV_TO_POSE_FEEDBACK_BODY = "nav2_msgs/action/NavigateToPose_Feedback"
#: the feedback message of Nav2's navigate_through_poses action (``<action>/_action/feedback``)
NAV_THROUGH_POSES_FEEDBACK = "nav2_msgs/action/NavigateThroughPoses_FeedbackMessage"
_NAV_THROUGH_POSES_FEEDBACK_BODY = "nav2_msgs/action/NavigateThroughPoses_Feedback"
#: action messages (encoded and decoded like messages; no type hash here)
ACTION_TYPES: tuple[str, ...] = (NAV_TO_POSE_FEEDBACK, NAV_THROUGH_POSES_FEEDBACK)

#: the cancel service every ROS 2 action has (``<action>/_action/cancel_goal``), e.g. Nav2's navigate_to_pose
CANCEL_GOAL = "action_msgs/srv/CancelGoal"
CANCEL_GOAL_REQUEST = "action_msgs/srv/CancelGoal_Request"
CANCEL_GOAL_RESPONSE = "action_msgs/srv/CancelGoal_Response"
#: the goal service of Nav2's navigate_through_poses action (``<action>/_action/send_goal``)
NAV_THROUGH_POSES_SEND_GOAL = "nav2_msgs/action/NavigateThroughPoses_SendGoal"
NAV_THROUGH_POSES_SEND_GOAL_REQUEST = "nav2_msgs/action/NavigateThroughPoses_SendGoal_Request"
NAV_THROUGH_POSES_SEND_GOAL_RESPONSE = "nav2_msgs/action/NavigateThroughPoses_SendGoal_Response"
_NAV_THROUGH_POSES_GOAL = "nav2_msgs/action/NavigateThroughPoses_Goal"
#: the result service of Nav2's navigate_through_poses action (``<action>/_action/get_result``): the request,
#: and the response as Jazzy (``uint16 error_code``, ``string error_msg``) and Humble (``std_msgs/Empty``)
#: define it (the bytes on the wire name no type: :func:`through_poses_result_from_response` tells them apart)
NAV_THROUGH_POSES_GET_RESULT = "nav2_msgs/action/NavigateThroughPoses_GetResult"
NAV_THROUGH_POSES_GET_RESULT_REQUEST = "nav2_msgs/action/NavigateThroughPoses_GetResult_Request"
NAV_THROUGH_POSES_GET_RESULT_RESPONSE = "nav2_msgs/action/NavigateThroughPoses_GetResult_Response"
NAV_THROUGH_POSES_GET_RESULT_RESPONSE_HUMBLE = "nav2_msgs/action/NavigateThroughPosesHumble_GetResult_Response"
_NAV_THROUGH_POSES_RESULT = "nav2_msgs/action/NavigateThroughPoses_Result"
_NAV_THROUGH_POSES_RESULT_HUMBLE = "nav2_msgs/action/NavigateThroughPosesHumble_Result"
#: service request and response types (encoded and decoded like messages; no type hash here)
SERVICE_TYPES: tuple[str, ...] = (CANCEL_GOAL_REQUEST, CANCEL_GOAL_RESPONSE, NAV_THROUGH_POSES_SEND_GOAL_REQUEST,
                                  NAV_THROUGH_POSES_SEND_GOAL_RESPONSE, NAV_THROUGH_POSES_GET_RESULT_REQUEST,
                                  NAV_THROUGH_POSES_GET_RESULT_RESPONSE, NAV_THROUGH_POSES_GET_RESULT_RESPONSE_HUMBLE)
#: ``CancelGoal_Response.return_code`` values and what they mean
CANCEL_RETURN_CODES = {0: "none (the goals are being canceled)", 1: "rejected", 2: "unknown goal id",
                       3: "goal already terminated"}

# action_msgs/srv/CancelGoal of ROS 2 (rosbags ships action_msgs' messages but not its services)
_CANCEL_GOAL_DEFS = {
    CANCEL_GOAL_REQUEST: "action_msgs/GoalInfo goal_info\n",
    CANCEL_GOAL_RESPONSE: ("int8 ERROR_NONE=0\nint8 ERROR_REJECTED=1\nint8 ERROR_UNKNOWN_GOAL_ID=2\n"
                           "int8 ERROR_GOAL_TERMINATED=3\nint8 return_code\naction_msgs/GoalInfo[] goals_canceling\n"),
}
# nav2_msgs/action/NavigateToPose of Nav2 (Jazzy): the feedback part, and the message an action server
# publishes on <action>/_action/feedback (the goal id, then the feedback), as rosidl generates it
_NAV_TO_POSE_DEFS = {
    _NAV_TO_POSE_FEEDBACK_BODY: ("geometry_msgs/PoseStamped current_pose\nbuiltin_interfaces/Duration navigation_time\n"
                                 "builtin_interfaces/Duration estimated_time_remaining\nint16 number_of_recoveries\n"
                                 "float32 distance_remaining\n"),
    NAV_TO_POSE_FEEDBACK: f"unique_identifier_msgs/UUID goal_id\n{_NAV_TO_POSE_FEEDBACK_BODY} feedback\n",
}

# nav2_msgs/action/NavigateThroughPoses of Nav2 as Humble and Jazzy define it (Kilted's goal is a
# nav_msgs/Goals): the goal, and the request and response of the action's send_goal service as rosidl
# generates them (the goal id, then the goal; accepted and the server's stamp); the feedback, the same in
# both (Kilted adds tracking errors and waypoint statuses after it), and its message on
# <action>/_action/feedback (the goal id, then the feedback)
_NAV_THROUGH_POSES_DEFS = {
    _NAV_THROUGH_POSES_FEEDBACK_BODY: (
        "geometry_msgs/PoseStamped current_pose\nbuiltin_interfaces/Duration navigation_time\n"
        "builtin_interfaces/Duration estimated_time_remaining\nint16 number_of_recoveries\n"
        "float32 distance_remaining\nint16 number_of_poses_remaining\n"),
    NAV_THROUGH_POSES_FEEDBACK: f"unique_identifier_msgs/UUID goal_id\n{_NAV_THROUGH_POSES_FEEDBACK_BODY} feedback\n",
    _NAV_THROUGH_POSES_GOAL: "geometry_msgs/PoseStamped[] poses\nstring behavior_tree\n",
    NAV_THROUGH_POSES_SEND_GOAL_REQUEST: f"unique_identifier_msgs/UUID goal_id\n{_NAV_THROUGH_POSES_GOAL} goal\n",
    NAV_THROUGH_POSES_SEND_GOAL_RESPONSE: "bool accepted\nbuiltin_interfaces/Time stamp\n",
    _NAV_THROUGH_POSES_RESULT: "uint16 NONE=0\nuint16 error_code\nstring error_msg\n",
    _NAV_THROUGH_POSES_RESULT_HUMBLE: "std_msgs/Empty result\n",
    NAV_THROUGH_POSES_GET_RESULT_REQUEST: "unique_identifier_msgs/UUID goal_id\n",
    NAV_THROUGH_POSES_GET_RESULT_RESPONSE: f"int8 status\n{_NAV_THROUGH_POSES_RESULT} result\n",
    NAV_THROUGH_POSES_GET_RESULT_RESPONSE_HUMBLE: f"int8 status\n{_NAV_THROUGH_POSES_RESULT_HUMBLE} result\n",
}

#: largest CDR payload :func:`decode` accepts [bytes] (a 4000 x 4000 grid is 16 MB)
MAX_PAYLOAD_BYTES = 17_000_000


class CdrError(ValueError):
    """A payload that is not a valid CDR message of the expected type, or a type this module lacks."""


@lru_cache(maxsize=1)
def typestore():
    """The (cached) rosbags type store of :data:`STORE`, with :data:`SERVICE_TYPES` and :data:`ACTION_TYPES`
    added."""
    from rosbags.typesys import get_types_from_msg

    ts = get_typestore(STORE)
    types = {}
    for name, text in (_CANCEL_GOAL_DEFS | _NAV_TO_POSE_DEFS | _NAV_THROUGH_POSES_DEFS).items():
        (fields,) = get_types_from_msg(text, name).values()  # keyed by a normalized name: keep ours
        types[name] = fields
    ts.register(types)
    return ts


def _check_type(typename: str, services: bool = True) -> None:
    extra = SERVICE_TYPES + ACTION_TYPES
    if typename not in TYPES and not (services and typename in extra):
        known = TYPES + (extra if services else ())
        raise CdrError(f"unsupported message type {typename!r}; supported: {', '.join(known)}")


def _cls(typename: str):
    return typestore().types[typename]


# --------------------------------------------------------------------------- codec, definitions


def encode(message: Any, typename: str) -> bytes:
    """Serialize a rosbags message object to little-endian CDR (with the 4-byte encapsulation header).

    Parameters
    ----------
    message : object
        A message object of ``typename`` (see the builders below).
    typename : str
        ROS type name, one of :data:`TYPES`.

    Returns
    -------
    bytes
        The CDR payload as rmw implementations put it on the wire.
    """
    _check_type(typename)
    try:
        return bytes(typestore().serialize_cdr(message, typename))
    except Exception as exc:  # rosbags raises several types on a malformed object
        raise CdrError(f"cannot serialize {typename}: {exc}") from None


def decode(payload: bytes | bytearray | memoryview, typename: str) -> Any:
    """Deserialize a CDR payload of ``typename`` into a rosbags message object.

    Raises
    ------
    CdrError
        The payload is too large, truncated, has a bad encapsulation header, or does not parse as
        ``typename``.
    """
    _check_type(typename)
    data = bytes(payload)
    if len(data) > MAX_PAYLOAD_BYTES:
        raise CdrError(f"{typename} payload of {len(data)} bytes exceeds the {MAX_PAYLOAD_BYTES}-byte limit")
    if len(data) < 4:
        raise CdrError(f"{typename} payload of {len(data)} bytes is shorter than the 4-byte CDR header")
    try:
        return typestore().deserialize_cdr(data, typename)
    except Exception as exc:  # SerdeError, struct.error, IndexError, UnicodeDecodeError, ...
        raise CdrError(f"payload is not a valid CDR {typename} ({len(data)} bytes): {exc}") from None


def type_hash(typename: str) -> str:
    """The RIHS01 type hash of a message type, e.g. ``RIHS01_3cc9...`` for ``nav_msgs/msg/Odometry``.

    Only the message types of :data:`TYPES`: a service's hash covers its whole type description (request,
    response and event), which is not computed here.
    """
    _check_type(typename, services=False)
    return typestore().hash_rihs01(typename)


def message_definition(typename: str) -> str:
    """The ``ros2msg`` definition text of a type with its dependencies (as MCAP schemas carry it)."""
    _check_type(typename, services=False)
    text, _md5 = typestore().generate_msgdef(typename, ros_version=2)
    return text


# --------------------------------------------------------------------------- small pieces


def stamp_parts(t_s: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a ``builtin_interfaces/msg/Time`` of a non-negative time ``t_s`` [s]."""
    if not math.isfinite(t_s) or t_s < 0.0:
        raise ValueError(f"a stamp must be a finite, non-negative time in seconds, got {t_s}")
    sec = int(math.floor(t_s))
    nanosec = int(round((t_s - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return sec, nanosec


def stamp(t_s: float):
    """``builtin_interfaces/msg/Time`` of a non-negative time ``t_s`` [s]."""
    sec, nanosec = stamp_parts(t_s)
    return _cls("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)


def stamp_s(time) -> float:
    """Seconds of a ``builtin_interfaces/msg/Time``."""
    return float(time.sec) + float(time.nanosec) * 1e-9


def header(frame_id: str, t_s: float):
    """``std_msgs/msg/Header`` with ``frame_id`` and the stamp of ``t_s`` [s]."""
    return _cls("std_msgs/msg/Header")(stamp=stamp(t_s), frame_id=frame_id)


def quaternion_from_yaw(yaw_rad: float):
    """``geometry_msgs/msg/Quaternion`` of a rotation by ``yaw_rad`` about z."""
    half = 0.5 * yaw_rad
    return _cls("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def yaw_from_quaternion(q) -> float:
    """Yaw [rad] in (-pi, pi] of a quaternion (any object with x, y, z, w), ZYX convention."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _pose(x_m: float, y_m: float, yaw_rad: float):
    point = _cls("geometry_msgs/msg/Point")(x=float(x_m), y=float(y_m), z=0.0)
    return _cls("geometry_msgs/msg/Pose")(position=point, orientation=quaternion_from_yaw(float(yaw_rad)))


def _vec(x: float = 0.0, y: float = 0.0, z: float = 0.0):
    return _cls("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))


def _finite(name: str, *values: float) -> None:
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")


# --------------------------------------------------------------------------- Odometry


@dataclass(frozen=True)
class Odom:
    """The planar content of a ``nav_msgs/Odometry``.

    Attributes
    ----------
    x_m, y_m : float
        Position in ``frame_id`` [m].
    theta_rad : float
        Yaw in ``frame_id`` [rad], from the orientation quaternion.
    v_mps : float
        Forward velocity ``twist.linear.x`` in the child (body) frame [m/s].
    omega_radps : float
        Yaw rate ``twist.angular.z`` [rad/s].
    stamp_s : float
        Header stamp [s].
    frame_id, child_frame_id : str
        Header frame (usually ``odom``) and body frame (usually ``base_link`` / ``base_footprint``).
    """

    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    omega_radps: float
    stamp_s: float
    frame_id: str
    child_frame_id: str


def odometry(x_m: float, y_m: float, theta_rad: float, v_mps: float, omega_radps: float, t_s: float,
             frame_id: str = "odom", child_frame_id: str = "base_link"):
    """Build a ``nav_msgs/msg/Odometry`` of a planar pose and body twist (covariances zero)."""
    _finite("odometry values", x_m, y_m, theta_rad, v_mps, omega_radps)
    cov = np.zeros(36, dtype=np.float64)
    pwc = _cls("geometry_msgs/msg/PoseWithCovariance")(pose=_pose(x_m, y_m, theta_rad), covariance=cov)
    tw = _cls("geometry_msgs/msg/Twist")(linear=_vec(v_mps), angular=_vec(z=omega_radps))
    twc = _cls("geometry_msgs/msg/TwistWithCovariance")(twist=tw, covariance=cov.copy())
    return _cls(ODOMETRY)(header=header(frame_id, t_s), child_frame_id=child_frame_id, pose=pwc, twist=twc)


def odom_from_msg(msg) -> Odom:
    """The planar :class:`Odom` of a decoded ``nav_msgs/msg/Odometry``.

    Raises
    ------
    ValueError
        A value is NaN or infinite.
    """
    p = msg.pose.pose
    tw = msg.twist.twist
    out = Odom(
        x_m=float(p.position.x), y_m=float(p.position.y), theta_rad=yaw_from_quaternion(p.orientation),
        v_mps=float(tw.linear.x), omega_radps=float(tw.angular.z), stamp_s=stamp_s(msg.header.stamp),
        frame_id=msg.header.frame_id, child_frame_id=msg.child_frame_id,
    )
    _finite("odometry values", out.x_m, out.y_m, out.theta_rad, out.v_mps, out.omega_radps)
    return out


# --------------------------------------------------------------------------- Twist


def twist(v_mps: float, omega_radps: float):
    """Build a ``geometry_msgs/msg/Twist`` of a planar velocity (linear.x, angular.z)."""
    _finite("twist values", v_mps, omega_radps)
    return _cls(TWIST)(linear=_vec(v_mps), angular=_vec(z=omega_radps))


def twist_from_msg(msg) -> tuple[float, float]:
    """``(v_mps, omega_radps)`` = (linear.x, angular.z) of a ``geometry_msgs/msg/Twist``."""
    v, w = float(msg.linear.x), float(msg.angular.z)
    _finite("twist values", v, w)
    return v, w


# --------------------------------------------------------------------------- PoseStamped


def pose_stamped(x_m: float, y_m: float, theta_rad: float, t_s: float, frame_id: str = "map"):
    """Build a ``geometry_msgs/msg/PoseStamped`` (a Nav2 ``goal_pose``)."""
    _finite("pose values", x_m, y_m, theta_rad)
    return _cls(POSE_STAMPED)(header=header(frame_id, t_s), pose=_pose(x_m, y_m, theta_rad))


def pose2d_from_pose_stamped(msg) -> tuple[Pose2D, str, float]:
    """``(pose, frame_id, stamp_s)`` of a ``geometry_msgs/msg/PoseStamped``."""
    p = msg.pose
    pose = Pose2D(x=float(p.position.x), y=float(p.position.y), theta=yaw_from_quaternion(p.orientation))
    return pose, msg.header.frame_id, stamp_s(msg.header.stamp)


# --------------------------------------------------------------------------- Path


def path(plan: Path, t_s: float | None = None):
    """Build a ``nav_msgs/msg/Path`` of a :class:`protocol.messages.Path`.

    Every pose gets the path's header; with ``times_s`` each pose's stamp is ``stamp + times_s[i]``.
    """
    t0 = plan.stamp_s if t_s is None else t_s
    t0 = 0.0 if t0 is None else t0
    poses = []
    for i, p in enumerate(plan.poses):
        ti = t0 + (plan.times_s[i] if plan.times_s is not None else 0.0)
        poses.append(pose_stamped(p.x, p.y, p.theta, ti, plan.frame_id))
    return _cls(PATH)(header=header(plan.frame_id, t0), poses=poses)


def path_from_msg(msg, kind: str | None = None) -> Path:
    """A :class:`protocol.messages.Path` of a ``nav_msgs/msg/Path``.

    Raises
    ------
    ValueError
        Too many poses, a non-finite value, or a frame id that is not a safe name.
    """
    poses = []
    for ps in msg.poses:
        p = ps.pose
        poses.append(Pose2D(x=float(p.position.x), y=float(p.position.y), theta=yaw_from_quaternion(p.orientation)))
    return Path(frame_id=msg.header.frame_id or "map", stamp_s=stamp_s(msg.header.stamp), kind=kind, poses=poses)


# --------------------------------------------------------------------------- LaserScan


def laser_scan(scan: LaserScan, t_s: float | None = None):
    """Build a ``sensor_msgs/msg/LaserScan`` of a :class:`protocol.messages.LaserScan`.

    A ``None`` range (no return) becomes ``+inf``, as REP-117 asks for "nothing within range_max".
    """
    t = scan.stamp_s if t_s is None else t_s
    ranges = np.array([math.inf if r is None else r for r in scan.ranges], dtype=np.float32)
    inten = np.array(scan.intensities if scan.intensities is not None else [], dtype=np.float32)
    return _cls(LASER_SCAN)(
        header=header(scan.frame_id, 0.0 if t is None else t),
        angle_min=scan.angle_min, angle_max=scan.angle_max, angle_increment=scan.angle_increment,
        time_increment=scan.time_increment, scan_time=scan.scan_time, range_min=scan.range_min,
        range_max=scan.range_max, ranges=ranges, intensities=inten,
    )


def laser_scan_from_msg(msg, pose: Pose2D | None = None, pose_frame_id: str = "map") -> LaserScan:
    """A :class:`protocol.messages.LaserScan` of a ``sensor_msgs/msg/LaserScan``.

    Ranges that are NaN, infinite or outside ``[range_min, range_max]`` are invalid returns in ROS
    (REP-117) and become ``None``. ``pose`` is the sensor pose in ``pose_frame_id`` when known.

    Raises
    ------
    ValueError
        Inconsistent angles, too many rays, or a non-finite header value.
    """
    rmin, rmax = float(msg.range_min), float(msg.range_max)
    raw = np.asarray(msg.ranges, dtype=np.float64)
    valid = np.isfinite(raw) & (raw >= rmin) & (raw <= rmax)
    ranges = [float(r) if ok else None for r, ok in zip(raw.tolist(), valid.tolist(), strict=True)]
    inten = np.asarray(msg.intensities, dtype=np.float64)
    intensities = None
    if inten.size == raw.size and inten.size and np.all(np.isfinite(inten)):
        intensities = inten.tolist()
    return LaserScan(
        frame_id=msg.header.frame_id or "laser", stamp_s=stamp_s(msg.header.stamp),
        angle_min=float(msg.angle_min), angle_max=float(msg.angle_max),
        angle_increment=float(msg.angle_increment), time_increment=max(0.0, float(msg.time_increment)),
        scan_time=max(0.0, float(msg.scan_time)), range_min=rmin, range_max=rmax, ranges=ranges,
        intensities=intensities, pose=pose, pose_frame_id=pose_frame_id,
    )


# --------------------------------------------------------------------------- OccupancyGrid


def occupancy_grid(grid: OccupancyGrid, t_s: float | None = None):
    """Build a ``nav_msgs/msg/OccupancyGrid`` of a :class:`protocol.messages.OccupancyGrid`."""
    t = grid.stamp_s if t_s is None else t_s
    t = 0.0 if t is None else t
    o = grid.info.origin
    info = _cls("nav_msgs/msg/MapMetaData")(
        map_load_time=stamp(t), resolution=float(grid.info.resolution), width=grid.info.width,
        height=grid.info.height, origin=_pose(o.x, o.y, o.theta),
    )
    data = np.ascontiguousarray(grid.cells(), dtype=np.int8).ravel()
    return _cls(OCCUPANCY_GRID)(header=header(grid.frame_id, t), info=info, data=data)


def occupancy_grid_from_msg(msg) -> OccupancyGrid:
    """A :class:`protocol.messages.OccupancyGrid` (compressed cells) of a ``nav_msgs/msg/OccupancyGrid``.

    Raises
    ------
    ValueError
        ``data`` does not hold ``width * height`` cells, a cell is outside -1..100, or the geometry
        is not valid (zero size, non-positive resolution).
    """
    info = msg.info
    w, h = int(info.width), int(info.height)
    data = np.asarray(msg.data, dtype=np.int8)
    if w < 1 or h < 1:
        raise ValueError(f"map is {w} x {h} cells; width and height must be at least 1")
    if data.size != w * h:
        raise ValueError(f"map data has {data.size} cells but width*height = {w * h}")
    if data.size and (int(data.min()) < -1 or int(data.max()) > 100):
        raise ValueError("map cells must be -1 (unknown) or 0..100 (occupancy probability %)")
    o = info.origin
    origin = Pose2D(x=float(o.position.x), y=float(o.position.y), theta=yaw_from_quaternion(o.orientation))
    MapMetaData(resolution=float(info.resolution), width=w, height=h, origin=origin)  # validates geometry
    return OccupancyGrid.from_cells(
        data.reshape(h, w), float(info.resolution), origin, frame_id=msg.header.frame_id or "map",
        stamp_s=stamp_s(msg.header.stamp),
    )


# --------------------------------------------------------------------------- TFMessage


@dataclass(frozen=True)
class Transform2D:
    """The planar part of a ``geometry_msgs/TransformStamped``: ``child`` frame pose in ``parent``.

    Attributes
    ----------
    parent, child : str
        ``header.frame_id`` and ``child_frame_id``.
    x_m, y_m, theta_rad : float
        Translation [m] and yaw [rad] of the child frame in the parent frame.
    stamp_s : float
        Header stamp [s].
    """

    parent: str
    child: str
    x_m: float
    y_m: float
    theta_rad: float
    stamp_s: float

    def apply(self, x_m: float, y_m: float, theta_rad: float) -> tuple[float, float, float]:
        """A pose given in ``child`` expressed in ``parent``: ``(x_m, y_m, theta_rad)``."""
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        th = math.atan2(math.sin(theta_rad + self.theta_rad), math.cos(theta_rad + self.theta_rad))
        return self.x_m + c * x_m - s * y_m, self.y_m + s * x_m + c * y_m, th

    def compose(self, other: Transform2D) -> Transform2D:
        """``self`` (``b`` in ``a``) followed by ``other`` (``c`` in ``b``): ``c`` in ``a``.

        With T(x, y, theta) the homogeneous matrix of a planar pose, the result is T_self @ T_other;
        its stamp is the older of the two.
        """
        x, y, th = self.apply(other.x_m, other.y_m, other.theta_rad)
        return Transform2D(self.parent, other.child, x, y, th, min(self.stamp_s, other.stamp_s))

    def inverse(self) -> Transform2D:
        """``parent`` in ``child``: T^-1 = (R^T, -R^T t)."""
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        return Transform2D(self.child, self.parent, -(c * self.x_m + s * self.y_m), s * self.x_m - c * self.y_m,
                           -self.theta_rad, self.stamp_s)


#: longest chain of frames :func:`lookup_transform` follows from a frame up to its root
MAX_TF_DEPTH = 64


def _chain_to_root(by_child: dict[str, Transform2D], frame: str) -> list[Transform2D]:
    """The transforms from ``frame`` up to the root of its tree, ``frame``'s own parent link first."""
    chain: list[Transform2D] = []
    seen = {frame}
    while frame in by_child and len(chain) < MAX_TF_DEPTH:
        t = by_child[frame]
        chain.append(t)
        frame = t.parent
        if frame in seen:  # a loop in a malformed tree: stop at the repeat
            break
        seen.add(frame)
    return chain


def lookup_transform(transforms, target: str, source: str) -> Transform2D | None:
    """The pose of frame ``source`` in frame ``target`` from a tree of planar transforms (tf2's lookup).

    Parameters
    ----------
    transforms : iterable of Transform2D
        Parent -> child links (the newest of each); a child has one parent, as in tf. A later link to
        the same child replaces an earlier one.
    target, source : str
        Frame ids (a leading ``/`` is ignored).

    Returns
    -------
    Transform2D or None
        ``source`` in ``target`` (parent ``target``, child ``source``); the identity when both are the
        same frame; None when the two frames are not in one tree.
    """
    target, source = target.lstrip("/"), source.lstrip("/")
    if target == source:
        return Transform2D(target, source, 0.0, 0.0, 0.0, 0.0)
    by_child = {t.child: t for t in transforms}
    up_s = _chain_to_root(by_child, source)
    up_t = _chain_to_root(by_child, target)
    # the frames above each, nearest first (the frame itself at index 0)
    frames_s = [source] + [t.parent for t in up_s]
    frames_t = [target] + [t.parent for t in up_t]
    common = next((f for f in frames_s if f in set(frames_t)), None)
    if common is None:
        return None
    # common -> source: the links from source up to common, applied from the top down
    down_s = Transform2D(common, common, 0.0, 0.0, 0.0, math.inf)
    for t in reversed(up_s[:frames_s.index(common)]):
        down_s = down_s.compose(t)
    down_t = Transform2D(common, common, 0.0, 0.0, 0.0, math.inf)
    for t in reversed(up_t[:frames_t.index(common)]):
        down_t = down_t.compose(t)
    out = down_t.inverse().compose(down_s)
    return Transform2D(target, source, out.x_m, out.y_m, out.theta_rad,
                       0.0 if math.isinf(out.stamp_s) else out.stamp_s)


def tf_message(transforms: list[Transform2D]):
    """Build a ``tf2_msgs/msg/TFMessage`` of planar transforms."""
    out = []
    for t in transforms:
        _finite("transform values", t.x_m, t.y_m, t.theta_rad)
        tr = _cls("geometry_msgs/msg/Transform")(translation=_vec(t.x_m, t.y_m),
                                                 rotation=quaternion_from_yaw(t.theta_rad))
        out.append(_cls("geometry_msgs/msg/TransformStamped")(
            header=header(t.parent, t.stamp_s), child_frame_id=t.child, transform=tr))
    return _cls(TF_MESSAGE)(transforms=out)


def transforms_from_msg(msg) -> list[Transform2D]:
    """The planar :class:`Transform2D` list of a ``tf2_msgs/msg/TFMessage``.

    Raises
    ------
    ValueError
        A transform has a NaN or infinite value.
    """
    out = []
    for t in msg.transforms:
        tr = t.transform
        item = Transform2D(parent=t.header.frame_id.lstrip("/"), child=t.child_frame_id.lstrip("/"),
                           x_m=float(tr.translation.x), y_m=float(tr.translation.y),
                           theta_rad=yaw_from_quaternion(tr.rotation), stamp_s=stamp_s(t.header.stamp))
        _finite(f"transform {item.parent} -> {item.child}", item.x_m, item.y_m, item.theta_rad)
        out.append(item)
    return out


# --------------------------------------------------------------------------- action cancel service


def cancel_goal_request(goal_id: bytes = bytes(16), t_s: float = 0.0):
    """``action_msgs/srv/CancelGoal_Request``; the zero goal id with stamp 0 cancels every goal of the action."""
    if len(goal_id) != 16:
        raise ValueError(f"a goal id is a 16-byte UUID, got {len(goal_id)} bytes")
    uuid = _cls("unique_identifier_msgs/msg/UUID")(uuid=np.frombuffer(bytes(goal_id), dtype=np.uint8).copy())
    info = _cls("action_msgs/msg/GoalInfo")(goal_id=uuid, stamp=stamp(t_s))
    return _cls(CANCEL_GOAL_REQUEST)(goal_info=info)


def cancel_goal_response(return_code: int, goal_ids: list[bytes]):
    """``action_msgs/srv/CancelGoal_Response`` (as an action server answers)."""
    infos = [_cls("action_msgs/msg/GoalInfo")(
        goal_id=_cls("unique_identifier_msgs/msg/UUID")(uuid=np.frombuffer(bytes(g), dtype=np.uint8).copy()),
        stamp=stamp(0.0)) for g in goal_ids]
    return _cls(CANCEL_GOAL_RESPONSE)(return_code=int(return_code), goals_canceling=infos)


def cancel_goal_response_from_msg(msg) -> tuple[int, list[bytes]]:
    """``(return_code, ids of the goals being canceled)`` of a ``CancelGoal_Response``."""
    return int(msg.return_code), [bytes(np.asarray(g.goal_id.uuid, dtype=np.uint8)) for g in msg.goals_canceling]


# --------------------------------------------------------------------------- navigate_through_poses goal service


def navigate_through_poses_request(goal_id: bytes, poses: list[tuple[float, float, float]], t_s: float,
                                   frame_id: str = "map", behavior_tree: str = ""):
    """``NavigateThroughPoses_SendGoal_Request``: the goal ``goal_id`` (16 bytes) through ``poses``, each
    ``(x_m, y_m, theta_rad)`` in ``frame_id``, stamped ``t_s`` [s]; an empty ``behavior_tree`` takes Nav2's
    default tree."""
    if not poses:
        raise ValueError("NavigateThroughPoses needs at least one pose")
    goal = _cls(_NAV_THROUGH_POSES_GOAL)(poses=[pose_stamped(x, y, th, t_s, frame_id) for x, y, th in poses],
                                        behavior_tree=behavior_tree)
    return _cls(NAV_THROUGH_POSES_SEND_GOAL_REQUEST)(goal_id=_uuid(goal_id), goal=goal)


def navigate_through_poses_response(accepted: bool, t_s: float = 0.0):
    """``NavigateThroughPoses_SendGoal_Response`` (as Nav2's action server answers)."""
    return _cls(NAV_THROUGH_POSES_SEND_GOAL_RESPONSE)(accepted=bool(accepted), stamp=stamp(t_s))


def navigate_through_poses_from_request(msg) -> tuple[bytes, list[tuple[Pose2D, str]]]:
    """``(goal_id, [(pose, frame_id), ...])`` of a decoded ``NavigateThroughPoses_SendGoal_Request``."""
    poses = [pose2d_from_pose_stamped(p)[:2] for p in msg.goal.poses]
    return bytes(np.asarray(msg.goal_id.uuid, dtype=np.uint8)), poses


def navigate_through_poses_result_request(goal_id: bytes):
    """``NavigateThroughPoses_GetResult_Request`` for the goal ``goal_id`` (16 bytes)."""
    return _cls(NAV_THROUGH_POSES_GET_RESULT_REQUEST)(goal_id=_uuid(goal_id))


def navigate_through_poses_result_response(status: int, error_code: int | None = None, error_msg: str = ""):
    """``NavigateThroughPoses_GetResult_Response`` as Nav2's action server answers: Jazzy's with
    ``error_code`` and ``error_msg``, Humble's (an empty result) when ``error_code`` is None; encode it with
    :data:`NAV_THROUGH_POSES_GET_RESULT_RESPONSE` or :data:`NAV_THROUGH_POSES_GET_RESULT_RESPONSE_HUMBLE`."""
    if error_code is None:
        result = _cls(_NAV_THROUGH_POSES_RESULT_HUMBLE)(result=_cls("std_msgs/msg/Empty")())
        return _cls(NAV_THROUGH_POSES_GET_RESULT_RESPONSE_HUMBLE)(status=int(status), result=result)
    result = _cls(_NAV_THROUGH_POSES_RESULT)(error_code=int(error_code), error_msg=str(error_msg))
    return _cls(NAV_THROUGH_POSES_GET_RESULT_RESPONSE)(status=int(status), result=result)


def through_poses_result_from_response(payload: bytes) -> tuple[int, int | None, str | None]:
    """``(status, error_code, error_msg)`` of a ``NavigateThroughPoses_GetResult_Response`` in CDR: Jazzy's
    layout first, then Humble's (``error_code`` and ``error_msg`` None: its result is empty).

    Raises
    ------
    CdrError
        The payload is neither.
    """
    try:
        msg = decode(payload, NAV_THROUGH_POSES_GET_RESULT_RESPONSE)
    except CdrError as jazzy:
        try:
            msg = decode(payload, NAV_THROUGH_POSES_GET_RESULT_RESPONSE_HUMBLE)
        except CdrError:
            raise jazzy from None
        return int(msg.status), None, None
    return int(msg.status), int(msg.result.error_code), str(msg.result.error_msg)


# --------------------------------------------------------------------------- action status and feedback


@dataclass(frozen=True)
class GoalState:
    """One ``action_msgs/msg/GoalStatus``: a goal of an action and its state.

    Attributes
    ----------
    goal_id : bytes
        The goal's 16-byte UUID.
    stamp_s : float
        When the action server accepted the goal (its clock: simulation time under ``use_sim_time``) [s].
    status : int
        One of :data:`GOAL_STATUS_NAMES` (1 accepted, 2 executing, 3 canceling, 4 succeeded, 5 canceled,
        6 aborted; 0 unknown).
    """

    goal_id: bytes
    stamp_s: float
    status: int

    @property
    def name(self) -> str:
        """The status constant's name, e.g. ``SUCCEEDED``."""
        return GOAL_STATUS_NAMES[self.status]


def _uuid(goal_id: bytes):
    if len(goal_id) != 16:
        raise ValueError(f"a goal id is a 16-byte UUID, got {len(goal_id)} bytes")
    return _cls("unique_identifier_msgs/msg/UUID")(uuid=np.frombuffer(bytes(goal_id), dtype=np.uint8).copy())


def goal_status_array(goals: list[GoalState]):
    """Build an ``action_msgs/msg/GoalStatusArray`` (as an action server publishes on ``_action/status``)."""
    out = []
    for g in goals:
        if g.status not in GOAL_STATUS_NAMES:
            raise ValueError(f"goal status {g.status} is not one of {sorted(GOAL_STATUS_NAMES)}")
        info = _cls("action_msgs/msg/GoalInfo")(goal_id=_uuid(g.goal_id), stamp=stamp(g.stamp_s))
        out.append(_cls("action_msgs/msg/GoalStatus")(goal_info=info, status=int(g.status)))
    return _cls(GOAL_STATUS_ARRAY)(status_list=out)


def goal_states_from_msg(msg) -> list[GoalState]:
    """The goals of a decoded ``action_msgs/msg/GoalStatusArray``, in the message's order.

    Raises
    ------
    ValueError
        A status value outside 0..6, or more than 1000 goals.
    """
    if len(msg.status_list) > 1000:
        raise ValueError(f"a goal status array of {len(msg.status_list)} goals exceeds the 1000 read here")
    out = []
    for st in msg.status_list:
        code = int(st.status)
        if code not in GOAL_STATUS_NAMES:
            raise ValueError(f"goal status {code} is not an action_msgs/msg/GoalStatus value (0..6)")
        out.append(GoalState(bytes(np.asarray(st.goal_info.goal_id.uuid, dtype=np.uint8)),
                             stamp_s(st.goal_info.stamp), code))
    return out


@dataclass(frozen=True)
class NavFeedback:
    """The feedback of Nav2's ``navigate_to_pose`` action for one goal.

    Attributes
    ----------
    goal_id : bytes
        The goal's 16-byte UUID.
    x_m, y_m, theta_rad : float
        ``current_pose`` in ``frame_id`` (Nav2's global frame, usually ``map``) [m, m, rad].
    frame_id : str
        Frame of ``current_pose``.
    navigation_time_s, estimated_time_remaining_s : float
        Time since the goal started and Nav2's estimate of the time left [s].
    number_of_recoveries : int
        Recovery behaviours run for this goal.
    distance_remaining_m : float
        Length of the rest of the global path [m].
    """

    goal_id: bytes
    x_m: float
    y_m: float
    theta_rad: float
    frame_id: str
    navigation_time_s: float
    estimated_time_remaining_s: float
    number_of_recoveries: int
    distance_remaining_m: float


def _duration(t_s: float):
    t = stamp(t_s)
    return _cls("builtin_interfaces/msg/Duration")(sec=t.sec, nanosec=t.nanosec)


def navigate_to_pose_feedback(goal_id: bytes, x_m: float, y_m: float, theta_rad: float, distance_remaining_m: float,
                              navigation_time_s: float = 0.0, estimated_time_remaining_s: float = 0.0,
                              number_of_recoveries: int = 0, t_s: float = 0.0, frame_id: str = "map"):
    """Build a ``nav2_msgs/action/NavigateToPose_FeedbackMessage`` (as Nav2's BT navigator publishes it)."""
    _finite("feedback values", x_m, y_m, theta_rad, distance_remaining_m)
    fb = _cls(_NAV_TO_POSE_FEEDBACK_BODY)(
        current_pose=pose_stamped(x_m, y_m, theta_rad, t_s, frame_id), navigation_time=_duration(navigation_time_s),
        estimated_time_remaining=_duration(estimated_time_remaining_s), number_of_recoveries=int(number_of_recoveries),
        distance_remaining=float(distance_remaining_m))
    return _cls(NAV_TO_POSE_FEEDBACK)(goal_id=_uuid(goal_id), feedback=fb)


def nav_feedback_from_msg(msg) -> NavFeedback:
    """The :class:`NavFeedback` of a decoded ``NavigateToPose_FeedbackMessage``.

    Raises
    ------
    ValueError
        A non-finite value or a negative ``distance_remaining``.
    """
    fb = msg.feedback
    pose, frame, _ = pose2d_from_pose_stamped(fb.current_pose)
    out = NavFeedback(
        goal_id=bytes(np.asarray(msg.goal_id.uuid, dtype=np.uint8)), x_m=pose.x, y_m=pose.y, theta_rad=pose.theta,
        frame_id=frame, navigation_time_s=stamp_s(fb.navigation_time),
        estimated_time_remaining_s=stamp_s(fb.estimated_time_remaining),
        number_of_recoveries=int(fb.number_of_recoveries), distance_remaining_m=float(fb.distance_remaining))
    _finite("feedback values", out.x_m, out.y_m, out.theta_rad, out.distance_remaining_m)
    if out.distance_remaining_m < 0.0:
        raise ValueError(f"distance_remaining must be >= 0 m, got {out.distance_remaining_m}")
    return out


@dataclass(frozen=True)
class ThroughPosesFeedback:
    """The feedback of Nav2's ``navigate_through_poses`` action for one goal (Humble and Jazzy alike).

    Attributes
    ----------
    goal_id : bytes
        The goal's 16-byte UUID.
    x_m, y_m, theta_rad : float
        ``current_pose`` in ``frame_id`` [m, m, rad].
    frame_id : str
        Frame of ``current_pose``.
    navigation_time_s, estimated_time_remaining_s : float
        Time since the goal started and Nav2's estimate of the time left [s].
    number_of_recoveries : int
        Recovery behaviours run for this goal.
    distance_remaining_m : float
        Length of the rest of the global path to the pose being driven to [m].
    poses_remaining : int
        ``number_of_poses_remaining``: the goal's poses not yet passed, the one being driven to included
        (Nav2's ``RemovePassedGoals`` drops a pose once the robot is within its radius, never the last).
    """

    goal_id: bytes
    x_m: float
    y_m: float
    theta_rad: float
    frame_id: str
    navigation_time_s: float
    estimated_time_remaining_s: float
    number_of_recoveries: int
    distance_remaining_m: float
    poses_remaining: int


def navigate_through_poses_feedback(goal_id: bytes, x_m: float, y_m: float, theta_rad: float,
                                    distance_remaining_m: float, poses_remaining: int,
                                    navigation_time_s: float = 0.0, estimated_time_remaining_s: float = 0.0,
                                    number_of_recoveries: int = 0, t_s: float = 0.0, frame_id: str = "map"):
    """Build a ``nav2_msgs/action/NavigateThroughPoses_FeedbackMessage`` (as Nav2's BT navigator publishes it)."""
    _finite("feedback values", x_m, y_m, theta_rad, distance_remaining_m)
    fb = _cls(_NAV_THROUGH_POSES_FEEDBACK_BODY)(
        current_pose=pose_stamped(x_m, y_m, theta_rad, t_s, frame_id), navigation_time=_duration(navigation_time_s),
        estimated_time_remaining=_duration(estimated_time_remaining_s), number_of_recoveries=int(number_of_recoveries),
        distance_remaining=float(distance_remaining_m), number_of_poses_remaining=int(poses_remaining))
    return _cls(NAV_THROUGH_POSES_FEEDBACK)(goal_id=_uuid(goal_id), feedback=fb)


def through_poses_feedback_from_msg(msg) -> ThroughPosesFeedback:
    """The :class:`ThroughPosesFeedback` of a decoded ``NavigateThroughPoses_FeedbackMessage``.

    Raises
    ------
    ValueError
        A non-finite value, a negative ``distance_remaining`` or a negative ``number_of_poses_remaining``.
    """
    fb = msg.feedback
    pose, frame, _ = pose2d_from_pose_stamped(fb.current_pose)
    out = ThroughPosesFeedback(
        goal_id=bytes(np.asarray(msg.goal_id.uuid, dtype=np.uint8)), x_m=pose.x, y_m=pose.y, theta_rad=pose.theta,
        frame_id=frame, navigation_time_s=stamp_s(fb.navigation_time),
        estimated_time_remaining_s=stamp_s(fb.estimated_time_remaining),
        number_of_recoveries=int(fb.number_of_recoveries), distance_remaining_m=float(fb.distance_remaining),
        poses_remaining=int(fb.number_of_poses_remaining))
    _finite("feedback values", out.x_m, out.y_m, out.theta_rad, out.distance_remaining_m)
    if out.distance_remaining_m < 0.0:
        raise ValueError(f"distance_remaining must be >= 0 m, got {out.distance_remaining_m}")
    if out.poses_remaining < 0:
        raise ValueError(f"number_of_poses_remaining must be >= 0, got {out.poses_remaining}")
    return out
