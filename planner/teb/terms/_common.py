"""Shared pieces of the TEB cost terms: the variable layout and segment velocities.

Variable layout
---------------
A band of ``n`` poses and ``n - 1`` time differences is stored as one vector ``z`` of
length ``4 n - 1``, interleaved per pose: ``[x_0, y_0, θ_0, ΔT_0, x_1, y_1, θ_1, ΔT_1, ...,
x_{n-1}, y_{n-1}, θ_{n-1}]``. Pose ``i`` component ``c`` sits at ``4 i + c`` and ``ΔT_k`` at
``4 k + 3``. With this order every TEB edge (which couples at most three consecutive poses
and two consecutive ΔT) touches a window of at most 11 consecutive entries, so the normal
matrix ``JᵀJ`` is banded with half-bandwidth 10 (see :mod:`planner.teb.solver`).

Every term returns a :class:`TermBlock`: the residual vector ``r`` and the Jacobian
``∂r/∂z`` as COO triplets over the *full* vector (the builder drops the columns of the
fixed start and goal poses).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.angles import wrap_angle

#: Gain of the smooth direction detector ``tanh(SIGN_GAIN · s)`` (``s`` in metres).
SIGN_GAIN = 100.0


@dataclass(frozen=True)
class TermBlock:
    """Residuals of one cost term and their Jacobian as COO triplets.

    Attributes
    ----------
    r : ndarray, shape (m,)
        Weighted residuals ``√w · e``.
    rows, cols : ndarray of int, shape (k,)
        Row (into ``r``) and column (into the full band vector ``z``) of each entry.
    vals : ndarray, shape (k,)
        ``∂r[row] / ∂z[col]``.
    """

    r: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray


def smooth_sign(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smooth sign ``tanh(s)`` and its derivative ``1 − tanh²(s)``.

    TEB multiplies the segment speed by ``fast_sigmoid(100 s) = 100 s / (1 + |100 s|)``, which
    also shrinks its *magnitude* (by 8 % for a 0.12 m segment, the default spacing), so a band
    can exceed ``max_vel_x`` by that much without penalty. ``tanh(100 s)`` is within 10⁻⁴ of ±1
    for segments longer than 5 cm and equally smooth through zero.
    """
    t = np.tanh(s)
    return t, 1.0 - t * t


@dataclass(frozen=True)
class SegmentVelocities:
    """Signed translational and rotational velocity of every band segment and their partials.

    For segment ``k`` (pose ``k`` → pose ``k+1`` in time ``ΔT_k``), with
    ``Δx = x_{k+1} − x_k``, ``Δy = y_{k+1} − y_k``, ``d = √(Δx² + Δy²)``,
    ``s = 100 (Δx cos θ_k + Δy sin θ_k)``::

        v_k = tanh(s) · d / ΔT_k          (TEB EdgeVelocity, Euclidean arc length; see smooth_sign)
        ω_k = normalize(θ_{k+1} − θ_k) / ΔT_k

    ``dv_*`` hold ``∂v_k/∂Δx, ∂v_k/∂Δy, ∂v_k/∂θ_k, ∂v_k/∂ΔT_k``; ``∂v/∂x_k = −∂v/∂Δx`` etc.
    ``∂ω_k/∂θ_{k+1} = −∂ω_k/∂θ_k = 1/ΔT_k``, ``∂ω_k/∂ΔT_k = −ω_k/ΔT_k``.
    """

    v: np.ndarray
    dv_ddx: np.ndarray
    dv_ddy: np.ndarray
    dv_dth: np.ndarray
    dv_ddt: np.ndarray
    w: np.ndarray
    dw_dth2: np.ndarray
    dw_ddt: np.ndarray


def segment_velocities(poses: np.ndarray, dts: np.ndarray) -> SegmentVelocities:
    """Velocities of all ``n − 1`` segments (see :class:`SegmentVelocities`)."""
    dx = poses[1:, 0] - poses[:-1, 0]
    dy = poses[1:, 1] - poses[:-1, 1]
    th = poses[:-1, 2]
    c = np.cos(th)
    s_ = np.sin(th)
    d = np.hypot(dx, dy)
    d_safe = np.where(d > 1e-12, d, 1.0)
    ux = np.where(d > 1e-12, dx / d_safe, 0.0)
    uy = np.where(d > 1e-12, dy / d_safe, 0.0)
    sarg = SIGN_GAIN * (dx * c + dy * s_)
    sig, dsig = smooth_sign(sarg)
    inv_dt = 1.0 / dts
    v = sig * d * inv_dt
    dv_ddx = (dsig * SIGN_GAIN * c * d + sig * ux) * inv_dt
    dv_ddy = (dsig * SIGN_GAIN * s_ * d + sig * uy) * inv_dt
    dv_dth = dsig * SIGN_GAIN * (-dx * s_ + dy * c) * d * inv_dt
    dv_ddt = -v * inv_dt
    dth = wrap_angle(poses[1:, 2] - th)
    w = dth * inv_dt
    return SegmentVelocities(v, dv_ddx, dv_ddy, dv_dth, dv_ddt, w, inv_dt, -w * inv_dt)


