"""What the simulator knows and the robot does not: the true map's clearance and the run-time obstacles.

:class:`SimulatedWorld` holds the world's occupancy map with its exact distance field and the dynamic
obstacles (:class:`sim.world.DynamicObstacles`); it measures the footprint's clearance (the collision
check of the metrics) and adds, moves and removes obstacles, refusing one dropped onto the robot or
off the map. The robot's own view of space is its costmap (:mod:`nav.surroundings`).

Several robots may share one world: :class:`FleetTable` holds every robot's true pose (in memory, or in
a file each robot process maps), :class:`FleetMember` is one robot's place in it, and the world then
treats the other robots as moving circular obstacles of their footprint; :func:`fleet_world` gives
robot ``k`` its own free start and goal beside the world's. Pure numpy/scipy, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from sim.world import DynamicObstacles


class SimulatedWorld:
    """The true map and the dynamic obstacles of a navigation simulation.

    Parameters
    ----------
    occupancy_map : planner.maps.OccupancyMap
        The world's (true) map.
    obstacles : sequence
        The world file's dynamic obstacles (:class:`sim.world.DynamicObstacles`).
    robot_radius_m : float
        Footprint radius [m].
    unknown_is_obstacle : bool
        Whether the map's unknown cells are solid (they count for contact too).
    """

    def __init__(self, occupancy_map, obstacles, robot_radius_m: float, unknown_is_obstacle: bool) -> None:
        from scipy import ndimage

        self.occupancy_map = occupancy_map
        self.robot_radius_m = float(robot_radius_m)
        self.dynamic = DynamicObstacles(obstacles)
        # exact clearance to the static map: distance from each cell centre to the nearest occupied cell
        occ = occupancy_map.occupied_mask
        if unknown_is_obstacle:
            occ = occ | occupancy_map.unknown_mask
        self._static_dist_m = ndimage.distance_transform_edt(~occ, sampling=occupancy_map.resolution_m) \
            if occ.any() else np.full(occ.shape, np.inf)
        #: this robot's place among the others of a shared world (:meth:`join_fleet`); None = alone
        self.fleet: FleetMember | None = None

    def join_fleet(self, table: FleetTable, slot: int, x) -> None:
        """Share this world with the robots of ``table`` as its robot ``slot``, now at the true state ``x``
        ``[x_m, y_m, theta_rad, ...]``: every other robot of the table is then a moving circular obstacle
        of its footprint for the lidar (:meth:`obstacle_arrays`, hence the costmap's obstacle layer) and the
        collision check (:meth:`clearance_m`), and :meth:`update` writes this robot's pose."""
        self.fleet = FleetMember(table, slot, self.robot_radius_m)
        self.fleet.put(x)

    def update(self, t_s: float, x, goal_xy) -> list[str]:
        """Once per control step at robot time ``t_s`` [s], the robot at the true state ``x``: the dynamic
        obstacles move and fire their triggers (:meth:`sim.world.DynamicObstacles.update`; returns the ids
        that appeared) and, in a shared world, the robot's pose is written for the others."""
        if self.fleet is not None:
            self.fleet.put(x)
        return self.dynamic.update(t_s, (float(x[0]), float(x[1])), goal_xy)

    def clearance_m(self, x_m: float, y_m: float) -> float:
        """Closest approach [m] of the footprint circle at ``(x_m, y_m)`` to the static map's occupied cells
        (cell squares), to the active dynamic obstacles and to the other robots of a shared world; negative
        = overlap (a collision)."""
        m = self.occupancy_map
        ix, iy = m.world_to_cell(x_m, y_m)
        if m.in_bounds(ix, iy):
            # distance between cell centres, minus half a cell for the occupied square's extent
            d_static = float(self._static_dist_m[int(iy), int(ix)]) - 0.5 * m.resolution_m
        else:
            d_static = 0.0
        d_dyn = float(self.dynamic.signed_distance(np.array([x_m]), np.array([y_m]))[0])
        c = min(d_static, d_dyn) - self.robot_radius_m
        return c if self.fleet is None else min(c, self.fleet.clearance_m(x_m, y_m))

    def reachable_clearance(self, xy, min_clearance_m: float):
        """:meth:`clearance_m`, but ``-inf`` at points the footprint cannot reach from ``xy`` [m] keeping
        ``min_clearance_m`` [m] from the static map (another room, behind a wall): the connected free
        region of the map's distance field that holds ``xy``."""
        from scipy import ndimage

        m = self.occupancy_map
        free = self._static_dist_m - 0.5 * m.resolution_m - self.robot_radius_m >= min_clearance_m
        labels, _ = ndimage.label(free)
        ix, iy = (int(v) for v in m.world_to_cell(float(xy[0]), float(xy[1])))
        home = labels[iy, ix] if m.in_bounds(ix, iy) else 0

        def clearance(x_m: float, y_m: float) -> float:
            cx, cy = (int(v) for v in m.world_to_cell(x_m, y_m))
            if home == 0 or not m.in_bounds(cx, cy) or labels[cy, cx] != home:
                return -math.inf
            return self.clearance_m(x_m, y_m)

        return clearance

    def obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The active obstacles for the lidar: circles (K, 3) ``[x_m, y_m, radius_m]`` (the other robots of a
        shared world among them) and boxes (J, 5) ``[x_m, y_m, width_m, height_m, yaw_rad]``."""
        circles, boxes = [], []
        for o in self.dynamic.as_dicts():
            if o["shape"] == "circle":
                circles.append((o["x_m"], o["y_m"], o["radius_m"]))
            else:
                boxes.append((o["x_m"], o["y_m"], o["width_m"], o["height_m"], o["yaw_rad"]))
        circles = np.array(circles, dtype=float).reshape(-1, 3)
        if self.fleet is not None:  # the other robots of a shared world, where they are now
            circles = np.vstack([circles, self.fleet.circles()])
        return circles, np.array(boxes, dtype=float).reshape(-1, 5)

    def _refuse_on_robot(self, obstacle_id: str, verb: str, robot_xy, at: tuple[float, float] | None = None) -> None:
        """Raise ValueError if the obstacle (at ``at`` if given) would overlap the robot's footprint: a
        simulated obstacle dropped onto the robot is a collision nobody could avoid, not a test of the stack."""
        x, y = float(robot_xy[0]), float(robot_xy[1])
        gap = self.dynamic.distance_of(obstacle_id, x, y, at=at) - self.robot_radius_m
        if gap < 0:
            raise ValueError(f"cannot {verb} obstacle '{obstacle_id}' there: it would overlap the robot at "
                             f"({x:.2f}, {y:.2f}) m by {-gap:.2f} m (footprint radius {self.robot_radius_m:.2f} m); "
                             f"place it clear of the robot")

    def _refuse_off_map(self, obstacle_id: str, verb: str, x_m, y_m) -> None:
        """Raise ValueError if the point ``(x_m, y_m)`` [m] lies outside the world's map: an obstacle no
        lidar beam can reach tests nothing, and its far-off geometry only overflows the ray casting."""
        m = self.occupancy_map
        u, v = m.world_to_map_continuous(float(x_m), float(y_m))  # no integer cast: 1e300 stays a float
        if not (0.0 <= float(u) < m.width and 0.0 <= float(v) < m.height):
            xs, ys = m.cell_to_world(np.array([0, m.width - 1, 0, m.width - 1]),
                                     np.array([0, 0, m.height - 1, m.height - 1]))
            h = 0.5 * m.resolution_m
            raise ValueError(f"cannot {verb} obstacle '{obstacle_id}' at ({float(x_m):.6g}, {float(y_m):.6g}) m: it is "
                             f"outside the map (x {xs.min() - h:.3f}..{xs.max() + h:.3f} m, "
                             f"y {ys.min() - h:.3f}..{ys.max() + h:.3f} m); place it on the map")

    def add_obstacle(self, spec: dict, t_s: float, robot_xy) -> str:
        """Add a run-time obstacle at robot time ``t_s`` [s]; returns its id. Refused (ValueError, nothing
        added) if it would overlap the robot at ``robot_xy`` or lies outside the map."""
        oid = self.dynamic.add(spec, t_s=t_s)
        try:
            o = next(o for o in self.dynamic.as_dicts(include_inactive=True) if o["id"] == oid)
            self._refuse_off_map(oid, "drop", o["x_m"], o["y_m"])
            self._refuse_on_robot(oid, "drop", robot_xy)
        except ValueError:
            self.dynamic.remove(oid)
            raise
        return oid

    def move_obstacle(self, obstacle_id, x_m, y_m, robot_xy) -> None:
        """Move an obstacle (refused, and left where it was, if it would overlap the robot at ``robot_xy``
        there or the point is outside the map)."""
        if obstacle_id in self.dynamic:  # an unknown id is refused by the move itself, with its hint
            self._refuse_off_map(obstacle_id, "move", x_m, y_m)
        self._refuse_on_robot(obstacle_id, "move", robot_xy, at=(x_m, y_m))
        self.dynamic.move(obstacle_id, x_m, y_m)





#: columns of a :class:`FleetTable` row: write sequence, pose, footprint radius, present flag
FLEET_COLUMNS = ("seq", "x_m", "y_m", "theta_rad", "radius_m", "present")


class FleetTable:
    """Where the robots of one simulated world truly are: one row per robot, shared by all of them.

    Each robot writes its own row (its true pose and footprint radius) after every control step and
    reads the others' rows before each lidar scan; the simulator then draws every other robot as a
    moving circular obstacle of its footprint (:meth:`circles`). The rows may live in any float64
    array of shape (N, 6): a plain one (robots stepped in one process) or a memory-mapped file
    (one process per robot, as ``abhsmc demo`` runs them; :func:`robot.fleet.open_fleet_file`).

    A row is written under a sequence lock (the ``seq`` column is odd while the row is being
    written), so a reader in another process never takes half of an old pose and half of a new one.
    A robot whose process ended keeps its last row: the robot still stands where it stopped.

    Parameters
    ----------
    rows : numpy.ndarray
        (N, 6) float64 array, columns :data:`FLEET_COLUMNS`; all zeros = no robot has written yet.
    """

    def __init__(self, rows: np.ndarray) -> None:
        if rows.ndim != 2 or rows.shape[1] != len(FLEET_COLUMNS) or rows.dtype != np.float64:
            raise ValueError(f"a fleet table is an (N, {len(FLEET_COLUMNS)}) float64 array, got "
                             f"{rows.shape} {rows.dtype}")
        self.rows = rows

    @classmethod
    def in_memory(cls, n: int) -> FleetTable:
        """A table of ``n`` robots in this process's memory."""
        if n < 1:
            raise ValueError(f"a fleet has at least one robot, got {n}")
        return cls(np.zeros((int(n), len(FLEET_COLUMNS)), dtype=np.float64))

    def __len__(self) -> int:
        return int(self.rows.shape[0])

    def check_slot(self, slot: int) -> int:
        """``slot`` if the table has that row, else ValueError naming the rows there are."""
        if not 0 <= int(slot) < len(self):
            raise ValueError(f"fleet slot {slot} does not exist: the table has slots 0..{len(self) - 1}")
        return int(slot)

    def put(self, slot: int, x_m: float, y_m: float, theta_rad: float, radius_m: float) -> None:
        """Write robot ``slot``'s true pose [m, m, rad] and footprint radius [m]."""
        row = self.rows[self.check_slot(slot)]
        row[0] += 1.0  # odd: being written
        row[1:6] = (x_m, y_m, theta_rad, radius_m, 1.0)
        row[0] += 1.0  # even: consistent again

    def read(self, slot: int) -> tuple[float, float, float, float] | None:
        """Robot ``slot``'s last written ``(x_m, y_m, theta_rad, radius_m)``, or None if it never wrote."""
        row = self.rows[self.check_slot(slot)]
        for _ in range(1000):
            seq = float(row[0])
            if seq % 2.0 == 0.0:
                vals = row[1:6].copy()
                if float(row[0]) == seq:
                    break
        else:  # a writer that died mid-row: take the row as it is
            vals = row[1:6].copy()
        if vals[4] != 1.0:
            return None
        return float(vals[0]), float(vals[1]), float(vals[2]), float(vals[3])

    def circles(self, exclude: int | None = None) -> np.ndarray:
        """The footprints (K, 3) ``[x_m, y_m, radius_m]`` of every robot that has written, but ``exclude``."""
        out = [(p[0], p[1], p[3]) for s in range(len(self)) if s != exclude
               for p in (self.read(s),) if p is not None]
        return np.array(out, dtype=float).reshape(-1, 3)


class FleetMember:
    """One robot's place in a :class:`FleetTable`: it writes its row, and sees the other rows.

    Parameters
    ----------
    table : FleetTable
    slot : int
        This robot's row.
    radius_m : float
        Its footprint radius [m].
    """

    def __init__(self, table: FleetTable, slot: int, radius_m: float) -> None:
        self.table, self.slot, self.radius_m = table, table.check_slot(slot), float(radius_m)

    def put(self, x) -> None:
        """Write the true state ``x`` ``[x_m, y_m, theta_rad, ...]`` as this robot's pose."""
        self.table.put(self.slot, float(x[0]), float(x[1]), float(x[2]), self.radius_m)

    def circles(self) -> np.ndarray:
        """The other robots' footprints (K, 3) ``[x_m, y_m, radius_m]``, for the lidar."""
        return self.table.circles(exclude=self.slot)

    def clearance_m(self, x_m: float, y_m: float) -> float:
        """Footprint-to-footprint gap [m] from this robot at ``(x_m, y_m)`` to the nearest other one (inf
        when alone); negative = overlap."""
        peers = self.circles()
        if not len(peers):
            return math.inf
        return float(np.min(np.hypot(peers[:, 0] - x_m, peers[:, 1] - y_m) - peers[:, 2])) - self.radius_m


def spread_poses(clearance_m, pose, n: int, gap_m: float, min_clearance_m: float = 0.1,
                 max_search_m: float = 5.0) -> list[tuple[float, float, float]]:
    """``n`` poses near ``pose`` at least ``gap_m`` apart, each with a free footprint.

    The first is ``pose`` itself; the others are the nearest points of a square grid of pitch ``gap_m``
    around it, side by side with it first (the smallest offset along its heading), with the same
    heading, where ``clearance_m(x_m, y_m) >= min_clearance_m`` (:meth:`SimulatedWorld.clearance_m`: the
    footprint keeps that much [m] from the map and the obstacles).

    Raises
    ------
    ValueError
        Fewer than ``n`` such points within ``max_search_m`` of ``pose``.
    """
    x0, y0, th = (float(v) for v in pose)
    poses = [(x0, y0, th)]
    if n <= 1:
        return poses
    k = int(math.ceil(max_search_m / gap_m))
    ii, jj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    along, side = ii.ravel() * gap_m, jj.ravel() * gap_m  # in the pose's frame
    dist = np.hypot(along, side)
    order = np.lexsort((np.abs(along), np.round(dist, 9)))
    c, s = math.cos(th), math.sin(th)
    for idx in order:
        if dist[idx] == 0 or dist[idx] > max_search_m:
            continue
        x = x0 + c * along[idx] - s * side[idx]
        y = y0 + s * along[idx] + c * side[idx]
        if clearance_m(x, y) < min_clearance_m:
            continue
        if all(math.hypot(x - px, y - py) >= gap_m - 1e-9 for px, py, _ in poses):
            poses.append((float(x), float(y), th))
            if len(poses) == n:
                return poses
    raise ValueError(f"only {len(poses)} free poses {gap_m:.2f} m apart within {max_search_m:g} m of "
                     f"({x0:.2f}, {y0:.2f}) m, {n} robots asked for: use fewer robots or a roomier start")

def fleet_world(world, occupancy_map, slot: int, n: int, resume=None):
    """The world of robot ``slot`` (0-based) of ``n`` robots sharing ``world``: its own start and goal.

    Robot 0 keeps the world's start and goal; robot ``k`` starts at the ``k``-th of :func:`spread_poses`
    around the world's start and drives to the ``k``-th around its goal (side by side, two footprints and
    a margin apart, on free cells of the true map). ``resume`` ``(x_m, y_m, theta_rad)``, the pose a
    robot whose process ended was last at (:meth:`FleetTable.read`), replaces the start, at rest: a
    restarted robot carries on from where it stood instead of appearing on top of another one.
    Returns a :class:`nav.world.WorldConfig`.
    """
    from dataclasses import replace

    if not 0 <= slot < n:
        raise ValueError(f"robot slot {slot} is not one of 0..{n - 1}")
    cfg = world.navigator
    truth = SimulatedWorld(occupancy_map, world.obstacles, cfg.robot_radius_m, world.lidar.unknown_is_obstacle)
    gap = 2.0 * cfg.robot_radius_m + FLEET_MARGIN_M
    starts = spread_poses(truth.reachable_clearance(world.robot.start, cfg.min_obstacle_dist_m), world.robot.start,
                          n, gap, cfg.min_obstacle_dist_m)
    robot = replace(world.robot, start=starts[slot])
    if resume is not None:
        robot = replace(world.robot, start=tuple(float(v) for v in resume[:3]), initial_velocity=(0.0, 0.0))
    goal = world.goal
    if goal is not None and slot > 0:
        x, y, th = spread_poses(truth.reachable_clearance(goal, cfg.min_obstacle_dist_m),
                                (goal[0], goal[1], goal[2] or 0.0), n, gap, cfg.min_obstacle_dist_m)[slot]
        goal = (x, y, goal[2] if goal[2] is None else th)
    return replace(world, robot=robot, goal=goal)


#: free space kept between two robots' footprints at their starts and goals [m]
FLEET_MARGIN_M = 0.3

__all__ = ["FLEET_COLUMNS", "FLEET_MARGIN_M", "FleetMember", "FleetTable", "SimulatedWorld", "fleet_world", "spread_poses"]
