"""Missions: a list of waypoints driven one after the other, each with a heading and a wait, once or
in a loop (a patrol), above the navigator (Nav2's ``NavigateThroughPoses`` / waypoint follower).

The :class:`MissionRunner` holds no navigation of its own: it hands each waypoint to the navigator as a
goal (``set_goal``), watches the navigator's state after every control step (:meth:`MissionRunner.tick`)
and reports what happens as events (``report(kind, **detail)``):

=====================  ====================================================================
``mission_started``    the first waypoint is planned (``mission_id``, ``count``, ``loop``, ``waypoints``)
``waypoint_reached``   waypoint ``index`` is reached (``lap``, ``x_m``, ``y_m``, ``wait_s``)
``mission_lap``        a looping mission starts again at the first waypoint (``lap``: passes done)
``mission_completed``  the last waypoint is reached and its wait is over
``mission_cancelled``  cancelled, or replaced by a new goal or mission (``reason``)
``mission_failed``     a waypoint could not be planned or the navigator failed on the way (``reason``)
=====================  ====================================================================

A waypoint counts as reached when the navigator reports ``goal_reached`` for it (position and, when
given, heading within the navigator's tolerances); the robot then holds there ``wait_s`` of robot time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

#: most waypoints one mission may hold (as the wire contract's ``MAX_WAYPOINTS``)
MAX_WAYPOINTS = 100


@dataclass(frozen=True)
class MissionWaypoint:
    """One waypoint: ``(x_m, y_m)`` [m] in the map frame, final heading ``theta_rad`` [rad] (None: any),
    ``wait_s`` [s] held there before the next one."""

    x_m: float
    y_m: float
    theta_rad: float | None = None
    wait_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "wait_s") + (("theta_rad",) if self.theta_rad is not None else ()):
            value = getattr(self, name)
            if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"waypoint {name} must be a finite number, got {value!r}")
        if self.wait_s < 0:
            raise ValueError(f"waypoint wait_s must be >= 0 s, got {self.wait_s!r}")


class MissionRunner:
    """Drive a mission's waypoints in order through a navigator.

    Parameters
    ----------
    set_goal : callable
        ``set_goal(x_m, y_m, theta_rad | None)`` plans to a goal now, or raises (nothing changed) when it
        cannot (e.g. :meth:`nav.navsim.NavSimulation.set_goal`).
    report : callable
        ``report(kind, **detail)`` records an event.
    """

    def __init__(self, set_goal: Callable[[float, float, float | None], None], report: Callable[..., None]):
        self._set_goal = set_goal
        self._report = report
        self._started = 0
        self.mission_id: str | None = None
        self.waypoints: tuple[MissionWaypoint, ...] = ()
        self.loop = False
        self.index = 0
        self.lap = 0
        #: ``driving``, ``waiting`` or how it ended (``completed``, ``cancelled``, ``failed``); None: no mission yet
        self.phase: str | None = None
        self.reason: str | None = None
        self._wait_until_s = 0.0

    @property
    def active(self) -> bool:
        """True while the mission drives to or waits at a waypoint."""
        return self.phase in ("driving", "waiting")

    def start(self, waypoints: Sequence[MissionWaypoint], loop: bool = False, mission_id: str | None = None) -> str:
        """Start a mission now: plan to its first waypoint (raises, and the running mission goes on, when
        that fails); a running mission is cancelled first. Returns the mission id."""
        wps = tuple(w if isinstance(w, MissionWaypoint) else MissionWaypoint(**w) for w in waypoints)
        if not 1 <= len(wps) <= MAX_WAYPOINTS:
            raise ValueError(f"a mission needs 1 to {MAX_WAYPOINTS} waypoints, got {len(wps)}")
        if loop and len(wps) < 2:
            raise ValueError("a looping mission needs at least 2 waypoints")
        first = wps[0]
        self._set_goal(first.x_m, first.y_m, first.theta_rad)  # raises before anything changes
        self._started += 1
        new_id = mission_id or f"mission-{self._started}"
        if self.active:
            self._end("cancelled", f"mission {new_id} replaced it")
        self.mission_id, self.waypoints, self.loop = new_id, wps, bool(loop)
        self.index, self.lap, self.phase, self.reason = 0, 0, "driving", None
        self._report("mission_started", mission_id=new_id, count=len(wps), loop=self.loop,
                     waypoints=[asdict(w) for w in wps])
        return new_id

    def cancel(self, reason: str = "cancelled") -> bool:
        """End the running mission as cancelled (the caller stops the navigator); False if none runs."""
        if not self.active:
            return False
        self._end("cancelled", reason)
        return True

    def tick(self, t_s: float, nav_state: str, failure_reason: str | None = None) -> None:
        """Follow the navigator after a control step at robot time ``t_s`` [s] in state ``nav_state``."""
        if self.phase == "driving":
            if nav_state == "goal_reached":
                wp = self.waypoints[self.index]
                self._report("waypoint_reached", mission_id=self.mission_id, index=self.index, lap=self.lap,
                             x_m=wp.x_m, y_m=wp.y_m, wait_s=wp.wait_s)
                self.phase = "waiting"
                self._wait_until_s = t_s + wp.wait_s
            elif nav_state in ("failed", "fault"):
                self._end("failed", f"waypoint {self.index + 1} of {len(self.waypoints)}: "
                          f"{failure_reason or nav_state}")
            elif nav_state == "idle":  # the navigator dropped the goal (a cancel that did not pass here)
                self._end("cancelled", "the navigator dropped the goal")
            return
        if self.phase != "waiting" or t_s < self._wait_until_s - 1e-9:
            return
        nxt = self.index + 1
        if nxt >= len(self.waypoints):
            if not self.loop:
                self._end("completed", None)
                return
            nxt = 0
            self.lap += 1
            self._report("mission_lap", mission_id=self.mission_id, lap=self.lap)
        wp = self.waypoints[nxt]
        try:
            self._set_goal(wp.x_m, wp.y_m, wp.theta_rad)
        except Exception as exc:  # noqa: BLE001 - a planner failure ends the mission, never the robot
            self.index = nxt
            self._end("failed", f"waypoint {nxt + 1} of {len(self.waypoints)} cannot be planned: {exc}")
            return
        self.index, self.phase = nxt, "driving"

    def _end(self, phase: str, reason: str | None) -> None:
        self.phase, self.reason = phase, reason
        detail: dict[str, Any] = {"mission_id": self.mission_id, "index": self.index, "lap": self.lap}
        if reason:
            detail["reason"] = reason
        self._report(f"mission_{phase}", **detail)

    def state(self) -> dict[str, Any] | None:
        """The mission as the status reports it (fields of ``protocol.messages.MissionState``), None before
        the first."""
        if self.phase is None:
            return None
        return {"mission_id": self.mission_id, "index": self.index, "count": len(self.waypoints), "loop": self.loop,
                "lap": self.lap, "phase": self.phase, "waypoints": [asdict(w) for w in self.waypoints],
                "reason": self.reason}


__all__ = ["MAX_WAYPOINTS", "MissionRunner", "MissionWaypoint"]
