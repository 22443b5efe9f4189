"""The timed elastic band: poses and time differences, initialisation, auto-resize, pruning.

Mirrors teb_local_planner's ``TimedElasticBand`` (``initTrajectoryToGoal``, ``autoResize``,
``updateAndPruneTEB``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.angles import wrap_angle


@dataclass
class TimedElasticBand:
    """Band state: ``poses`` (n, 3) rows ``[x_m, y_m, theta_rad]`` and ``dts`` (n − 1,) ``ΔT_k`` [s]."""

    poses: np.ndarray
    dts: np.ndarray

    def __post_init__(self) -> None:
        self.poses = np.array(self.poses, dtype=float).reshape(-1, 3)
        self.dts = np.array(self.dts, dtype=float).reshape(-1)
        if len(self.poses) < 2 or len(self.dts) != len(self.poses) - 1:
            raise ValueError(f"band needs n >= 2 poses and n - 1 dts, got {len(self.poses)} and {len(self.dts)}")

    @property
    def n(self) -> int:
        return len(self.poses)

    @property
    def total_time_s(self) -> float:
        return float(np.sum(self.dts))

    def copy(self) -> TimedElasticBand:
        return TimedElasticBand(self.poses.copy(), self.dts.copy())

    # -- vector packing (layout: planner.teb.terms._common) ------------------------------------
    def to_vector(self) -> np.ndarray:
        z = np.zeros((self.n, 4))
        z[:, :3] = self.poses
        z[:-1, 3] = self.dts
        return z.reshape(-1)[:-1]

    @staticmethod
    def split_vector(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`to_vector`: ``(poses (n, 3), dts (n-1,))``."""
        m = np.append(z, 0.0).reshape(-1, 4)
        return m[:, :3], m[:-1, 3]


def _estimate_dts(poses: np.ndarray, max_vel_x: float, max_vel_theta: float) -> np.ndarray:
    """TEB ``estimateDeltaT`` of every segment: the slower of translation at max_vel_x and rotation at
    max_vel_theta, at least 1 ms [s] (elementwise, the same operations as one segment at a time)."""
    dp = poses[1:] - poses[:-1]
    d = np.hypot(dp[:, 0], dp[:, 1])
    dth = np.abs(wrap_angle(dp[:, 2]))
    return np.maximum(np.maximum(d / max_vel_x, dth / max_vel_theta), 1e-3)


def init_band(
    start: np.ndarray,
    goal: np.ndarray,
    *,
    max_vel_x: float,
    max_vel_theta: float,
    dt_ref: float,
    waypoints: np.ndarray | None = None,
    min_samples: int = 3,
) -> TimedElasticBand:
    """Band from ``start`` to ``goal`` along the polyline ``start → waypoints → goal``.

    Poses are spaced ``max_vel_x · dt_ref`` apart with headings along the polyline (TEB
    ``initTrajectoryToGoal``); the first/last pose keep the start/goal heading, and ΔT are
    estimated from ``max_vel_x`` and ``max_vel_theta``.
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    pts = [start[:2]]
    if waypoints is not None and len(waypoints):
        pts.extend(np.asarray(waypoints, dtype=float)[:, :2])
    pts.append(goal[:2])
    pts = np.asarray(pts)
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = np.concatenate([[True], seg_len > 1e-9])
    pts = pts[keep]
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    total = float(seg_len.sum())
    step = max_vel_x * dt_ref
    n = max(int(np.ceil(total / step)) + 1, min_samples)
    if total < 1e-9:
        xy = np.repeat(start[None, :2], n, axis=0)
        th = np.linspace(start[2], start[2] + wrap_angle(goal[2] - start[2]), n)
    else:
        s = np.linspace(0.0, total, n)
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        xy = np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], axis=1)
        j = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
        th = np.arctan2(seg[j, 1], seg[j, 0])
    poses = np.column_stack([xy, th])
    poses[0] = start
    poses[-1] = goal
    poses[:, 2] = wrap_angle(poses[:, 2])
    dts = _estimate_dts(poses, max_vel_x, max_vel_theta)
    return TimedElasticBand(poses, dts)


def auto_resize(band: TimedElasticBand, dt_ref: float, dt_hysteresis: float, min_samples: int, max_samples: int,
                max_passes: int = 100) -> bool:
    """Insert/remove poses so every ΔT lies in ``dt_ref ± dt_hysteresis`` (TEB ``autoResize``).

    A segment with ``ΔT > dt_ref + dt_hysteresis`` is split at its midpoint (two halves of ΔT);
    one with ``ΔT < dt_ref − dt_hysteresis`` is merged with the next (the pose between them is
    removed), never touching the fixed start and goal poses. Returns whether the band changed.
    """
    hi = dt_ref + dt_hysteresis
    lo = dt_ref - dt_hysteresis
    # a converged band usually needs no change: skip building the per-pose lists of the passes below
    can_split = len(band.poses) < max_samples and bool(np.any(band.dts > hi))
    can_merge = len(band.poses) > min_samples and bool(np.any(band.dts[:-1] < lo))
    if not (can_split or can_merge):
        return False
    # plain floats: the split arithmetic below is the same IEEE operations as on numpy rows, without
    # numpy's per-call overhead on 3-vectors
    poses = band.poses.tolist()
    dts = band.dts.tolist()
    any_change = False
    for _ in range(max_passes):
        changed = False
        k = 0
        while k < len(dts):
            if dts[k] > hi and len(poses) < max_samples:
                a, b = poses[k], poses[k + 1]
                # wrap_angle's formula (Python's float % and numpy's both take fmod, then the divisor's sign)
                dth = (b[2] - a[2] + math.pi) % (2.0 * math.pi) - math.pi
                poses.insert(k + 1, [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), a[2] + 0.5 * dth])
                half = 0.5 * dts[k]
                dts[k] = half
                dts.insert(k + 1, half)
                changed = True
                k += 2
            elif dts[k] < lo and len(poses) > min_samples and k < len(dts) - 1:
                dts[k] += dts[k + 1]
                del dts[k + 1]
                del poses[k + 1]
                changed = True
                k += 1
            else:
                k += 1
        any_change |= changed
        if not changed:
            break
    if any_change:
        band.poses = np.array(poses, dtype=float)
        band.poses[:, 2] = wrap_angle(band.poses[:, 2])
        band.dts = np.asarray(dts)
    return any_change


def prune_and_update(band: TimedElasticBand, start: np.ndarray, goal: np.ndarray, min_samples: int) -> None:
    """Warm start (TEB ``updateAndPruneTEB``): drop poses the robot has passed, pin start and goal.

    The closest of the first poses to the new start (looking at most 10 ahead) becomes the
    new first pose, earlier poses and their ΔT are removed; the first pose is then set to the
    robot pose and the last pose to the new local goal.
    """
    look = min(10, band.n - 1)
    d = np.hypot(band.poses[: look + 1, 0] - start[0], band.poses[: look + 1, 1] - start[1])
    j = int(np.argmin(d))
    j = min(j, max(band.n - min_samples, 0))
    if j > 0:
        band.poses = band.poses[j:].copy()
        band.dts = band.dts[j:].copy()
    band.poses[0] = start
    band.poses[-1] = goal
