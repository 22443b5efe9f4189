"""Obstacle and inflation distance (teb_local_planner ``EdgeObstacle`` / ``EdgeInflatedObstacle``).

For an associated pair (pose ``i``, obstacle ``j`` with centre ``o_j`` and radius ``ρ_j``;
points have ``ρ_j = 0``) and a circular footprint of radius ``R`` (0 = TEB's point model)::

    d_ij  = ‖p_i − o_j‖ − R − ρ_j                              (clearance [m])
    e_obs = penalty_below(d_ij, min_obstacle_dist, ε)
    e_inf = penalty_below(d_ij, inflation_dist, 0)
    r = [√w_obs · e_obs ; √w_inf · e_inf]

Jacobian analytic: ``∂d/∂x_i = (x_i − o_x)/‖p_i − o_j‖``, ``∂d/∂y_i`` likewise; the penalty slope is −1
inside the bound, 0 outside. Which pairs enter is decided by the association step of the
builder (all pairs whose clearance is below a cut-off, refreshed every outer iteration, as TEB
re-associates obstacles before each optimisation).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from common.jitcache import stamp_covers
from planner.teb.terms import _common
from planner.teb.terms._common import TermBlock, block_from_kernel, nb_below

# before the first @njit(cache=True): these kernels inline compiled code of the shared term helpers
stamp_covers(__file__, _common.__file__)


def clearance(poses_xy: np.ndarray, centres: np.ndarray, radii: np.ndarray, robot_radius: float) -> np.ndarray:
    """Clearance matrix ``d_ij`` (shape (n, M)) between footprints and obstacles [m]."""
    diff = poses_xy[:, None, :] - centres[None, :, :]
    return np.hypot(diff[..., 0], diff[..., 1]) - robot_radius - radii[None, :]


def close_pairs(poses_xy: np.ndarray, centres: np.ndarray, radii: np.ndarray, robot_radius: float,
                cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero(clearance(...) < cutoff)``: (pose, obstacle) index pairs closer than ``cutoff`` [m], row-major.

    ``hypot`` (numpy's, as in :func:`clearance`) is only evaluated for the pairs a compiled pass over all
    pairs leaves open by their axis offsets (the full matrix dominated the association): the rounded
    ``hypot`` is never below ``|Δx|`` or ``|Δy|`` and the subtractions round monotonically, so a skipped
    pair would have failed the same test.
    """
    i, j, dx, dy = _axis_candidates(np.ascontiguousarray(poses_xy, dtype=float), np.ascontiguousarray(centres, dtype=float),
                                    np.ascontiguousarray(radii, dtype=float), float(robot_radius), float(cutoff))
    keep = np.hypot(dx, dy) - robot_radius - radii[j] < cutoff
    return i[keep], j[keep]


@njit(cache=True)
def _axis_candidates(poses_xy, centres, radii, robot_radius, cutoff):
    """Pairs ``(i, j)`` in row-major order with ``|Δx| − R − ρ_j < cutoff`` and ``|Δy| − R − ρ_j < cutoff``, and their
    ``Δx = x_i − x_j``, ``Δy`` (the same subtractions as numpy's; no products, so nothing to round differently)."""
    n = poses_xy.shape[0]
    m = centres.shape[0]
    ii = np.empty(n * m, np.int64)
    jj = np.empty(n * m, np.int64)
    dxs = np.empty(n * m)
    dys = np.empty(n * m)
    q = 0
    for a in range(n):
        px = poses_xy[a, 0]
        py = poses_xy[a, 1]
        for b in range(m):
            dx = px - centres[b, 0]
            if abs(dx) - robot_radius - radii[b] >= cutoff:
                continue
            dy = py - centres[b, 1]
            if abs(dy) - robot_radius - radii[b] >= cutoff:
                continue
            ii[q] = a
            jj[q] = b
            dxs[q] = dx
            dys[q] = dy
            q += 1
    return ii[:q], jj[:q], dxs[:q], dys[:q]


@njit(cache=True)
def kernel(poses, pose_idx, centres, radii, robot_radius, dmin, dinf, eps, swo, swi):
    m = len(pose_idx)
    per = (1 if swo > 0 else 0) + (1 if swi > 0 else 0)
    r = np.zeros(m * per)
    rows = np.empty(2 * m * per, np.int64)
    cols = np.empty(2 * m * per, np.int64)
    vals = np.empty(2 * m * per)
    q = 0
    row = 0
    for j in range(m):
        i = pose_idx[j]
        ex = poses[i, 0] - centres[j, 0]
        ey = poses[i, 1] - centres[j, 1]
        dist = np.sqrt(ex * ex + ey * ey)
        ux = ex / dist if dist > 1e-12 else 0.0
        uy = ey / dist if dist > 1e-12 else 0.0
        d = dist - robot_radius - radii[j]
        for comp in range(2):
            sw = swo if comp == 0 else swi
            if sw <= 0:
                continue
            e, de = nb_below(d, dmin if comp == 0 else dinf, eps if comp == 0 else 0.0)
            r[row] = sw * e
            if de != 0.0:
                g = sw * de
                rows[q] = row
                rows[q + 1] = row
                cols[q] = 4 * i
                cols[q + 1] = 4 * i + 1
                vals[q] = g * ux
                vals[q + 1] = g * uy
                q += 2
            row += 1
    return r, rows[:q], cols[:q], vals[:q]


def residuals(
    poses: np.ndarray,
    dts: np.ndarray,
    *,
    pose_idx: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    robot_radius: float,
    min_obstacle_dist: float,
    inflation_dist: float,
    eps: float,
    weight_obstacle: float,
    weight_inflation: float,
) -> TermBlock:
    """Obstacle residuals of the associated pairs ``(pose_idx[q], obstacle q)`` (see module docstring).

    ``centres`` (P, 2) and ``radii`` (P,) are given per pair (already gathered); rows are
    interleaved per pair (obstacle, inflation).
    """
    del dts
    return block_from_kernel(kernel(
        np.ascontiguousarray(poses), np.asarray(pose_idx, np.int64), np.ascontiguousarray(centres, dtype=float),
        np.ascontiguousarray(radii, dtype=float), float(robot_radius), float(min_obstacle_dist),
        float(inflation_dist), float(eps), float(np.sqrt(weight_obstacle)), float(np.sqrt(weight_inflation))))
