"""The planner interfaces, after Nav2's ``nav2_core`` (``GlobalPlanner``, ``Controller``), without pluginlib.

Implementations are plain classes that satisfy these protocols structurally; they are chosen by id from
:mod:`planner.registry`. Failures are the typed exceptions of :mod:`planner.errors` (``StartOccupied``,
``GoalOccupied``, ``NoPathFound``, ``PlannerTimedOut``, ``NoValidControl``, all ``PlannerError``).
All quantities are SI and REP-103 (x forward, y left, theta counter-clockwise) in the map frame.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from planner.types import LocalPlan, Path, Pose2D


@runtime_checkable
class TimedReference(Protocol):
    """A timed reference ``q_r(t) = [x_r, y_r, theta_r]`` for the tracking controller, ``t`` [s] since
    the planning instant; after ``duration_s`` it holds its end at rest."""

    kind: str
    duration_s: float

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_r, dq_r, ddq_r)`` at ``t_s``, each of shape (3,): pose [m, m, rad] and its first and
        second time derivatives."""
        ...

    def poses_times(self, n: int = 30) -> tuple[np.ndarray, np.ndarray]:
        """Poses (N, 3) along the reference and their times [s], for display and the wire."""
        ...


@runtime_checkable
class GlobalPlanner(Protocol):
    """A global planner (``nav2_core::GlobalPlanner::createPlan``)."""

    def create_plan(self, start: Pose2D, goal: Pose2D) -> Path:
        """A path from ``start`` to ``goal``.

        Raises
        ------
        StartOutsideMap, GoalOutsideMap, StartOccupied, GoalOccupied, NoPathFound, PlannerTimedOut
        """
        ...


@runtime_checkable
class LocalPlanner(Protocol):
    """A local planner (``nav2_core::Controller``): one call per planning cycle.

    Where Nav2's controller returns a velocity command, a local planner here returns its local plan, one
    :class:`planner.types.LocalPlan` whatever the planner: a timed reference the tracking controller
    follows until the next cycle (TEB: its trajectory's splines; the navigator's path follower: a
    time-parameterised path), with the planner's own result beside it.
    """

    def reset(self) -> None:
        """Forget what earlier cycles left (new goal, recovery)."""
        ...

    def compute_plan(self, pose: Pose2D | np.ndarray, velocity: tuple[float, float], global_path: Path,
                     obstacles: Any = None) -> LocalPlan:
        """The local plan from ``pose`` moving at ``velocity`` along ``global_path``.

        Parameters
        ----------
        pose : Pose2D or (3,) array
            Robot pose ``[x_m, y_m, theta_rad]``.
        velocity : (float, float)
            Odometry ``(v [m/s], omega [rad/s])``.
        global_path : Path
            The current global plan; its last pose is the goal.
        obstacles : (M, 2) points [m], or None
            Obstacles near the robot (lidar hits), for planners that use them.

        Returns
        -------
        LocalPlan

        Raises
        ------
        NoValidControl
            No feasible local plan.
        """
        ...


__all__ = ["GlobalPlanner", "LocalPlanner", "TimedReference"]
