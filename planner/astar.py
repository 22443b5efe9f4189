"""A* global planner on a :class:`~planner.costmap.Costmap2D` (Nav2 ``nav2_core::GlobalPlanner``-like).

Search semantics
----------------
* 8-connected grid, cardinal step length 1 cell, diagonal sqrt(2); **no corner
  cutting**: a diagonal move needs both orthogonally adjacent cells passable.
* Step cost (Nav2 Smac-2D style)::

      step = length_cells * (1 + alpha * cost(target) / 252)

  with ``cost`` the costmap value of the entered cell. Cells with cost >= 253
  (inscribed / lethal) are impassable; NO_INFORMATION (255) is impassable unless
  ``allow_unknown`` (then it costs as 252).
* Octile heuristic (admissible and consistent because the multiplier is >= 1),
  so the returned grid path is optimal for that cost (to < 1e-8 cells; see
  :mod:`planner._astar_kernel`); ties in f go to the larger g.
* ``Path.cost`` is the grid cost times the resolution [m]: with ``alpha = 0`` it is
  the optimal 8-connected, no-corner-cutting grid path length in metres between
  the start and goal cell centres.
* ``tolerance_m``: if the goal cell is impassable or unreachable, the reachable
  cell whose centre is closest to the goal within ``tolerance_m`` is used
  (Nav2's planner tolerance).
* The returned poses: the exact start point, the cell centres of the grid path,
  the exact goal point; then smoothed (:mod:`planner.smoothing`) and given
  headings along the path, the last pose carrying the goal heading.
"""

from __future__ import annotations

import math
import numbers
import time

import numpy as np

from planner import _astar_kernel as K
from planner.costmap import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    MAX_NON_OBSTACLE,
    NO_INFORMATION,
    Costmap2D,
)
from planner.errors import (
    GoalOccupied,
    GoalOutsideMap,
    NoPathFound,
    PlannerTimedOut,
    StartOccupied,
    StartOutsideMap,
)
from planner.smoothing import remove_duplicates, smooth_path, with_headings
from planner.types import Path, Pose2D

_CHUNK = 50_000  # expansions between two time-out checks

def _m(v: float) -> str:
    """A coordinate [m] for a message: millimetres, or 6 significant digits when it is huge (1e308)."""
    return f"{v:.3f}" if abs(v) < 1e9 else f"{v:.6g}"



class GridSearchResult:
    """Result of :func:`grid_search` (cells, cost in cells, effort)."""

    __slots__ = ("cells", "cost_cells", "expanded_nodes", "goal_cell", "workspace")

    def __init__(self, cells: np.ndarray, cost_cells: float, expanded_nodes: int, goal_cell: tuple[int, int]):
        self.cells = cells  # (N, 2) int64 rows of (ix, iy)
        self.cost_cells = cost_cells
        self.expanded_nodes = expanded_nodes
        self.goal_cell = goal_cell
        self.workspace = None


