"""All TEB terms of one band evaluated in a single compiled call (the solver's fast path).

Calls the same per-term numba kernels as :meth:`planner.teb.problem.BandProblem.evaluate_triplets`
(same order: velocity, acceleration, kinematics, time optimality, obstacles, via-points), so the
result is identical (tested); it only removes the Python dispatch between the terms, which
dominated an LM iteration (~0.2 ms of ~0.25 ms) on a 40-pose band.

``prm`` layout (see :func:`pack_params`): ``[max_vel_x, max_vel_x_backwards, max_vel_theta, eps,
√w_v, √w_ω, acc_lim_x, acc_lim_theta, √w_a, √w_α, v_start, ω_start, v_goal, ω_goal, √w_nh, √w_fd,
√w_t, R_footprint, min_obstacle_dist, inflation_dist, √w_obs, √w_infl, √w_via]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from common.jitcache import stamp_covers
from planner.teb.terms import acceleration, kinematics, obstacle, time_optimal, velocity, via_point
from planner.teb.terms.acceleration import kernel as acc_kernel
from planner.teb.terms.kinematics import kernel as kin_kernel
from planner.teb.terms.obstacle import kernel as obs_kernel
from planner.teb.terms.time_optimal import kernel as time_kernel
from planner.teb.terms.velocity import kernel as vel_kernel
from planner.teb.terms.via_point import kernel as via_kernel

# before the first @njit(cache=True): these kernels inline compiled code of every cost term
stamp_covers(__file__, *(m.__file__ for m in (acceleration, kinematics, obstacle, time_optimal, velocity, via_point)))


def pack_params(problem) -> tuple[np.ndarray, bool, bool]:
    """``(prm, has_start, has_goal)`` of a :class:`~planner.teb.problem.BandProblem`."""
    c = problem.cfg
    sv = problem.start_velocity
    gv = problem.goal_velocity or (0.0, 0.0)
    w_inf = c.weight_inflation if c.inflation_dist_m > c.min_obstacle_dist_m else 0.0
    prm = np.array([
        c.max_vel_x_mps, c.max_vel_x_backwards_mps, c.max_vel_theta_radps, c.penalty_epsilon,
        np.sqrt(c.weight_max_vel_x), np.sqrt(c.weight_max_vel_theta),
        c.acc_lim_x_mps2, c.acc_lim_theta_radps2, np.sqrt(c.weight_acc_lim_x), np.sqrt(c.weight_acc_lim_theta),
        sv[0], sv[1], gv[0], gv[1],
        np.sqrt(c.weight_kinematics_nh), np.sqrt(c.weight_kinematics_forward_drive), np.sqrt(c.weight_optimaltime),
        c.footprint_radius_m, c.min_obstacle_dist_m, c.inflation_dist_m, np.sqrt(c.weight_obstacle), np.sqrt(w_inf),
        np.sqrt(c.weight_viapoint),
    ], dtype=float)
    return prm, problem.start_velocity is not None, problem.goal_velocity is not None


@njit(cache=True)
def term_residuals(z, prm, has_start, has_goal, obs_pose, obs_c, obs_r, via_pose, via_pts):
    """Residuals, rows, columns and values of each term of :func:`evaluate`, in its order, not concatenated.

    A term that :meth:`~planner.teb.problem.BandProblem.term_functions` skips (zero weight, nothing
    associated) has no residuals here, except velocity, acceleration and kinematics, which are always
    evaluated (zero residuals for zero weights).
    """
    n = (len(z) + 1) // 4
    buf = np.zeros(4 * n)
    buf[: len(z)] = z
    M = buf.reshape(n, 4)
    poses = np.ascontiguousarray(M[:, :3])
    dts = np.ascontiguousarray(M[:-1, 3])
    eps = prm[3]
    t1 = vel_kernel(poses, dts, prm[0], prm[1], prm[2], eps, prm[4], prm[5])
    t2 = acc_kernel(poses, dts, prm[6], prm[7], eps, prm[8], prm[9], has_start, prm[10], prm[11], has_goal, prm[12],
                    prm[13])
    t3 = kin_kernel(poses, prm[14], prm[15])
    none = (np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    t4 = time_kernel(dts, prm[16]) if prm[16] > 0 else none
    if len(obs_pose) > 0 and (prm[20] > 0 or prm[21] > 0):
        t5 = obs_kernel(poses, obs_pose, obs_c, obs_r, prm[17], prm[18], prm[19], eps, prm[20], prm[21])
    else:
        t5 = none
    t6 = via_kernel(poses, via_pose, via_pts, prm[22]) if len(via_pose) > 0 and prm[22] > 0 else none
    return t1, t2, t3, t4, t5, t6


@njit(cache=True)
def term_residual_vectors(z, prm, has_start, has_goal, obs_pose, obs_c, obs_r, via_pose, via_pts):
    """Only the residual vector of each term of :func:`term_residuals` (six arrays handed back instead of 24)."""
    t1, t2, t3, t4, t5, t6 = term_residuals(z, prm, has_start, has_goal, obs_pose, obs_c, obs_r, via_pose, via_pts)
    return t1[0], t2[0], t3[0], t4[0], t5[0], t6[0]


@njit(cache=True)
def evaluate(z, prm, has_start, has_goal, obs_pose, obs_c, obs_r, via_pose, via_pts):
    """Residuals and full-vector COO Jacobian of the band ``z`` (row-major, rows non-decreasing)."""
    (r1, a1, b1, v1), (r2, a2, b2, v2), (r3, a3, b3, v3), (r4, a4, b4, v4), (r5, a5, b5, v5), (r6, a6, b6, v6) = \
        term_residuals(z, prm, has_start, has_goal, obs_pose, obs_c, obs_r, via_pose, via_pts)
    o2 = len(r1)
    o3 = o2 + len(r2)
    o4 = o3 + len(r3)
    o5 = o4 + len(r4)
    o6 = o5 + len(r5)
    r = np.concatenate((r1, r2, r3, r4, r5, r6))
    rows = np.concatenate((a1, a2 + o2, a3 + o3, a4 + o4, a5 + o5, a6 + o6))
    cols = np.concatenate((b1, b2, b3, b4, b5, b6))
    vals = np.concatenate((v1, v2, v3, v4, v5, v6))
    return r, rows, cols, vals
