"""The figures of a navigation run, from the record of a :class:`nav.navsim.NavSimulation`.

:func:`compute_metrics` gives the metrics of ``abhsmc nav`` (goal reached, time to goal, overshoot,
clearance, collisions, tracking errors, replans); :func:`localization_metrics` the figures of the
estimated pose against the true one (localisation modes; ``abhsmc nav`` and ``abhsmc map``);
:func:`clearance_metrics` the clearance, collision and path-length figures both commands report.
Non-finite figures are None (JSON ``null``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from common.angles import wrap_angle
from nav.navigator import NavState

if TYPE_CHECKING:
    from nav.navsim import NavSimulation

#: position error of the estimate [m] below which the localisation counts as settled (``settle_time_s``)
SETTLED_POSITION_ERROR_M = 0.02


def clearance_metrics(clearance_m, state) -> dict[str, Any]:
    """``min_clearance_m`` (None when nothing was ever within reach: an obstacle-free map's distance field
    is inf), ``collisions`` (how often the footprint came into contact, from no contact) and
    ``path_length_m`` (the driven polyline) of recorded clearances [m] and states (K, 5)."""
    clear = np.asarray(clearance_m)
    xs = np.asarray(state).reshape(-1, 5)
    contact = clear < 0.0
    return {
        "min_clearance_m": float(clear.min()) if len(clear) and np.isfinite(clear.min()) else None,
        "collisions": int(np.sum(contact[1:] & ~contact[:-1]) + (1 if len(contact) and contact[0] else 0)),
        "path_length_m": float(np.sum(np.hypot(*np.diff(xs[:, :2], axis=0).T))) if len(xs) > 1 else 0.0,
    }


def compute_metrics(sim: NavSimulation, timed_out: bool) -> dict[str, Any]:
    """The ``abhsmc nav`` metrics from a simulation's record (see the module docstring of nav)."""
    r = sim.rec
    nav = sim.navigator
    t = np.asarray(r.t_s)
    xs = np.asarray(r.state).reshape(-1, 5)
    refs = np.asarray(r.ref).reshape(-1, 3)
    states = np.asarray(r.nav_state)
    reached = nav.state is NavState.GOAL_REACHED
    goal = nav.goal
    m: dict[str, Any] = {"world": sim.world.name, "controller_id": sim.controller_id,
                         "local_planner": sim.local_planner_kind, "plant_mode": sim.world.plant.mode,
                         "reached_goal": bool(reached)}
    first_reached = np.flatnonzero(states == "goal_reached")
    m["time_to_goal_s"] = float(t[first_reached[0]]) if len(first_reached) else None
    if goal is not None and len(xs):
        m["final_goal_distance_m"] = float(math.hypot(xs[-1, 0] - goal[0], xs[-1, 1] - goal[1]))
        m["final_heading_error_rad"] = float(wrap_angle(xs[-1, 2] - goal[2])) if goal[2] is not None else None
        # overshoot: how far the robot ever went past the goal along the final approach direction
        d_goal = np.hypot(xs[:, 0] - goal[0], xs[:, 1] - goal[1])
        m["min_goal_distance_m"] = float(d_goal.min())
        # overshoot: how far the robot went past the goal along its final approach direction (the
        # direction from where it first came within 0.5 m of the goal to the goal)
        near = np.flatnonzero(d_goal <= 0.5)
        if len(near):
            p0 = xs[near[0], :2]
            u = np.array([goal[0], goal[1]]) - p0
            u = u / max(float(np.hypot(*u)), 1e-9)
            along = (xs[near[0]:, :2] - np.array([goal[0], goal[1]])) @ u
            m["overshoot_m"] = float(max(0.0, along.max()))
        else:
            m["overshoot_m"] = None
    else:
        m["final_goal_distance_m"] = None
        m["final_heading_error_rad"] = None
    m["goal"] = None if goal is None else list(goal)
    m.update(clearance_metrics(r.clearance_m, xs))
    moving = np.isin(states, ("following", "blocked", "replanning", "recovery", "planning"))
    if moving.any():
        e = xs[moving, :3] - refs[moving]
        e[:, 2] = wrap_angle(e[:, 2])
        m["max_tracking_error_x_m"] = float(np.max(np.abs(e[:, 0])))
        m["max_tracking_error_y_m"] = float(np.max(np.abs(e[:, 1])))
        m["max_tracking_error_theta_rad"] = float(np.max(np.abs(e[:, 2])))
        m["rms_tracking_error_position_m"] = float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))
        p95 = np.percentile(np.abs(e), 95, axis=0)
        m["p95_tracking_error_x_m"] = float(p95[0])
        m["p95_tracking_error_y_m"] = float(p95[1])
        m["p95_tracking_error_theta_rad"] = float(p95[2])
        m["time_of_max_tracking_error_theta_s"] = float(t[moving][int(np.argmax(np.abs(e[:, 2])))])
    else:
        m["max_tracking_error_x_m"] = m["max_tracking_error_y_m"] = m["max_tracking_error_theta_rad"] = None
    m["replans"] = int(nav.replans)
    m["recoveries"] = int(nav.recoveries)
    m["path_blocked_events"] = [e["kind"] for e in r.events].count("path_blocked")
    m["local_plan_fallbacks"] = int(nav.fallbacks)
    m["failure_reason"] = nav.failure_reason if not reached else None
    if not reached and m["failure_reason"] is None:
        m["failure_reason"] = "timeout" if timed_out else nav.state.value
    m["final_speed_mps"] = float(xs[-1, 3]) if len(xs) else None
    m["sim_time_s"] = float(sim.t_s)
    m["max_speed_mps"] = float(np.max(np.abs(xs[:, 3]))) if len(xs) else None
    kinds = [e["kind"] for e in r.events]
    m["obstacles_appeared"] = kinds.count("obstacle_appeared")
    if sim.estimator is not None:
        m.update(localization_metrics(sim))
    return m


