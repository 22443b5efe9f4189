"""Levenberg–Marquardt on the band with a banded Cholesky solve (numba kernels).

Why our own LM instead of ``scipy.optimize.least_squares``: TEB runs a few inner iterations per
outer iteration (``no_inner_iterations``) on a problem whose structure changes between outer
iterations (auto-resize, re-association); ``least_squares``' per-call set-up and its trust-region
sub-solvers cost milliseconds per call, while the normal matrix ``JᵀJ`` of a band is *banded*:
with the interleaved layout of :mod:`planner.teb.terms._common` every edge touches at most 11
consecutive variables, so ``JᵀJ`` has half-bandwidth 10 and each step is an ``O(n · 10²)``
banded Cholesky factorisation — the sparsity g2o exploits with its sparse Cholesky.
``JᵀJ`` and ``Jᵀr`` are accumulated directly from the row-major COO triplets of the terms (no
sparse-matrix objects). ``bench/bench_teb.py`` compares against ``least_squares`` on the same
residuals.

Step: ``(JᵀJ + λ diag(JᵀJ) + λ·10⁻⁶ I) δ = −Jᵀ r`` (Marquardt scaling), accepted if the cost
``‖r‖²`` decreases (then ``λ ← λ/3``), else ``λ ← 4λ``; ΔT are projected onto ``ΔT ≥ min_dt`` and
headings wrapped after every step. The inner loop stops after ``max_iterations`` Jacobian
evaluations or when an accepted step lowers the cost by less than ``rel_cost_tol`` (relative).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from common.jitcache import stamp_covers
from planner.teb import fused
from planner.teb.fused import evaluate
from planner.teb.problem import BandProblem

# before the first @njit(cache=True): these kernels inline compiled code of the fused cost evaluation
stamp_covers(__file__, fused.__file__)

#: Half-bandwidth of ``JᵀJ`` for the interleaved band layout (acceleration edges span 11 columns).
BANDWIDTH = 10


@dataclass
class SolveInfo:
    """Inner-loop statistics: ``iterations`` (Jacobian evaluations), initial/final ``cost``."""

    iterations: int
    initial_cost: float
    final_cost: float


@njit(cache=True)
def normal_equations(r, rows, cols, vals, nf, offset):
    """Banded ``JᵀJ`` (lower storage ``ab[i − j, j]``) and ``Jᵀr`` over free columns ``offset … offset + nf``.

    ``rows`` must be non-decreasing (row-major triplets); duplicate columns within a row are summed.
    """
    ab = np.zeros((BANDWIDTH + 1, nf))
    g = np.zeros(nf)
    E = len(rows)
    i = 0
    while i < E:
        j = i
        ri = rows[i]
        while j < E and rows[j] == ri:
            j += 1
        rr = r[ri]
        for p in range(i, j):
            cp = cols[p] - offset
            if cp < 0 or cp >= nf:
                continue
            vp = vals[p]
            g[cp] += vp * rr
            for q in range(i, j):
                cq = cols[q] - offset
                if cq < 0 or cq >= nf or cq > cp:
                    continue
                ab[cp - cq, cq] += vp * vals[q]
        i = j
    return ab, g


@njit(cache=True)
def banded_cholesky_solve(ab, b, lam):
    """Solve ``(A + λ diag(A) + λ·10⁻⁶ + 10⁻¹²) x = b`` for banded SPD ``A`` (lower storage).

    Returns ``(x, ok)``; ``ok`` is False if the damped matrix is not positive definite.
    The factor is kept row-wise (``R[i, d] = L[i, i − d]``) so that the products of every inner sum
    read consecutive memory; the sums themselves run in the same order as column-wise storage would.
    """
    bw = ab.shape[0] - 1
    n = ab.shape[1]
    R = np.zeros((n, bw + 1))
    for d in range(bw + 1):
        for j in range(n - d):
            R[j + d, d] = ab[d, j]
    for j in range(n):
        R[j, 0] += lam * ab[0, j] + lam * 1e-6 + 1e-12
    for j in range(n):
        s = R[j, 0]
        for k in range(max(0, j - bw), j):
            s -= R[j, j - k] * R[j, j - k]
        if s <= 0.0:
            return np.zeros(n), False
        d = np.sqrt(s)
        R[j, 0] = d
        for i in range(j + 1, min(j + bw + 1, n)):
            s = R[i, i - j]
            for k in range(max(0, i - bw), j):
                s -= R[i, i - k] * R[j, j - k]
            R[i, i - j] = s / d
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(max(0, i - bw), i):
            s -= R[i, i - k] * y[k]
        y[i] = s / R[i, 0]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, min(i + bw + 1, n)):
            s -= R[k, k - i] * x[k]
        x[i] = s / R[i, 0]
    return x, True


@njit(cache=True)
def _project(z, n, min_dt):
    for i in range(n):
        z[4 * i + 2] = (z[4 * i + 2] + np.pi) % (2.0 * np.pi) - np.pi
    for k in range(n - 1):
        if z[4 * k + 3] < min_dt:
            z[4 * k + 3] = min_dt


@njit(cache=True)
def lm_solve(z, prm, has_start, has_goal, obs_pose, obs_c, obs_r, via_pose, via_pts, max_iterations, lam0,
             rel_cost_tol, min_dt):
    """The LM loop of :func:`levenberg_marquardt`, compiled; returns ``(z, iterations, c0, cost, λ)``."""
    n = (len(z) + 1) // 4
    nf = 4 * n - 7
    z = z.copy()
    r, rows, cols, vals = evaluate(z, prm, has_start, has_goal, obs_pose, obs_c, obs_r, via_pose, via_pts)
    cost = float(np.dot(r, r))
    c0 = cost
    lam = lam0
    it = 0
    ab, g = normal_equations(r, rows, cols, vals, nf, 3)
    while it < max_iterations:
        it += 1
        step, ok = banded_cholesky_solve(ab, -g, lam)
        if not ok:
            lam = min(lam * 10.0, 1e9)
            continue
        zn = z.copy()
        zn[3: 4 * n - 4] += step
        _project(zn, n, min_dt)
        rn, rows_n, cols_n, vals_n = evaluate(zn, prm, has_start, has_goal, obs_pose, obs_c, obs_r, via_pose,
                                              via_pts)
        cn = float(np.dot(rn, rn))
        if cn < cost:
            done = (cost - cn) <= rel_cost_tol * cost
            z = zn
            cost = cn
            lam = max(lam / 3.0, 1e-9)
            if done:
                break
            ab, g = normal_equations(rn, rows_n, cols_n, vals_n, nf, 3)
        else:
            lam = min(lam * 4.0, 1e9)
            if np.max(np.abs(step)) < 1e-9:
                break
    return z, it, c0, cost, lam


def levenberg_marquardt(problem: BandProblem, z: np.ndarray, *, max_iterations: int, lam0: float,
                        rel_cost_tol: float, min_dt: float) -> tuple[np.ndarray, SolveInfo, float]:
    """Minimise ``‖r(z)‖²`` over the free part ``z[3 : 4n − 4]``; returns ``(z, info, final λ)``."""
    prm, hs, hg = problem.packed_params()
    op, oc, orad, vp, vpts = problem.associations()
    z, it, c0, cost, lam = lm_solve(np.ascontiguousarray(z, dtype=float), prm, hs, hg, op, oc, orad, vp, vpts,
                                    int(max_iterations), float(lam0), float(rel_cost_tol), float(min_dt))
    return z, SolveInfo(int(it), float(c0), float(cost)), float(lam)
