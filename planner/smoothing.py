"""Path smoothing and headings for grid paths (after Nav2's ``nav2_smoother`` SimpleSmoother).

The smoother moves every interior point toward the mean of its neighbours while
a data term holds it near the original grid path::

    p_i <- p_i + w_data (o_i - p_i) + w_smooth (p_{i-1} + p_{i+1} - 2 p_i)

(Gauss-Seidel sweeps until the total change is below ``tolerance`` or
``max_iterations``). A move that would put a point into a cell with cost >=
``max_cost`` is refused (the point keeps its previous position). Afterwards
every segment is checked densely against the costmap; if any sample would be
in collision the unsmoothed path is returned instead, so smoothing never makes
a path worse than the grid path it started from.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.costmap import NO_INFORMATION


@njit(cache=True)
def _smooth_kernel(orig, costs, width, height, inv_res, ox, oy, cos_t, sin_t, w_data, w_smooth, max_cost,
                   tolerance, max_iterations):
    path = orig.copy()
    n = path.shape[0]
    for _ in range(max_iterations):
        change = 0.0
        # the previous point's (new) position and the current point's, in registers: each point's update
        # waits on its predecessor's, and a round trip through memory would lengthen that chain
        px = path[0, 0]
        py = path[0, 1]
        cx = path[1, 0] if n > 1 else 0.0
        cy = path[1, 1] if n > 1 else 0.0
        for i in range(1, n - 1):
            qx = path[i + 1, 0]
            qy = path[i + 1, 1]
            nx = cx + w_data * (orig[i, 0] - cx) + w_smooth * (px + qx - 2.0 * cx)
            ny = cy + w_data * (orig[i, 1] - cy) + w_smooth * (py + qy - 2.0 * cy)
            dx = nx - ox
            dy = ny - oy
            u = (cos_t * dx + sin_t * dy) * inv_res
            v = (-sin_t * dx + cos_t * dy) * inv_res
            ix = int(np.floor(u))
            iy = int(np.floor(v))
            if ix < 0 or iy < 0 or ix >= width or iy >= height or costs[iy, ix] >= max_cost:
                px = cx
                py = cy
            else:
                change += abs(nx - cx) + abs(ny - cy)
                path[i, 0] = nx
                path[i, 1] = ny
                px = nx
                py = ny
            cx = qx
            cy = qy
        if change < tolerance:
            break
    return path


@njit(cache=True)
def _segments_free_kernel(xy, costs, width, height, res, ox, oy, cos_t, sin_t, step, max_cost):
    """The samples of :func:`segments_collision_free`, computed point by point as its array form would."""
    n = xy.shape[0]
    for i in range(n):
        if i < n - 1:
            sx = xy[i + 1, 0] - xy[i, 0]
            sy = xy[i + 1, 1] - xy[i, 1]
            count = max(np.int64(np.ceil(np.hypot(sx, sy) / step)), 1)
        else:  # the last point itself
            sx = sy = 0.0
            count = 1
        for k in range(count):
            t = k / count
            dx = (xy[i, 0] + sx * t) - ox
            dy = (xy[i, 1] + sy * t) - oy
            u = (cos_t * dx + sin_t * dy) / res
            v = (-sin_t * dx + cos_t * dy) / res
            ix = np.floor(u)
            iy = np.floor(v)
            if not (ix >= 0 and iy >= 0 and ix < width and iy < height):  # (NaN too: outside, as in cost_at)
                if NO_INFORMATION >= max_cost:
                    return False
                continue
            if costs[np.int64(iy), np.int64(ix)] >= max_cost:
                return False
    return True


def segments_collision_free(xy: np.ndarray, costmap, max_cost: int = 253, step_fraction: float = 0.25) -> bool:
    """True if every segment of the polyline ``xy`` (N, 2) [m] stays in cells with cost < ``max_cost``.

    Segments are sampled every ``step_fraction`` cells (``ceil(length / step)`` evenly spaced samples from
    each segment's start, and the last point); a point outside the map counts as unknown (255).  Compiled:
    the same samples as the array form ``xy[i] + (xy[i+1] - xy[i]) k / count``, without its temporaries.
    """
    xy = np.ascontiguousarray(xy, dtype=float)
    if len(xy) < 2:
        c = np.asarray(costmap.cost_at(xy[:, 0], xy[:, 1]))
        return bool((c < max_cost).all())
    m = costmap.map
    return bool(_segments_free_kernel(xy, np.ascontiguousarray(costmap.costs), m.width, m.height,
                                      float(m.resolution_m), float(m.origin[0]), float(m.origin[1]),
                                      float(m._cos), float(m._sin), float(step_fraction * costmap.resolution_m),
                                      int(max_cost)))


def smooth_path(
    xy: np.ndarray,
    costmap,
    w_data: float = 0.2,
    w_smooth: float = 0.3,
    tolerance: float = 1e-10,
    max_iterations: int = 1000,
    max_cost: int = 253,
) -> np.ndarray:
    """Smooth a world-frame polyline ``(N, 2)`` [m] against a costmap; endpoints stay fixed.

    Parameters
    ----------
    xy : ndarray (N, 2)
        Points [m] (typically the A* cell centres with the exact start and goal).
    costmap : planner.costmap.Costmap2D
        Points are kept in cells of cost < ``max_cost``.
    w_data, w_smooth, tolerance, max_iterations
        Nav2 SimpleSmoother defaults.

    Returns
    -------
    ndarray (N, 2)
        The smoothed points, or ``xy`` unchanged if the smoothed polyline would
        cross a cell of cost >= ``max_cost``.
    """
    xy = np.ascontiguousarray(xy, dtype=float)
    if len(xy) < 3:
        return xy.copy()
    m = costmap.map
    out = _smooth_kernel(
        xy,
        np.ascontiguousarray(costmap.costs),
        m.width,
        m.height,
        1.0 / m.resolution_m,
        m.origin[0],
        m.origin[1],
        np.cos(m.origin[2]),
        np.sin(m.origin[2]),
        float(w_data),
        float(w_smooth),
        int(max_cost),
        float(tolerance),
        int(max_iterations),
    )
    if not segments_collision_free(out, costmap, max_cost=max_cost):
        return xy.copy()
    return out


def remove_duplicates(xy: np.ndarray, min_spacing_m: float = 1e-9) -> np.ndarray:
    """Drop points closer than ``min_spacing_m`` to their predecessor; first and last points are kept."""
    xy = np.asarray(xy, dtype=float)
    if len(xy) < 2:
        return xy.copy()
    keep = np.ones(len(xy), dtype=bool)
    keep[1:] = np.hypot(*np.diff(xy, axis=0).T) > min_spacing_m
    if not keep[-1]:
        # the last point duplicates its predecessor: keep the last one instead (unless that is the first)
        keep[-1] = True
        prev = np.flatnonzero(keep[:-1])[-1]
        if prev != 0:
            keep[prev] = False
    return xy[keep]


def with_headings(xy: np.ndarray, goal_theta_rad: float | None = None, start_theta_rad: float | None = None):
    """Poses ``(N, 3)`` [m, m, rad]: each heading points along the next segment.

    The last pose takes ``goal_theta_rad`` when given (Nav2 sets the goal
    orientation on the final pose), otherwise the last segment's direction. A
    single point gets ``goal_theta_rad`` or ``start_theta_rad`` or 0.
    """
    xy = np.asarray(xy, dtype=float)
    n = len(xy)
    theta = np.zeros(n)
    if n >= 2:
        seg = np.diff(xy, axis=0)
        ang = np.arctan2(seg[:, 1], seg[:, 0])
        theta[:-1] = ang
        theta[-1] = ang[-1] if goal_theta_rad is None else goal_theta_rad
    elif n == 1:
        theta[0] = goal_theta_rad if goal_theta_rad is not None else (start_theta_rad or 0.0)
    return np.column_stack([xy, theta])
