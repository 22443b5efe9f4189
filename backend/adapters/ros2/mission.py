"""Missions of ROS 2 robots, sequenced by the bridge over Nav2's ``navigate_through_poses`` action.

Nav2's ``NavigateThroughPoses`` drives its poses once and does not stop at them. A mission with waits or a
loop is therefore split into legs (:func:`mission_legs`): a leg ends at a waypoint with ``wait_s > 0`` (or at
the last one). :class:`MissionRun` sends one ``NavigateThroughPoses`` goal per leg; when Nav2 reports the
leg's goal SUCCEEDED on the action's ``_action/status`` it waits the waypoint's ``wait_s`` [s] (wall-clock
time of the service) and sends the next leg; after the last leg a looping mission starts again at the
first waypoint. The waypoint being driven to comes from the action's feedback:
``number_of_poses_remaining`` counts the leg's poses not yet passed (:func:`leg_index`).

A leg's goal ABORTED or CANCELED by Nav2, a leg Nav2 rejects or does not answer, or a goal Nav2 never
shows on its status within :data:`STATUS_SILENCE_S` ends the mission with the reason. :meth:`MissionRun.stop`
(a cancel, a new goal or mission) ends it at once, a pending wait or leg included.

The run reports as the simulated robot's mission runner (:mod:`nav.mission`) does: a
``protocol.messages.MissionState`` for the status, and the events ``mission_started``,
``waypoint_reached``, ``mission_lap``, ``mission_completed``, ``mission_cancelled`` and ``mission_failed``
with the same details. Indices are of the whole mission, 0-based.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from backend.adapters.ros2.nav2 import Nav2Client, mission_poses
from interop import rmw_zenoh as rz
from protocol.messages import CommandReply, Event, Goal, MissionCommand, MissionState, Status, Waypoint

log = logging.getLogger("abhsmc.ros2")

#: Nav2 must show an accepted leg's goal on the action's status within this time [s], or the mission fails
STATUS_SILENCE_S = 30.0
#: a looping mission whose laps all end this quickly [s] ...
QUICK_LAP_S = 1.0
#: ... this many times in a row is stopped as a runaway (an action server that succeeds without driving)
MAX_QUICK_LAPS = 5
#: the navigator state a ROS 2 robot's status shows in each mission phase
MISSION_NAV_STATE = {"driving": "following", "waiting": "goal_reached", "completed": "goal_reached",
                     "cancelled": "idle", "failed": "failed"}
#: action goal states (``action_msgs/msg/GoalStatus``) a leg's goal ends in
SUCCEEDED, CANCELED, ABORTED = 4, 5, 6


@dataclass(frozen=True)
class Leg:
    """Waypoints ``first`` to ``last`` (inclusive, 0-based) of a mission, sent as one NavigateThroughPoses
    goal; ``wait_s`` [s] is held at ``last`` once Nav2 reports the goal succeeded."""

    first: int
    last: int
    wait_s: float

    @property
    def count(self) -> int:
        return self.last - self.first + 1


def mission_legs(waypoints: Sequence[Waypoint]) -> list[Leg]:
    """Split a mission at each waypoint with a wait: a leg ends at such a waypoint or at the last.

    ``[a, b(wait 2), c, d]`` gives ``[Leg(0, 1, 2.0), Leg(2, 3, 0.0)]``; without waits, one leg.
    """
    legs, first = [], 0
    for i, w in enumerate(waypoints):
        if w.wait_s > 0 or i == len(waypoints) - 1:
            legs.append(Leg(first, i, float(w.wait_s)))
            first = i + 1
    return legs


def leg_index(leg: Leg, poses_remaining: int) -> int:
    """The mission index of the waypoint Nav2 drives to when its feedback for ``leg`` says
    ``number_of_poses_remaining`` = ``poses_remaining``: ``first + count - remaining``, within the leg
    (Nav2 counts the pose being driven to, and keeps the last one until the goal ends)."""
    k = min(max(int(poses_remaining), 1), leg.count)
    return leg.first + leg.count - k


class MissionRun:
    """One mission of one robot: its legs sent in order, its waits held, its state reported.

    Parameters
    ----------
    mission_id : str
        The mission's name (the sender's, or one the bridge makes).
    waypoints : sequence of Waypoint
        The mission's waypoints.
    loop : bool
        Start again at the first waypoint after the last (patrol) until stopped.
    poses_first, poses_loop : list of (x_m, y_m, theta_rad)
        The waypoints as poses on the first pass, and on later passes (the first waypoint's heading
        then faces along the leg from the last one).
    send_leg : callable
        ``send_leg(poses) -> (accepted, reason, goal_id)`` sends one NavigateThroughPoses goal; it may
        raise (no answer), which ends the mission with the error's text.
    cancel_leg : callable
        ``cancel_leg(goal_id)`` asks Nav2 to cancel one goal (best effort).
    publish : callable
        ``publish(state, events, goal)``: the mission's :class:`MissionState`, its new events as
        ``(kind, detail)`` and the pose of the waypoint it is on (None once cancelled); called in order.
    clock : callable
        Monotonic time [s].
    explain : callable, optional
        ``explain(goal_id) -> str | None``: why Nav2 aborted a goal (its result's error), added to the
        reason; errors are ignored.
    """

    def __init__(self, mission_id: str, waypoints: Sequence[Waypoint], loop: bool,
                 poses_first: list[tuple[float, float, float]], poses_loop: list[tuple[float, float, float]],
                 send_leg: Callable[[list[tuple[float, float, float]]], tuple[bool, str | None, bytes | None]],
                 cancel_leg: Callable[[bytes], Any],
                 publish: Callable[[MissionState, list[tuple[str, dict[str, Any]]], tuple | None], None],
                 clock: Callable[[], float] = time.monotonic,
                 explain: Callable[[bytes], str | None] | None = None):
        self.mission_id = mission_id
        self.waypoints = list(waypoints)
        self.loop = bool(loop)
        self.legs = mission_legs(self.waypoints)
        self._poses = (poses_first, poses_loop)
        self._send_leg, self._cancel_leg, self._publish, self._clock = send_leg, cancel_leg, publish, clock
        self._explain = explain
        self._cond = threading.Condition()
        self._stopped = False
        self._thread: threading.Thread | None = None
        self.index = 0
        self.lap = 0
        self.phase = "driving"
        self.reason: str | None = None
        self._leg = 0
        #: the goal id of the leg in flight (None between legs)
        self.goal_id: bytes | None = None
        #: the newest states Nav2 showed for its goals: goal id -> status
        self._states: dict[bytes, int] = {}
        self._reported = -1  # the highest index reported reached on this pass

    # ------------------------------------------------------------------ what the caller sees
    @property
    def active(self) -> bool:
        return self.phase in ("driving", "waiting")

    def state(self) -> MissionState:
        """The mission as the status carries it."""
        return MissionState(mission_id=self.mission_id, index=self.index, count=len(self.waypoints),
                            loop=self.loop, lap=self.lap, phase=self.phase, waypoints=self.waypoints,
                            reason=self.reason)

    def poses_of_leg(self, leg: Leg) -> list[tuple[float, float, float]]:
        """The poses of ``leg`` on the current pass."""
        return self._poses[0 if self.lap == 0 else 1][leg.first:leg.last + 1]

    # ------------------------------------------------------------------ lifecycle
    def start(self, goal_id: bytes) -> None:
        """The first leg was accepted as ``goal_id``: report the start and follow the mission on a thread."""
        with self._cond:
            self.goal_id = goal_id
            self._emit([("mission_started", {"mission_id": self.mission_id, "count": len(self.waypoints),
                                             "loop": self.loop,
                                             "waypoints": [w.model_dump() for w in self.waypoints]})])
        self._thread = threading.Thread(target=self._main, name="abhsmc-ros2-mission", daemon=True)
        self._thread.start()

    def stop(self, reason: str, report: bool = True) -> bytes | None:
        """End the mission as cancelled (with ``report``: its event and status); the pending wait or leg is
        dropped. Returns the goal id of the leg in flight, for the caller to cancel, or None."""
        with self._cond:
            gid = self.goal_id
            self._stopped = True
            if self.active:
                if report:
                    self._end("cancelled", reason)
                else:
                    self.phase, self.reason = "cancelled", reason
            self._cond.notify_all()
        return gid

    def join(self, timeout_s: float) -> None:
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)

    # ------------------------------------------------------------------ from the bridge's thread
    def on_status(self, goals) -> None:
        """The action's newest goal states (``interop.ros2msg.GoalState`` list)."""
        with self._cond:
            self._states = {g.goal_id: g.status for g in goals}
            self._cond.notify_all()

    def on_feedback(self, goal_id: bytes, poses_remaining: int) -> None:
        """Feedback of a goal: for the leg in flight, the waypoint it drives to now."""
        with self._cond:
            if self._stopped or goal_id != self.goal_id or self.phase != "driving":
                return
            idx = leg_index(self.legs[self._leg], poses_remaining)
            if idx > self.index:
                events = self._reached(idx - 1)
                self.index = idx
                self._emit(events)

    # ------------------------------------------------------------------ the sequence
    def _main(self) -> None:
        try:
            self._follow()
        except Exception as exc:  # noqa: BLE001 - a failure ends the mission, never the bridge
            log.exception("mission %s stopped by an error", self.mission_id)
            with self._cond:
                if self.active and not self._stopped:
                    self._end("failed", f"waypoint {self.index + 1} of {len(self.waypoints)}: {exc}")

    def _follow(self) -> None:
        quick, lap_started = 0, self._clock()
        while True:
            leg = self.legs[self._leg]
            outcome = self._await_goal()
            why = None
            if outcome == ABORTED and self._explain is not None and self.goal_id is not None:
                try:
                    why = self._explain(self.goal_id)
                except Exception as exc:  # noqa: BLE001 - the reason is then the abort alone
                    log.info("mission %s: no result for the aborted goal: %s", self.mission_id, exc)
            with self._cond:
                if self._stopped:
                    return
                where = f"waypoint {self.index + 1} of {len(self.waypoints)}"
                gid = self.goal_id.hex() if self.goal_id else "?"
                if outcome is None:
                    self._end("failed", f"{where}: Nav2 accepted goal {gid} but never showed it on its status "
                              f"within {STATUS_SILENCE_S:g} s")
                    return
                if outcome == ABORTED:
                    self._end("failed", f"{where}: Nav2 aborted goal {gid} of navigate_through_poses"
                              + (f" ({why})" if why else ""))
                    return
                if outcome == CANCELED:
                    self._end("cancelled", f"{where}: Nav2 canceled goal {gid} of navigate_through_poses")
                    return
                self.goal_id = None
                events = self._reached(leg.last)
                self.index = leg.last
                if leg.wait_s > 0:
                    self.phase = "waiting"
                self._emit(events)
            if leg.wait_s > 0 and self._sleep(leg.wait_s):
                return
            with self._cond:
                if self._stopped:
                    return
                self._leg += 1
                if self._leg == len(self.legs):
                    if not self.loop:
                        self._end("completed", None)
                        return
                    now = self._clock()
                    quick = quick + 1 if now - lap_started < QUICK_LAP_S else 0
                    lap_started = now
                    if quick >= MAX_QUICK_LAPS:
                        self._end("failed", f"Nav2 finished {quick} laps in a row in less than {QUICK_LAP_S:g} s "
                                  "each without driving: the patrol is stopped")
                        return
                    self._leg, self._reported = 0, -1
                    self.lap += 1
                    self._emit([("mission_lap", {"mission_id": self.mission_id, "lap": self.lap})])
                nxt = self.legs[self._leg]
                self.index, self.phase = nxt.first, "driving"
                self._emit([])
                poses = self.poses_of_leg(nxt)
            try:
                accepted, reason, gid = self._send_leg(poses)
            except Exception as exc:  # noqa: BLE001 - no answer: the mission ends with the reason
                accepted, reason, gid = False, str(exc), None
            with self._cond:
                if self._stopped:
                    late = gid if accepted else None
                else:
                    late = None
                    if not accepted:
                        self._end("failed", f"waypoint {nxt.first + 1} of {len(self.waypoints)}: {reason}")
                        return
                    self.goal_id = gid
            if late is not None:  # stopped while the leg was on its way: it must not drive
                try:
                    self._cancel_leg(late)
                except Exception as exc:  # noqa: BLE001
                    log.warning("mission %s: the leg sent while it stopped was not cancelled: %s", self.mission_id, exc)
                return
            if self._stopped:
                return

    def _await_goal(self) -> int | None:
        """The state the leg's goal ended in (SUCCEEDED, CANCELED, ABORTED); 0 once stopped; None when Nav2
        does not show the goal within :data:`STATUS_SILENCE_S`."""
        deadline = self._clock() + STATUS_SILENCE_S
        seen = False
        with self._cond:
            while not self._stopped:
                st = self._states.get(self.goal_id)
                if st in (SUCCEEDED, CANCELED, ABORTED):
                    return st
                seen = seen or st is not None
                left = deadline - self._clock()
                if not seen and left <= 0:
                    return None
                self._cond.wait(min(1.0, left) if not seen else 1.0)
            return 0

    def _sleep(self, wait_s: float) -> bool:
        """Wait ``wait_s`` [s]; True if stopped meanwhile."""
        end = self._clock() + wait_s
        with self._cond:
            while not self._stopped:
                left = end - self._clock()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    # ------------------------------------------------------------------ reporting (lock held)
    def _reached(self, upto: int) -> list[tuple[str, dict[str, Any]]]:
        """``waypoint_reached`` events for the waypoints after the last reported, up to ``upto``."""
        out = []
        for i in range(max(self._reported + 1, self.index), upto + 1):
            w = self.waypoints[i]
            out.append(("waypoint_reached", {"mission_id": self.mission_id, "index": i, "lap": self.lap,
                                             "x_m": w.x_m, "y_m": w.y_m, "wait_s": w.wait_s}))
        self._reported = max(self._reported, upto)
        return out

    def _end(self, phase: str, reason: str | None) -> None:
        if not self.active:
            return
        self.phase, self.reason = phase, reason
        detail: dict[str, Any] = {"mission_id": self.mission_id, "index": self.index, "lap": self.lap}
        if reason:
            detail["reason"] = reason
        self._emit([(f"mission_{phase}", detail)])
        self._cond.notify_all()

    def _emit(self, events: list[tuple[str, dict[str, Any]]]) -> None:
        pose = None if self.phase == "cancelled" else self._poses[0 if self.lap == 0 else 1][self.index]
        try:
            self._publish(self.state(), events, pose)
        except Exception as exc:  # noqa: BLE001 - reporting must not stop the mission
            log.warning("mission %s: status not published: %s", self.mission_id, exc)


class Missions:
    """The missions of one bridge's robots: started on Nav2, replaced, stopped, and reported as the robots'
    status.

    Parameters
    ----------
    nav2 : Nav2Client
        Sends the legs, cancels, asks for results.
    timeout_s : float
        How long Nav2 may take to answer a query [s] (``ABHSMC_COMMAND_TIMEOUT_S``).
    lock : threading.Lock
        Guards each robot's ``mission_run`` (the bridge's lock).
    status_lock : threading.Lock
        A robot's status is built and published under it, also by the bridge for Nav2's navigate_to_pose
        status: one sequence, one ``nav_state``.
    latest : callable
        ``latest(robot, status, now)`` stores and streams a status.
    """

    def __init__(self, nav2: Nav2Client, timeout_s: float, lock: threading.Lock, status_lock: threading.Lock,
                 latest: Callable[[Any, Status, float], None]):
        self._nav2, self._timeout_s, self._lock, self._status_lock = nav2, timeout_s, lock, status_lock
        self._latest = latest
        self._sent = 0

    def send(self, r, mission: MissionCommand) -> CommandReply:
        """Start ``mission`` on robot ``r``'s Nav2: its first leg (:func:`mission_legs`: up to the first
        waypoint with a wait, or all) as a ``navigate_through_poses`` goal now, the rest sequenced by a
        :class:`MissionRun` (waits, loop). A mission already running is replaced once Nav2 accepts the new
        goal; a refused one leaves it running.

        Raises
        ------
        RobotTimeout
            No ``navigate_through_poses`` action server answered within ``timeout_s``.
        """
        timeout_s = self._timeout_s
        p = r.map_pose
        first = mission_poses(mission, None if p is None else (p.x, p.y))
        last = mission.waypoints[-1]
        again = mission_poses(mission, (last.x_m, last.y_m)) if mission.loop else first
        legs = mission_legs(mission.waypoints)
        reply, goal_id = self._nav2.send_through_poses(r, first[legs[0].first:legs[0].last + 1], timeout_s)
        if not reply.accepted:
            return reply
        with self._lock:
            self._sent += 1
            mission_id = mission.mission_id or f"mission-{self._sent}"

        def send_leg(poses):
            rep, gid = self._nav2.send_through_poses(r, poses, timeout_s)
            return rep.accepted, rep.reason, gid

        run = MissionRun(mission_id, mission.waypoints, mission.loop, first, again, send_leg,
                         lambda gid: self._nav2.cancel_through_poses_goal(r, gid, timeout_s),
                         lambda state, events, pose: self._publish(r, run, state, events, pose),
                         explain=lambda gid: self._nav2.through_poses_result(r, gid, min(timeout_s, 2.0)))
        with self._lock:
            old, r.mission_run = r.mission_run, run
        if old is not None and old.active:
            old.stop(f"mission {mission_id} replaced it")  # Nav2 preempted its goal by accepting the new one
        run.start(goal_id)
        return CommandReply(accepted=True, detail={
            **reply.detail, "mission_id": mission_id, "count": len(mission.waypoints), "loop": mission.loop,
            "legs": [[leg.first, leg.last] for leg in legs], "theta_rad": [th for _, _, th in first]})

    def stop(self, r, reason: str, cancel_leg: bool = False) -> None:
        """End robot ``r``'s running mission, if any, as cancelled; with ``cancel_leg`` also ask Nav2 to
        cancel its leg in flight (best effort: a failure is logged)."""
        run = r.mission_run
        if run is None or not run.active:
            return
        gid = run.stop(reason)
        if gid is None or not cancel_leg:
            return
        try:
            self._nav2.cancel_through_poses_goal(r, gid, self._timeout_s)
        except Exception as exc:  # noqa: BLE001 - the mission is stopped here whatever Nav2 answers
            log.warning("robot %s: the mission's goal %s was not cancelled: %s", r.robot_id, gid.hex(), exc)

    def _publish(self, r, run: MissionRun, state: MissionState, events: list[tuple[str, dict[str, Any]]],
                 pose: tuple[float, float, float] | None) -> None:
        """A status with the mission's ``state``, its ``events`` and the navigator state of its phase
        (:data:`MISSION_NAV_STATE`, with a ``nav_state`` event on a change)."""
        now = time.time()
        with self._status_lock:
            nav = MISSION_NAV_STATE[state.phase]
            goal = None if pose is None or nav == "idle" else Goal(x_m=pose[0], y_m=pose[1], theta_rad=pose[2])
            t_s = max(0.0, r.t_robot_s or 0.0)
            evs = []
            if nav != r.nav_state:
                evs.append(Event(t_s=t_s, kind="nav_state", detail={
                    "from": r.nav_state, "to": nav, "action": rz.join_name(r.namespace, "navigate_through_poses"),
                    "mission_id": state.mission_id}))
            evs += [Event(t_s=t_s, kind=kind, detail=detail) for kind, detail in events]
            failure = state.reason if state.phase == "failed" else None
            st = Status(robot_id=r.robot_id, seq=r.status_seq + 1, t_robot_s=t_s, t_wall_s=now, nav_state=nav,
                        goal=goal, failure_reason=failure, kind="real", events=evs, mission=state)
            r.status_seq += 1
            r.nav_state, r.goal, r.mission = nav, goal, state
            r.mission_goal_id = run.goal_id if state.phase == "driving" else None
            self._latest(r, st, now)


__all__ = ["Leg", "MISSION_NAV_STATE", "MissionRun", "Missions", "leg_index", "mission_legs"]
