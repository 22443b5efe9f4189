"""Plain geometric types shared by the planners (ROS ``geometry_msgs``/``nav_msgs`` shaped).

All quantities are SI and REP-103: x forward/east [m], y left/north [m],
theta counter-clockwise [rad], in the map frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from planner.interfaces import TimedReference


@dataclass(frozen=True)
class Pose2D:
    """A planar pose, like ``geometry_msgs/Pose2D``.

    Attributes
    ----------
    x : float
        Position [m].
    y : float
        Position [m].
    theta : float
        Heading, counter-clockwise from the x axis [rad].
    """

    x: float
    y: float
    theta: float = 0.0

    def as_array(self) -> np.ndarray:
        """``[x_m, y_m, theta_rad]`` as a float array of shape (3,)."""
        return np.array([self.x, self.y, self.theta], dtype=float)


@dataclass(frozen=True)
class Path:
    """A world-frame path, like ``nav_msgs/Path`` with planar poses.

    Attributes
    ----------
    poses : ndarray, shape (N, 3)
        Rows of ``[x_m, y_m, theta_rad]``.
    frame_id : str
        Frame of the poses (``"map"``).
    cost : float
        Planner-specific cost (A*: the grid cost, see :mod:`planner.astar`).
    expanded_nodes : int
        Search effort, where the planner reports one (0 otherwise).
    """

    poses: np.ndarray
    frame_id: str = "map"
    cost: float = 0.0
    expanded_nodes: int = 0
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        poses = np.asarray(self.poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"Path.poses must have shape (N, 3) of [x_m, y_m, theta_rad], got {poses.shape}")
        if not np.all(np.isfinite(poses)):
            bad = int(np.flatnonzero(~np.isfinite(poses).all(axis=1))[0])
            raise ValueError(f"Path.poses must be finite; pose {bad} is {poses[bad].tolist()}")
        object.__setattr__(self, "poses", poses)

    @property
    def length_m(self) -> float:
        """Polyline length of the poses [m]."""
        if len(self.poses) < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))

    def __len__(self) -> int:
        return len(self.poses)


@dataclass(frozen=True)
class LocalPlan:
    """What every local planner returns for one cycle: the reference the tracking controller follows.

    Attributes
    ----------
    reference : TimedReference
        ``sample(t_s) -> (q_r, dq_r, ddq_r)`` since the planning instant, with ``duration_s``, ``kind``
        and ``poses_times()`` (:class:`planner.interfaces.TimedReference`).
    trajectory : object or None
        The planner's own result behind the reference, for inspection (TEB: its
        :class:`planner.teb.TebTrajectory`; None for planners that have nothing more to say).
    """

    reference: TimedReference
    trajectory: Any = None

    @property
    def kind(self) -> str:
        """What the reference does (``"teb"``, ``"path"``, ``"rotate"``, ``"hold"``, ...)."""
        return self.reference.kind

    @property
    def duration_s(self) -> float:
        """How long the reference runs [s] (it holds its end afterwards)."""
        return self.reference.duration_s
