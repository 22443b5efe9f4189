"""Commands to a ROS 2 robot's Nav2 over rmw_zenoh: a goal on ``goal_pose``, a mission as goals of the
``navigate_through_poses`` action (its ``send_goal`` service; one per leg, sequenced by
:mod:`backend.adapters.ros2.mission`), a cancel through the actions' ``cancel_goal`` services
(:class:`Nav2Client`)."""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Iterator

from backend.core.errors import RobotTimeout
from interop import rmw_zenoh as rz
from interop import ros2msg as rm
from protocol.messages import CommandReply, Goal, GoalCommand, MissionCommand

#: Nav2's action that drives through several poses in order (Humble and Jazzy: ``PoseStamped[] poses``)
THROUGH_POSES = "navigate_through_poses"


def mission_poses(mission: MissionCommand, start: tuple[float, float] | None) -> list[tuple[float, float, float]]:
    """The waypoints of ``mission`` as ``(x_m, y_m, theta_rad)``: a waypoint without a heading faces along
    the leg that reaches it (from ``start``, the robot's position, for the first; along x when unknown)."""
    out = []
    prev = start
    for w in mission.waypoints:
        theta = w.theta_rad
        if theta is None:
            theta = math.atan2(w.y_m - prev[1], w.x_m - prev[0]) if prev is not None and (
                w.x_m, w.y_m) != tuple(prev) else 0.0
        out.append((w.x_m, w.y_m, theta))
        prev = (w.x_m, w.y_m)
    return out


