"""Decoding of the ROS 2 world into our messages: pure functions over one robot's state, no zenoh.

The transport (:mod:`backend.adapters.ros2.transport`) receives rmw_zenoh samples, decodes their CDR
(:mod:`interop.ros2msg`) and hands each message to :func:`apply` (or :func:`status_of` for Nav2's goal
states) with the robot's :class:`RobotState`; what comes back — a telemetry sample, the newest map, plan,
scan or status — it stores and streams. Everything here can be tested with plain messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from interop import rmw_zenoh as rz
from interop import ros2msg as rm
from protocol import keys
from protocol.messages import Event, Goal, Message, MissionState, NavState, Path, Pose2D, Status, Telemetry

SOURCE = "ros2"
#: Nav2's navigate_to_pose action: its status and feedback topics (relative to the robot's namespace)
NAV_STATUS = "navigate_to_pose/_action/status"
NAV_FEEDBACK = "navigate_to_pose/_action/feedback"
#: Nav2's navigate_through_poses action (a mission's legs): its status and feedback topics
THROUGH_STATUS = "navigate_through_poses/_action/status"
THROUGH_FEEDBACK = "navigate_through_poses/_action/feedback"
#: topic name relative to the robot's namespace -> the message type the bridge expects on it
TOPICS: dict[str, str] = {
    "odom": rm.ODOMETRY,
    "cmd_vel": rm.TWIST,
    "scan": rm.LASER_SCAN,
    "map": rm.OCCUPANCY_GRID,
    "plan": rm.PATH,
    "local_plan": rm.PATH,
    "tf": rm.TF_MESSAGE,
    "tf_static": rm.TF_MESSAGE,
    NAV_STATUS: rm.GOAL_STATUS_ARRAY,
    NAV_FEEDBACK: rm.NAV_TO_POSE_FEEDBACK,
    THROUGH_STATUS: rm.GOAL_STATUS_ARRAY,
    THROUGH_FEEDBACK: rm.NAV_THROUGH_POSES_FEEDBACK,
}
#: the navigator state of each terminal goal status (see :func:`nav_state_of`)
TERMINAL_NAV_STATE: dict[int, NavState] = {4: "goal_reached", 5: "idle", 6: "failed"}
#: feedback older than this no longer gives the telemetry's distance to the goal [s]
FEEDBACK_FRESH_S = 2.0
#: a velocity command older than this is no longer the reference of a telemetry sample [s]
CMD_VEL_FRESH_S = 1.0
#: transforms kept per robot at most
MAX_TRANSFORMS = 256
#: what a refused command says, per command topic
REFUSED = {
    keys.CMD_GAINS: "gains of a ROS 2 robot are its controller's ROS parameters; this service does not set them",
    keys.CMD_CONTROLLER: "a ROS 2 robot's controller is chosen by its Nav2 configuration, not by this service",
    keys.CMD_OBSTACLE: "obstacles can only be placed in a simulated robot's world",
}


def nav_state_of(goals: list[rm.GoalState]) -> tuple[NavState, rm.GoalState | None]:
    """The navigator state of a robot from the goals of its ``navigate_to_pose`` action.

    The newest goal (largest accept stamp; the later one in the list on a tie) among those still
    running (ACCEPTED, EXECUTING, CANCELING) makes the robot ``following``; with none running, the
    newest finished goal decides: SUCCEEDED -> ``goal_reached``, CANCELED -> ``idle``, ABORTED ->
    ``failed``. Without any goal of a known status (an empty list: Nav2 has forgotten its finished goals
    after its result timeout) the robot is ``idle``.

    Returns
    -------
    (nav_state, goal)
        The state and the goal that decided it (None when idle without a goal).
    """
    def newest(gs: list[rm.GoalState]) -> rm.GoalState:
        return max(enumerate(gs), key=lambda ig: (ig[1].stamp_s, ig[0]))[1]

    active = [g for g in goals if g.status in rm.GOAL_ACTIVE]
    if active:
        return "following", newest(active)
    done = [g for g in goals if g.status in rm.GOAL_TERMINAL]
    if done:
        g = newest(done)
        return TERMINAL_NAV_STATE[g.status], g
    return "idle", None


def _frame(name: str) -> str:
    """A ROS frame id as a wire-contract name: leading ``/`` dropped, inner ``/`` as ``:``."""
    out = name.lstrip("/").replace("/", ":")
    return out[:64] if out else "map"


def frame_name(name: str) -> str:
    """A ROS frame id as a wire-contract name: leading ``/`` dropped, inner ``/`` as ``:``."""
    out = name.lstrip("/").replace("/", ":")
    return out[:64] if out else "map"


def _is_map(frame: str) -> bool:
    return frame == "map" or frame.endswith("/map")


@dataclass
class RobotState:
    """What the decoding keeps of one ROS 2 robot (a namespace) between messages."""

    robot_id: str
    namespace: str
    seq: int = 0
    last_kept: dict[str, float] = field(default_factory=dict)
    cmd_vel: tuple[float, float, float] | None = None  # (v_r, omega_r, monotonic time)
    transforms: dict[tuple[str, str], rm.Transform2D] = field(default_factory=dict)
    map_pose: Pose2D | None = None
    map_key: bytes | None = None
    plan_key: bytes | None = None
    base_frame: str | None = None  # odometry's child frame (base_link / base_footprint)
    odom_frame: str | None = None  # odometry's frame (odom), as received
    pose_tf: rm.Transform2D | None = None  # map -> odom_frame applied to the newest odometry (None: none)
    static_frames: set[tuple[str, str]] = field(default_factory=set)  # (parent, child) seen on tf_static
    t_robot_s: float | None = None  # newest odometry stamp
    nav_state: NavState | None = None  # None until Nav2's status is seen
    goal_id: bytes | None = None  # the goal that decided nav_state
    goal: Goal | None = None  # its pose, when this service sent it
    sent_goal: Goal | None = None  # a goal published on goal_pose and not yet seen accepted
    status_seq: int = 0
    feedback: tuple[bytes, float, float] | None = None  # (goal id, distance remaining [m], monotonic time)
    through_feedback: rm.ThroughPosesFeedback | None = None  # the newest navigate_through_poses feedback
    mission: MissionState | None = None  # the mission the robot runs or last ran (None: none yet)
    mission_goal_id: bytes | None = None  # the navigate_through_poses goal of the mission's leg in flight


@dataclass
class Decoded:
    """What one message gave: ``kept`` False when it was skipped (``skipped`` says why: ``rate_skipped``,
    ``unchanged``); a telemetry sample (contract field names) and newest messages ``(topic, message)`` to
    store and stream; ``missing_laser_tf`` names a laser frame with no transform from the base."""

    kept: bool
    telemetry: dict[str, Any] | None = None
    latest: list[tuple[str, Message]] = field(default_factory=list)
    skipped: str | None = None
    missing_laser_tf: str | None = None


def keep(r: RobotState, what: str, rate_hz: float, mono: float) -> bool:
    """Rate limit: True if a ``what`` sample may be kept at monotonic time ``mono`` [s] (and note it);
    ``rate_hz`` 0 keeps all."""
    if rate_hz > 0 and mono - r.last_kept.get(what, -1e9) < 1.0 / rate_hz:
        return False
    r.last_kept[what] = mono
    return True


def map_transform(r: RobotState, frame: str) -> rm.Transform2D | None:
    """The newest transform from a ``map`` frame to ``frame``."""
    for (parent, child), t in r.transforms.items():
        if child == frame and _is_map(parent):
            return t
    return None


def laser_pose(r: RobotState, laser_frame: str) -> tuple[Pose2D | None, bool]:
    """The laser's pose in the map: the robot's map pose followed by base -> laser from ``tf``/``tf_static``.

    Returns
    -------
    (pose, missing)
        None without odometry; the base's pose, with ``missing`` True, when no transform from the base to
        the laser frame is known (the scan is then drawn from the base).
    """
    base, laser = r.base_frame, laser_frame.lstrip("/")
    p = r.map_pose
    if p is None or base is None or not laser or laser == base:
        return p, False
    t = rm.lookup_transform(r.transforms.values(), base, laser)
    if t is None:
        return p, True
    x, y, th = rm.Transform2D("map", base, p.x, p.y, p.theta, 0.0).apply(t.x_m, t.y_m, t.theta_rad)
    return Pose2D(x=x, y=y, theta=th), False


def path_in_map(r: RobotState, msg) -> Path:
    """A ``nav_msgs/msg/Path`` as our :class:`Path`, in the map frame when ``tf`` gives map -> its frame."""
    frame = (msg.header.frame_id or "map").lstrip("/")
    msg.header.frame_id = frame_name(frame)
    path = rm.path_from_msg(msg)
    if _is_map(frame):
        return path
    tf = map_transform(r, frame)
    if tf is None:
        return path
    poses = [Pose2D(x=x, y=y, theta=th) for x, y, th in (tf.apply(p.x, p.y, p.theta) for p in path.poses)]
    return path.model_copy(update={"poses": poses, "frame_id": "map"})


def status_of(r: RobotState, goals: list[rm.GoalState], now: float,
              sent_goal: Goal | None) -> tuple[Status, bool] | None:
    """Nav2's goal states as the robot's ``nav_state``: a status on a change, with an event on each
    transition of the state; None when nothing changed.

    A goal Nav2 has not shown before is, when it runs, taken to be ``sent_goal`` (the goal this service
    published last and has not seen accepted, None if none); a goal first seen finished has no pose here.
    The robot's state changes only when the status is built (a status our shapes refuse changes nothing).

    Returns
    -------
    (status, took_sent_goal)
        The status to publish (``t_wall_s`` = ``now``), and whether ``sent_goal`` became its goal.
    """
    state, g = nav_state_of(goals)
    gid = None if g is None else g.goal_id
    if state == r.nav_state and gid == r.goal_id:
        return None
    action = rz.join_name(r.namespace, "navigate_to_pose")
    goal, take_sent = r.goal, False
    if gid != r.goal_id:
        take_sent = g is not None and g.status in rm.GOAL_ACTIVE
        goal = sent_goal if take_sent else None
    prev = r.nav_state
    t_s = max(0.0, r.t_robot_s if r.t_robot_s is not None else (g.stamp_s if g is not None else 0.0))
    events = []
    if state != prev and (prev is not None or state != "idle"):
        detail: dict[str, Any] = {"from": prev, "to": state, "action": action}
        if g is not None:
            detail.update(goal_id=g.goal_id.hex(), goal_status=g.name)
        events.append(Event(t_s=t_s, kind="nav_state", detail=detail))
    failure = f"Nav2 aborted goal {gid.hex()} of {action}" if state == "failed" and gid is not None else None
    st = Status(robot_id=r.robot_id, seq=r.status_seq + 1, t_robot_s=t_s, t_wall_s=now, nav_state=state,
                goal=goal if state != "idle" else None, failure_reason=failure, kind="real", events=events,
                mission=r.mission)
    r.nav_state, r.goal_id, r.goal = state, gid, goal
    r.status_seq += 1
    return st, take_sent


def _odometry(r: RobotState, msg, mono: float, now: float, telemetry_hz: float) -> Decoded:
    od = rm.odom_from_msg(msg)
    x, y, th = od.x_m, od.y_m, od.theta_rad
    frame = od.frame_id.lstrip("/")
    tf = None if _is_map(frame) else map_transform(r, frame)
    if tf is not None:
        x, y, th = tf.apply(x, y, th)
    r.map_pose = Pose2D(x=x, y=y, theta=th)
    r.base_frame = od.child_frame_id.lstrip("/") or None
    r.odom_frame, r.pose_tf = frame or None, tf
    r.t_robot_s = max(0.0, od.stamp_s)
    if not keep(r, "odom", telemetry_hz, mono):
        return Decoded(False, skipped="rate_skipped")
    r.seq += 1
    d: dict[str, Any] = dict(robot_id=r.robot_id, seq=r.seq, t_robot_s=max(0.0, od.stamp_s),
                             t_wall_s=now, x_m=x, y_m=y, theta_rad=th, v_mps=od.v_mps,
                             omega_radps=od.omega_radps)
    if r.cmd_vel is not None and mono - r.cmd_vel[2] <= CMD_VEL_FRESH_S:
        v_r, w_r, _ = r.cmd_vel
        d.update(v_r_mps=v_r, omega_r_radps=w_r, e_v_mps=od.v_mps - v_r, e_omega_radps=od.omega_radps - w_r)
    if r.nav_state is not None:
        d["nav_state"] = r.nav_state
    fb = r.feedback
    if (r.nav_state == "following" and fb is not None and fb[0] in (r.goal_id, r.mission_goal_id)
            and mono - fb[2] <= FEEDBACK_FRESH_S):
        d["distance_to_goal_m"] = fb[1]
    return Decoded(True, telemetry=Telemetry(**d).__dict__)


def frames_record(r: RobotState) -> dict[str, Any] | None:
    """The robot's frames as received, for its recordings (the ``frames`` record of
    :mod:`interop.mcap_export`): its odometry frames, the frame of its stored pose with the transform back
    to the odometry frame, and the transforms received on ``tf`` / ``tf_static`` (the per-sample
    ``odom -> base`` one only as a flag: a recording writes it from each sample). None before odometry."""
    if r.odom_frame is None:
        return None
    odom, base = r.odom_frame, r.base_frame or "base_link"
    back = r.pose_tf.inverse() if r.pose_tf is not None else None
    moving, static, odom_tf = [], [], False
    for (p, c), t in sorted(r.transforms.items()):
        if (p, c) == (odom, base) and (p, c) not in r.static_frames:
            odom_tf = True
            continue
        (static if (p, c) in r.static_frames else moving).append([p, c, t.x_m, t.y_m, t.theta_rad])
    return {"odom_frame": odom, "base_frame": base, "pose_frame": r.pose_tf.parent if back else odom,
            "pose_to_odom": [back.x_m, back.y_m, back.theta_rad] if back else None, "odom_tf": odom_tf,
            "tf": moving, "tf_static": static}


def apply(r: RobotState, base: str, msg, mono: float, now: float, telemetry_hz: float) -> Decoded:
    """Apply one decoded message of topic ``base`` (relative to the robot's namespace, a key of
    :data:`TOPICS` other than Nav2's status) to the robot's state.

    Parameters
    ----------
    r : RobotState
        The robot; updated in place.
    base : str
        The topic, e.g. ``odom``, ``scan``, ``plan``.
    msg
        The message as :func:`interop.ros2msg.decode` gives it.
    mono, now : float
        Monotonic time [s] (freshness, rate limits) and wall-clock time [s] (``t_wall_s``).
    telemetry_hz : float
        Odometry samples kept [1/s] (0 = all).

    Raises
    ------
    ValueError
        Values our shapes refuse (pydantic's ValidationError is one).
    """
    if base == "cmd_vel":
        v_r, w_r = rm.twist_from_msg(msg)
        r.cmd_vel = (v_r, w_r, mono)
        return Decoded(True)
    if base in ("tf", "tf_static"):
        for t in rm.transforms_from_msg(msg):
            if len(r.transforms) < MAX_TRANSFORMS or (t.parent, t.child) in r.transforms:
                r.transforms[(t.parent, t.child)] = t
                if base == "tf_static":
                    r.static_frames.add((t.parent, t.child))
                else:
                    r.static_frames.discard((t.parent, t.child))
        return Decoded(True)
    if base == "odom":
        return _odometry(r, msg, mono, now, telemetry_hz)
    if base == "scan":
        pose, missing = laser_pose(r, msg.header.frame_id)
        scan = rm.laser_scan_from_msg(msg, pose=pose, pose_frame_id="map")
        scan = scan.model_copy(update={"frame_id": frame_name(msg.header.frame_id or "laser")})
        return Decoded(True, latest=[("scan", scan)],
                       missing_laser_tf=msg.header.frame_id.lstrip("/") if missing else None)
    if base == NAV_FEEDBACK:
        fb = rm.nav_feedback_from_msg(msg)
        r.feedback = (fb.goal_id, fb.distance_remaining_m, mono)
        return Decoded(True)
    if base == THROUGH_FEEDBACK:  # the mission's waypoint comes from it (backend.adapters.ros2.mission)
        tfb = rm.through_poses_feedback_from_msg(msg)
        r.through_feedback = tfb
        if tfb.goal_id == r.mission_goal_id:
            r.feedback = (tfb.goal_id, tfb.distance_remaining_m, mono)
        return Decoded(True)
    if base in ("plan", "local_plan"):
        path = path_in_map(r, msg)
        kind = "global" if base == "plan" else "local"
        if kind == "global":
            ident = repr([(p.x, p.y) for p in path.poses]).encode()
            if ident == r.plan_key:
                return Decoded(False, skipped="unchanged")
            r.plan_key = ident
        return Decoded(True, latest=[(f"plan/{kind}", path.model_copy(update={"kind": kind}))])
    if base == "map":
        frame = frame_name(msg.header.frame_id or "map")
        ident = msg.data.tobytes() + repr((msg.info.width, msg.info.height, msg.info.resolution,
                                           msg.info.origin.position.x, msg.info.origin.position.y)).encode()
        if ident == r.map_key:
            return Decoded(False, skipped="unchanged")
        msg.header.frame_id = frame
        grid = rm.occupancy_grid_from_msg(msg)
        r.map_key = ident
        return Decoded(True, latest=[("map", grid)])
    return Decoded(False)
