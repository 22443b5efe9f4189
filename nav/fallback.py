"""The fallback beside the local planner: follow the (collision-free) global path when the local planner
finds no feasible plan or makes no progress.

:class:`Fallback` holds the fallback planner (the path follower beside TEB), how often it took over,
until when it holds the robot, and the no-progress watchdog's reference point. The navigator asks it
each planning cycle (:meth:`Fallback.holding`, :meth:`Fallback.watch_progress`,
:meth:`Fallback.plan`); every threshold is a ``fallback_*`` / ``progress_*`` field of
:class:`nav.config.NavigatorConfig`. Pure numpy, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from nav.config import NavigatorConfig
from nav.follower import project_on_polyline
from nav.profiles import PathReference
from nav.surroundings import Surroundings
from planner.interfaces import LocalPlanner, TimedReference
from planner.types import Path


class Fallback:
    """The fallback planner and its watchdog.

    Parameters
    ----------
    cfg : NavigatorConfig
    planner : planner.interfaces.LocalPlanner or None
        The fallback planner; None: no fallback (the local planner is the path follower itself).
    surroundings : Surroundings
        The costmap and lidar hits its plans are checked against.
    event : callable
        ``event(t_s, kind, **detail)``: how it reports ``local_plan_fallback`` and ``no_progress``.

    Attributes
    ----------
    count : int
        How often the fallback took over.
    """

    def __init__(self, cfg: NavigatorConfig, planner: LocalPlanner | None, surroundings: Surroundings,
                 event: Callable[..., None]) -> None:
        self.cfg = cfg
        self.planner = planner
        self.surroundings = surroundings
        self._event = event
        self.count = 0
        self._until = -math.inf
        self._progress_ref: tuple[float, float] | None = None

    def reset(self) -> None:
        """A new goal: no hold, no watchdog reference."""
        self._progress_ref = None
        self._until = -math.inf

    def holding(self, t_s: float) -> bool:
        """Whether the fallback holds the robot at ``t_s`` (``fallback_hold_s`` after it took over)."""
        return t_s < self._until

    def path_replaced(self, path: Path, x) -> None:
        """The global path changed: measure the watchdog's remaining length on the new one."""
        if self._progress_ref is not None:
            s_proj, cum = project_on_polyline(path.poses[:, :2], x[:2])
            self._progress_ref = (self._progress_ref[0], float(cum[-1] - s_proj))

    def plan(self, t_s: float, x, global_path: Path, exc: Exception) -> TimedReference | None:
        """When the local planner finds no feasible plan (``exc``), follow the (collision-free) global
        path itself if the time-parameterised path ahead is free in the costmap; None if it is not (or
        there is no fallback planner)."""
        if self.planner is None:
            return None
        cfg = self.cfg
        ref = self.planner.compute_plan(x[:3], (float(x[3]), float(x[4])), global_path).reference
        if isinstance(ref, PathReference):
            if self.surroundings.segment_blocked(np.column_stack([ref.xy, np.zeros(len(ref.xy))]), skip_xy=x[:2]):
                return None
            # and no fresh lidar hit within the footprint (+ fallback_clearance_margin_m) of its first
            # fallback_check_distance_m: a moving obstacle the costmap has not caught up with
            near = ref.xy[ref.s <= cfg.fallback_check_distance_m]
            pts = self.surroundings.nearby_obstacles(x)
            if len(pts) and len(near):
                d = np.hypot(near[:, None, 0] - pts[None, :, 0], near[:, None, 1] - pts[None, :, 1])
                if float(d.min()) < cfg.robot_radius_m + cfg.fallback_clearance_margin_m:
                    return None
        if t_s >= self._until:
            self.count += 1
            self._event(t_s, "local_plan_fallback", reason=str(exc)[:200])
            self._until = t_s + cfg.fallback_hold_s
        return ref

    def watch_progress(self, t_s: float, x, global_path: Path | None) -> None:
        """No-progress watchdog: if the remaining path length has not shrunk by ``progress_min_gain_m`` within
        ``progress_timeout_s`` while following, hand the next ``fallback_hold_s`` to the fallback planner."""
        if self.planner is None or global_path is None:
            return
        cfg = self.cfg
        s_proj, cum = project_on_polyline(global_path.poses[:, :2], x[:2])
        remaining = float(cum[-1] - s_proj)
        if self._progress_ref is None or remaining < self._progress_ref[1] - cfg.progress_min_gain_m:
            self._progress_ref = (t_s, remaining)
        elif t_s - self._progress_ref[0] > cfg.progress_timeout_s and t_s >= self._until:
            self._event(t_s, "no_progress", remaining_m=remaining)
            self.count += 1
            self._until = t_s + cfg.fallback_hold_s
            self._progress_ref = (t_s, remaining)


__all__ = ["Fallback"]
