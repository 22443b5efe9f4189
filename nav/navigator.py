"""Robot-side navigator: goal handling, global/local planning and the tracking controller.

State machine (:class:`NavState`; its values are the wire's ``nav_state``)::

    idle --set_goal--> planning --> following --(goal within tolerance, stopped)--> goal_reached
                                        |  ^
                       path blocked /   |  | new plan
                       no local plan    v  |
                                     blocked --> replanning --(no path for blocked_timeout_s)--> recovery
                                                                 (back up, replan) --(max_recoveries)--> failed

    any state --(non-finite or out-of-envelope state, reference or torque)--> fault
    fault --(cancel / new gains / controller switch)--> idle;  fault --(new goal)--> planning

In ``fault`` the tracking controller is set aside: the navigator brakes with :class:`Brake` (torques
within the robot's limit), holds the pose where the fault happened as its reference, resets the
controller's adaptive state and lets its owner roll the gains back (:attr:`Navigator.on_fault`); it
publishes one ``fault`` event with the reason and the offending values (non-finite ones as ``None``,
JSON ``null``). The envelope and the brake law are :mod:`nav.faults`; its limits are
:class:`nav.config.NavigatorConfig` fields (``fault_*``).

Rates: the navigator is called once per control period (100 Hz) by the simulation (or the robot
process); every ``local_plan_period_s`` (10 Hz) it re-plans the local reference; every
``global_replan_period_s`` it re-runs A* on the current costmap, and at once when the global path
ahead is blocked (a costmap check along the path, like Nav2's ``IsPathValid``). The tracking controller
(ABHSMC by default) follows the local reference through a reference sampler that gives
``q_r = [x_r, y_r, θ_r]`` and its first and second time derivatives at the control rate.

Near the goal the navigator uses its own stopping profile instead of the local planner: a cubic Bezier
curve from the robot's pose (or, when the robot stands or faces away, a straight line) to the goal with
a trapezoidal speed profile that starts at the robot's speed and ends at rest
exactly on the goal (so there is no overshoot), followed by an in-place rotation to the goal heading
with a trapezoidal yaw-rate profile. The references are plain objects with ``sample(t)``
(:mod:`nav.profiles`); the path follower is :mod:`nav.follower`; every threshold is a field of
:class:`nav.config.NavigatorConfig`. This module has no I/O.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from controller.interface import TrackingController
from nav.config import NavigatorConfig
from nav.fallback import Fallback
from nav.faults import Brake, Fault, check_reference, check_state, check_torque
from nav.follower import project_on_polyline, prune_to_nearest
from nav.goals import at_goal, checked_goal, goal_pose, plan_path
from nav.maneuvers import approach_reference, backup_reference
from nav.profiles import (
    HoldReference,
    Reference,
    stop_reference,
)
from nav.surroundings import Surroundings
from planner.costmap import Costmap2D
from planner.errors import NoPathFound, NoValidControl, PlannerError, StartOccupied
from planner.interfaces import GlobalPlanner, LocalPlanner, TimedReference
from planner.types import Path
from sim.dynamics import RobotParams


class NavState(enum.StrEnum):
    """The navigator's states; each value is the string the status and events carry (``nav_state``)."""

    IDLE = "idle"
    PLANNING = "planning"
    FOLLOWING = "following"
    BLOCKED = "blocked"
    REPLANNING = "replanning"
    RECOVERY = "recovery"
    GOAL_REACHED = "goal_reached"
    FAILED = "failed"
    FAULT = "fault"


#: the wire's ``nav_state`` values, in the order of :class:`NavState`
NAV_STATES: tuple[str, ...] = tuple(s.value for s in NavState)


