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
from dataclasses import replace

import numpy as np

from common.angles import wrap_angle
from controller.interface import TrackingController
from nav.config import NavigatorConfig
from nav.faults import Brake, Fault, check_reference, check_state, check_torque
from nav.follower import project_on_polyline, prune_to_nearest
from nav.profiles import (
    HoldReference,
    PathReference,
    Profile1D,
    Reference,
    RotateReference,
    SequenceReference,
    curvature_limited_speeds,
    stop_reference,
)
from planner.costmap import INSCRIBED_INFLATED_OBSTACLE, Costmap2D
from planner.errors import NoPathFound, NoValidControl, PlannerError, StartOccupied
from planner.interfaces import GlobalPlanner, LocalPlanner, TimedReference
from planner.types import Path, Pose2D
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


#: largest |goal heading| [rad] accepted (wrapped into [-pi, pi)); far beyond it a float angle modulo
#: 2 pi has no precision left (1e30 rad is not a heading)
MAX_GOAL_HEADING_RAD = 1000.0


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
        self._bounds = None
        self.fallback_planner = fallback_planner
        self._fallbacks = 0
        self._fallback_until = -math.inf
        self._progress_ref: tuple[float, float] | None = None
        self._blocked_xy = (math.nan, math.nan)
        self.costmap = costmap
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
        self.obstacle_points = np.zeros((0, 2))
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
        return self._fallbacks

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
        for name, v in (("x_m", x_m), ("y_m", y_m)) + ((("theta_rad", theta_rad),) if theta_rad is not None else ()):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"goal {name} must be a finite number, got {v!r}")
        if theta_rad is not None and abs(theta_rad) > MAX_GOAL_HEADING_RAD:
            raise ValueError(f"goal theta_rad = {theta_rad:.6g} rad is not a usable heading: give it in [-pi, pi] "
                             f"(any |theta_rad| <= {MAX_GOAL_HEADING_RAD:g} rad is wrapped into it; beyond that "
                             "the angle has lost its precision), or omit it for any final heading")
        goal = (float(x_m), float(y_m), None if theta_rad is None else float(wrap_angle(float(theta_rad))))
        path = self._plan(x[:3], goal)
        self.goal = goal
        self.global_path = path
        self.failure_reason = None
        self.local_planner.reset()
        self._progress_ref = None
        self._fallback_until = -math.inf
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
        m = self.costmap.map
        if self._bounds is not None and self._bounds[0] is m:
            return self._bounds[1]
        w, h = m.size_m
        ox, oy, yaw = (float(v) for v in m.origin)
        c, s = math.cos(yaw), math.sin(yaw)
        u = np.array([0.0, w, 0.0, w])
        v = np.array([0.0, 0.0, h, h])
        xs, ys = ox + c * u - s * v, oy + s * u + c * v
        bounds = (float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max()))
        self._bounds = (m, bounds)  # the map object is replaced, not changed, when it changes
        return bounds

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
        """The goal as ``[x_m, y_m, theta_rad]``; without a goal heading, the global path's last heading."""
        gx, gy, gth = self.goal
        if gth is None:
            p = self.global_path
            gth = float(p.poses[-1, 2]) if p is not None and len(p) else 0.0
        return np.array([gx, gy, gth])

    def _free_start_near(self, start):
        """The centre of the nearest non-inscribed costmap cell within ``free_start_search_radius_m`` of
        ``start`` (or None)."""
        radius_m = self.cfg.free_start_search_radius_m
        cm = self.costmap
        m = cm.map
        ix, iy = (int(v) for v in m.world_to_cell(start[0], start[1]))
        r = int(math.ceil(radius_m / m.resolution_m))
        xs = np.arange(max(ix - r, 0), min(ix + r + 1, m.width))
        ys = np.arange(max(iy - r, 0), min(iy + r + 1, m.height))
        if len(xs) == 0 or len(ys) == 0:
            return None
        IX, IY = np.meshgrid(xs, ys)
        ok = cm.costs[IY, IX] < INSCRIBED_INFLATED_OBSTACLE
        if not ok.any():
            return None
        cx, cy = m.cell_to_world(IX[ok], IY[ok])
        d = np.hypot(cx - start[0], cy - start[1])
        k = int(np.argmin(d))
        return None if d[k] > radius_m else (float(cx[k]), float(cy[k]))

    def _plan(self, start, goal) -> Path:
        gth = goal[2] if goal[2] is not None else 0.0
        g = Pose2D(float(goal[0]), float(goal[1]), float(gth))
        start = np.asarray(start, float)
        try:
            path = self.global_planner.create_plan(Pose2D(*map(float, start)), g)
        except StartOccupied:
            # the robot stands in the inscribed zone (an obstacle came close): plan from the nearest free cell
            # within free_start_search_radius_m and join it from the robot position, instead of refusing to move
            free = self._free_start_near(start)
            if free is None:
                raise
            path = self.global_planner.create_plan(Pose2D(free[0], free[1], float(start[2])), g)
            path = replace(path, poses=np.vstack([start[None, :], path.poses]))
        if goal[2] is None and len(path) >= 2:
            # no goal heading: the path ends along its last segment
            poses = path.poses.copy()
            d = poses[-1, :2] - poses[-2, :2]
            poses[-1, 2] = math.atan2(d[1], d[0])
            path = replace(path, poses=poses)
        return path

    # ------------------------------------------------------------------ sensing
    def on_scan(self, scan: dict) -> None:
        """Update the costmap's obstacle layer from a LaserScan-shaped dict (with ``pose`` of the sensor)."""
        ranges = np.asarray(scan["ranges"], dtype=float)
        angles = scan["angle_min"] + scan["angle_increment"] * np.arange(len(ranges))
        self.costmap.update_scan(scan["pose"], angles, ranges, scan["range_max"], scan["range_min"])
        ok = np.isfinite(ranges) & (ranges < scan["range_max"]) & (ranges >= scan["range_min"])
        sx, sy, sth = scan["pose"]
        pts = np.column_stack([sx + ranges[ok] * np.cos(sth + angles[ok]), sy + ranges[ok] * np.sin(sth + angles[ok])])
        self.obstacle_points = pts

    def nearby_obstacles(self, x: np.ndarray) -> np.ndarray:
        """Lidar hit points within ``obstacle_range_m`` of the robot, thinned to one per square cell of
        ``obstacle_thinning_cell_m``."""
        pts = self.obstacle_points
        if len(pts) == 0:
            return pts
        d = np.hypot(pts[:, 0] - x[0], pts[:, 1] - x[1])
        pts = pts[d < self.cfg.obstacle_range_m]
        if len(pts) == 0:
            return pts
        _, idx = np.unique(np.floor(pts / self.cfg.obstacle_thinning_cell_m).astype(np.int64), axis=0, return_index=True)
        return pts[np.sort(idx)]

    # ------------------------------------------------------------------ checks
    def remaining_path(self, x) -> np.ndarray:
        """The global path's poses (M, 3) from the vertex nearest to the robot on."""
        return prune_to_nearest(self.global_path.poses, x[:2])

    def _segment_blocked(self, pts: np.ndarray, skip_xy=None) -> bool:
        if len(pts) < 2:
            return False
        seg = np.hypot(*np.diff(pts[:, :2], axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        ss = np.arange(0.0, s[-1] + 1e-9, self.costmap.resolution_m * 0.5)
        px = np.interp(ss, s, pts[:, 0])
        py = np.interp(ss, s, pts[:, 1])
        if skip_xy is not None:
            far = np.hypot(px - skip_xy[0], py - skip_xy[1]) > self.cfg.robot_radius_m
            px, py = px[far], py[far]
        if len(px) == 0:
            return False
        return bool(np.any(np.asarray(self.costmap.cost_at(px, py)) >= INSCRIBED_INFLATED_OBSTACLE))

    def path_blocked(self, x) -> bool:
        """Whether the global path within ``path_check_distance_m`` ahead crosses a lethal/inscribed cell."""
        rem = self.remaining_path(x)
        seg = np.hypot(*np.diff(rem[:, :2], axis=0).T) if len(rem) > 1 else np.zeros(0)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        ahead = rem[: int(np.searchsorted(cum, self.cfg.path_check_distance_m)) + 1]
        return self._segment_blocked(ahead, skip_xy=x[:2])

    def _at_goal(self, x) -> tuple[bool, float, float]:
        g = self._goal_pose()
        dist = float(math.hypot(x[0] - g[0], x[1] - g[1]))
        yaw_err = float(wrap_angle(x[2] - g[2])) if self.goal[2] is not None else 0.0
        stopped = abs(x[3]) < self.cfg.stopped_speed_mps and abs(x[4]) < self.cfg.stopped_yaw_rate_radps
        ok = dist <= self.cfg.xy_goal_tolerance_m and abs(yaw_err) <= self.cfg.yaw_goal_tolerance_rad and stopped
        return ok, dist, yaw_err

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
        self.global_path = path
        self.replans += 1
        if self._progress_ref is not None:
            s_proj, cum = project_on_polyline(path.poses[:, :2], x[:2])
            self._progress_ref = (self._progress_ref[0], float(cum[-1] - s_proj))
        self._event(t_s, "global_plan", reason=reason, length_m=path.length_m)
        return True

    def _make_approach(self, t_s: float, x) -> Reference | None:
        g = self._goal_pose()
        d = float(math.hypot(g[0] - x[0], g[1] - x[1]))
        line = np.array([[x[0], x[1], 0.0], [g[0], g[1], 0.0]])
        if self._segment_blocked(line, skip_xy=x[:2]):
            return None
        cfg = self.cfg
        parts: list[Reference] = []
        if d > cfg.approach_min_distance_m:
            psi = math.atan2(g[1] - x[1], g[0] - x[0])
            heading_err = float(wrap_angle(x[2] - psi))
            ref = None
            if (abs(heading_err) < cfg.approach_bezier_max_heading_err_rad
                    and x[3] > cfg.approach_bezier_min_speed_mps):
                # cubic Bezier from the robot pose (its heading: no step in θ_r) to the goal, arriving
                # along the chord; keeps the reference continuous where the straight line would not be
                h = np.array([math.cos(x[2]), math.sin(x[2])])
                u = np.array([math.cos(psi), math.sin(psi)])
                p0, p3 = x[:2], g[:2]
                p1, p2 = p0 + d / 3 * h, p3 - d / 3 * u
                w = np.linspace(0.0, 1.0, max(int(d / cfg.approach_bezier_spacing_m),
                                              cfg.approach_bezier_min_samples))[:, None]
                bez = ((1 - w) ** 3) * p0 + 3 * ((1 - w) ** 2) * w * p1 + 3 * (1 - w) * w * w * p2 + (w ** 3) * p3
                if not self._segment_blocked(np.column_stack([bez, np.zeros(len(bez))]), skip_xy=x[:2]):
                    # to rest at the goal within max_yaw_rate_radps along the curve (v <= w_max/|kappa|),
                    # braking from the robot's speed at acc_lim_x_mps2 into a curve entered too fast: a
                    # trapezoid along a tight curve asked for 3x the yaw rate, saturated the torques in the
                    # heading loop, and the position loop then caught up the lag at 0.76 m/s
                    ref = PathReference(bez, Profile1D([], 0.0))
                    v = curvature_limited_speeds(ref.s, ref.curvature, float(x[3]), cfg.max_speed_mps,
                                                 cfg.max_yaw_rate_radps, cfg.acc_lim_x_mps2,
                                                 cfg.approach_decel_mps2, a_brake_mps2=cfg.acc_lim_x_mps2)
                    ref.profile = Profile1D.from_speed_nodes(ref.s, v)
                    ref.duration_s = ref.profile.duration_s
                    theta_end = float(ref.tangent[-1])
            if ref is None:
                v_along = float(x[3]) * math.cos(heading_err)
                prof = Profile1D.stop_at(d, max(v_along, 0.0), cfg.max_speed_mps, cfg.acc_lim_x_mps2,
                                         cfg.approach_decel_mps2)
                ref = PathReference(np.array([x[:2], g[:2]]), prof, heading=np.array([psi, psi]))
                theta_end = psi
            parts.append(ref)
        else:
            theta_end = float(x[2])
        if self.goal[2] is not None:
            delta = float(wrap_angle(g[2] - theta_end))
            if abs(delta) > cfg.approach_min_turn_rad:
                parts.append(RotateReference(g[:2], theta_end, delta, 0.0, cfg.max_yaw_rate_radps, cfg.max_yaw_accel_radps2))
        if not parts:
            return HoldReference(np.array([g[0], g[1], theta_end]))
        return SequenceReference(parts) if len(parts) > 1 else parts[0]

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
        ok, dist, yaw_err = self._at_goal(x)
        if ok and self._approach and t_s - self.ref_t0 < self.reference.duration_s:
            ok = False  # within tolerance but the stopping profile is still running: let it finish
        if ok:
            self._set_state(t_s, NavState.GOAL_REACHED, distance_m=dist, heading_error_rad=yaw_err)
            self._set_reference(t_s, HoldReference(x[:3]))
            return
        if self._approach:
            line_clear = not self._segment_blocked(np.array([[x[0], x[1], 0], [*self._goal_pose()[:2], 0]]), x[:2])
            if not line_clear:
                self._approach = False
            elif t_s - self.ref_t0 > self.reference.duration_s + cfg.approach_grace_s:
                # the profile ended but the robot is not within tolerance: approach again from here
                self._approach_tries += 1
                if self._approach_tries > cfg.max_approach_tries:
                    self._fail(t_s, x, "goal_tolerance_not_met")
                    return
                ref = self._make_approach(t_s, x)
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
            ref = self._make_approach(t_s, x)
            if ref is not None:
                self._approach = True
                self._set_reference(t_s, ref)
                self._event(t_s, "approach", distance_m=dist)
                return
        self._watch_progress(t_s, x)
        try:
            if t_s < self._fallback_until:
                raise NoValidControl("local planner made no progress or was infeasible here: following the global path")
            obstacles = self.nearby_obstacles(x)
            plan = self.local_planner.compute_plan(x[:3], (float(x[3]), float(x[4])), self.global_path,
                                                   obstacles if len(obstacles) else None)
            ref = plan.reference
        except NoValidControl as exc:
            ref = self._fallback_plan(t_s, x, exc)
            if ref is None:
                self._event(t_s, "local_plan_failed", message=str(exc))
                self._enter_blocked(t_s, x, "no_valid_control")
                self._next_retry_t = t_s + cfg.retry_period_s
                return
        if (self._blocked_since is not None
                and math.hypot(x[0] - self._blocked_xy[0], x[1] - self._blocked_xy[1]) > cfg.unblock_distance_m):
            self._blocked_since = None  # progress made since the robot got stuck
        self._set_reference(t_s, ref)

    def _fallback_plan(self, t_s: float, x, exc) -> Reference | None:
        """When the local planner finds no feasible plan, follow the (collision-free) global path itself
        if the time-parameterised path ahead is free in the costmap."""
        if self.fallback_planner is None:
            return None
        ref = self.fallback_planner.compute_plan(x[:3], (float(x[3]), float(x[4])), self.global_path).reference
        if isinstance(ref, PathReference):
            if self._segment_blocked(np.column_stack([ref.xy, np.zeros(len(ref.xy))]), skip_xy=x[:2]):
                return None
            # and no fresh lidar hit within the footprint (+ fallback_clearance_margin_m) of its first
            # fallback_check_distance_m: a moving obstacle the costmap has not caught up with
            near = ref.xy[ref.s <= self.cfg.fallback_check_distance_m]
            pts = self.nearby_obstacles(x)
            if len(pts) and len(near):
                d = np.hypot(near[:, None, 0] - pts[None, :, 0], near[:, None, 1] - pts[None, :, 1])
                if float(d.min()) < self.cfg.robot_radius_m + self.cfg.fallback_clearance_margin_m:
                    return None
        if t_s >= self._fallback_until:
            self._fallbacks += 1
            self._event(t_s, "local_plan_fallback", reason=str(exc)[:200])
            self._fallback_until = t_s + self.cfg.fallback_hold_s
        return ref

    def _watch_progress(self, t_s: float, x) -> None:
        """No-progress watchdog: if the remaining path length has not shrunk by ``progress_min_gain_m`` within
        ``progress_timeout_s`` while following, hand the next ``fallback_hold_s`` to the fallback planner."""
        if self.fallback_planner is None or self.global_path is None:
            return
        s_proj, cum = project_on_polyline(self.global_path.poses[:, :2], x[:2])
        remaining = float(cum[-1] - s_proj)
        if self._progress_ref is None or remaining < self._progress_ref[1] - self.cfg.progress_min_gain_m:
            self._progress_ref = (t_s, remaining)
        elif t_s - self._progress_ref[0] > self.cfg.progress_timeout_s and t_s >= self._fallback_until:
            self._event(t_s, "no_progress", remaining_m=remaining)
            self._fallbacks += 1
            self._fallback_until = t_s + self.cfg.fallback_hold_s
            self._progress_ref = (t_s, remaining)

    def _start_recovery(self, t_s: float, x) -> None:
        cfg = self.cfg
        if self.recoveries >= cfg.max_recoveries:
            err = self._last_plan_error
            self._fail(t_s, x, err.reason if err is not None else NoPathFound.reason)
            return
        self.recoveries += 1
        self._blocked_since = None
        h = float(x[2])
        back = x[:2] - cfg.recovery_backup_distance_m * np.array([math.cos(h), math.sin(h)])
        psi = h + math.pi
        prof = Profile1D.stop_at(cfg.recovery_backup_distance_m, 0.0, cfg.recovery_backup_speed_mps,
                                 cfg.acc_lim_x_mps2, cfg.acc_lim_x_mps2)
        ref = PathReference(np.array([x[:2], back]), prof, reverse=True, heading=np.array([psi, psi]))
        ref.kind = "backup"
        self._set_state(t_s, NavState.RECOVERY, attempt=self.recoveries)
        self._set_reference(t_s, ref)

    # ------------------------------------------------------------------ control
    def control(self, t_s: float, x: np.ndarray):
        """One control period: maybe a planning cycle, then the controller. Returns ``(torques, ref)``.

        The state received, the reference sampled and the controller's torques are checked against the
        envelope (:func:`check_state`, :func:`check_reference`, :func:`check_torque`); the first one out
        of it puts the navigator into ``fault``. In ``fault`` the torques are the brake law's
        (:class:`Brake`, within the robot's limit) and the reference holds the pose.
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
                        return torques, ref
            self.fault(t_s, x, bad)
        ref = self.reference.sample(t_s - self.ref_t0)
        return self.brake(x), ref



__all__ = ["MAX_GOAL_HEADING_RAD", "NAV_STATES", "NavState", "Navigator"]
