"""Goals and the global plan to them: the check of a goal the navigator is given, the global planner's
call with the navigator's two refinements (a start inside the inscribed zone, no goal heading), and
when the goal counts as reached.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from common.angles import wrap_angle
from nav.config import NavigatorConfig
from planner.errors import StartOccupied
from planner.interfaces import GlobalPlanner
from planner.types import Path, Pose2D

#: largest |goal heading| [rad] accepted (wrapped into [-pi, pi)); far beyond it a float angle modulo
#: 2 pi has no precision left (1e30 rad is not a heading)
MAX_GOAL_HEADING_RAD = 1000.0


def checked_goal(x_m: float, y_m: float, theta_rad: float | None = None) -> tuple[float, float, float | None]:
    """The goal ``(x_m, y_m, theta_rad or None)`` with its heading wrapped into [-pi, pi).

    Raises
    ------
    ValueError
        A coordinate that is not a finite number, or a heading beyond :data:`MAX_GOAL_HEADING_RAD`.
    """
    for name, v in (("x_m", x_m), ("y_m", y_m)) + ((("theta_rad", theta_rad),) if theta_rad is not None else ()):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"goal {name} must be a finite number, got {v!r}")
    if theta_rad is not None and abs(theta_rad) > MAX_GOAL_HEADING_RAD:
        raise ValueError(f"goal theta_rad = {theta_rad:.6g} rad is not a usable heading: give it in [-pi, pi] "
                         f"(any |theta_rad| <= {MAX_GOAL_HEADING_RAD:g} rad is wrapped into it; beyond that "
                         "the angle has lost its precision), or omit it for any final heading")
    return (float(x_m), float(y_m), None if theta_rad is None else float(wrap_angle(float(theta_rad))))


def plan_path(global_planner: GlobalPlanner, free_start_near: Callable[..., tuple[float, float] | None], start,
              goal: tuple[float, float, float | None]) -> Path:
    """The global plan from ``start`` ``[x_m, y_m, theta_rad]`` to ``goal``.

    A start in the inscribed zone (an obstacle came close: :class:`planner.errors.StartOccupied`) is
    planned from ``free_start_near(start)``, the nearest free cell, joined from the start; without a
    goal heading the path ends along its last segment.

    Raises
    ------
    planner.errors.PlannerError
        The global planner's failure (``StartOccupied`` when no free cell is near either).
    """
    gth = goal[2] if goal[2] is not None else 0.0
    g = Pose2D(float(goal[0]), float(goal[1]), float(gth))
    start = np.asarray(start, float)
    try:
        path = global_planner.create_plan(Pose2D(*map(float, start)), g)
    except StartOccupied:
        # the robot stands in the inscribed zone (an obstacle came close): plan from the nearest free cell
        # within free_start_search_radius_m and join it from the robot position, instead of refusing to move
        free = free_start_near(start)
        if free is None:
            raise
        path = global_planner.create_plan(Pose2D(free[0], free[1], float(start[2])), g)
        path = replace(path, poses=np.vstack([start[None, :], path.poses]))
    if goal[2] is None and len(path) >= 2:
        # no goal heading: the path ends along its last segment
        poses = path.poses.copy()
        d = poses[-1, :2] - poses[-2, :2]
        poses[-1, 2] = math.atan2(d[1], d[0])
        path = replace(path, poses=poses)
    return path



def goal_pose(goal: tuple[float, float, float | None], global_path: Path | None) -> np.ndarray:
    """The goal as ``[x_m, y_m, theta_rad]``; without a goal heading, the global path's last heading."""
    gx, gy, gth = goal
    if gth is None:
        p = global_path
        gth = float(p.poses[-1, 2]) if p is not None and len(p) else 0.0
    return np.array([gx, gy, gth])


def at_goal(cfg: NavigatorConfig, x, goal: np.ndarray, has_heading: bool) -> tuple[bool, float, float]:
    """Whether the state ``x`` has reached ``goal`` ``[x_m, y_m, theta_rad]`` (within ``xy_goal_tolerance_m``
    and, if ``has_heading``, ``yaw_goal_tolerance_rad``, and stopped), its distance [m] and heading
    error [rad] (0 without a heading)."""
    dist = float(math.hypot(x[0] - goal[0], x[1] - goal[1]))
    yaw_err = float(wrap_angle(x[2] - goal[2])) if has_heading else 0.0
    stopped = abs(x[3]) < cfg.stopped_speed_mps and abs(x[4]) < cfg.stopped_yaw_rate_radps
    ok = dist <= cfg.xy_goal_tolerance_m and abs(yaw_err) <= cfg.yaw_goal_tolerance_rad and stopped
    return ok, dist, yaw_err


__all__ = ["MAX_GOAL_HEADING_RAD", "at_goal", "checked_goal", "goal_pose", "plan_path"]
