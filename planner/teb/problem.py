"""The TEB optimisation problem: a builder that stacks the cost terms into ``r(z)`` and ``J(z)``.

As teb_local_planner's ``TebOptimalPlanner::buildGraph``: one set of residuals per cost term,
terms whose weight is zero are skipped, obstacles and via-points are (re-)associated with band
poses before each outer iteration, the start pose and the goal pose are fixed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from planner.teb.config import TebConfig
from planner.teb.fused import pack_params, term_residual_vectors
from planner.teb.terms import acceleration, kinematics, obstacle, time_optimal, velocity, via_point
from planner.teb.terms._common import TermBlock


@dataclass(frozen=True)
class ObstacleSet:
    """Obstacles as circles: ``centres`` (M, 2) [m] and ``radii`` (M,) [m] (points have radius 0)."""

    centres: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        c = np.asarray(self.centres, dtype=float).reshape(-1, 2)
        r = np.asarray(self.radii, dtype=float).reshape(-1)
        if len(r) != len(c):
            raise ValueError(f"ObstacleSet: {len(c)} centres but {len(r)} radii")
        if not (np.all(r >= 0) and np.all(np.isfinite(r)) and np.all(np.isfinite(c))):  # NaN fails `r >= 0`
            raise ValueError("ObstacleSet: radii must be finite and >= 0 [m] and centres finite [m]; "
                             "drop or fix the non-finite obstacles")
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "radii", r)

    def __len__(self) -> int:
        return len(self.radii)


TermFn = Callable[[np.ndarray, np.ndarray], TermBlock]

#: The terms in the order of :meth:`BandProblem.term_functions` and :func:`planner.teb.fused.term_residuals`.
_TERM_ORDER = ("velocity", "acceleration", "kinematics", "time_optimal", "obstacle", "via_point")


class BandProblem:
    """Residuals and sparse Jacobian of one band for fixed associations.

    Parameters
    ----------
    config : TebConfig
    start_velocity : (float, float)
        Odometry ``(v [m/s], ω [rad/s])`` used by the start-acceleration edge.
    goal_velocity : (float, float) or None
        Velocity at the goal pose (``None``: free, no goal-acceleration edge).
    obstacles : ObstacleSet
    via_points : ndarray, shape (V, 2)
    """

    def __init__(self, config: TebConfig, start_velocity, goal_velocity, obstacles: ObstacleSet,
                 via_points: np.ndarray | None = None) -> None:
        self.cfg = config
        self.start_velocity = (float(start_velocity[0]), float(start_velocity[1]))
        self.goal_velocity = None if goal_velocity is None else (float(goal_velocity[0]), float(goal_velocity[1]))
        self.obstacles = obstacles
        self.via_points = np.zeros((0, 2)) if via_points is None else np.asarray(via_points, float).reshape(-1, 2)
        self._obs_pose = np.zeros(0, np.int64)
        self._obs_c = np.zeros((0, 2))
        self._obs_r = np.zeros(0)
        self._via_pose = np.zeros(0, np.int64)
        self._via_pts = np.zeros((0, 2))
        self._packed: tuple[np.ndarray, bool, bool] | None = None

    def packed_params(self) -> tuple[np.ndarray, bool, bool]:
        """:func:`planner.teb.fused.pack_params` of this problem, packed on first use: the settings and the
        start/goal velocities are fixed at construction, and the solver asks every outer iteration."""
        if self._packed is None:
            self._packed = pack_params(self)
        return self._packed

    # -- association ---------------------------------------------------------------------------
    def associate(self, poses: np.ndarray) -> None:
        """Attach obstacles (clearance below the cut-off) and via-points (nearest pose) to interior poses."""
        cfg = self.cfg
        n = len(poses)
        n_interior = max(n - 2, 0)
        if len(self.obstacles) and n_interior:
            pi, oj = obstacle.close_pairs(poses[1:n - 1, :2], self.obstacles.centres, self.obstacles.radii,
                                          cfg.footprint_radius_m, cfg.obstacle_association_cutoff_m)
            self._obs_pose = pi + 1  # index among all poses
            self._obs_c = np.take(self.obstacles.centres, oj, axis=0)  # the rows of centres[oj], gathered faster
            self._obs_r = self.obstacles.radii[oj]
        else:
            self._obs_pose = np.zeros(0, np.int64)
            self._obs_c = np.zeros((0, 2))
            self._obs_r = np.zeros(0)
        if len(self.via_points) and n_interior and cfg.weight_viapoint > 0:
            diff = poses[1:n - 1, None, :2] - self.via_points[None, :, :]
            nearest = np.argmin(np.hypot(diff[..., 0], diff[..., 1]), axis=0)
            self._via_pose = nearest + 1
            self._via_pts = self.via_points
        else:
            self._via_pose = np.zeros(0, np.int64)
            self._via_pts = np.zeros((0, 2))

    def associations(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Current ``(obstacle pose idx, centres, radii, via pose idx, via points)`` as contiguous arrays."""
        return (np.ascontiguousarray(self._obs_pose, dtype=np.int64), np.ascontiguousarray(self._obs_c, dtype=float),
                np.ascontiguousarray(self._obs_r, dtype=float), np.ascontiguousarray(self._via_pose, dtype=np.int64),
                np.ascontiguousarray(self._via_pts, dtype=float).reshape(-1, 2))

    # -- terms ---------------------------------------------------------------------------------
    def term_functions(self) -> dict[str, TermFn]:
        """The active terms (zero-weight terms are skipped), each ``f(poses, dts) -> TermBlock``."""
        c = self.cfg
        eps = c.penalty_epsilon
        out: dict[str, TermFn] = {}
        if c.weight_max_vel_x > 0 or c.weight_max_vel_theta > 0:
            out["velocity"] = lambda p, t: velocity.residuals(
                p, t, max_vel_x=c.max_vel_x_mps, max_vel_x_backwards=c.max_vel_x_backwards_mps,
                max_vel_theta=c.max_vel_theta_radps, eps=eps, weight_v=c.weight_max_vel_x,
                weight_w=c.weight_max_vel_theta)
        if c.weight_acc_lim_x > 0 or c.weight_acc_lim_theta > 0:
            out["acceleration"] = lambda p, t: acceleration.residuals(
                p, t, acc_lim_x=c.acc_lim_x_mps2, acc_lim_theta=c.acc_lim_theta_radps2, eps=eps,
                weight_acc_x=c.weight_acc_lim_x, weight_acc_theta=c.weight_acc_lim_theta,
                start_velocity=self.start_velocity, goal_velocity=self.goal_velocity)
        if c.weight_kinematics_nh > 0 or c.weight_kinematics_forward_drive > 0:
            out["kinematics"] = lambda p, t: kinematics.residuals(
                p, t, weight_nh=c.weight_kinematics_nh, weight_forward=c.weight_kinematics_forward_drive)
        if c.weight_optimaltime > 0:
            out["time_optimal"] = lambda p, t: time_optimal.residuals(p, t, weight=c.weight_optimaltime)
        if (c.weight_obstacle > 0 or c.weight_inflation > 0) and len(self._obs_pose):
            out["obstacle"] = lambda p, t: obstacle.residuals(
                p, t, pose_idx=self._obs_pose, centres=self._obs_c, radii=self._obs_r,
                robot_radius=c.footprint_radius_m, min_obstacle_dist=c.min_obstacle_dist_m,
                inflation_dist=c.inflation_dist_m, eps=eps, weight_obstacle=c.weight_obstacle,
                weight_inflation=c.weight_inflation if c.inflation_dist_m > c.min_obstacle_dist_m else 0.0)
        if c.weight_viapoint > 0 and len(self._via_pose):
            out["via_point"] = lambda p, t: via_point.residuals(
                p, t, pose_idx=self._via_pose, points=self._via_pts, weight=c.weight_viapoint)
        return out

    def evaluate_triplets(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Residuals ``r`` and the Jacobian over the *full* vector ``z`` as row-major COO triplets."""
        n = (len(z) + 1) // 4
        m = np.append(z, 0.0).reshape(n, 4)
        poses, dts = np.ascontiguousarray(m[:, :3]), np.ascontiguousarray(m[:-1, 3])
        blocks = [f(poses, dts) for f in self.term_functions().values()]
        r = np.concatenate([b.r for b in blocks])
        offs = np.cumsum([0] + [len(b.r) for b in blocks[:-1]])
        rows = np.concatenate([b.rows + o for b, o in zip(blocks, offs, strict=True)])
        cols = np.concatenate([b.cols for b in blocks])
        vals = np.concatenate([b.vals for b in blocks])
        return r, rows, cols, vals

    def evaluate(self, z: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix]:
        """Residuals ``r`` and the Jacobian w.r.t. the free variables ``z[3 : 4n − 4]`` (CSR)."""
        n = (len(z) + 1) // 4
        r, rows, cols, vals = self.evaluate_triplets(z)
        keep = (cols >= 3) & (cols < 4 * n - 4)
        J = sp.csr_matrix((vals[keep], (rows[keep], cols[keep] - 3)), shape=(len(r), 4 * n - 7))
        return r, J

    def cost_breakdown(self, poses: np.ndarray, dts: np.ndarray) -> dict[str, float]:
        """Sum of squared weighted residuals per term (the TEB chi² per edge type).

        The residuals come from one compiled call of :func:`planner.teb.fused.term_residual_vectors` (the same
        kernels as :meth:`term_functions`, so the same values) instead of one Python dispatch per term.
        """
        z = np.zeros((len(poses), 4))
        z[:, :3] = poses
        z[:-1, 3] = dts
        prm, hs, hg = self.packed_params()
        rs = term_residual_vectors(z.reshape(-1)[:-1], prm, hs, hg, *self.associations())
        return {name: float(np.sum(rs[_TERM_ORDER.index(name)] ** 2)) for name in self.term_functions()}
