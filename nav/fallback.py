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
        #: (t_s, remaining path length [m], heading error to the path ahead [rad]) when progress was last made
        self._progress_ref: tuple[float, float, float] | None = None

    def reset(self) -> None:
        """A new goal: no hold, no watchdog reference."""
        self._progress_ref = None
        self._until = -math.inf

    def holding(self, t_s: float) -> bool:
        """Whether the fallback holds the robot at ``t_s`` (``fallback_hold_s`` after it took over)."""
        return t_s < self._until

    def path_replaced(self, path: Path, x, previous: Path | None = None) -> None:
        """The global path changed (``previous`` was in force until now): carry the watchdog's reference
        over to the new path.

        The progress made since the reference is kept: the reference length moves by the difference of
        the two paths' remaining lengths at ``x``. (Setting it to the new path's remaining length at ``x``
        erased that progress at every periodic replan, so a robot moving less than
        ``progress_min_gain_m`` per replan period, e.g. while it accelerates, counted as stalled.)
        Without ``previous`` the reference is measured again at ``x``.
        """
        if self._progress_ref is None:
            return
        t_ref, ref_remaining, ref_heading = self._progress_ref
        new_remaining = remaining_length_m(path, x)
        if previous is not None and len(previous.poses) > 1:
            ref_remaining += new_remaining - remaining_length_m(previous, x)
        else:
            ref_remaining = new_remaining
        self._progress_ref = (t_ref, ref_remaining, min(ref_heading, heading_error_to_path(path, x,
                                                                                           self.cfg.lookahead_m)))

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
        """No-progress watchdog: if within ``progress_timeout_s`` while following neither the remaining path
        length has shrunk by ``progress_min_gain_m`` nor the robot has turned ``progress_min_turn_rad``
        closer to the path ahead, report ``no_progress`` and hand the next ``fallback_hold_s`` to the
        fallback planner.

        Turning towards the path counts as progress (as Nav2's ``PoseProgressChecker`` counts rotation):
        a robot sent to a goal behind it turns in place first, at most ``max_vel_theta`` — a half turn
        takes longer than ``progress_timeout_s``, and the length alone called that a stall after almost
        every new goal. Turning back and forth does not count: the heading error must fall below its
        value at the last progress.
        """
        if self.planner is None or global_path is None:
            return
        cfg = self.cfg
        remaining = remaining_length_m(global_path, x)
        heading = heading_error_to_path(global_path, x, cfg.lookahead_m)
        ref = self._progress_ref
        if (ref is None or remaining < ref[1] - cfg.progress_min_gain_m
                or heading < ref[2] - cfg.progress_min_turn_rad):
            self._progress_ref = (t_s, min(remaining, ref[1]) if ref is not None else remaining, heading)
        elif t_s - ref[0] > cfg.progress_timeout_s and t_s >= self._until:
            self._event(t_s, "no_progress", remaining_m=remaining)
            self.count += 1
            self._until = t_s + cfg.fallback_hold_s
            self._progress_ref = (t_s, remaining, heading)


def remaining_length_m(path: Path, x) -> float:
    """Length [m] of ``path`` from the point nearest to the robot position ``x[:2]`` to its end."""
    s_proj, cum = project_on_polyline(path.poses[:, :2], x[:2])
    return float(cum[-1] - s_proj)


def heading_error_to_path(path: Path, x, lookahead_m: float) -> float:
    """Angle [rad] in [0, pi] between the robot's heading ``x[2]`` and the direction from ``x[:2]`` to the
    point of ``path`` ``lookahead_m`` ahead of the point nearest to the robot (its end if nearer); 0 when
    that point is where the robot stands."""
    xy = path.poses[:, :2]
    s_proj, cum = project_on_polyline(xy, x[:2])
    s = min(s_proj + lookahead_m, float(cum[-1]))
    px, py = np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])
    dx, dy = px - float(x[0]), py - float(x[1])
    if math.hypot(dx, dy) < 1e-9:
        return 0.0
    return abs(math.remainder(math.atan2(dy, dx) - float(x[2]), math.tau))


__all__ = ["Fallback", "heading_error_to_path", "remaining_length_m"]
