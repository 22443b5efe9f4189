"""Time-parameterised TEB output and the reference sampler for the tracking controller."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from planner.teb.band import TimedElasticBand
from planner.teb.terms._common import segment_velocities


@dataclass(frozen=True)
class TebTrajectory:
    """A local plan: poses with time stamps and velocities.

    Attributes
    ----------
    poses : ndarray, shape (N, 3)
        ``[x_m, y_m, theta_rad]``; ``poses[0]`` is the robot pose at planning time.
    times_s : ndarray, shape (N,)
        Time of each pose relative to the planning instant [s] (``times_s[0] = 0``).
    v : ndarray, shape (N,)
        Signed translational velocity [m/s]: ``v[0]`` is the odometry velocity at planning time,
        ``v[i]`` (``0 < i < N − 1``) the mean of the segment velocities before and after pose ``i``,
        ``v[N − 1]`` the goal velocity (0 unless ``free_goal_vel``).
    omega : ndarray, shape (N,)
        Turn rate [rad/s], same convention as ``v``.
    segment_v, segment_omega : ndarray, shape (N − 1,)
        Velocities of the band segments (what TEB commands).
    cost : float
        Selection cost of the band (see :func:`planner.teb.optimal_planner.selection_cost`).
    homotopy_id : int
        Identifier of the homotopy class / band that produced it.
    iterations : int
        Levenberg–Marquardt iterations spent on this band in the cycle.
    """

    poses: np.ndarray
    times_s: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    segment_v: np.ndarray
    segment_omega: np.ndarray
    cost: float = 0.0
    homotopy_id: int = 0
    iterations: int = 0
    meta: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])

    @classmethod
    def from_band(cls, band: TimedElasticBand, start_velocity, goal_velocity, **kw) -> TebTrajectory:
        """Build from an optimised band (``goal_velocity`` ``None`` = free: last segment's)."""
        sv = segment_velocities(band.poses, band.dts)
        times = np.concatenate([[0.0], np.cumsum(band.dts)])
        v = np.empty(band.n)
        w = np.empty(band.n)
        v[0], w[0] = start_velocity
        v[1:-1] = 0.5 * (sv.v[:-1] + sv.v[1:])
        w[1:-1] = 0.5 * (sv.w[:-1] + sv.w[1:])
        if goal_velocity is None:
            v[-1], w[-1] = sv.v[-1], sv.w[-1]
        else:
            v[-1], w[-1] = goal_velocity
        return cls(band.poses.copy(), times, v, w, sv.v.copy(), sv.w.copy(), **kw)

    @staticmethod
    def saturated_timing(band: TimedElasticBand, max_vel_x: float, max_vel_x_backwards: float,
                         max_vel_theta: float) -> TimedElasticBand:
        """Copy of ``band`` whose ΔT are stretched so every segment is within the velocity limits.

        TEB's bounds are soft (the optimum trades a few percent of overspeed against time);
        teb_local_planner saturates the *command*. Here the trajectory handed to the
        controller is made admissible instead: ``ΔT_k ← max(ΔT_k, ‖Δp_k‖/v_lim, |Δθ_k|/ω_max)``
        with ``v_lim = max_vel_x`` forward and ``max_vel_x_backwards`` backward.
        """
        out = band.copy()
        sv = segment_velocities(band.poses, band.dts)
        d = np.abs(sv.v) * band.dts
        dth = np.abs(sv.w) * band.dts
        vlim = np.where(sv.v >= 0, max_vel_x, max(max_vel_x_backwards, 1e-9))
        out.dts = np.maximum(band.dts, np.maximum(d / vlim, dth / max_vel_theta) * (1.0 + 1e-12))
        return out

    @classmethod
    def stationary(cls, pose, duration_s: float = 0.3) -> TebTrajectory:
        """A plan that holds ``pose`` with zero velocity (goal reached)."""
        p = np.asarray(pose, dtype=float).reshape(3)
        return cls(np.stack([p, p]), np.array([0.0, duration_s]), np.zeros(2), np.zeros(2), np.zeros(1),
                   np.zeros(1), meta={"stationary": True})


class TrajectorySampler:
    """Smooth reference ``q_r(t) = [x_r, y_r, θ_r]`` with first and second derivatives.

    ``x(t)``, ``y(t)`` and the unwrapped ``θ(t)`` are C² cubic splines through the band poses at
    their time stamps, clamped at the start to the planning-time velocity
    ``(v₀ cos θ₀, v₀ sin θ₀, ω₀)`` and at the end to the goal velocity. The band satisfies the
    differential-drive constraint (TEB kinematics term), so ``θ_r`` agrees with the direction of
    ``(ẋ_r, ẏ_r)`` up to that residual while staying defined when the robot turns on the spot.
    Outside ``[0, T]`` the reference holds the end points with zero derivatives after ``T``.

    ``sample(t)`` returns ``(q, dq, ddq)`` as arrays of shape (3,) in sim/trajectories' order
    ``[x, y, θ]`` (``θ`` not wrapped, continuous in time).
    """

    def __init__(self, traj: TebTrajectory) -> None:
        t = np.asarray(traj.times_s, dtype=float)
        if len(t) < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("TrajectorySampler needs >= 2 poses with strictly increasing times_s")
        p = traj.poses
        th = np.unwrap(p[:, 2])
        c0, s0 = np.cos(th[0]), np.sin(th[0])
        c1, s1 = np.cos(th[-1]), np.sin(th[-1])
        v0, w0 = float(traj.v[0]), float(traj.omega[0])
        v1, w1 = float(traj.v[-1]), float(traj.omega[-1])
        self._t0 = float(t[0])
        self._t1 = float(t[-1])
        self._splines = [
            CubicSpline(t, p[:, 0], bc_type=((1, v0 * c0), (1, v1 * c1))),
            CubicSpline(t, p[:, 1], bc_type=((1, v0 * s0), (1, v1 * s1))),
            CubicSpline(t, th, bc_type=((1, w0), (1, w1))),
        ]
        self._end = np.array([p[-1, 0], p[-1, 1], th[-1]])
        self._start = np.array([p[0, 0], p[0, 1], th[0]])

    @property
    def duration_s(self) -> float:
        return self._t1 - self._t0

    def sample(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference pose, velocity and acceleration at time(s) ``t_s`` [s] since planning.

        Scalar ``t_s`` gives arrays of shape (3,); an array gives ``t_s.shape + (3,)``
        (vectorised like :mod:`sim.trajectories`).
        """
        t = np.asarray(t_s, dtype=float)
        tc = np.clip(t, self._t0, self._t1)
        after = t >= self._t1
        q = np.stack([s(tc) for s in self._splines], axis=-1)
        dq = np.stack([s(tc, 1) for s in self._splines], axis=-1)
        ddq = np.stack([s(tc, 2) for s in self._splines], axis=-1)
        q = np.where(after[..., None], self._end, q)
        dq = np.where(after[..., None], 0.0, dq)
        ddq = np.where(after[..., None], 0.0, ddq)
        return q, dq, ddq


class TebReference:
    """A TEB trajectory as the tracking controller's reference (a :class:`planner.interfaces.TimedReference`).

    ``sample(t)`` is the :class:`TrajectorySampler` of the trajectory within ``[0, duration_s]``; from
    ``duration_s`` on it holds the last pose at rest (zero derivatives). A trajectory of fewer than two
    poses holds its first pose.

    Parameters
    ----------
    traj : TebTrajectory
    """

    kind = "teb"

    def __init__(self, traj: TebTrajectory) -> None:
        self.poses = np.asarray(traj.poses, dtype=float)
        self.times_s = np.asarray(traj.times_s, dtype=float)
        self.sampler = TrajectorySampler(traj) if len(self.times_s) >= 2 else None
        self.duration_s = float(self.times_s[-1]) if self.sampler is not None else 0.0

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_r, dq_r, ddq_r)`` at ``t_s`` [s] since planning (arrays of shape (3,))."""
        if self.sampler is None:
            return self.poses[0].copy(), np.zeros(3), np.zeros(3)
        q, dq, ddq = self.sampler.sample(min(max(t_s, 0.0), self.duration_s))
        q = np.asarray(q, dtype=float)
        if t_s >= self.duration_s:
            return q, np.zeros(3), np.zeros(3)
        return q, np.asarray(dq, dtype=float), np.asarray(ddq, dtype=float)

    def poses_times(self, n: int = 30) -> tuple[np.ndarray, np.ndarray]:
        """The band's own poses (N, 3) and time stamps [s] (``n`` is not used: the band is the display)."""
        del n
        return self.poses, self.times_s
