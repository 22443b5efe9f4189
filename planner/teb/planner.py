"""Nav2-style TEB local planner with homotopy-class alternatives and warm start."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from common.angles import wrap_angle
from planner.errors import NoValidControl
from planner.teb.band import TimedElasticBand, init_band, prune_and_update
from planner.teb.config import TebConfig
from planner.teb.feasibility import first_infeasible
from planner.teb.homotopy import blocking_clusters, detour_waypoints, same_class, winding_signature
from planner.teb.local_goal import LocalGoal, select_local_goal
from planner.teb.obstacles import make_obstacles
from planner.teb.optimal_planner import OptimizeResult, optimize_band
from planner.teb.problem import ObstacleSet
from planner.teb.trajectory import TebReference, TebTrajectory
from planner.types import LocalPlan, Path, Pose2D


@dataclass
class _Candidate:
    band: TimedElasticBand
    ident: int
    label: str
    result: OptimizeResult | None = None
    signature: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _pose_array(pose) -> np.ndarray:
    if isinstance(pose, Pose2D):
        return pose.as_array()
    p = np.asarray(pose, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"pose must be Pose2D or [x_m, y_m, theta_rad], got {pose!r}")
    return p


def _as_obstacles(obstacles) -> ObstacleSet:
    if obstacles is None:
        return ObstacleSet()
    if isinstance(obstacles, ObstacleSet):
        return obstacles
    arr = np.asarray(obstacles, dtype=float)
    if arr.ndim == 2 and arr.shape[1] == 3:
        return make_obstacles(circles=arr)
    return make_obstacles(points=arr)


class TebLocalPlanner:
    """Timed-Elastic-Band local planner (Rösmann et al.; teb_local_planner's design).

    It implements :class:`planner.interfaces.LocalPlanner` (registered as ``"teb"`` in
    :mod:`planner.registry`): :meth:`compute_plan` returns a :class:`planner.types.LocalPlan` whose
    reference is the trajectory's :class:`~planner.teb.trajectory.TebReference` and whose ``trajectory``
    is the :class:`~planner.teb.trajectory.TebTrajectory` that :meth:`compute_trajectory` returns alone.

    Per cycle (:meth:`compute_trajectory`): pick the local goal on the global path, warm-start the
    bands of the previous cycle (prune passed poses, pin start and goal), add initial bands
    for homotopy classes not yet covered (left/right of the blocking obstacle cluster),
    optimise every band (:func:`~planner.teb.optimal_planner.optimize_band`), drop duplicates
    of a class, and select the cheapest with hysteresis: the selected band is only replaced if
    another costs less than ``selection_hysteresis`` times its cost.
    """

    def __init__(self, config: TebConfig | None = None, *, cost_at: Callable[[float, float], int] | None = None,
                 inner_solver: Callable | None = None) -> None:
        """``cost_at`` is the default costmap lookup of :meth:`compute_trajectory`; ``inner_solver`` (benchmarks
        only) replaces the inner Levenberg–Marquardt solve."""
        self.config = config or TebConfig()
        self.cost_at = cost_at
        self._inner_solver = inner_solver
        self._ids = itertools.count()
        self._cands: list[_Candidate] = []
        self._selected: int | None = None
        self._last_goal: np.ndarray | None = None
        self._progress = 0
        self._progress_path: np.ndarray | None = None
        self._last_v0 = (0.0, 0.0)

    # -- nav2_core-like API ----------------------------------------------------------------------
    def reset(self) -> None:
        """Forget all bands and the selection (new goal, recovery)."""
        self._cands = []
        self._selected = None
        self._last_goal = None
        self._progress = 0
        self._progress_path = None

    @property
    def candidates(self) -> list[TebTrajectory]:
        """The optimised alternatives of the last cycle (one per homotopy class)."""
        return [self._to_traj(c, self._last_v0) for c in self._cands if c.result is not None]

    def compute_plan(self, pose, velocity, global_path: Path, obstacles=None, **options) -> LocalPlan:
        """The local plan of one control cycle (:class:`planner.interfaces.LocalPlanner`): the trajectory of
        :meth:`compute_trajectory` (same arguments and failures) and its reference for the controller."""
        traj = self.compute_trajectory(pose, velocity, global_path, obstacles, **options)
        return LocalPlan(reference=TebReference(traj), trajectory=traj)

    def compute_trajectory(self, pose, velocity, global_path: Path, obstacles=None, *,
                           cost_at: Callable[[float, float], int] | None = None,
                           goal_reached_tolerance_m: float | None = None,
                           stopped_speed_tolerance_mps: float = 0.05) -> TebTrajectory:
        """Optimise the local trajectory for one control cycle.

        Parameters
        ----------
        pose : Pose2D or (3,) array
            Robot pose ``[x_m, y_m, theta_rad]`` in the path frame.
        velocity : (float, float)
            Odometry ``(v [m/s], ω [rad/s])``.
        global_path : Path
            Global plan (e.g. A*); the local goal is its point at ``lookahead_dist_m``.
        obstacles : ObstacleSet, (M, 2) points, (K, 3) circles, or None
        cost_at : callable ``(x_m, y_m) -> cost`` or None
            Costmap lookup for the feasibility check of the first poses (default: the one given at
            construction; None there too: no check).
        goal_reached_tolerance_m : float or None
            If the robot is this close to the global goal *and* slower than
            ``stopped_speed_tolerance_mps`` a stationary plan is returned (a robot still moving
            keeps a band that brings it to rest on the goal instead of being stopped abruptly).

        Raises
        ------
        NoValidControl
            No band is feasible against ``cost_at``.
        """
        cfg = self.config
        if cost_at is None:
            cost_at = self.cost_at
        p = _pose_array(pose)
        v0 = (float(velocity[0]), float(velocity[1]))
        if not np.all(np.isfinite(v0)):
            raise ValueError(f"velocity must be finite (v_mps, omega_radps), got {velocity!r}")
        if not isinstance(global_path, Path) or len(global_path) == 0:
            raise ValueError("global_path must be a non-empty planner.types.Path")
        obs = _as_obstacles(obstacles)
        self._last_v0 = v0
        lg = self._local_goal(global_path, p, obs)
        self._progress = lg.start_index
        final = global_path.poses[-1]
        if (goal_reached_tolerance_m is not None and np.hypot(*(final[:2] - p[:2])) <= goal_reached_tolerance_m
                and abs(v0[0]) <= stopped_speed_tolerance_mps):
            self._cands = []
            self._selected = None
            return TebTrajectory.stationary(p)
        goal = lg.pose
        goal_vel = None if (cfg.free_goal_vel and not lg.is_final) else (0.0, 0.0)
        self._update_bands(p, goal)
        clusters = []
        if cfg.enable_homotopy_class_planning and len(obs):
            clusters = blocking_clusters(obs, p[:2], goal[:2], corridor_m=self._corridor(), gap_m=cfg.cluster_gap_m)
        self._explore(p, goal, lg, obs, clusters)
        for c in self._cands:
            c.result = optimize_band(c.band, cfg, start_velocity=v0, goal_velocity=goal_vel, obstacles=obs,
                                     via_points=lg.via_points, inner_solver=self._inner_solver)
        self._dedupe(clusters)
        order = self._select()
        if cost_at is not None:
            # only the first feasible band in the order of preference is used: the ones after it are not checked
            best = next((c for c in order if first_infeasible(
                c.band.poses, cost_at, n_poses=cfg.feasibility_check_no_poses, lethal_cost=cfg.lethal_cost) is None),
                None)
            if best is None:
                hit = first_infeasible(order[0].band.poses, cost_at, n_poses=cfg.feasibility_check_no_poses,
                                       lethal_cost=cfg.lethal_cost)
                self.reset()
                raise NoValidControl(
                    f"TEB: all {len(order)} local plan(s) infeasible; the best reaches cost {hit[2]} "
                    f"(>= {cfg.lethal_cost}) at ({hit[0]:.2f}, {hit[1]:.2f}) m within its first "
                    f"{cfg.feasibility_check_no_poses} poses — path blocked near the robot, replan or recover")
            if best is not order[0]:
                self._selected = best.ident
        else:
            best = order[0]
        self._last_goal = goal.copy()
        return self._to_traj(best, v0, goal_vel, lg)

    def compute_command(self, pose, velocity, plan: TebTrajectory | LocalPlan) -> tuple[float, float]:
        """First-segment velocities of ``plan`` (TEB ``getVelocityCommand``), clipped to the limits.

        The plan's timing is already saturated (:meth:`TebTrajectory.saturated_timing`), so the
        clip only guards against plans built elsewhere.

        Returns ``(v [m/s], ω [rad/s])``; ``(0, 0)`` for a stationary plan.
        """
        del pose, velocity
        cfg = self.config
        if isinstance(plan, LocalPlan):
            plan = plan.trajectory
        if plan.meta.get("stationary"):
            return 0.0, 0.0
        v = float(np.clip(plan.segment_v[0], -cfg.max_vel_x_backwards_mps, cfg.max_vel_x_mps))
        w = float(np.clip(plan.segment_omega[0], -cfg.max_vel_theta_radps, cfg.max_vel_theta_radps))
        return v, w

    # -- internals -----------------------------------------------------------------------------
    def _local_goal(self, path: Path, p: np.ndarray, obs: ObstacleSet) -> LocalGoal:
        """Local goal at the look-ahead; moved further along the path (up to +2 m) if it lies in an obstacle.

        A goal pose inside an obstacle (e.g. one that appeared on the global path) would pin the
        band's end into it; TEB users avoid this by pruning the plan, here the goal slides past.
        """
        cfg = self.config
        # progress along the path only counts for the same path (callers may pass a pruned copy)
        same = self._progress_path is not None and np.array_equal(self._progress_path, path.poses)
        hint = min(self._progress, len(path) - 1) if same else 0
        self._progress_path = path.poses
        lg = select_local_goal(path, p, cfg.lookahead_dist_m, cfg.viapoint_separation_m, start_hint=hint)
        if len(obs) == 0:
            return lg
        for extra in np.arange(0.1, 2.0 + 1e-9, 0.1):
            gap = np.min(np.hypot(*(obs.centres - lg.pose[:2]).T) - obs.radii) - cfg.footprint_radius_m
            if gap >= self._corridor() or lg.is_final:
                break
            lg = select_local_goal(path, p, cfg.lookahead_dist_m + extra, cfg.viapoint_separation_m, start_hint=hint)
        return lg

    def _new_band(self, start, goal, waypoints=None) -> TimedElasticBand:
        c = self.config
        return init_band(start, goal, max_vel_x=c.max_vel_x_mps, max_vel_theta=c.max_vel_theta_radps,
                         dt_ref=c.dt_ref_s, waypoints=waypoints, min_samples=c.min_samples)

    def _update_bands(self, start: np.ndarray, goal: np.ndarray) -> None:
        cfg = self.config
        if self._last_goal is not None:
            jump = np.hypot(*(goal[:2] - self._last_goal[:2]))
            turn = abs(float(wrap_angle(goal[2] - self._last_goal[2])))
            if jump > cfg.force_reinit_new_goal_dist_m or turn > cfg.force_reinit_new_goal_angular_rad:
                self._cands = []
                self._selected = None
        for c in self._cands:
            prune_and_update(c.band, start, goal, cfg.min_samples)

    def _explore(self, start, goal, lg: LocalGoal, obs: ObstacleSet, clusters: list) -> None:
        """Add initial bands for homotopy classes that no current band covers.

        With a blocking cluster the classes are "left" and "right" of it; a warm band that runs
        *through* the cluster (an obstacle appeared on it) belongs to neither and is dropped.
        Without one, a single band along the global path is kept.
        """
        cfg = self.config
        if not clusters:
            if not self._cands:
                self._cands.append(_Candidate(self._new_band(start, goal, lg.via_points), next(self._ids), "path"))
            return
        members = clusters[0].indices  # the blocking cluster the detours go around
        through = 0.5 * cfg.min_obstacle_dist_m
        self._cands = [c for c in self._cands if self._min_clearance(c.band, obs, members) > through]
        reps = np.array([cl.representative for cl in clusters])
        sigs = [winding_signature(c.band.poses[:, :2], reps) for c in self._cands]
        wps = detour_waypoints(obs, clusters[0], start[:2], goal[:2],
                               clearance_m=self._corridor() + cfg.homotopy_detour_margin_m)
        for label, wp in wps.items():
            if len(self._cands) >= cfg.max_number_classes:
                break
            h = winding_signature(np.vstack([start[:2], wp, goal[:2]]), reps)
            if any(same_class(h, s) for s in sigs):
                continue
            self._cands.append(_Candidate(self._new_band(start, goal, wp), next(self._ids), label))
            sigs.append(h)
        if not self._cands:  # both detours coincide (degenerate geometry): fall back to the path
            self._cands.append(_Candidate(self._new_band(start, goal, lg.via_points), next(self._ids), "path"))

    def _corridor(self) -> float:
        return self.config.footprint_radius_m + self.config.min_obstacle_dist_m

    def _min_clearance(self, band: TimedElasticBand, obs: ObstacleSet, idx: np.ndarray) -> float:
        """Smallest footprint clearance of the band polyline (exact point–segment distances) to obstacles ``idx`` [m]."""
        a = band.poses[:-1, :2]
        ab = band.poses[1:, :2] - a
        c = obs.centres[idx]
        L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
        t = np.clip(np.einsum("sk,msk->ms", ab, c[:, None, :] - a[None, :, :]) / L2[None, :], 0.0, 1.0)
        proj = a[None, :, :] + t[..., None] * ab[None, :, :]
        d = np.hypot(*(c[:, None, :] - proj).transpose(2, 0, 1)) - obs.radii[idx][:, None]
        return float(np.min(d)) - self.config.footprint_radius_m

    def _dedupe(self, clusters: list) -> None:
        """After optimisation keep one band per class (the selected one, else the cheapest)."""
        if len(self._cands) < 2:
            for c in self._cands:
                c.signature = np.zeros(0)
            return
        reps = np.array([cl.representative for cl in clusters]).reshape(-1, 2)
        for c in self._cands:
            c.signature = winding_signature(c.band.poses[:, :2], reps)
        ranked = sorted(self._cands, key=lambda c: (c.ident != self._selected, c.result.cost))
        kept: list[_Candidate] = []
        for c in ranked:
            if not any(same_class(c.signature, k.signature) for k in kept):
                kept.append(c)
        self._cands = sorted(kept, key=lambda c: c.ident)

    def _select(self) -> list[_Candidate]:
        """Candidates ordered by preference; the first is the selection (with hysteresis)."""
        by_cost = sorted(self._cands, key=lambda c: c.result.cost)
        cur = next((c for c in self._cands if c.ident == self._selected), None)
        best = by_cost[0]
        if cur is not None and best is not cur and not best.result.cost < self.config.selection_hysteresis * cur.result.cost:
            best = cur
        self._selected = best.ident
        return [best] + [c for c in by_cost if c is not best]

    def _to_traj(self, c: _Candidate, v0, goal_vel=(0.0, 0.0), lg: LocalGoal | None = None) -> TebTrajectory:
        res = c.result
        meta = {"label": c.label, "n_candidates": len(self._cands)}
        if res is not None:
            meta["cost_breakdown"] = res.breakdown
        if lg is not None:
            meta["local_goal"] = lg.pose.copy()
            meta["local_goal_is_final"] = lg.is_final
        cfg = self.config
        band = TebTrajectory.saturated_timing(c.band, cfg.max_vel_x_mps, cfg.max_vel_x_backwards_mps,
                                              cfg.max_vel_theta_radps)
        meta["time_stretch_s"] = band.total_time_s - c.band.total_time_s
        return TebTrajectory.from_band(band, v0, goal_vel, cost=0.0 if res is None else res.cost,
                                       homotopy_id=c.ident, iterations=0 if res is None else res.iterations,
                                       meta=meta)
