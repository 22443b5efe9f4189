"""Tracking references of the navigator: ``sample(t) -> (q, dq, ddq)`` with ``q = [x_r, y_r, theta_r]``.

A reference is what the tracking controller follows between two planning cycles: a pose held still
(:class:`HoldReference`), a planar path moved along by a one-dimensional speed profile
(:class:`PathReference` with :class:`Profile1D`), an in-place turn (:class:`RotateReference`), several
played one after the other (:class:`SequenceReference`). Each is a
:class:`planner.interfaces.TimedReference`, as TEB's trajectory is (:class:`planner.teb.TebReference`),
so the navigator follows either the same way. All quantities are SI and REP-103 (x forward, y left, theta
counter-clockwise). Pure numpy, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from common.angles import wrap_angle


class Profile1D:
    """Piecewise-constant-acceleration motion along a scalar coordinate s [m or rad].

    Parameters
    ----------
    segments : list of (duration_s, accel)
        Consecutive phases; s(0) = 0 and ṡ(0) = ``v0``.
    v0 : float
        Initial rate.
    """

    def __init__(self, segments: list[tuple[float, float]], v0: float):
        t, s, v = 0.0, 0.0, float(v0)
        rows = []
        for dur, acc in segments:
            if dur <= 0:
                continue
            rows.append((t, s, v, acc))
            s += v * dur + 0.5 * acc * dur * dur
            v += acc * dur
            t += dur
        self._rows = np.array(rows if rows else [(0.0, 0.0, float(v0), 0.0)], dtype=float)
        self.duration_s = t
        self.length = s
        self.v_end = v

    def eval(self, t: float) -> tuple[float, float, float]:
        """``(s, ṡ, s̈)`` at time ``t`` [s]; after the end the motion holds at the final s (at rest)."""
        if t >= self.duration_s:
            return self.length, 0.0 if abs(self.v_end) < 1e-9 else self.v_end, 0.0
        t = max(t, 0.0)
        i = int(np.searchsorted(self._rows[:, 0], t, side="right") - 1)
        t0, s0, v0, a = self._rows[max(i, 0)]
        tau = t - t0
        return s0 + v0 * tau + 0.5 * a * tau * tau, v0 + a * tau, a

    @classmethod
    def stop_at(cls, distance: float, v0: float, v_max: float, a_acc: float, a_dec: float) -> Profile1D:
        """Trapezoid from rate ``v0`` >= 0 to rest after exactly ``distance`` >= 0.

        Accelerates at ``a_acc`` up to ``v_max`` (never above it unless ``v0`` already is), cruises, and
        decelerates at ``a_dec``; when ``v0`` is too high to stop at ``a_dec`` within the distance the
        deceleration is raised to ``v0²/(2·distance)`` so that the motion still ends on the mark.
        """
        distance = max(float(distance), 0.0)
        v0 = max(float(v0), 0.0)
        if distance < 1e-9:
            return cls([(v0 / a_dec, -a_dec)] if v0 > 0 else [], v0) if v0 > 1e-6 else cls([], 0.0)
        d_stop = v0 * v0 / (2 * a_dec)
        if d_stop >= distance:
            a = v0 * v0 / (2 * distance)
            return cls([(v0 / a, -a)], v0)
        v_max = max(v_max, v0)
        vp = math.sqrt((2 * a_acc * a_dec * distance + a_dec * v0 * v0) / (a_acc + a_dec))
        vp = min(vp, v_max)
        d1 = (vp * vp - v0 * v0) / (2 * a_acc)
        d3 = vp * vp / (2 * a_dec)
        d2 = max(distance - d1 - d3, 0.0)
        return cls([((vp - v0) / a_acc, a_acc), (d2 / vp if vp > 0 else 0.0, 0.0), (vp / a_dec, -a_dec)], v0)

    @classmethod
    def from_speed_nodes(cls, s_nodes: np.ndarray, v_nodes: np.ndarray) -> Profile1D:
        """Constant acceleration between consecutive (s, v) nodes (v >= 0, not both zero)."""
        ds = np.diff(s_nodes)
        v0, v1 = v_nodes[:-1], v_nodes[1:]
        vsum = np.maximum(v0 + v1, 1e-9)
        dur = 2 * ds / vsum
        acc = (v1 * v1 - v0 * v0) / np.maximum(2 * ds, 1e-12)
        return cls(list(zip(dur.tolist(), acc.tolist(), strict=True)), float(v_nodes[0]))


def curvature_limited_speeds(s: np.ndarray, curvature: np.ndarray, v0_mps: float, v_max_mps: float,
                             w_max_radps: float, a_acc_mps2: float, a_dec_mps2: float, v_min_mps: float = 0.0,
                             stop_at_end: bool = True, a_brake_mps2: float | None = None) -> np.ndarray:
    """Speeds [m/s] at the nodes of a path that respect a speed, a yaw-rate and two acceleration limits.

    The speed limit at node i is ``min(v_max, w_max / |kappa_i|)`` (floored at ``v_min``), so the yaw rate
    ``kappa v`` of the path stays within ``w_max`` wherever the floor is not reached; a forward pass
    from the start speed ``v0`` (capped at ``v_max``) bounds the acceleration by ``a_acc``, and a
    backward pass (from rest at the last node if ``stop_at_end``) bounds the deceleration by ``a_dec``.
    The backward pass may lower the first node below ``v0``. Without ``a_brake`` the profile then starts
    slower than the robot moves (a step down in the reference speed). With ``a_brake`` it starts at
    ``v0`` and brakes at ``a_brake`` (raised to ``v0²/(2 s_end)`` if the path is too short to stop on,
    as :meth:`Profile1D.stop_at` does) until it meets the limits: the yaw-rate limit is exceeded only
    while braking into a curve entered too fast, and the reference has no speed step, which a tracking
    law with a stiff position surface would turn into a brake through zero speed (measured: the ABHSMC's
    c1 = 50 /s reversed the robot to -0.11 m/s after a step from 0.34 to 0.15 m/s).

    Parameters
    ----------
    s : (N,) array
        Arc length of the nodes [m], increasing.
    curvature : (N,) array
        Signed curvature of the path at the nodes [1/m].
    v0_mps : float
        Speed at the first node before the limits [m/s] (negative counts as 0).
    v_max_mps, w_max_radps : float
        Speed limit [m/s] and yaw-rate limit [rad/s].
    a_acc_mps2, a_dec_mps2 : float
        Acceleration and deceleration limits [m/s^2].
    v_min_mps : float
        Floor of the curvature speed limit [m/s] (a path is never crept along slower than this).
    stop_at_end : bool
        Whether the speed at the last node is 0 (the path ends at the goal).
    a_brake_mps2 : float or None
        Deceleration from ``v0`` into a curve too tight for it [m/s^2]; None lowers the first node instead.

    Returns
    -------
    (N,) array
        The node speeds [m/s], >= 0; :meth:`Profile1D.from_speed_nodes` turns them into a profile.
    """
    s = np.asarray(s, dtype=float)
    k = np.abs(np.asarray(curvature, dtype=float))
    vmax = np.minimum(v_max_mps, w_max_radps / np.maximum(k, 1e-6))
    v = np.maximum(vmax, v_min_mps)
    v[0] = min(max(float(v0_mps), 0.0), v_max_mps)
    for i in range(len(v) - 1):
        v[i + 1] = min(v[i + 1], math.sqrt(v[i] ** 2 + 2 * a_acc_mps2 * (s[i + 1] - s[i])))
    if stop_at_end:
        v[-1] = 0.0
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * a_dec_mps2 * (s[i + 1] - s[i])))
    v0c = min(max(float(v0_mps), 0.0), v_max_mps)
    if a_brake_mps2 is not None and v[0] < v0c:
        length = float(s[-1] - s[0])
        a = max(a_brake_mps2, v0c * v0c / (2 * length)) if stop_at_end and length > 0 else a_brake_mps2
        brake = np.sqrt(np.maximum(v0c * v0c - 2 * a * (s - s[0]), 0.0))
        v = np.maximum(v, brake)
        if stop_at_end:
            v[-1] = 0.0
    return v


class Reference:
    """Base of the tracking references: ``sample(t) -> (q, dq, ddq)`` with q = [x_r, y_r, θ_r]."""

    duration_s: float = 0.0
    kind: str = "reference"

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def poses_times(self, n: int = 30) -> tuple[np.ndarray, np.ndarray]:
        """``n`` poses (n, 3) along the reference and their times [s] (for display and the wire)."""
        times = np.linspace(0.0, max(self.duration_s, 1e-3), n)
        return np.array([self.sample(t)[0] for t in times]), times


class HoldReference(Reference):
    """Stand still at a pose."""

    kind = "hold"

    def __init__(self, pose):
        self.pose = np.asarray(pose, dtype=float).copy()

    def sample(self, t_s):
        return self.pose.copy(), np.zeros(3), np.zeros(3)


class PathReference(Reference):
    """A time-parameterised planar path: a polyline with per-node heading and curvature, moved along
    by a :class:`Profile1D` in arc length (``reverse`` drives it backwards, heading = tangent + π)."""

    kind = "path"

    def __init__(self, xy: np.ndarray, profile: Profile1D, reverse: bool = False,
                 heading: np.ndarray | None = None):
        xy = np.asarray(xy, dtype=float)
        seg = np.hypot(*np.diff(xy, axis=0).T)
        keep = np.concatenate([[True], seg > 1e-9])
        xy = xy[keep]
        if len(xy) < 2:
            raise ValueError("PathReference needs at least two distinct points")
        self.xy = xy
        self.s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        if heading is None:
            d = np.gradient(xy, self.s, axis=0) if len(xy) > 2 else np.repeat(np.diff(xy, axis=0), 2, axis=0)
            heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        self.tangent = np.asarray(heading, dtype=float)
        curv = np.gradient(self.tangent, self.s) if len(xy) > 2 else np.zeros(len(xy))
        if len(curv) >= 5:
            curv = np.convolve(np.pad(curv, 2, mode="edge"), np.ones(5) / 5, mode="valid")
        self.curvature = curv
        self.profile = profile
        self.reverse = reverse
        self.duration_s = profile.duration_s
        self.length_m = float(self.s[-1])

    def sample(self, t_s):
        s, sd, sdd = self.profile.eval(t_s)
        s = min(max(s, 0.0), self.length_m)
        x = np.interp(s, self.s, self.xy[:, 0])
        y = np.interp(s, self.s, self.xy[:, 1])
        psi = float(np.interp(s, self.s, self.tangent))
        k = float(np.interp(s, self.s, self.curvature))
        c, sn = math.cos(psi), math.sin(psi)
        theta = psi + (math.pi if self.reverse else 0.0)
        q = np.array([x, y, float(wrap_angle(theta))])
        dq = np.array([c * sd, sn * sd, k * sd])
        # d/dt (t̂ ṡ) = t̂ s̈ + n̂ κ ṡ²
        ddq = np.array([c * sdd - sn * k * sd * sd, sn * sdd + c * k * sd * sd, k * sdd])
        return q, dq, ddq


class RotateReference(Reference):
    """Turn in place from ``theta0`` by ``delta`` [rad] with a trapezoidal yaw-rate profile."""

    kind = "rotate"

    def __init__(self, xy, theta0: float, delta: float, omega0: float, w_max: float, a_max: float):
        self.xy = np.asarray(xy, dtype=float)[:2].copy()
        self.theta0 = float(theta0)
        self.sign = 1.0 if delta >= 0 else -1.0
        self.profile = Profile1D.stop_at(abs(delta), max(self.sign * omega0, 0.0), w_max, a_max, a_max)
        self.duration_s = self.profile.duration_s

    def sample(self, t_s):
        a, ad, add = self.profile.eval(t_s)
        q = np.array([self.xy[0], self.xy[1], float(wrap_angle(self.theta0 + self.sign * a))])
        return q, np.array([0.0, 0.0, self.sign * ad]), np.array([0.0, 0.0, self.sign * add])


class SequenceReference(Reference):
    """References played one after the other."""

    kind = "sequence"

    def __init__(self, parts: list[Reference]):
        self.parts = parts
        self.starts = np.cumsum([0.0] + [p.duration_s for p in parts[:-1]])
        self.duration_s = float(sum(p.duration_s for p in parts))

    def sample(self, t_s):
        i = int(np.clip(np.searchsorted(self.starts, t_s, side="right") - 1, 0, len(self.parts) - 1))
        return self.parts[i].sample(t_s - self.starts[i])


def stop_reference(x: np.ndarray, a_dec: float) -> Reference:
    """Brake along the current heading from the current speed to rest at ``a_dec`` [m/s²]."""
    v = float(x[3])
    if abs(v) < 1e-3:
        return HoldReference(x[:3])
    d = v * v / (2 * a_dec)
    direction = math.copysign(1.0, v)
    h = float(x[2])
    end = x[:2] + direction * d * np.array([math.cos(h), math.sin(h)])
    prof = Profile1D.stop_at(d, abs(v), abs(v), a_dec, a_dec)
    psi = h if direction > 0 else h + math.pi
    return PathReference(np.array([x[:2], end]), prof, reverse=direction < 0, heading=np.array([psi, psi]))


__all__ = ["HoldReference", "PathReference", "Profile1D", "Reference", "RotateReference", "SequenceReference",
           "curvature_limited_speeds", "stop_reference"]
