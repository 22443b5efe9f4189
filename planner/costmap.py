"""A layered 2D costmap after ROS ``costmap_2d`` (static, obstacle and inflation layers).

Cost values (``uint8``, costmap_2d's)
-------------------------------------
* ``254`` LETHAL_OBSTACLE: an obstacle is in the cell;
* ``253`` INSCRIBED_INFLATED_OBSTACLE: the cell centre is within the robot's
  inscribed radius of an obstacle cell centre, so the robot centred here collides;
* ``1..252``: ``floor(252 * exp(-cost_scaling_factor * (d - r_inscribed)))`` for
  ``r_inscribed < d <= inflation_radius`` (d = distance to the nearest obstacle
  cell centre [m]); ``0`` beyond;
* ``255`` NO_INFORMATION: unknown (only with ``unknown_as="unknown"``).

Layers
------
* static: occupied map cells are lethal; unknown map cells are lethal, free or
  NO_INFORMATION according to ``unknown_as``;
* obstacle: lidar hits are marked lethal; cells crossed by a beam before its hit
  (or up to ``range_max`` for a beam with no return) are cleared, like
  costmap_2d's ``raytrace``; clearing removes earlier marks of this layer and
  turns unknown static cells into free ones (as ``updateWithMax`` does with
  ``track_unknown_space``), never static obstacles;
* inflation: a Euclidean distance transform (``scipy.ndimage``) of the static
  lethal cells, computed once; observed cells are stamped on top with a disc of
  precomputed distances (compiled loop over the observed cells only); no
  per-cell Python loops.

Robot footprint
---------------
A circle. The default radius :data:`DEFAULT_ROBOT_RADIUS_M` = 0.22 m comes from
the paper robot's geometry: half wheel track L = 0.19 m (paper Table 1) plus
about 0.03 m for half a wheel width and the chassis overhang, so the circle
covers both driven wheels and the body. Inscribed and circumscribed radius are
the same for a circle.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from numba import njit
from scipy import ndimage

from planner.maps import OccupancyMap

MAX_NON_OBSTACLE = 252
INSCRIBED_INFLATED_OBSTACLE = 253
LETHAL_OBSTACLE = 254
NO_INFORMATION = 255

#: Paper robot: half wheel track L = 0.19 m (Table 1) + 0.03 m wheel half-width / chassis overhang [m].
DEFAULT_ROBOT_RADIUS_M = 0.22
DEFAULT_INFLATION_RADIUS_M = 0.55
DEFAULT_COST_SCALING_FACTOR = 10.0

UNKNOWN_AS = ("lethal", "free", "unknown")


class Costmap2D:
    """Static + obstacle + inflation layers on the grid of an :class:`~planner.maps.OccupancyMap`.

    Parameters
    ----------
    occ_map : OccupancyMap
        The static map; the costmap shares its grid geometry and transforms.
    robot_radius_m : float
        Inscribed radius of the circular footprint [m] (0 plans for a point).
    inflation_radius_m : float
        Distance out to which costs are inflated [m] (>= robot_radius_m).
    cost_scaling_factor : float
        Exponential decay rate of the inflated cost [1/m].
    unknown_as : {"lethal", "free", "unknown"}
        How unknown static cells (-1) enter the costmap: as obstacles (inflated),
        as free space, or as NO_INFORMATION (255; not inflated, like costmap_2d
        with ``track_unknown_space``).

    dynamic_distance_limit_m : float or None
        Observed (obstacle-layer) cells are inflated and enter
        :attr:`distance_field_m` out to this distance [m] (>= inflation_radius_m);
        None (default) = ``max(1.0, inflation_radius_m)``. Distances to static
        obstacles are exact everywhere.

    Notes
    -----
    The static layer is inflated once with a Euclidean distance transform. After
    :meth:`update_scan`, :meth:`mark_points` or :meth:`clear_dynamic` the
    observed cells are stamped with a precomputed disc of distances (a compiled
    loop over observed cells only), so an update costs milliseconds, not a full
    transform.
    """

    def __init__(
        self,
        occ_map: OccupancyMap,
        robot_radius_m: float = DEFAULT_ROBOT_RADIUS_M,
        inflation_radius_m: float = DEFAULT_INFLATION_RADIUS_M,
        cost_scaling_factor: float = DEFAULT_COST_SCALING_FACTOR,
        unknown_as: str = "lethal",
        dynamic_distance_limit_m: float | None = None,
    ) -> None:
        for name, value in (
            ("robot_radius_m", robot_radius_m),
            ("inflation_radius_m", inflation_radius_m),
            ("cost_scaling_factor", cost_scaling_factor),
            ("dynamic_distance_limit_m", 0.0 if dynamic_distance_limit_m is None else dynamic_distance_limit_m),
        ):
            if not (isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if inflation_radius_m < robot_radius_m:
            raise ValueError(
                f"inflation_radius_m ({inflation_radius_m} m) must be >= robot_radius_m ({robot_radius_m} m); "
                "raise the inflation radius or lower the robot radius"
            )
        if dynamic_distance_limit_m is None:
            dynamic_distance_limit_m = max(1.0, float(inflation_radius_m))
        if dynamic_distance_limit_m < inflation_radius_m:
            raise ValueError(
                f"dynamic_distance_limit_m ({dynamic_distance_limit_m} m) must be >= inflation_radius_m "
                f"({inflation_radius_m} m): observed obstacles would be inflated less than static ones; "
                "raise it or leave it unset (None)"
            )
        if unknown_as not in UNKNOWN_AS:
            raise ValueError(f"unknown_as must be one of {UNKNOWN_AS}, got {unknown_as!r}")
        self.robot_radius_m = float(robot_radius_m)
        self.inflation_radius_m = float(inflation_radius_m)
        self.cost_scaling_factor = float(cost_scaling_factor)
        self.unknown_as = unknown_as
        shape = occ_map.grid.shape
        self.dynamic_distance_limit_m = float(dynamic_distance_limit_m)
        self._dynamic = np.zeros(shape, dtype=bool)
        self._seen_free = np.zeros(shape, dtype=bool)
        self._costs = np.zeros(shape, dtype=np.uint8)
        self._dist_m = np.zeros(shape, dtype=float)
        self.set_static_map(occ_map)

    def set_static_map(self, occ_map: OccupancyMap) -> None:
        """Replace the static layer by ``occ_map`` (same grid geometry), keeping the obstacle layer.

        The map being built while mapping is handed in this way as it grows.
        """
        if hasattr(self, "map") and (occ_map.grid.shape != self.map.grid.shape
                                     or occ_map.resolution_m != self.map.resolution_m
                                     or tuple(occ_map.origin) != tuple(self.map.origin)):
            raise ValueError("set_static_map needs a map on the costmap's grid (same shape, resolution and origin)")
        self.map = occ_map
        self._static_lethal = occ_map.occupied_mask.copy()
        self._static_unknown = occ_map.unknown_mask.copy()
        if self.unknown_as == "lethal":
            self._static_lethal |= self._static_unknown
            self._static_unknown[:] = False
        elif self.unknown_as == "free":
            self._static_unknown[:] = False
        self._any_static_unknown = bool(self._static_unknown.any())
        # static layer inflated once; observations are stamped on top (cost is monotone in distance,
        # so cost(min(d_static, d_dynamic)) = max(cost(d_static), cost(d_dynamic)))
        if self._static_lethal.any():
            self._static_dist_m = ndimage.distance_transform_edt(~self._static_lethal, sampling=occ_map.resolution_m)
        else:
            self._static_dist_m = np.full(occ_map.grid.shape, np.inf)
        self._static_costs = self.inflation_cost(self._static_dist_m)
        self._update_costs()

    @classmethod
    def from_map(
        cls,
        occ_map: OccupancyMap,
        robot_radius_m: float = DEFAULT_ROBOT_RADIUS_M,
        inflation_radius_m: float = DEFAULT_INFLATION_RADIUS_M,
        cost_scaling_factor: float = DEFAULT_COST_SCALING_FACTOR,
        unknown_as: str = "lethal",
    ) -> Costmap2D:
        """Build a costmap from a static map (see the class parameters)."""
        return cls(occ_map, robot_radius_m, inflation_radius_m, cost_scaling_factor, unknown_as)

    # -------------------------------------------------------------- geometry
    @property
    def resolution_m(self) -> float:
        return self.map.resolution_m

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` in cells; arrays are indexed ``[iy, ix]``, row 0 = lowest y."""
        return self._costs.shape

    def world_to_cell(self, x_m, y_m):
        """World [m] -> ``(ix, iy)``; delegates to :meth:`OccupancyMap.world_to_cell`."""
        return self.map.world_to_cell(x_m, y_m)

    def cell_to_world(self, ix, iy):
        """Cell centre ``(ix, iy)`` -> world [m]; delegates to :meth:`OccupancyMap.cell_to_world`."""
        return self.map.cell_to_world(ix, iy)

    # --------------------------------------------------------------- outputs
    @property
    def costs(self) -> np.ndarray:
        """Master cost grid (uint8, read-only view), indexed ``[iy, ix]``."""
        view = self._costs.view()
        view.setflags(write=False)
        return view

    @property
    def distance_field_m(self) -> np.ndarray:
        """Distance from each cell centre to the nearest lethal cell centre [m] (read-only)."""
        view = self._dist_m.view()
        view.setflags(write=False)
        return view

    @property
    def lethal_mask(self) -> np.ndarray:
        """Cells that are lethal in the master grid (static or observed obstacles)."""
        return self._costs == LETHAL_OBSTACLE

    def cost_at(self, x_m, y_m):
        """Cost of the cell containing each point; ``NO_INFORMATION`` (255) outside the map.

        Scalars in -> int out; arrays in -> uint8 array out.
        """
        ix, iy = self.map.world_to_cell(x_m, y_m)
        inside = self.map.in_bounds(ix, iy)
        out = np.full(np.shape(ix), NO_INFORMATION, dtype=np.uint8)
        out[inside] = self._costs[iy[inside], ix[inside]]
        return int(out) if out.ndim == 0 else out

    def cost_at_point(self, x_m: float, y_m: float) -> int:
        """:meth:`cost_at` of ONE point as a Python int: the same cell (``OccupancyMap.world_to_cell_scalar``),
        without numpy's per-call overhead (the local planner's feasibility check asks it for every sample
        along its first poses, thousands a second)."""
        ix, iy = self.map.world_to_cell_scalar(x_m, y_m)
        if 0 <= ix < self.map.width and 0 <= iy < self.map.height:
            return int(self._costs[iy, ix])
        return NO_INFORMATION

    def is_free(self, x_m, y_m, max_cost: int = INSCRIBED_INFLATED_OBSTACLE - 1):
        """True where the robot centred at the point does not collide (cost <= ``max_cost``, inside the map)."""
        c = np.asarray(self.cost_at(x_m, y_m))
        out = c <= max_cost
        return bool(out) if out.ndim == 0 else out

    def distance_to_obstacle(self, x_m, y_m):
        """Distance [m] from the cell containing each point to the nearest lethal cell centre.

        Outside the map it is 0. Resolution-limited (cell centres); for a
        footprint clearance subtract :attr:`robot_radius_m`.
        """
        ix, iy = self.map.world_to_cell(x_m, y_m)
        inside = self.map.in_bounds(ix, iy)
        out = np.zeros(np.shape(ix), dtype=float)
        out[inside] = self._dist_m[iy[inside], ix[inside]]
        return float(out) if out.ndim == 0 else out

    def wall_distance(self, x_m, y_m) -> float:
        """Distance [m] from the cell containing the point to the nearest lethal cell centre of the static
        map alone (walls; lidar obstacles left out); 0 outside the map."""
        ix, iy = self.map.world_to_cell_scalar(x_m, y_m)
        if not (0 <= ix < self.map.width and 0 <= iy < self.map.height):
            return 0.0
        return float(self._static_dist_m[int(iy), int(ix)])

    # -------------------------------------------------------- obstacle layer
    def _cells_in_map(self, x_m, y_m):
        ix, iy = self.map.world_to_cell(np.atleast_1d(x_m), np.atleast_1d(y_m))
        inside = self.map.in_bounds(ix, iy)
        return ix[inside], iy[inside]

    def mark_points(self, points_xy: np.ndarray, update: bool = True) -> int:
        """Mark world points ``(N, 2)`` [m] as obstacles in the obstacle layer.

        Points outside the map are ignored (costmap_2d does the same). Returns the
        number of points marked.
        """
        pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        finite = np.isfinite(pts).all(axis=1)
        ix, iy = self._cells_in_map(pts[finite, 0], pts[finite, 1])
        self._dynamic[iy, ix] = True
        if update:
            self._update_costs()
        return int(ix.size)

    def clear_dynamic(self) -> None:
        """Forget every observation of the obstacle layer (marks and cleared unknown space)."""
        self._dynamic[:] = False
        self._seen_free[:] = False
        self._update_costs()

    def update_scan(
        self,
        sensor_pose,
        angles_rad: np.ndarray,
        ranges_m: np.ndarray,
        range_max_m: float,
        range_min_m: float = 0.0,
        raytrace_range_m: float | None = None,
        obstacle_range_m: float | None = None,
    ) -> None:
        """Clear along every beam, then mark the hits (costmap_2d ObstacleLayer order).

        Parameters
        ----------
        sensor_pose : Pose2D or sequence (x_m, y_m, theta_rad)
            Sensor pose in the map frame.
        angles_rad : ndarray (N,)
            Beam angles in the sensor frame [rad].
        ranges_m : ndarray (N,)
            Measured ranges [m]; ``inf``/``nan``/``>= range_max_m`` means no return
            (the beam clears out to ``raytrace_range_m``, default ``range_max_m``);
            ``-inf`` or below ``range_min_m`` is ignored.
        range_max_m, range_min_m : float
            The sensor's valid range [m].
        raytrace_range_m : float, optional
            How far beams clear (costmap_2d ``raytrace_range``; default ``range_max_m``).
        obstacle_range_m : float, optional
            Only hits closer than this are marked (costmap_2d ``obstacle_range``;
            default: every valid hit). Farther hits still clear up to the hit.
        """
        if hasattr(sensor_pose, "x"):
            sx, sy, sth = float(sensor_pose.x), float(sensor_pose.y), float(sensor_pose.theta)
        else:
            sx, sy, sth = (float(v) for v in sensor_pose)
        angles = np.asarray(angles_rad, dtype=float).ravel()
        ranges = np.asarray(ranges_m, dtype=float).ravel()
        if angles.shape != ranges.shape:
            raise ValueError(f"angles ({angles.shape}) and ranges ({ranges.shape}) must have the same length")
        raytrace = float(range_max_m if raytrace_range_m is None else raytrace_range_m)
        hit = np.isfinite(ranges) & (ranges < range_max_m) & (ranges >= range_min_m)
        mark = hit if obstacle_range_m is None else hit & (ranges <= obstacle_range_m)
        no_return = (np.isposinf(ranges) | np.isnan(ranges)) | (np.isfinite(ranges) & (ranges >= range_max_m))
        use = hit | no_return
        clear_len = np.where(hit, np.minimum(ranges, raytrace), raytrace)
        a = sth + angles[use]
        ex = sx + clear_len[use] * np.cos(a)
        ey = sy + clear_len[use] * np.sin(a)
        self._raytrace_clear(sx, sy, ex, ey)
        hx = sx + ranges[mark] * np.cos(sth + angles[mark])
        hy = sy + ranges[mark] * np.sin(sth + angles[mark])
        self.mark_points(np.column_stack([hx, hy]), update=False)
        self._update_costs()

    def _raytrace_clear(self, sx: float, sy: float, ex: np.ndarray, ey: np.ndarray) -> None:
        """Clear the cells crossed by segments sensor->end (end cell excluded), all beams at once.

        Supercover-free DDA: each segment is sampled at ``max(|du|, |dv|)`` evenly
        spaced points in cell units (one sample per column or row crossed), the
        line-drawing rule Bresenham's algorithm implements. The samples are walked by a
        compiled loop (:func:`_clear_segments`); a scan of 360 beams of a few metres
        crosses thousands of cells, which as whole-array temporaries cost milliseconds.
        """
        if ex.size == 0:
            return
        u0, v0 = self.map.world_to_map_continuous(sx, sy)
        u1, v1 = self.map.world_to_map_continuous(ex, ey)
        c0u, c0v = float(np.floor(u0)), float(np.floor(v0))
        c1u = np.floor(np.asarray(u1, dtype=float))
        c1v = np.floor(np.asarray(v1, dtype=float))
        steps = np.maximum(np.abs(c1u - c0u), np.abs(c1v - c0v)).astype(np.int64)
        _clear_segments(self._dynamic, self._seen_free, c0u, c0v, c1u, c1v, steps)

    # ------------------------------------------------------------- inflation
    def inflation_cost(self, distance_m: np.ndarray) -> np.ndarray:
        """Inflated cost for a distance [m] to the nearest obstacle (costmap_2d's ``computeCost``).

        ``254`` at 0, ``253`` up to the inscribed radius, then
        ``floor(252 exp(-k (d - r)))`` up to the inflation radius, 0 beyond.
        """
        d = np.asarray(distance_m, dtype=float)
        decay = np.floor(
            MAX_NON_OBSTACLE * np.exp(-self.cost_scaling_factor * np.maximum(d - self.robot_radius_m, 0.0))
        )
        out = np.where(d <= self.inflation_radius_m, decay, 0.0)
        out = np.where(d <= self.robot_radius_m, INSCRIBED_INFLATED_OBSTACLE, out)
        out = np.where(d <= 0.0, LETHAL_OBSTACLE, out)
        return out.astype(np.uint8)

    def _update_costs(self) -> None:
        res = self.map.resolution_m
        dyn = self._dynamic & ~self._static_lethal
        dist = self._static_dist_m
        costs = self._static_costs.copy()
        if dyn.any():
            iy, ix = _nonzero_cells(dyn)
            r_cells = int(math.ceil(self.dynamic_distance_limit_m / res))
            dist = dist.copy()
            _stamp_min_distance(dist, iy, ix, r_cells, res, self.dynamic_distance_limit_m)
            lo_y, hi_y = max(iy.min() - r_cells, 0), iy.max() + r_cells + 1
            lo_x, hi_x = max(ix.min() - r_cells, 0), ix.max() + r_cells + 1
            window = (slice(lo_y, hi_y), slice(lo_x, hi_x))
            # only the cells an observation brought closer to an obstacle change: elsewhere the distance is
            # the static one, whose cost the copy already holds
            nearer = dist[window] < self._static_dist_m[window]
            part = costs[window]
            part[nearer] = np.maximum(part[nearer], self.inflation_cost(dist[window][nearer]))
        if self._any_static_unknown:
            unknown = self._static_unknown & ~self._seen_free & ~self._dynamic
            costs[unknown & (costs < INSCRIBED_INFLATED_OBSTACLE)] = NO_INFORMATION
        self._dist_m = dist
        self._costs = costs