class Navigator:
    """Robot-side state machine: call :meth:`on_scan` with each lidar scan and :meth:`control` every
    control period; it returns the wheel torques [T1 right, T2 left] and the reference it tracked.

    Parameters
    ----------
    cfg : NavigatorConfig
    costmap : planner.costmap.Costmap2D
        Static + obstacle + inflation layers; updated from scans here.
    global_planner : planner.interfaces.GlobalPlanner
        ``create_plan(start: Pose2D, goal: Pose2D) -> Path``, raising ``planner.errors`` failures
        (e.g. :class:`planner.astar.AStarPlanner`).
    local_planner : planner.interfaces.LocalPlanner
        ``compute_plan(pose, velocity, global_path, obstacles) -> LocalPlan``, raising ``NoValidControl``;
        the controller follows the plan's ``reference`` (a :class:`planner.interfaces.TimedReference`).
    controller : controller.interface.TrackingController
        ``step(state(5,), (q, dq, ddq)) -> torques(2,)`` and ``reset()``.
    fallback_planner : planner.interfaces.LocalPlanner or None
        Follows the global path when the local planner has no feasible plan or makes no progress (the
        :class:`nav.follower.PathFollowerPlanner` beside TEB).
    brake : Brake or None
        The brake law of the ``fault`` state (default: :meth:`Brake.for_robot` of the paper's robot,
        5 N m per wheel).

    Attributes
    ----------
    state : NavState
        The current state (a ``str``: its value is the wire's ``nav_state``).
    global_path : Path or None
        The global plan being followed.
    on_fault : callable or None
        ``on_fault(fault) -> dict``, called when the navigator enters ``fault`` (after the controller's
        reset); what it returns (JSON-safe, e.g. which gains were rolled back) is added to the ``fault``
        event.
    faults : int
        How many faults happened.
    """

    def __init__(self, cfg: NavigatorConfig, costmap: Costmap2D, global_planner: GlobalPlanner,
                 local_planner: LocalPlanner, controller: TrackingController,
                 fallback_planner: LocalPlanner | None = None, brake: Brake | None = None):
        self.cfg = cfg
        self.brake = brake or Brake.for_robot(RobotParams(), cfg.fault_brake_rate_per_s)
        self.on_fault = None
        self.faults = 0
        self._last_pose: np.ndarray | None = None
        self._blocked_xy = (math.nan, math.nan)
        self.costmap = costmap
        self.surroundings = Surroundings(cfg, costmap)
        self.fallback = Fallback(cfg, fallback_planner, self.surroundings, self._event)
        self.global_planner = global_planner
        self.local_planner = local_planner
        self.controller = controller
        self.state = NavState.IDLE
        self.goal: tuple[float, float, float | None] | None = None
        self.failure_reason: str | None = None
        self.global_path: Path | None = None
        self.reference: TimedReference | None = None
        self.ref_t0 = 0.0
        self.replans = 0
        self.recoveries = 0
        self._events: list[dict] = []
        self._next_local_t = 0.0
        self._next_global_t = math.inf
        self._blocked_since: float | None = None
        self._next_retry_t = 0.0
        self._approach = False
        self._approach_tries = 0
        self._last_plan_error: PlannerError | None = None

    @property
    def fallbacks(self) -> int:
        """How often the fallback planner took over (local plan infeasible or no progress)."""
        return self.fallback.count

    @property
    def fallback_planner(self) -> LocalPlanner | None:
        """The fallback planner beside the local planner (None: none)."""
        return self.fallback.planner

    # ------------------------------------------------------------------ events and state
    def _event(self, t_s: float, kind: str, **detail) -> None:
        self._events.append({"t_s": float(t_s), "kind": kind, "detail": detail})

    def _set_state(self, t_s: float, state: NavState, **detail) -> None:
        if state is not self.state:
            # the event carries the plain wire strings
            self._event(t_s, "nav_state", previous=self.state.value, state=state.value, **detail)
            self.state = state

    def drain_events(self) -> list[dict]:
        ev, self._events = self._events, []
        return ev

    def _set_reference(self, t_s: float, ref: TimedReference) -> None:
        self.reference = ref
        self.ref_t0 = t_s

    @property
    def local_plan(self) -> tuple[np.ndarray, np.ndarray] | None:
        if self.reference is None or isinstance(self.reference, HoldReference):
            return None
        return self.reference.poses_times()

    # ------------------------------------------------------------------ commands
    def set_goal(self, t_s: float, x: np.ndarray, x_m: float, y_m: float, theta_rad: float | None = None) -> None:
        """Plan to a new goal at once; raises ``planner.errors.*`` (state unchanged) if that fails."""
        goal = checked_goal(x_m, y_m, theta_rad)
        path = self._plan(x[:3], goal)
        self.goal = goal
        self.global_path = path
        self.failure_reason = None
        self.local_planner.reset()
        self.fallback.reset()
        self.recoveries = 0
        self._approach = False
        self._approach_tries = 0
        self._blocked_since = None
        self._set_state(t_s, NavState.PLANNING, goal=list(goal))
        self._event(t_s, "global_plan", reason="new_goal", length_m=path.length_m)
        self._next_local_t = t_s
        self._next_global_t = t_s + self.cfg.global_replan_period_s if self.cfg.global_replan_period_s > 0 else math.inf

    def cancel(self, t_s: float, x: np.ndarray) -> None:
        if self.state is NavState.FAULT:
            self.clear_fault(t_s, x, "cancelled")
            return
        self.goal = None
        self.global_path = None
        self._approach = False
        self._set_state(t_s, NavState.IDLE, reason="cancelled")
        self._set_reference(t_s, stop_reference(x, self.cfg.approach_decel_mps2 * self.cfg.cancel_decel_factor))

    # ------------------------------------------------------------------ fault
    def map_bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` [m] of the planning map's extent in the world frame."""
        return self.surroundings.map_bounds()

    def _hold_pose(self, x) -> np.ndarray:
        """Where to hold in ``fault``: the pose of ``x`` if finite, else the last finite pose seen."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape[0] >= 3 and np.all(np.isfinite(x[:3])):
            return x[:3].copy()
        return self._last_pose.copy() if self._last_pose is not None else np.zeros(3)

    def fault(self, t_s: float, x, fault: Fault) -> None:
        """Enter (or stay in) ``fault``: brake, hold the pose, reset the controller's adaptive state, let
        :attr:`on_fault` roll the gains back, and publish a ``fault`` event with ``fault``'s reason and
        values. A goal being pursued is abandoned (``failure_reason`` says why); cancel, a new goal or new
        gains leave the state."""
        self.faults += 1
        self.failure_reason = f"fault: {fault.reason}"
        self._approach = False
        self.controller.reset()
        extra = dict(self.on_fault(fault) or {}) if self.on_fault is not None else {}
        self._set_state(t_s, NavState.FAULT, reason=fault.reason)
        self._event(t_s, "fault", reason=fault.reason, **fault.detail, **extra)
        self._set_reference(t_s, HoldReference(self._hold_pose(x)))

    def clear_fault(self, t_s: float, x, why: str) -> bool:
        """Leave ``fault`` for ``idle`` (cancel or new gains; a new goal goes through :meth:`set_goal`);
        returns whether the navigator was in ``fault``."""
        if self.state is not NavState.FAULT:
            return False
        self.goal = None
        self.global_path = None
        self.failure_reason = None
        self._set_state(t_s, NavState.IDLE, reason=why)
        self._set_reference(t_s, HoldReference(self._hold_pose(x)))
        return True

    def _goal_pose(self) -> np.ndarray:
        return goal_pose(self.goal, self.global_path)

    def _plan(self, start, goal) -> Path:
        return plan_path(self.global_planner, self.surroundings.free_start_near, start, goal)

    # ------------------------------------------------------------------ sensing
    def on_scan(self, scan: dict) -> None:
        """Update the costmap's obstacle layer from a LaserScan-shaped dict (with ``pose`` of the sensor)."""
        self.surroundings.on_scan(scan)

    @property
    def obstacle_points(self) -> np.ndarray:
        """The hit points (M, 2) [m] of the last scan."""
        return self.surroundings.obstacle_points

    # ------------------------------------------------------------------ checks
    def remaining_path(self, x) -> np.ndarray:
        """The global path's poses (M, 3) from the vertex nearest to the robot on."""
        return prune_to_nearest(self.global_path.poses, x[:2])

    def path_blocked(self, x) -> bool:
        """Whether the global path within ``path_check_distance_m`` ahead crosses a lethal/inscribed cell."""
        return self.surroundings.path_ahead_blocked(self.remaining_path(x), x)

    # ------------------------------------------------------------------ planning cycles
    def _replan(self, t_s: float, x, reason: str) -> bool:
        try:
            path = self._plan(x[:3], self.goal)
        except StartOccupied as exc:
            # the robot stands inside the inflated zone: keep the old path if it is still valid
            self._event(t_s, "replan_failed", reason=reason, error=exc.reason, message=str(exc))
            return False
        except PlannerError as exc:
            self._event(t_s, "replan_failed", reason=reason, error=exc.reason, message=str(exc))
            self._last_plan_error = exc
            return False
        if (reason == "periodic" and self.cfg.replan_min_gain > 0 and self.global_path is not None
                and len(self.global_path) > 1):
            # hysteresis: keep the current (still valid) path unless the new one is clearly shorter, so that
            # the route does not flip from one side of an obstacle to the other at every replan
            s_old, cum_old = project_on_polyline(self.global_path.poses[:, :2], x[:2])
            old_remaining = float(cum_old[-1] - s_old)
            if path.length_m > (1.0 - self.cfg.replan_min_gain) * old_remaining and not self.path_blocked(x):
                return False
        previous, self.global_path = self.global_path, path
        self.replans += 1
        self.fallback.path_replaced(path, x, previous)
        self._event(t_s, "global_plan", reason=reason, length_m=path.length_m)
        return True

    def _make_approach(self, x) -> Reference | None:
        return approach_reference(self.cfg, x, self._goal_pose(), self.goal[2] is not None,
                                  self.surroundings.segment_blocked)

    def _enter_blocked(self, t_s, x, why: str) -> None:
        if self._blocked_since is None:
            self._blocked_since = t_s
            self._blocked_xy = (float(x[0]), float(x[1]))
        self._approach = False
        self._set_state(t_s, NavState.BLOCKED, why=why)
        if not isinstance(self.reference, HoldReference) and self.reference is not None and self.reference.kind != "stop":
            ref = stop_reference(x, max(self.cfg.acc_lim_x_mps2, self.cfg.approach_decel_mps2))
            ref.kind = "stop"
            self._set_reference(t_s, ref)

    def _fail(self, t_s, x, reason: str) -> None:
        self.failure_reason = reason
        self._approach = False
        self._set_state(t_s, NavState.FAILED, reason=reason)
        self._set_reference(t_s, stop_reference(x, self.cfg.acc_lim_x_mps2))

    def stop(self, t_s: float, x: np.ndarray, reason: str) -> None:
        """Fail the current goal for an outside reason (e.g. the localisation was lost) and brake to a stop.

        Does nothing when no goal is being pursued (idle, reached or already failed).
        """
        if self.goal is None or self.state in (NavState.IDLE, NavState.GOAL_REACHED, NavState.FAILED,
                                               NavState.FAULT):
            return
        self._fail(t_s, np.asarray(x, dtype=float), reason)

    def _local_cycle(self, t_s: float, x: np.ndarray) -> None:
        cfg = self.cfg
        st = self.state
        if st in (NavState.IDLE, NavState.GOAL_REACHED, NavState.FAILED) or self.goal is None:
            if self.reference is None:
                self._set_reference(t_s, stop_reference(x, cfg.acc_lim_x_mps2))
            return
        if st is NavState.RECOVERY:
            if t_s - self.ref_t0 < self.reference.duration_s + cfg.recovery_settle_s:
                return
            self._set_state(t_s, NavState.REPLANNING, why="after_recovery")
            st = NavState.REPLANNING
        if st in (NavState.BLOCKED, NavState.REPLANNING):
            if t_s >= self._next_retry_t:
                self._next_retry_t = t_s + cfg.retry_period_s
                self._set_state(t_s, NavState.REPLANNING)
                if self._replan(t_s, x, "blocked") and not self.path_blocked(x):
                    self._set_state(t_s, NavState.FOLLOWING)
                    st = NavState.FOLLOWING
                else:
                    self._set_state(t_s, NavState.BLOCKED)
                    if self._blocked_since is None:
                        self._blocked_since = t_s
                        self._blocked_xy = (float(x[0]), float(x[1]))
            if st is not NavState.FOLLOWING:
                if self._blocked_since is not None and t_s - self._blocked_since >= cfg.blocked_timeout_s:
                    self._start_recovery(t_s, x)
                return
        if st is NavState.PLANNING:
            self._set_state(t_s, NavState.FOLLOWING)

        # --- following
        ok, dist, yaw_err = at_goal(self.cfg, x, self._goal_pose(), self.goal[2] is not None)
        if ok and self._approach and t_s - self.ref_t0 < self.reference.duration_s:
            ok = False  # within tolerance but the stopping profile is still running: let it finish
        if ok:
            self._set_state(t_s, NavState.GOAL_REACHED, distance_m=dist, heading_error_rad=yaw_err)
            self._set_reference(t_s, HoldReference(x[:3]))
            return
        if self._approach:
            line_clear = not self.surroundings.segment_blocked(np.array([[x[0], x[1], 0], [*self._goal_pose()[:2], 0]]), x[:2])
            if not line_clear:
                self._approach = False
            elif t_s - self.ref_t0 > self.reference.duration_s + cfg.approach_grace_s:
                # the profile ended but the robot is not within tolerance: approach again from here
                self._approach_tries += 1
                if self._approach_tries > cfg.max_approach_tries:
                    self._fail(t_s, x, "goal_tolerance_not_met")
                    return
                ref = self._make_approach(x)
                if ref is not None:
                    self._set_reference(t_s, ref)
                return
            else:
                return
        if t_s >= self._next_global_t:
            self._next_global_t = t_s + cfg.global_replan_period_s
            self._replan(t_s, x, "periodic")
        if self.path_blocked(x):
            self._event(t_s, "path_blocked")
            self._set_state(t_s, NavState.BLOCKED, why="path_blocked")
            self._set_state(t_s, NavState.REPLANNING)
            if not (self._replan(t_s, x, "blocked") and not self.path_blocked(x)):
                self._enter_blocked(t_s, x, "no_free_path")
                self._next_retry_t = t_s + cfg.retry_period_s
                return
            self._set_state(t_s, NavState.FOLLOWING)
        if dist <= cfg.approach_distance_m:
            ref = self._make_approach(x)
            if ref is not None:
                self._approach = True
                self._set_reference(t_s, ref)
                self._event(t_s, "approach", distance_m=dist)
                return
        self.fallback.watch_progress(t_s, x, self.global_path)
        try:
            if self.fallback.holding(t_s):
                raise NoValidControl("local planner made no progress or was infeasible here: following the global path")
            obstacles = self.surroundings.nearby_obstacles(x)
            plan = self.local_planner.compute_plan(x[:3], (float(x[3]), float(x[4])), self.global_path,
                                                   obstacles if len(obstacles) else None)
            ref = plan.reference
        except NoValidControl as exc:
            ref = self.fallback.plan(t_s, x, self.global_path, exc)
            if ref is None:
                self._event(t_s, "local_plan_failed", message=str(exc))
                self._enter_blocked(t_s, x, "no_valid_control")
                self._next_retry_t = t_s + cfg.retry_period_s
                return
        if (self._blocked_since is not None
                and math.hypot(x[0] - self._blocked_xy[0], x[1] - self._blocked_xy[1]) > cfg.unblock_distance_m):
            self._blocked_since = None  # progress made since the robot got stuck
        self._set_reference(t_s, ref)

    def _start_recovery(self, t_s: float, x) -> None:
        cfg = self.cfg
        if self.recoveries >= cfg.max_recoveries:
            err = self._last_plan_error
            self._fail(t_s, x, err.reason if err is not None else NoPathFound.reason)
            return
        self.recoveries += 1
        self._blocked_since = None
        ref = backup_reference(cfg, x)
        self._set_state(t_s, NavState.RECOVERY, attempt=self.recoveries)
        self._set_reference(t_s, ref)

    # ------------------------------------------------------------------ control
    @property
    def holding(self) -> bool:
        """At rest: goal reached, idle or failed, the reference a hold. :meth:`control` then applies the
        brake law, since a sliding-mode law held at a pose chatters (RBFN-SOSMC: v ±0.013 m/s)."""
        return (self.state in (NavState.GOAL_REACHED, NavState.IDLE, NavState.FAILED)
                and isinstance(self.reference, HoldReference))

    def control(self, t_s: float, x: np.ndarray):
        """One control period: maybe a planning cycle, then the controller. Returns ``(torques, ref)``.

        The state received, the reference sampled and the controller's torques are checked against the
        envelope (:func:`check_state`, :func:`check_reference`, :func:`check_torque`); the first one out
        of it puts the navigator into ``fault``. In ``fault`` the torques are the brake law's
        (:class:`Brake`, within the robot's limit) and the reference holds the pose.

        At rest (:attr:`holding`) the applied torques are the brake law's too; the controller is still
        stepped and its torques checked, so its state and a board running it stay in step.
        """
        x = np.asarray(x, dtype=float)
        if self.state is not NavState.FAULT:
            bounds = self.map_bounds()
            bad = check_state(self.cfg, x, bounds, what="state")
            if bad is None:
                self._last_pose = x[:3].copy()
                if t_s + 1e-9 >= self._next_local_t:
                    self._next_local_t = t_s + self.cfg.local_plan_period_s
                    self._local_cycle(t_s, x)
                if self.reference is None:
                    self._set_reference(t_s, stop_reference(x, self.cfg.acc_lim_x_mps2))
                ref = self.reference.sample(t_s - self.ref_t0)
                bad = check_reference(self.cfg, ref, bounds)
                if bad is None:
                    torques = np.asarray(self.controller.step(x, ref), dtype=float)
                    bad = check_torque(self.cfg, torques)
                    if bad is None:
                        return (self.brake(x) if self.holding else torques), ref
            self.fault(t_s, x, bad)
        ref = self.reference.sample(t_s - self.ref_t0)
        return self.brake(x), ref



__all__ = ["NAV_STATES", "NavState", "Navigator"]
