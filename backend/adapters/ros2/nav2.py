"""Commands to a ROS 2 robot's Nav2 over rmw_zenoh: a goal on ``goal_pose``, a cancel through the
``navigate_to_pose`` action's ``cancel_goal`` service (:class:`Nav2Client`)."""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Iterator

from backend.core.errors import RobotTimeout
from interop import rmw_zenoh as rz
from interop import ros2msg as rm
from protocol.messages import CommandReply, Goal, GoalCommand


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

    def cancel(self, r, timeout_s: float) -> CommandReply:
        """Cancel every goal of the namespace's ``navigate_to_pose`` action (its ``cancel_goal`` service).

        The request is an ``action_msgs/srv/CancelGoal_Request`` with the zero goal id and stamp 0 (every
        goal), sent as a zenoh query with the rmw_zenoh attachment from a client whose ``SC`` liveliness
        token ROS tools see.

        Raises
        ------
        RobotTimeout
            No action server answered within ``timeout_s`` [s].
        """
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
        payload = rm.encode(rm.cancel_goal_request(), rm.CANCEL_GOAL_REQUEST)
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
            if code != 0:
                return CommandReply(accepted=False, reason=f"Nav2 did not cancel: {service} answered return code "
                                    f"{code} ({meaning})")
            return CommandReply(accepted=True, detail={"service": service, "goals_canceling": len(ids)})
        raise RobotTimeout(f"no navigate_to_pose action server of robot {r.robot_id} answered {service} within "
                           f"{timeout_s:g} s (is Nav2's bt_navigator running in namespace {r.namespace}?)")