@njit(cache=True)
def _clear_segments(dynamic, seen_free, c0u, c0v, c1u, c1v, steps):
    """Mark free the cells of each segment from cell ``(c0u, c0v)`` to ``(c1u[b], c1v[b])`` (cell units,
    floored), end cell excluded: sample ``k = 0 .. steps[b] - 1`` lies at ``t = k / steps[b]`` of the way,
    in the cell ``floor(c0 + 0.5 + t (c1 - c0))``; samples outside the grid are skipped."""
    h, w = dynamic.shape
    bu = c0u + 0.5
    bv = c0v + 0.5
    for b in range(steps.shape[0]):
        n = steps[b]
        du = c1u[b] - c0u
        dv = c1v[b] - c0v
        den = float(max(n, 1))
        for k in range(n):
            t = float(k) / den
            cu = int(math.floor(bu + t * du))
            cv = int(math.floor(bv + t * dv))
            if 0 <= cu < w and 0 <= cv < h:
                dynamic[cv, cu] = False
                seen_free[cv, cu] = True


@njit(cache=True)
def _nonzero_cells(mask):
    """``np.nonzero`` of a 2-D boolean grid, as ``(iy, ix)`` int64 arrays in row-major order."""
    h, w = mask.shape
    n = 0
    for y in range(h):
        for x in range(w):
            if mask[y, x]:
                n += 1
    iy = np.empty(n, dtype=np.int64)
    ix = np.empty(n, dtype=np.int64)
    k = 0
    for y in range(h):
        for x in range(w):
            if mask[y, x]:
                iy[k] = y
                ix[k] = x
                k += 1
    return iy, ix


@njit(cache=True)
def _stamp_min_distance(dist, iy, ix, r_cells, res, limit_m):
    """dist[y, x] = min(dist[y, x], |(y, x) - cell| * res) within ``limit_m`` of every given cell."""
    h, w = dist.shape
    disc = np.empty((2 * r_cells + 1, 2 * r_cells + 1))
    for dy in range(-r_cells, r_cells + 1):
        for dx in range(-r_cells, r_cells + 1):
            disc[dy + r_cells, dx + r_cells] = math.sqrt(dx * dx + dy * dy) * res
    for k in range(iy.shape[0]):
        cy = iy[k]
        cx = ix[k]
        for dy in range(-r_cells, r_cells + 1):
            y = cy + dy
            if y < 0 or y >= h:
                continue
            for dx in range(-r_cells, r_cells + 1):
                x = cx + dx
                if x < 0 or x >= w:
                    continue
                d = disc[dy + r_cells, dx + r_cells]
                if d <= limit_m and d < dist[y, x]:
                    dist[y, x] = d