class Nav2Client:
    """Publishes goals and calls cancel for the robots of one ROS domain on a zenoh session.

    Parameters
    ----------
    session
        The service's zenoh session.
    domain_id : int
        ROS domain id.
    zid : str
        The session's zenoh id (in the liveliness tokens).
    node_name : str
        The node the publisher and the client belong to in the ROS graph.
    entity_ids : iterator of int
        The node's entity ids (shared with its subscriptions).
    lock : threading.Lock
        Guards each robot's publisher, client and ``sent_goal`` (also read by the receiving thread).
    """

    def __init__(self, session, domain_id: int, zid: str, node_name: str, entity_ids: Iterator[int],
                 lock: threading.Lock):
        self.session = session
        self.domain_id = domain_id
        self._zid = zid
        self.node_name = node_name
        self._entity_ids = entity_ids
        self._lock = lock

    def send_goal(self, r, goal: GoalCommand, type_hash: str | None = None) -> CommandReply:
        """Publish ``goal`` as a ``geometry_msgs/msg/PoseStamped`` on ``<namespace>/goal_pose``.

        ``type_hash`` is the one the robot's ``goal_pose`` subscriber announced (Jazzy's ``RIHS01_...``,
        or ``TypeHashNotSupported`` from a Humble system): the goal goes on that key, the only one its
        subscriber listens to. Without ``theta_rad`` the goal faces away from the robot's current position
        (the direction of travel), or along x when the position is unknown.
        """
        theta = goal.theta_rad
        if theta is None:
            p = r.map_pose
            theta = math.atan2(goal.y_m - p.y, goal.x_m - p.x) if p is not None and (
                goal.x_m, goal.y_m) != (p.x, p.y) else 0.0
        topic = rz.join_name(r.namespace, "goal_pose")
        thash = type_hash or rm.type_hash(rm.POSE_STAMPED)
        key = rz.topic_key(self.domain_id, topic, rm.POSE_STAMPED, thash)
        with self._lock:
            if r.goal_pub is not None and getattr(r, "goal_key", key) != key:  # the subscriber's key changed
                for obj in (r.goal_pub, r.goal_token):
                    try:
                        obj.undeclare()
                    except Exception:  # already gone with its session
                        pass
                r.goal_pub = r.goal_token = None
            if r.goal_pub is None:
                r.goal_key = key
                eid = next(self._entity_ids)
                r.goal_gid = os.urandom(rz.GID_LEN)
                r.goal_pub = self.session.declare_publisher(key)
                r.goal_token = self.session.liveliness().declare_token(rz.endpoint_token(
                    self.domain_id, self._zid, 0, eid, "MP", "/", self.node_name, topic, rm.POSE_STAMPED, thash))
            r.goal_seq += 1
            att = rz.encode_attachment(rz.Attachment(r.goal_seq, time.time_ns(), r.goal_gid))
            payload = rm.encode(rm.pose_stamped(goal.x_m, goal.y_m, theta, time.time(), "map"), rm.POSE_STAMPED)
            r.goal_pub.put(payload, attachment=att)
            r.sent_goal = Goal(x_m=goal.x_m, y_m=goal.y_m, theta_rad=theta)
        return CommandReply(accepted=True, detail={"topic": topic, "frame_id": "map", "theta_rad": theta,
                                                   "type": rm.POSE_STAMPED, "type_hash": thash})

    def _service_client(self, r, service: str, ros_type: str) -> tuple[bytes, bytes]:
        """The attachment of the next request from the service client of ``service`` (its ``SC`` token
        declared on first use) and the client's gid; call with the lock held."""
        clients = r.clients
        if service not in clients:
            eid = next(self._entity_ids)
            token = self.session.liveliness().declare_token(rz.endpoint_token(
                self.domain_id, self._zid, 0, eid, "SC", "/", self.node_name, service, ros_type, rz.NO_TYPE_HASH))
            clients[service] = [token, os.urandom(rz.GID_LEN), 0]
        entry = clients[service]
        entry[2] += 1
        return rz.encode_attachment(rz.Attachment(entry[2], time.time_ns(), entry[1])), entry[1]

    def send_through_poses(self, r, poses: list[tuple[float, float, float]],
                           timeout_s: float) -> tuple[CommandReply, bytes | None]:
        """Send one goal of the namespace's ``navigate_through_poses`` action through ``poses`` (each
        ``(x_m, y_m, theta_rad)``, as ``PoseStamped`` in ``map``): a ``NavigateThroughPoses_SendGoal_Request``
        with a new goal id queried on ``<namespace>/navigate_through_poses/_action/send_goal``, which Humble's
        and Jazzy's action servers answer alike (the selector takes any type hash). A mission is one or
        more such goals (:class:`backend.adapters.ros2.mission.MissionRun`).

        Returns
        -------
        (reply, goal_id)
            The reply (refused with the reason when Nav2 rejects the goal or answers garbage) and the goal's
            16-byte id when accepted.

        Raises
        ------
        RobotTimeout
            No action server answered within ``timeout_s`` [s].
        """
        service = rz.join_name(r.namespace, f"{THROUGH_POSES}/_action/send_goal")
        goal_id = os.urandom(16)
        with self._lock:
            att, _ = self._service_client(r, service, rm.NAV_THROUGH_POSES_SEND_GOAL)
        payload = rm.encode(rm.navigate_through_poses_request(goal_id, poses, time.time()),
                            rm.NAV_THROUGH_POSES_SEND_GOAL_REQUEST)
        replies = self.session.get(rz.service_selector(self.domain_id, service, rm.NAV_THROUGH_POSES_SEND_GOAL),
                                   payload=payload, attachment=att, timeout=timeout_s)
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                answer = rm.decode(reply.ok.payload.to_bytes(), rm.NAV_THROUGH_POSES_SEND_GOAL_RESPONSE)
            except rm.CdrError as exc:
                return CommandReply(accepted=False, reason=f"{service} answered with a bad SendGoal response: "
                                    f"{exc}"), None
            if not answer.accepted:
                return CommandReply(accepted=False, reason=f"Nav2 rejected the mission: {service} did not accept "
                                    f"the goal through {len(poses)} poses"), None
            with self._lock:
                r.through_poses_goal = goal_id
            return CommandReply(accepted=True, detail={
                "action": rz.join_name(r.namespace, THROUGH_POSES), "goal_id": goal_id.hex(), "poses": len(poses),
                "frame_id": "map"}), goal_id
        raise RobotTimeout(f"no {THROUGH_POSES} action server of robot {r.robot_id} answered {service} within "
                           f"{timeout_s:g} s (is Nav2's bt_navigator running in namespace {r.namespace}?)")

    def through_poses_result(self, r, goal_id: bytes, timeout_s: float) -> str | None:
        """Why Nav2 ended a ``navigate_through_poses`` goal, from the action's ``get_result`` service: Jazzy's
        ``error_code`` and ``error_msg`` as ``"error 104: ..."``; None from Humble (an empty result), for
        a zero error code, or when no usable answer comes within ``timeout_s`` [s]."""
        service = rz.join_name(r.namespace, f"{THROUGH_POSES}/_action/get_result")
        with self._lock:
            att, _ = self._service_client(r, service, rm.NAV_THROUGH_POSES_GET_RESULT)
        payload = rm.encode(rm.navigate_through_poses_result_request(goal_id), rm.NAV_THROUGH_POSES_GET_RESULT_REQUEST)
        replies = self.session.get(rz.service_selector(self.domain_id, service, rm.NAV_THROUGH_POSES_GET_RESULT),
                                   payload=payload, attachment=att, timeout=timeout_s)
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                _status, code, text = rm.through_poses_result_from_response(reply.ok.payload.to_bytes())
            except rm.CdrError:
                return None
            if not code:
                return None
            return f"error {code}: {text[:500]}" if text else f"error {code}"
        return None

    def cancel_through_poses_goal(self, r, goal_id: bytes, timeout_s: float) -> CommandReply:
        """Cancel one goal of the namespace's ``navigate_through_poses`` action (a leg of a mission that
        was stopped or replaced); a goal already ended is no refusal.

        Raises
        ------
        RobotTimeout
            No action server answered within ``timeout_s`` [s].
        """
        service = rz.join_name(r.namespace, f"{THROUGH_POSES}/_action/cancel_goal")
        with self._lock:
            att, _ = self._service_client(r, service, rm.CANCEL_GOAL)
        return self._cancel_query(r, service, att, timeout_s, nothing_left_ok=True, goal_id=goal_id)

    def cancel(self, r, timeout_s: float) -> CommandReply:
        """Cancel every goal of the namespace's ``navigate_to_pose`` action (its ``cancel_goal`` service),
        and, after a mission was sent, of its ``navigate_through_poses`` action too.

        The request is an ``action_msgs/srv/CancelGoal_Request`` with the zero goal id and stamp 0 (every
        goal), sent as a zenoh query with the rmw_zenoh attachment from a client whose ``SC`` liveliness
        token ROS tools see.

        Raises
        ------
        RobotTimeout
            No action server answered within ``timeout_s`` [s].
        """
        if getattr(r, "through_poses_goal", None) is None:
            return self._cancel_to_pose(r, timeout_s)
        # after a mission: its action first; an action with nothing left to cancel is no refusal then
        service = rz.join_name(r.namespace, f"{THROUGH_POSES}/_action/cancel_goal")
        with self._lock:
            att, _ = self._service_client(r, service, rm.CANCEL_GOAL)
        mission = self._cancel_query(r, service, att, timeout_s, nothing_left_ok=True)
        if not mission.accepted:
            return mission
        with self._lock:
            r.through_poses_goal = None
        try:
            single = self._cancel_to_pose(r, timeout_s, nothing_left_ok=True)
        except RobotTimeout:  # a robot may serve navigate_through_poses alone
            return mission
        if not single.accepted:
            return single
        return CommandReply(accepted=True, detail={"services": [mission.detail["service"], single.detail["service"]],
                                                   "goals_canceling": mission.detail["goals_canceling"]
                                                   + single.detail["goals_canceling"]})

    def _cancel_to_pose(self, r, timeout_s: float, nothing_left_ok: bool = False) -> CommandReply:
        service = rz.join_name(r.namespace, "navigate_to_pose/_action/cancel_goal")
        with self._lock:
            if r.cancel_token is None:
                eid = next(self._entity_ids)
                r.cancel_gid = os.urandom(rz.GID_LEN)
                # a service token carries the service type; its hash is not computed here (see ros2msg)
                r.cancel_token = self.session.liveliness().declare_token(rz.endpoint_token(
                    self.domain_id, self._zid, 0, eid, "SC", "/", self.node_name, service, rm.CANCEL_GOAL,
                    rz.NO_TYPE_HASH))
            r.cancel_seq += 1
            att = rz.encode_attachment(rz.Attachment(r.cancel_seq, time.time_ns(), r.cancel_gid))
        return self._cancel_query(r, service, att, timeout_s, nothing_left_ok)

    def _cancel_query(self, r, service: str, att: bytes, timeout_s: float,
                      nothing_left_ok: bool = False, goal_id: bytes = bytes(16)) -> CommandReply:
        """Ask ``service`` to cancel every goal (the zero ``goal_id``) or one; with ``nothing_left_ok`` a
        server with no goal to cancel (return codes 1 to 3) answers an accepted reply with no goals canceling."""
        payload = rm.encode(rm.cancel_goal_request(goal_id), rm.CANCEL_GOAL_REQUEST)
        replies = self.session.get(rz.service_selector(self.domain_id, service, rm.CANCEL_GOAL), payload=payload,
                                   attachment=att, timeout=timeout_s)
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                code, ids = rm.cancel_goal_response_from_msg(
                    rm.decode(reply.ok.payload.to_bytes(), rm.CANCEL_GOAL_RESPONSE))
            except rm.CdrError as exc:
                return CommandReply(accepted=False, reason=f"{service} answered with a bad CancelGoal response: {exc}")
            meaning = rm.CANCEL_RETURN_CODES.get(code, "unknown return code")
            if code != 0 and nothing_left_ok and code in (1, 2, 3) and not ids:
                return CommandReply(accepted=True, detail={"service": service, "goals_canceling": 0})
            if code != 0:
                return CommandReply(accepted=False, reason=f"Nav2 did not cancel: {service} answered return code "
                                    f"{code} ({meaning})")
            return CommandReply(accepted=True, detail={"service": service, "goals_canceling": len(ids)})
        action = service.rsplit("/_action/", 1)[0].rsplit("/", 1)[-1]
        raise RobotTimeout(f"no {action} action server of robot {r.robot_id} answered {service} within "
                           f"{timeout_s:g} s (is Nav2's bt_navigator running in namespace {r.namespace}?)")
