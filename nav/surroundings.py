"""What the navigator knows of its surroundings: the costmap it plans on and the latest lidar hits.

:class:`Surroundings` updates the costmap's obstacle layer from each scan, keeps the scan's hit points,
and answers the navigator's questions about space: is this polyline blocked (a costmap check along it,
like Nav2's ``IsPathValid``), which free cell is nearest to a start in the inscribed zone, which hits
are near the robot, and what the map's extent is. Pure numpy, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from nav.config import NavigatorConfig
from planner.costmap import INSCRIBED_INFLATED_OBSTACLE, Costmap2D


class Surroundings:
    """The costmap and the lidar hits of one navigator.

    Parameters
    ----------
    cfg : NavigatorConfig
        ``robot_radius_m``, ``free_start_search_radius_m``, ``obstacle_range_m``,
        ``obstacle_thinning_cell_m``, ``path_check_distance_m``.
    costmap : planner.costmap.Costmap2D
        Static + obstacle + inflation layers; its obstacle layer is updated here (:meth:`on_scan`).

    Attributes
    ----------
    obstacle_points : ndarray, shape (M, 2)
        The hit points [m] of the last scan in the map frame.
    """

    def __init__(self, cfg: NavigatorConfig, costmap: Costmap2D) -> None:
        self.cfg = cfg
        self.costmap = costmap
        self.obstacle_points = np.zeros((0, 2))
        self._bounds = None

    def map_bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` [m] of the planning map's extent in the world frame."""
        m = self.costmap.map
        if self._bounds is not None and self._bounds[0] is m:
            return self._bounds[1]
        w, h = m.size_m
        ox, oy, yaw = (float(v) for v in m.origin)
        c, s = math.cos(yaw), math.sin(yaw)
        u = np.array([0.0, w, 0.0, w])
        v = np.array([0.0, 0.0, h, h])
        xs, ys = ox + c * u - s * v, oy + s * u + c * v
        bounds = (float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max()))
        self._bounds = (m, bounds)  # the map object is replaced, not changed, when it changes
        return bounds

    def free_start_near(self, start) -> tuple[float, float] | None:
        """The centre of the nearest non-inscribed costmap cell within ``free_start_search_radius_m`` of
        ``start`` (or None)."""
        radius_m = self.cfg.free_start_search_radius_m
        cm = self.costmap
        m = cm.map
        ix, iy = (int(v) for v in m.world_to_cell(start[0], start[1]))
        r = int(math.ceil(radius_m / m.resolution_m))
        xs = np.arange(max(ix - r, 0), min(ix + r + 1, m.width))
        ys = np.arange(max(iy - r, 0), min(iy + r + 1, m.height))
        if len(xs) == 0 or len(ys) == 0:
            return None
        IX, IY = np.meshgrid(xs, ys)
        ok = cm.costs[IY, IX] < INSCRIBED_INFLATED_OBSTACLE
        if not ok.any():
            return None
        cx, cy = m.cell_to_world(IX[ok], IY[ok])
        d = np.hypot(cx - start[0], cy - start[1])
        k = int(np.argmin(d))
        return None if d[k] > radius_m else (float(cx[k]), float(cy[k]))

    def on_scan(self, scan: dict) -> None:
        """Update the costmap's obstacle layer from a LaserScan-shaped dict (with ``pose`` of the sensor)."""
        ranges = np.asarray(scan["ranges"], dtype=float)
        angles = scan["angle_min"] + scan["angle_increment"] * np.arange(len(ranges))
        self.costmap.update_scan(scan["pose"], angles, ranges, scan["range_max"], scan["range_min"])
        ok = np.isfinite(ranges) & (ranges < scan["range_max"]) & (ranges >= scan["range_min"])
        sx, sy, sth = scan["pose"]
        pts = np.column_stack([sx + ranges[ok] * np.cos(sth + angles[ok]), sy + ranges[ok] * np.sin(sth + angles[ok])])
        self.obstacle_points = pts

    def nearby_obstacles(self, x: np.ndarray) -> np.ndarray:
        """Lidar hit points within ``obstacle_range_m`` of the robot, thinned to one per square cell of
        ``obstacle_thinning_cell_m``."""
        pts = self.obstacle_points
        if len(pts) == 0:
            return pts
        d = np.hypot(pts[:, 0] - x[0], pts[:, 1] - x[1])
        pts = pts[d < self.cfg.obstacle_range_m]
        if len(pts) == 0:
            return pts
        _, idx = np.unique(np.floor(pts / self.cfg.obstacle_thinning_cell_m).astype(np.int64), axis=0, return_index=True)
        return pts[np.sort(idx)]

    def segment_blocked(self, pts: np.ndarray, skip_xy=None) -> bool:
        """Whether the polyline ``pts`` (N, >=2) [m], sampled every half cell, crosses a lethal or
        inscribed cell; samples within ``robot_radius_m`` of ``skip_xy`` (the robot) do not count."""
        if len(pts) < 2:
            return False
        seg = np.hypot(*np.diff(pts[:, :2], axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        ss = np.arange(0.0, s[-1] + 1e-9, self.costmap.resolution_m * 0.5)
        px = np.interp(ss, s, pts[:, 0])
        py = np.interp(ss, s, pts[:, 1])
        if skip_xy is not None:
            far = np.hypot(px - skip_xy[0], py - skip_xy[1]) > self.cfg.robot_radius_m
            px, py = px[far], py[far]
        if len(px) == 0:
            return False
        return bool(np.any(np.asarray(self.costmap.cost_at(px, py)) >= INSCRIBED_INFLATED_OBSTACLE))

    def path_ahead_blocked(self, remaining: np.ndarray, x) -> bool:
        """Whether the path ``remaining`` (M, 3) within ``path_check_distance_m`` from its start crosses a
        lethal/inscribed cell (the robot's own footprint at ``x`` left out)."""
        rem = remaining
        seg = np.hypot(*np.diff(rem[:, :2], axis=0).T) if len(rem) > 1 else np.zeros(0)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        ahead = rem[: int(np.searchsorted(cum, self.cfg.path_check_distance_m)) + 1]
        return self.segment_blocked(ahead, skip_xy=x[:2])


__all__ = ["Surroundings"]
