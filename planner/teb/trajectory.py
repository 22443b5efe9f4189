"""Time-parameterised TEB output and the reference sampler for the tracking controller."""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg.lapack import dgtsv as _dgtsv

from planner.teb.band import TimedElasticBand
from planner.teb.terms._common import segment_speeds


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
        sv, sw = segment_speeds(band.poses, band.dts)
        times = np.concatenate([[0.0], np.cumsum(band.dts)])
        v = np.empty(band.n)
        w = np.empty(band.n)
        v[0], w[0] = start_velocity
        v[1:-1] = 0.5 * (sv[:-1] + sv[1:])
        w[1:-1] = 0.5 * (sw[:-1] + sw[1:])
        if goal_velocity is None:
            v[-1], w[-1] = sv[-1], sw[-1]
        else:
            v[-1], w[-1] = goal_velocity
        return cls(band.poses.copy(), times, v, w, sv, sw, **kw)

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
        sv, sw = segment_speeds(band.poses, band.dts)
        d = np.abs(sv) * band.dts
        dth = np.abs(sw) * band.dts
        vlim = np.where(sv >= 0, max_vel_x, max(max_vel_x_backwards, 1e-9))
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

    The splines are those of ``scipy.interpolate.CubicSpline(t, ·, bc_type=((1, ·), (1, ·)))``
    with the same floating-point operations in the same order (bit-identical values, tested):
    building three ``CubicSpline`` objects and calling each three times per sample cost more
    than the rest of a control cycle's reference handling, almost all of it Python overhead
    (argument checks and array wrapping) on bands of a few dozen poses.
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
        y = np.column_stack([p[:, 0], p[:, 1], th]).astype(float)
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise ValueError("TrajectorySampler needs finite poses and times_s")
        self._t = np.ascontiguousarray(t)
        self._c = _clamped_cubic_coefficients(self._t, y, [v0 * c0, v0 * s0, w0], [v1 * c1, v1 * s1, w1])
        self._t_list = self._t.tolist()
        # per interval the 12 coefficients [x: c3 c2 c1 c0, y: …, θ: …] (constant term first) as floats
        self._rows = np.ascontiguousarray(self._c[::-1].transpose(1, 2, 0)).reshape(len(t) - 1, 12).tolist()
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
        if isinstance(t_s, float) and math.isfinite(t_s):  # the per-control-step call (numpy floats included)
            return self._sample_scalar(float(t_s))
        t = np.asarray(t_s, dtype=float)
        if t.ndim == 0 and np.isfinite(t):
            return self._sample_scalar(float(t))
        tc = np.clip(t, self._t0, self._t1)
        after = t >= self._t1
        q, dq, ddq = _evaluate(self._t, self._c, tc.reshape(-1))
        shape = tc.shape + (3,)
        q, dq, ddq = q.reshape(shape), dq.reshape(shape), ddq.reshape(shape)
        q = np.where(after[..., None], self._end, q)
        dq = np.where(after[..., None], 0.0, dq)
        ddq = np.where(after[..., None], 0.0, ddq)
        return q, dq, ddq

    def _sample_scalar(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`sample` of one finite time in Python floats (the per-control-step call)."""
        if t >= self._t1:
            return self._end.copy(), np.zeros(3), np.zeros(3)
        tc = max(t, self._t0)
        # the interval with t_i <= tc < t_{i+1} (tc < t1 here, so i <= n - 2)
        i = bisect_right(self._t_list, tc) - 1
        s = tc - self._t_list[i]
        s2 = s * s
        s3 = s2 * s
        row = self._rows[i]
        q = []
        dq = []
        ddq = []
        for j in (0, 4, 8):
            a0, a1, a2, a3 = row[j], row[j + 1], row[j + 2], row[j + 3]
            # the order of scipy's power-basis evaluation (constant term first, x^k by repeated products)
            q.append(0.0 + a0 + a1 * s + a2 * s2 + a3 * s3)
            dq.append(0.0 + a1 + a2 * s * 2.0 + a3 * s2 * 3.0)
            ddq.append(0.0 + a2 * 2.0 + a3 * s * 6.0)
        return np.array(q), np.array(dq), np.array(ddq)


def _clamped_cubic_coefficients(t: np.ndarray, y: np.ndarray, d0, d1) -> np.ndarray:
    """Power-basis coefficients ``c`` (4, n − 1, k) of the C² cubic splines through ``y`` (n, k) at ``t`` (n,)
    with first derivatives ``d0`` (k,) at ``t[0]`` and ``d1`` (k,) at ``t[-1]`` (highest order first).

    The arithmetic of ``scipy.interpolate.CubicSpline`` with ``bc_type=((1, d0), (1, d1))`` per column:
    the tridiagonal slope system solved by LAPACK ``dgtsv`` one column at a time (as ``solve_banded``
    does for each spline), then the Hermite coefficients of ``CubicHermiteSpline``.
    """
    n, k = y.shape
    dx = np.diff(t)
    dxr = dx[:, None]
    slope = np.diff(y, axis=0) / dxr
    A = np.zeros((3, n))
    A[1, 1:-1] = 2 * (dx[:-1] + dx[1:])
    A[0, 2:] = dx[:-1]
    A[-1, :-2] = dx[1:]
    A[1, 0] = 1
    A[0, 1] = 0
    A[1, -1] = 1
    A[-1, -2] = 0
    b = np.empty((n, k))
    b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
    b[0] = d0
    b[-1] = d1
    s = np.empty((n, k))
    for j in range(k):
        _, _, _, x, info = _dgtsv(A[2, :-1], A[1, :], A[0, 1:], b[:, j:j + 1])
        if info > 0:
            raise np.linalg.LinAlgError("singular matrix")
        if info < 0:
            raise ValueError(f"illegal value in {-info}-th argument of internal gtsv")
        s[:, j] = x[:, 0]
    if not np.all(np.isfinite(s)):
        raise ValueError("TrajectorySampler: the spline slopes are not finite")
    tt = (s[:-1] + s[1:] - 2 * slope) / dxr
    return np.stack((tt / dxr, (slope - s[:-1]) / dxr - tt, s[:-1], y[:-1]))


def _evaluate(t: np.ndarray, c: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Values and first two derivatives (each (len(x), k)) of the splines ``c`` at ``x`` within ``[t[0], t[-1]]``.

    The interval rule (half-open, the last one closed) and the power-basis sums of scipy's
    ``PPoly`` evaluation, vectorised over the points.
    """
    i = np.clip(np.searchsorted(t, x, side="right") - 1, 0, len(t) - 2)
    s = (x - t[i])[:, None]
    a = c[:, i, :]
    s2 = s * s
    s3 = s2 * s
    q = 0.0 + a[3] + a[2] * s + a[1] * s2 + a[0] * s3
    dq = 0.0 + a[2] + a[1] * s * 2.0 + a[0] * s2 * 3.0
    ddq = 0.0 + a[1] * 2.0 + a[0] * s * 6.0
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
