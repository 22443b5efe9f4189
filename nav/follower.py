"""The path follower: a local planner that time-parameterises the global path ahead (no optimisation).

It implements :class:`planner.interfaces.LocalPlanner` (registered as ``"path"`` in
:data:`planner.registry.LOCAL_PLANNERS`, built with ``make_local_planner("path", cfg=...)``) and returns
a :class:`planner.types.LocalPlan` whose reference is one of :mod:`nav.profiles`. The navigator uses it as the local planner (``local_planner: path``) or,
beside TEB, as the fallback that follows the collision-free global path when TEB finds no feasible
plan or makes no progress.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.angles import wrap_angle
from nav.config import NavigatorConfig
from nav.profiles import (
    HoldReference,
    PathReference,
    Profile1D,
    Reference,
    RotateReference,
    curvature_limited_speeds,
    stop_reference,
)
from planner.registry import LOCAL_PLANNERS
from planner.types import LocalPlan, Path, Pose2D


def project_on_polyline(xy: np.ndarray, p) -> tuple[float, np.ndarray]:
    """Arc length [m] of the point of polyline ``xy`` (N, 2) nearest to ``p``, and the cumulative lengths."""
    a = xy[:-1]
    d = np.diff(xy, axis=0)
    L2 = np.maximum(np.sum(d * d, axis=1), 1e-18)
    t = np.clip(np.sum((np.asarray(p)[None, :2] - a) * d, axis=1) / L2, 0.0, 1.0)
    proj = a + t[:, None] * d
    k = int(np.argmin(np.hypot(*(proj - np.asarray(p)[None, :2]).T)))
    seg = np.sqrt(L2)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    return float(cum[k] + t[k] * seg[k]), cum



def prune_to_nearest(poses: np.ndarray, xy) -> np.ndarray:
    """The rows of ``poses`` (N, 3) from the vertex nearest to ``xy`` [m] on (the path still ahead)."""
    d = np.hypot(poses[:, 0] - xy[0], poses[:, 1] - xy[1])
    return poses[int(np.argmin(d)):]


@dataclass
class PathFollowerPlanner:
    """Local planner that time-parameterises the global path ahead (no optimisation).

    From the path vertex nearest to the robot, the next ``lookahead_m`` of the path are joined from the
    robot pose by a cubic Bezier curve (heading continuity) and time-parameterised: speed limits
    ``v ≤ min(max_vel_x, max_vel_theta/|κ|)`` and acceleration limits are applied by a forward-backward
    pass over the path; the speed starts at the robot's speed and ends at rest at the goal when the goal
    lies within the look-ahead. A robot facing away from the path first turns in place (or brakes first
    if it is moving). The thresholds are the ``follower_*`` fields of :class:`nav.config.NavigatorConfig`.
    """

    cfg: NavigatorConfig
    kind: str = "path"

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def compute_plan(self, pose, velocity, global_path: Path, obstacles=None) -> LocalPlan:
        """The local plan along the global path ahead of ``pose`` (:meth:`compute_reference` as a
        :class:`planner.types.LocalPlan`)."""
        return LocalPlan(reference=self.compute_reference(pose, velocity, global_path, obstacles))

    def compute_reference(self, pose, velocity, global_path: Path, obstacles=None) -> Reference:
        """The reference along the global path ahead of ``pose``.

        Parameters
        ----------
        pose : Pose2D or (3,) array
            Robot pose ``[x_m, y_m, theta_rad]`` in the map frame.
        velocity : (float, float)
            Odometry ``(v [m/s], omega [rad/s])``.
        global_path : Path
            The global plan; its last pose is the goal.
        obstacles : ignored
            The follower trusts the (collision-free) global path; the navigator checks it against the
            costmap.

        Returns
        -------
        Reference
        """
        del obstacles
        cfg = self.cfg
        p = pose.as_array() if isinstance(pose, Pose2D) else np.asarray(pose, dtype=float)
        x = np.array([p[0], p[1], p[2], float(velocity[0]), float(velocity[1])])
        pose = x[:3]
        xy = prune_to_nearest(global_path.poses, pose[:2])[:, :2]
        if len(xy) < 2:
            return HoldReference(pose)
        s_proj, cum = project_on_polyline(xy, pose[:2])
        s_end = min(s_proj + cfg.lookahead_m, cum[-1])
        reaches_end = s_end >= cum[-1] - 1e-9
        rest = s_end - s_proj
        tol = cfg.follower_goal_tolerance_m
        if rest < tol and np.hypot(*(xy[-1] - pose[:2])) < tol:
            return HoldReference(pose)
        ds = cfg.follower_sample_spacing_m
        join = min(cfg.follower_join_distance_m, rest)
        s_path = np.linspace(s_proj + join, s_end, max(int(math.ceil((rest - join) / ds)) + 1, 2))
        px = np.interp(s_path, cum, xy[:, 0])
        py = np.interp(s_path, cum, xy[:, 1])
        pj = np.array([px[0], py[0]])
        # tangent of the path at the join point
        s2 = min(s_proj + join + ds, cum[-1])
        s1 = max(s2 - 2 * ds, 0.0)
        tj = np.array([np.interp(s2, cum, xy[:, 0]) - np.interp(s1, cum, xy[:, 0]),
                       np.interp(s2, cum, xy[:, 1]) - np.interp(s1, cum, xy[:, 1])])
        tj = tj / max(np.hypot(*tj), 1e-9)
        ahead = pj - pose[:2]
        d = float(np.hypot(*ahead))
        want = math.atan2(ahead[1], ahead[0]) if d > 1e-6 else float(pose[2])
        err = float(wrap_angle(want - pose[2]))
        if abs(err) > cfg.follower_rotate_threshold_rad:
            if abs(x[3]) < cfg.follower_rotate_max_speed_mps:
                return RotateReference(pose[:2], pose[2], err, float(x[4]), cfg.max_yaw_rate_radps,
                                       cfg.max_yaw_accel_radps2)
            # facing away from the path while moving: brake first (a join curve would be too tight)
            return stop_reference(x, cfg.acc_lim_x_mps2)
        # cubic Bezier from the robot pose (its heading) onto the path (its tangent): heading continuity
        h = np.array([math.cos(pose[2]), math.sin(pose[2])])
        p0, p1, p2, p3 = pose[:2], pose[:2] + d / 3 * h, pj - d / 3 * tj, pj
        u = np.linspace(0.0, 1.0, max(int(math.ceil(d / ds)) + 1, 3))[:-1, None]
        bez = ((1 - u) ** 3) * p0 + 3 * ((1 - u) ** 2) * u * p1 + 3 * (1 - u) * u * u * p2 + (u ** 3) * p3
        res = np.vstack([bez, np.column_stack([px, py])])
        ref = PathReference(res, Profile1D([], 0.0))
        s = ref.s
        # the path's end is the goal (reaches_end): arrive there at rest
        v = curvature_limited_speeds(s, ref.curvature, float(x[3]), cfg.max_vel_x_mps, cfg.max_vel_theta_radps,
                                     cfg.acc_lim_x_mps2, cfg.approach_decel_mps2, cfg.follower_min_speed_mps,
                                     stop_at_end=reaches_end)
        if v[0] < 1e-6 and len(v) > 1:
            v[0] = 0.0
            v[1] = max(v[1], cfg.follower_start_speed_mps)
        ref.profile = Profile1D.from_speed_nodes(s, v)
        ref.duration_s = ref.profile.duration_s
        return ref


LOCAL_PLANNERS.register("path", PathFollowerPlanner)


__all__ = ["PathFollowerPlanner", "project_on_polyline", "prune_to_nearest"]
