"""The navigator's own references: the stopping approach to the goal and the recovery back-up.

Where the local planner would stop short of the goal or overshoot it, the navigator drives the last
``approach_distance_m`` itself (:func:`approach_reference`); when it is stuck, it backs up
(:func:`backup_reference`). Both are :mod:`nav.profiles` references; every threshold is a field of
:class:`nav.config.NavigatorConfig`. Pure numpy, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from common.angles import wrap_angle
from nav.config import NavigatorConfig
from nav.profiles import (
    HoldReference,
    PathReference,
    Profile1D,
    Reference,
    RotateReference,
    SequenceReference,
    curvature_limited_speeds,
)


def approach_reference(cfg: NavigatorConfig, x: np.ndarray, goal_pose: np.ndarray, goal_has_heading: bool,
                       blocked: Callable[..., bool]) -> Reference | None:
    """The stopping profile to the goal from the state ``x`` ``[x_m, y_m, theta_rad, v_mps, omega_radps]``,
    or None when the straight line to the goal is blocked.

    A cubic Bezier curve from the robot's pose to the goal ``goal_pose`` ``[x_m, y_m, theta_rad]``
    (while the robot moves roughly towards it), with a curvature- and acceleration-limited speed profile
    that starts at the robot's speed and ends at rest on the goal; else (standing, or facing away) a
    straight line with a trapezoidal profile. Then, if ``goal_has_heading``, an in-place rotation to the
    goal heading. ``blocked(points (N, 3), skip_xy)`` is the costmap check of a polyline
    (:meth:`nav.surroundings.Surroundings.segment_blocked`); the ``approach_*`` fields of ``cfg`` are the
    thresholds.
    """
    g = goal_pose
    d = float(math.hypot(g[0] - x[0], g[1] - x[1]))
    line = np.array([[x[0], x[1], 0.0], [g[0], g[1], 0.0]])
    if blocked(line, skip_xy=x[:2]):
        return None
    parts: list[Reference] = []
    if d > cfg.approach_min_distance_m:
        psi = math.atan2(g[1] - x[1], g[0] - x[0])
        heading_err = float(wrap_angle(x[2] - psi))
        ref = None
        if (abs(heading_err) < cfg.approach_bezier_max_heading_err_rad
                and x[3] > cfg.approach_bezier_min_speed_mps):
            # cubic Bezier from the robot pose (its heading: no step in θ_r) to the goal, arriving
            # along the chord; keeps the reference continuous where the straight line would not be
            h = np.array([math.cos(x[2]), math.sin(x[2])])
            u = np.array([math.cos(psi), math.sin(psi)])
            p0, p3 = x[:2], g[:2]
            p1, p2 = p0 + d / 3 * h, p3 - d / 3 * u
            w = np.linspace(0.0, 1.0, max(int(d / cfg.approach_bezier_spacing_m),
                                          cfg.approach_bezier_min_samples))[:, None]
            bez = ((1 - w) ** 3) * p0 + 3 * ((1 - w) ** 2) * w * p1 + 3 * (1 - w) * w * w * p2 + (w ** 3) * p3
            if not blocked(np.column_stack([bez, np.zeros(len(bez))]), skip_xy=x[:2]):
                # to rest at the goal within max_yaw_rate_radps along the curve (v <= w_max/|kappa|),
                # braking from the robot's speed at acc_lim_x_mps2 into a curve entered too fast: a
                # trapezoid along a tight curve asked for 3x the yaw rate, saturated the torques in the
                # heading loop, and the position loop then caught up the lag at 0.76 m/s
                ref = PathReference(bez, Profile1D([], 0.0))
                v = curvature_limited_speeds(ref.s, ref.curvature, float(x[3]), cfg.max_speed_mps,
                                             cfg.max_yaw_rate_radps, cfg.acc_lim_x_mps2,
                                             cfg.approach_decel_mps2, a_brake_mps2=cfg.acc_lim_x_mps2)
                ref.profile = Profile1D.from_speed_nodes(ref.s, v)
                ref.duration_s = ref.profile.duration_s
                theta_end = float(ref.tangent[-1])
        if ref is None:
            v_along = float(x[3]) * math.cos(heading_err)
            prof = Profile1D.stop_at(d, max(v_along, 0.0), cfg.max_speed_mps, cfg.acc_lim_x_mps2,
                                     cfg.approach_decel_mps2)
            ref = PathReference(np.array([x[:2], g[:2]]), prof, heading=np.array([psi, psi]))
            theta_end = psi
        parts.append(ref)
    else:
        theta_end = float(x[2])
    if goal_has_heading:
        delta = float(wrap_angle(g[2] - theta_end))
        if abs(delta) > cfg.approach_min_turn_rad:
            parts.append(RotateReference(g[:2], theta_end, delta, 0.0, cfg.max_yaw_rate_radps, cfg.max_yaw_accel_radps2))
    if not parts:
        return HoldReference(np.array([g[0], g[1], theta_end]))
    return SequenceReference(parts) if len(parts) > 1 else parts[0]


def backup_reference(cfg: NavigatorConfig, x: np.ndarray) -> PathReference:
    """Back up ``recovery_backup_distance_m`` straight behind the robot at ``recovery_backup_speed_mps``,
    facing along its heading, from rest to rest (kind ``"backup"``)."""
    h = float(x[2])
    back = x[:2] - cfg.recovery_backup_distance_m * np.array([math.cos(h), math.sin(h)])
    psi = h + math.pi
    prof = Profile1D.stop_at(cfg.recovery_backup_distance_m, 0.0, cfg.recovery_backup_speed_mps,
                             cfg.acc_lim_x_mps2, cfg.acc_lim_x_mps2)
    ref = PathReference(np.array([x[:2], back]), prof, reverse=True, heading=np.array([psi, psi]))
    ref.kind = "backup"
    return ref


__all__ = ["approach_reference", "backup_reference"]