def segment_speeds(poses: np.ndarray, dts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(v, ω)`` of :func:`segment_velocities` (same operations, same values) without the partials,
    for callers that only need the velocities (the trajectory built once per cycle)."""
    dx = poses[1:, 0] - poses[:-1, 0]
    dy = poses[1:, 1] - poses[:-1, 1]
    th = poses[:-1, 2]
    sig = np.tanh(SIGN_GAIN * (dx * np.cos(th) + dy * np.sin(th)))
    inv_dt = 1.0 / dts
    return sig * np.hypot(dx, dy) * inv_dt, wrap_angle(poses[1:, 2] - th) * inv_dt


# --- scalar kernels shared by the numba-compiled terms ------------------------------------------
# The term modules compute their residual rows with these (one edge at a time, row-major
# COO output) so the same code serves the tests (via TermBlock) and the solver's fast path.

from numba import njit  # noqa: E402


@njit(cache=True)
def nb_wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True)
def nb_interval(x, lo, hi, eps):
    """(value, slope) of the hinge penalty keeping ``x`` inside ``[lo, hi]`` (TEB ``penalty_interval``):
    ``(lo + eps) - x`` below ``lo + eps``, ``x - (hi - eps)`` above ``hi - eps``, else 0."""
    if x < lo + eps:
        return lo + eps - x, -1.0
    if x > hi - eps:
        return x - (hi - eps), 1.0
    return 0.0, 0.0


@njit(cache=True)
def nb_below(x, lo, eps):
    """(value, slope) of the hinge penalty keeping ``x >= lo`` (TEB ``penalty_below``):
    ``(lo + eps) - x`` below ``lo + eps``, else 0."""
    if x < lo + eps:
        return lo + eps - x, -1.0
    return 0.0, 0.0


@njit(cache=True)
def nb_segment(poses, dts, k):
    """Scalar version of :func:`segment_velocities` for segment ``k``.

    Returns ``(v, ∂v/∂Δx, ∂v/∂Δy, ∂v/∂θ_k, ∂v/∂ΔT, ω, ∂ω/∂θ_{k+1}, ∂ω/∂ΔT)``.
    """
    dx = poses[k + 1, 0] - poses[k, 0]
    dy = poses[k + 1, 1] - poses[k, 1]
    th = poses[k, 2]
    c = np.cos(th)
    s = np.sin(th)
    d = np.sqrt(dx * dx + dy * dy)
    ux = dx / d if d > 1e-12 else 0.0
    uy = dy / d if d > 1e-12 else 0.0
    sig = np.tanh(SIGN_GAIN * (dx * c + dy * s))
    dsig = 1.0 - sig * sig
    inv = 1.0 / dts[k]
    v = sig * d * inv
    dvx = (dsig * SIGN_GAIN * c * d + sig * ux) * inv
    dvy = (dsig * SIGN_GAIN * s * d + sig * uy) * inv
    dvth = dsig * SIGN_GAIN * (-dx * s + dy * c) * d * inv
    w = nb_wrap(poses[k + 1, 2] - th) * inv
    return v, dvx, dvy, dvth, -v * inv, w, inv, -w * inv


@njit(cache=True)
def nb_put_v(cols, vals, q, k, seg, scale):
    """Write ``scale · ∂v_k/∂z`` (6 entries) at position ``q``; returns the new ``q``."""
    _, dvx, dvy, dvth, dvdt, _, _, _ = seg
    cols[q] = 4 * k
    vals[q] = -dvx * scale
    cols[q + 1] = 4 * k + 1
    vals[q + 1] = -dvy * scale
    cols[q + 2] = 4 * k + 2
    vals[q + 2] = dvth * scale
    cols[q + 3] = 4 * k + 4
    vals[q + 3] = dvx * scale
    cols[q + 4] = 4 * k + 5
    vals[q + 4] = dvy * scale
    cols[q + 5] = 4 * k + 3
    vals[q + 5] = dvdt * scale
    return q + 6


@njit(cache=True)
def nb_put_w(cols, vals, q, k, seg, scale):
    """Write ``scale · ∂ω_k/∂z`` (3 entries) at position ``q``; returns the new ``q``."""
    dw2 = seg[6]
    cols[q] = 4 * k + 2
    vals[q] = -dw2 * scale
    cols[q + 1] = 4 * k + 6
    vals[q + 1] = dw2 * scale
    cols[q + 2] = 4 * k + 3
    vals[q + 2] = seg[7] * scale
    return q + 3


def block_from_kernel(out) -> TermBlock:
    r, rows, cols, vals = out
    return TermBlock(r, rows, cols, vals)