class _Workspace:
    """Reusable search arrays for one padded grid size."""

    def __init__(self, n: int) -> None:
        self.g = np.empty(n, dtype=np.float64)
        self.parent = np.empty(n, dtype=np.int32)
        self.state = np.empty(n, dtype=np.uint8)
        cap = max(1024, n // 8)
        self.heap_k = np.empty(cap, dtype=np.float64)
        self.heap_n = np.empty(cap, dtype=np.int64)
        self.counters = np.zeros(3, dtype=np.int64)

    def grow_heap(self) -> None:
        size = int(self.counters[0])
        for name in ("heap_k", "heap_n"):
            old = getattr(self, name)
            new = np.empty(2 * old.size, dtype=old.dtype)
            new[:size] = old[:size]
            setattr(self, name, new)


def step_multiplier_lut(alpha: float, allow_unknown: bool = False) -> np.ndarray:
    """Multiplier ``1 + alpha * cost / 252`` per costmap value; -1 marks impassable values.

    253 (inscribed) and 254 (lethal) are impassable; 255 (unknown) too unless
    ``allow_unknown`` (then it costs as 252).
    """
    lut = 1.0 + alpha * np.arange(256, dtype=np.float64) / MAX_NON_OBSTACLE
    lut[INSCRIBED_INFLATED_OBSTACLE:] = -1.0
    if allow_unknown:
        lut[NO_INFORMATION] = 1.0 + alpha
    return lut


def padded_classes(classes: np.ndarray) -> np.ndarray:
    """Flattened copy of ``classes[iy, ix]`` (uint8) with a one-cell border of 254 (lethal)."""
    h, w = classes.shape
    out = np.full((h + 2, w + 2), LETHAL_OBSTACLE, dtype=np.uint8)
    out[1:-1, 1:-1] = classes
    return out.ravel()


def grid_search(
    classes: np.ndarray,
    lut: np.ndarray,
    start_cell: tuple[int, int],
    goal_cell: tuple[int, int] | None,
    timeout_s: float | None = None,
    max_expansions: int | None = None,
    workspace: _Workspace | None = None,
) -> tuple[int, _Workspace, int]:
    """Run the compiled A* on a cost grid ``classes[iy, ix]`` (uint8) with multiplier table ``lut``.

    ``goal_cell=None`` expands every reachable cell (Dijkstra). Returns the
    kernel status (``FOUND``/``EXHAUSTED``), the workspace (g, parent, state
    over padded nodes ``(iy + 1) * (width + 2) + ix + 1``) and the padded width.
    Raises :class:`PlannerTimedOut` when ``timeout_s`` or ``max_expansions`` is exceeded.
    """
    h, w = classes.shape
    W = w + 2
    n = (h + 2) * W
    flat = padded_classes(np.asarray(classes, dtype=np.uint8))
    lut = np.ascontiguousarray(lut, dtype=np.float64)
    ws = workspace if workspace is not None and workspace.g.size == n else _Workspace(n)
    sx, sy = start_cell
    start = (sy + 1) * W + sx + 1
    if goal_cell is None:
        goal, gx, gy, use_h = -1, 0, 0, False
    else:
        gx, gy = goal_cell[0] + 1, goal_cell[1] + 1
        goal, use_h = gy * W + gx, True
    K.astar_init(start, W, gx, gy, use_h, ws.g, ws.parent, ws.state, ws.heap_k, ws.heap_n, ws.counters)
    t0 = time.perf_counter()
    while True:
        budget = _CHUNK
        if max_expansions is not None:
            budget = min(budget, max(max_expansions - int(ws.counters[1]), 0))
        status = K.astar_run(
            flat, lut, W, goal, gx, gy, use_h, ws.g, ws.parent, ws.state, ws.heap_k, ws.heap_n,
            ws.counters, budget,
        )
        if status == K.HEAP_FULL:
            ws.grow_heap()
            continue
        if status != K.BUDGET:
            return status, ws, W
        if max_expansions is not None and ws.counters[1] >= max_expansions:
            raise PlannerTimedOut(
                f"A* stopped after max_expansions={max_expansions} expanded cells without reaching the goal"
            )
        if timeout_s is not None and time.perf_counter() - t0 > timeout_s:
            raise PlannerTimedOut(
                f"A* timed out after {timeout_s:.3f} s ({int(ws.counters[1])} cells expanded); "
                "raise timeout_s or plan a shorter distance"
            )


def warm_up() -> float:
    """Load (or compile) the numba kernels with a 3 x 3 search; returns the time taken [ms]."""
    t0 = time.perf_counter()
    shortest_grid_path(np.ones((3, 3), dtype=bool), (0, 0), (2, 2))
    return (time.perf_counter() - t0) * 1e3


def _unpad(nodes: np.ndarray, W: int) -> tuple[np.ndarray, np.ndarray]:
    return nodes % W - 1, nodes // W - 1


def shortest_grid_path(
    passable: np.ndarray,
    start_cell,
    goal_cell,
    costs: np.ndarray | None = None,
    alpha: float = 0.0,
    workspace: _Workspace | None = None,
) -> GridSearchResult | None:
    """Optimal 8-connected, no-corner-cutting path on ``passable[iy, ix]`` (None if unreachable).

    With ``costs`` (uint8 0..252 per cell) the step cost is ``length * (1 + alpha * cost / 252)``.
    ``cost_cells`` is in cell units (cardinal 1, diagonal sqrt(2), times the multiplier).
    Pass the ``workspace`` of a previous result (``result.workspace``) to reuse its arrays.
    """
    passable = np.asarray(passable, dtype=bool)
    if passable.ndim != 2:
        raise ValueError(f"passable must be a 2-D grid [iy, ix], got shape {passable.shape}")
    h, w = passable.shape
    for name, cell in (("start_cell", start_cell), ("goal_cell", goal_cell)):
        # the compiled search indexes the padded grid without bounds checks
        ok = len(cell) == 2 and all(isinstance(c, numbers.Integral) for c in cell)
        if not ok or not (0 <= cell[0] < w and 0 <= cell[1] < h):
            raise ValueError(f"{name} must be integer (ix, iy) with 0 <= ix < {w}, 0 <= iy < {h}, got {cell!r}")
    if costs is None:
        classes = np.zeros(passable.shape, np.uint8)
    else:
        raw = np.asarray(costs)
        if raw.shape != passable.shape:
            raise ValueError(f"costs must have the shape of passable {passable.shape}, got {raw.shape}")
        # checked before the uint8 cast, which would wrap 300 to 44 or -1 to 255
        if raw.size and (not np.issubdtype(raw.dtype, np.integer) or raw.min() < 0 or raw.max() > MAX_NON_OBSTACLE):
            raise ValueError("costs must be integers 0..252 (use passable=False for obstacles)")
        classes = raw.astype(np.uint8)
    classes[~passable] = LETHAL_OBSTACLE
    status, ws, W = grid_search(classes, step_multiplier_lut(alpha), tuple(start_cell), tuple(goal_cell),
                                workspace=workspace)
    if status != K.FOUND:
        return None
    node = int(ws.counters[2])
    ix, iy = _unpad(K.reconstruct(ws.parent, node), W)
    res = GridSearchResult(np.column_stack([ix, iy]), float(ws.g[node]), int(ws.counters[1]),
                           (int(ix[-1]), int(iy[-1])))
    res.workspace = ws
    return res


class AStarPlanner:
    """A* global planner: ``create_plan(start, goal) -> Path`` on a costmap.

    Parameters
    ----------
    costmap : Costmap2D
        Read at every :meth:`create_plan` (so obstacle-layer updates are seen).
    alpha : float
        Cost penalty weight in ``step = length * (1 + alpha * cost / 252)`` (>= 0).
    tolerance_m : float
        Goal tolerance [m] (0: the goal cell must be reachable).
    timeout_s : float or None
        Wall-time limit of one search [s]; raises :class:`PlannerTimedOut`.
    allow_unknown : bool
        Let the search enter NO_INFORMATION (255) cells (at the cost of 252).
    smooth : bool
        Smooth the returned path (:func:`planner.smoothing.smooth_path`).
    max_expansions : int or None
        Upper bound on expanded cells (Nav2 ``max_iterations``).
    """

    plugin_id = "astar"

    def __init__(
        self,
        costmap: Costmap2D,
        alpha: float = 2.0,
        tolerance_m: float = 0.0,
        timeout_s: float | None = 5.0,
        allow_unknown: bool = False,
        smooth: bool = True,
        max_expansions: int | None = None,
    ) -> None:
        if not isinstance(costmap, Costmap2D):
            raise TypeError(f"AStarPlanner needs a planner.costmap.Costmap2D, got {type(costmap).__name__}")
        for name, value in (("alpha", alpha), ("tolerance_m", tolerance_m)):
            if not (isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if timeout_s is not None and not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"timeout_s must be > 0 seconds or None, got {timeout_s!r}")
        if max_expansions is not None and max_expansions <= 0:
            raise ValueError(f"max_expansions must be a positive integer or None, got {max_expansions!r}")
        self.costmap = costmap
        self.alpha = float(alpha)
        self.tolerance_m = float(tolerance_m)
        self.timeout_s = timeout_s
        self.allow_unknown = bool(allow_unknown)
        self.smooth = bool(smooth)
        self.max_expansions = max_expansions
        self._ws: _Workspace | None = None

    def reset(self) -> None:
        """Drop the cached search buffers."""
        self._ws = None

    # --------------------------------------------------------------- helpers
    def _describe(self, which: str, pose: Pose2D, cost: int) -> str:
        """Why ``pose`` cannot be planned from or to, in the robot's terms: on a wall or an obstacle, too
        close to one for the footprint (the distance and the footprint radius, [m]), or in unknown space.
        The exception's ``reason`` stays the machine-readable code."""
        cm = self.costmap
        where = f"{which} ({pose.x:.3f} m, {pose.y:.3f} m)"
        map_value = cm.map.value_at(pose.x, pose.y)
        dist_m = cm.distance_to_obstacle(pose.x, pose.y)
        static_m = cm.wall_distance(pose.x, pose.y)
        # the nearest lethal cell is the map's (a wall) unless a lidar obstacle is nearer
        thing = "a wall" if static_m <= dist_m + 1e-9 else "an obstacle the lidar sees"
        if cost == NO_INFORMATION or (map_value == -1 and dist_m <= 0.0):
            return (f"{where} is in an unmapped part of the map: unknown cells are impassable here "
                    f"(unknown cells count as {cm.unknown_as}); choose a {which} in mapped free space")
        if cost == LETHAL_OBSTACLE or dist_m <= 0.0:
            return f"{where} is on {thing}; choose a point in free space at least " \
                   f"{cm.robot_radius_m:.2f} m from walls and obstacles"
        return (f"{where} is too close to {thing} ({dist_m:.2f} m from it; the robot needs more than "
                f"{cm.robot_radius_m:.2f} m, its footprint radius)")

    def _check_inside(self, pose: Pose2D, which: str) -> tuple[int, int]:
        for v in (pose.x, pose.y, pose.theta):
            if not math.isfinite(v):
                raise ValueError(f"{which} pose must be finite, got ({pose.x}, {pose.y}, {pose.theta})")
        m = self.costmap.map
        ix, iy = m.world_to_cell_scalar(pose.x, pose.y)
        if not (0 <= ix < m.width and 0 <= iy < m.height):
            (x0, y0), (x1, y1) = self._extent()
            exc = StartOutsideMap if which == "start" else GoalOutsideMap
            raise exc(
                f"{which} ({_m(pose.x)} m, {_m(pose.y)} m) is outside the map "
                f"(x {x0:.3f}..{x1:.3f} m, y {y0:.3f}..{y1:.3f} m)"
            )
        return int(ix), int(iy)

    def _extent(self):
        m = self.costmap.map
        xs, ys = m.cell_to_world(np.array([-0.5, m.width - 0.5, -0.5, m.width - 0.5]),
                                 np.array([-0.5, -0.5, m.height - 0.5, m.height - 0.5]))
        return (xs.min(), ys.min()), (xs.max(), ys.max())

    def _tolerance_goal(self, ws: _Workspace, goal: Pose2D) -> int | None:
        """Closest closed (reached) cell within tolerance of the goal, or None."""
        m = self.costmap.map
        r_cells = int(math.ceil(self.tolerance_m / m.resolution_m)) + 1
        gix, giy = (int(v) for v in m.world_to_cell(goal.x, goal.y))
        ix = np.arange(gix - r_cells, gix + r_cells + 1)
        iy = np.arange(giy - r_cells, giy + r_cells + 1)
        IX, IY = np.meshgrid(ix, iy)
        IX, IY = IX.ravel(), IY.ravel()
        ok = m.in_bounds(IX, IY)
        IX, IY = IX[ok], IY[ok]
        cx, cy = m.cell_to_world(IX, IY)
        d = np.hypot(cx - goal.x, cy - goal.y)
        nodes = (IY + 1) * (m.width + 2) + IX + 1  # padded node ids (see grid_search)
        ok = (d <= self.tolerance_m) & (ws.state[nodes] == K.CLOSED)
        if not ok.any():
            return None
        d, nodes = d[ok], nodes[ok]
        order = np.lexsort((ws.g[nodes], d))
        return int(nodes[order[0]])

    # ------------------------------------------------------------------ plan
    def create_plan(self, start: Pose2D, goal: Pose2D) -> Path:
        """Plan from ``start`` to ``goal`` (map frame, metres/radians).

        Returns
        -------
        Path
            Smoothed world-frame poses with headings; ``cost`` = grid cost [m]
            (see the module docstring); ``expanded_nodes``; ``meta`` holds
            ``grid_length_m``, ``grid_cells`` ((N, 2) ix, iy), ``goal_cell``,
            ``reached_exact_goal``, ``time_ms`` and ``alpha``.

        Raises
        ------
        StartOutsideMap, GoalOutsideMap, StartOccupied, GoalOccupied, NoPathFound, PlannerTimedOut
        """
        t0 = time.perf_counter()
        m = self.costmap.map
        s_cell = self._check_inside(start, "start")
        g_cell = self._check_inside(goal, "goal")
        costs = self.costmap.costs
        lut = step_multiplier_lut(self.alpha, self.allow_unknown)
        s_cost = int(costs[s_cell[1], s_cell[0]])
        if lut[s_cost] < 0:
            raise StartOccupied(self._describe("start", start, s_cost))
        g_cost = int(costs[g_cell[1], g_cell[0]])
        goal_passable = bool(lut[g_cost] >= 0)
        if not goal_passable and self.tolerance_m <= 0:
            raise GoalOccupied(self._describe("goal", goal, g_cost))
        timeout = self.timeout_s
        target = g_cell if goal_passable else None
        try:
            status, ws, W = grid_search(costs, lut, s_cell, target, timeout, self.max_expansions, self._ws)
        except PlannerTimedOut as exc:  # say where, like the other failures
            raise PlannerTimedOut(f"from start ({start.x:.3f} m, {start.y:.3f} m) to goal ({goal.x:.3f} m, "
                                  f"{goal.y:.3f} m): {exc}") from None
        self._ws = ws
        node = int(ws.counters[2]) if status == K.FOUND else None
        if node is None and self.tolerance_m > 0:
            # the search above was exhaustive: every reachable cell is closed with its optimal g
            node = self._tolerance_goal(ws, goal)
            if node is None and not goal_passable:
                raise GoalOccupied(
                    self._describe("goal", goal, g_cost)
                    + f" and no reachable free cell lies within tolerance {self.tolerance_m:.3f} m"
                )
        if node is None:
            raise NoPathFound(
                f"no path from start ({start.x:.3f} m, {start.y:.3f} m) to goal ({goal.x:.3f} m, {goal.y:.3f} m): "
                f"the goal is not connected to the start through free cells "
                f"({int(ws.counters[1])} cells reachable; robot radius {self.costmap.robot_radius_m:.3f} m"
                + (f", tolerance {self.tolerance_m:.3f} m" if self.tolerance_m > 0 else "")
                + ")"
            )
        ix, iy = _unpad(K.reconstruct(ws.parent, node), W)
        cx, cy = m.cell_to_world(ix, iy)
        grid_xy = np.column_stack([cx, cy])
        reached_exact_goal = (int(ix[-1]), int(iy[-1])) == g_cell
        end = np.array([[goal.x, goal.y]]) if reached_exact_goal else grid_xy[-1:]
        middle = grid_xy[1:-1] if len(grid_xy) > 2 else grid_xy[:0]
        xy = np.vstack([[[start.x, start.y]], middle, end])
        xy = remove_duplicates(xy)
        if self.smooth:
            xy = smooth_path(xy, self.costmap)
        goal_theta = goal.theta if reached_exact_goal else None
        poses = with_headings(xy, goal_theta_rad=goal_theta, start_theta_rad=start.theta)
        if len(poses) == 1:
            poses = np.vstack([poses, poses])
        cost_cells = float(ws.g[node])
        grid_len = float(np.sum(np.hypot(np.diff(ix), np.diff(iy)))) * m.resolution_m
        return Path(
            poses=poses,
            cost=cost_cells * m.resolution_m,
            expanded_nodes=int(ws.counters[1]),
            meta={
                "planner": self.plugin_id,
                "alpha": self.alpha,
                "grid_length_m": grid_len,
                "goal_cell": (int(ix[-1]), int(iy[-1])),
                "grid_cells": np.column_stack([ix, iy]),
                "reached_exact_goal": bool(reached_exact_goal),
                "time_ms": (time.perf_counter() - t0) * 1e3,
            },
        )
