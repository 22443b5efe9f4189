"""Feasibility check of the first poses of a local plan against the costmap (TEB ``isTrajectoryFeasible``)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner.errors import NoValidControl


def first_infeasible(poses: np.ndarray, cost_at: Callable[[float, float], int], *, n_poses: int,
                     lethal_cost: int, step_m: float = 0.05) -> tuple[float, float, int] | None:
    """First point ``(x, y, cost)`` on the path through poses ``0 … n_poses`` whose cost is ``>= lethal_cost``.

    Segments are sampled every ``step_m`` so a thin obstacle between two poses is not missed.
    The robot's own pose (index 0) is not tested: the planner must be able to steer out of an
    inscribed zone. Returns ``None`` if every tested point is free.
    """
    last = min(n_poses, len(poses) - 1)
    for k in range(last):
        a, b = poses[k, :2], poses[k + 1, :2]
        m = max(int(np.ceil(np.hypot(*(b - a)) / step_m)), 1)
        # all sample points of the segment at once (the same a + s·(b − a) per point), then looked up in order
        pts = a + (np.arange(1, m + 1) / m)[:, None] * (b - a)
        for x, y in pts.tolist():
            c = int(cost_at(x, y))
            if c >= lethal_cost:
                return x, y, c
    return None


def check_feasibility(poses: np.ndarray, cost_at: Callable[[float, float], int], *, n_poses: int,
                      lethal_cost: int) -> None:
    """Raise :class:`~planner.errors.NoValidControl` if the first ``n_poses`` poses hit the costmap."""
    hit = first_infeasible(poses, cost_at, n_poses=n_poses, lethal_cost=lethal_cost)
    if hit is not None:
        x, y, c = hit
        raise NoValidControl(
            f"TEB local plan infeasible: its first {n_poses} poses reach cost {c} (>= {lethal_cost}) "
            f"at ({x:.2f}, {y:.2f}) m; the path is blocked near the robot — replan or recover")
