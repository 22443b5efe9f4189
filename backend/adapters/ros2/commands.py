"""The command side of the ROS 2 bridge (:class:`~backend.adapters.ros2.transport.Ros2Bridge` inherits it):
a goal published on ``goal_pose``, a mission started as ``navigate_through_poses`` legs
(:class:`~backend.adapters.ros2.mission.Missions`), a cancel sent to Nav2's actions, the rest refused."""

from __future__ import annotations

from backend.adapters.ros2 import decode as D
from interop import rmw_zenoh as rz
from interop import ros2msg as rm
from protocol import keys
from protocol.messages import CommandReply, GoalCommand, Message, MissionCommand


def _not_ros2(robot_id: str) -> CommandReply:
    return CommandReply(accepted=False, reason=f"robot {robot_id} is not a ROS 2 robot of this service")


class Ros2Commands:
    """Commands for the bridge's robots; uses the bridge's ``_lock``, ``_by_id``, ``_nav2``, ``_missions``,
    ``entities`` (with ``_diag_lock``), ``_zid``, ``domain_id`` and ``settings``."""

    def command(self, robot_id: str, topic: str, cmd: Message) -> CommandReply:
        """Carry out a command for a ROS 2 robot: a goal is published, a mission and a cancel sent to Nav2's
        actions (:meth:`backend.adapters.ros2.mission.Missions.send`, :meth:`cancel`), the rest refused.

        Raises
        ------
        RobotTimeout
            No ``navigate_to_pose`` (or ``navigate_through_poses``) action server answered in time.
        """
        if topic == keys.CMD_CANCEL:
            return self.cancel(robot_id)
        if topic == keys.CMD_MISSION and isinstance(cmd, MissionCommand):  # navigate_through_poses goals
            return self.send_mission(robot_id, cmd)
        if topic != keys.CMD_GOAL or not isinstance(cmd, GoalCommand):
            return CommandReply(accepted=False, reason=f"robot {robot_id} is a ROS 2 robot: "
                                + D.REFUSED.get(topic, f"{topic} is not supported for ROS 2 robots"))
        return self.send_goal(robot_id, cmd)

    def _commandable(self, robot_id: str):
        with self._lock:
            r = self._by_id.get(robot_id)
        return None if r is None or self._nav2 is None else r

    def goal_type_hashes(self, namespace: str) -> list[str]:
        """Type hashes announced by the subscribers of ``<namespace>/goal_pose`` (``MS`` liveliness tokens
        for ``geometry_msgs/msg/PoseStamped``): Jazzy's ``RIHS01_...``, Humble's ``TypeHashNotSupported``."""
        topic = rz.join_name(namespace, "goal_pose")
        with self._diag_lock:
            ents = list(self.entities.values())
        return sorted({e.type_hash for e in ents if e.kind == "MS" and e.topic == topic
                       and e.ros_type == rm.POSE_STAMPED and e.zid != self._zid and e.type_hash})

    def send_goal(self, robot_id: str, goal: GoalCommand) -> CommandReply:
        """Publish ``goal`` to Nav2 (:meth:`backend.adapters.ros2.nav2.Nav2Client.send_goal`) on the key of
        the robot's ``goal_pose`` subscriber; refused (never "accepted") when no subscriber is seen, since a
        goal on a key nobody listens to is lost."""
        r = self._commandable(robot_id)
        if r is None:
            return _not_ros2(robot_id)
        hashes = self.goal_type_hashes(r.namespace)
        if not hashes:
            topic = rz.join_name(r.namespace, "goal_pose")
            return CommandReply(accepted=False, reason=f"no subscriber of {topic} ({rm.POSE_STAMPED}) is seen in the "
                                f"ROS graph of domain {self.domain_id}, so a goal would reach nobody: is Nav2's "
                                "bt_navigator running in that namespace?")
        reply = None
        for thash in hashes:  # one, unless Jazzy and Humble nodes share the namespace
            reply = self._nav2.send_goal(r, goal, thash)
        # Nav2's bt_navigator refuses a navigate_to_pose goal while navigate_through_poses runs
        self._missions.stop(r, "a new goal replaced it", cancel_leg=True)
        return reply

    def send_mission(self, robot_id: str, mission: MissionCommand) -> CommandReply:
        """Start ``mission`` on the robot's Nav2 (:meth:`backend.adapters.ros2.mission.Missions.send`: its
        first leg now, the rest sequenced).

        Raises
        ------
        RobotTimeout
            No ``navigate_through_poses`` action server answered within ``ABHSMC_COMMAND_TIMEOUT_S``.
        """
        r = self._commandable(robot_id)
        return self._missions.send(r, mission) if r is not None else _not_ros2(robot_id)

    def cancel(self, robot_id: str) -> CommandReply:
        """Cancel every goal of the robot's Nav2 (:meth:`backend.adapters.ros2.nav2.Nav2Client.cancel`);
        :class:`RobotTimeout` when no action server answers within ``ABHSMC_COMMAND_TIMEOUT_S``."""
        r = self._commandable(robot_id)
        if r is None:
            return _not_ros2(robot_id)
        self._missions.stop(r, "cancelled")  # no further leg or wait; Nav2's goals are cancelled below
        return self._nav2.cancel(r, self.settings.command_timeout_s)