def localization_metrics(sim: NavSimulation) -> dict[str, Any]:
    """Figures of the estimated pose against the true one (localisation modes): ``ate_rms_m``,
    ``ate_max_m``, ``odometry_ate_rms_m`` (dead reckoning over the same drive), ``final_pose_error_m``,
    ``final_heading_error_estimate_rad``, ``settle_time_s`` (from when the position error stays within
    :data:`SETTLED_POSITION_ERROR_M`; None if it never does), ``first_within_2cm_s``,
    ``max_error_after_3s_m``, ``rms_error_after_3s_m``, ``start_pose_error_m``, ``start_heading_error_rad``
    (the error the robot started with, from ``localization.initial_pose_error``), ``scans``,
    ``lost_scans``, ``scan_match_hz`` (None without matching)."""
    from planner.slam.metrics import trajectory_errors

    r = sim.rec
    est = sim.estimator
    xs = np.asarray(r.state).reshape(-1, 5)
    xm = np.asarray(r.measured).reshape(-1, 5)
    od = np.asarray(r.odometry).reshape(-1, 3)
    m: dict[str, Any] = {"localization_mode": est.mode}
    if len(xs):
        te = trajectory_errors(xs[:, :2], xm[:, :2])
        m["ate_rms_m"], m["ate_max_m"] = te["ate_rms_m"], te["ate_max_m"]
        m["odometry_ate_rms_m"] = trajectory_errors(xs[:, :2], od[:, :2])["ate_rms_m"]
        m["final_pose_error_m"] = float(math.hypot(*(xm[-1, :2] - xs[-1, :2])))
        m["final_heading_error_estimate_rad"] = float(abs(wrap_angle(xm[-1, 2] - xs[-1, 2])))
        # settling: the first instant from which the position error stays within 2 cm
        err = np.hypot(*(xm[:, :2] - xs[:, :2]).T)
        above = np.flatnonzero(err > SETTLED_POSITION_ERROR_M)
        t = np.asarray(r.t_s)
        if not len(above):
            m["settle_time_s"] = 0.0
        elif above[-1] + 1 < len(err):
            m["settle_time_s"] = float(t[above[-1] + 1])
        else:
            m["settle_time_s"] = None
        within = np.flatnonzero(err <= SETTLED_POSITION_ERROR_M)
        m["first_within_2cm_s"] = float(t[within[0]]) if len(within) else None
        late = t >= t[0] + 3.0
        m["max_error_after_3s_m"] = float(err[late].max()) if late.any() else None
        m["rms_error_after_3s_m"] = float(np.sqrt(np.mean(err[late] ** 2))) if late.any() else None
    else:
        m["ate_rms_m"] = m["ate_max_m"] = m["odometry_ate_rms_m"] = None
        m["final_pose_error_m"] = m["final_heading_error_estimate_rad"] = None
        m["settle_time_s"] = m["first_within_2cm_s"] = None
        m["max_error_after_3s_m"] = m["rms_error_after_3s_m"] = None
    m["start_pose_error_m"] = float(math.hypot(*sim.world.localization.initial_pose_error[:2]))
    m["start_heading_error_rad"] = float(abs(sim.world.localization.initial_pose_error[2]))
    m["scans"] = int(est.scans)
    m["lost_scans"] = int(est.lost_scans)
    hz = est.scan_match_hz
    m["scan_match_hz"] = None if hz is None else float(hz)
    return m


__all__ = ["SETTLED_POSITION_ERROR_M", "clearance_metrics", "compute_metrics", "localization_metrics"]
