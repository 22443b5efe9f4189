"""What the simulator knows and the robot does not: the true map's clearance and the run-time obstacles.

:class:`SimulatedWorld` holds the world's occupancy map with its exact distance field and the dynamic
obstacles (:class:`sim.world.DynamicObstacles`); it measures the footprint's clearance (the collision
check of the metrics) and adds, moves and removes obstacles, refusing one dropped onto the robot or
off the map. The robot's own view of space is its costmap (:mod:`nav.surroundings`). Pure numpy/scipy,
no I/O.
"""

from __future__ import annotations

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

    def clearance_m(self, x_m: float, y_m: float) -> float:
        """Closest approach [m] of the footprint circle at ``(x_m, y_m)`` to the static map's occupied cells
        (cell squares) and to the active dynamic obstacles; negative = overlap (a collision)."""
        m = self.occupancy_map
        ix, iy = m.world_to_cell(x_m, y_m)
        if m.in_bounds(ix, iy):
            # distance between cell centres, minus half a cell for the occupied square's extent
            d_static = float(self._static_dist_m[int(iy), int(ix)]) - 0.5 * m.resolution_m
        else:
            d_static = 0.0
        d_dyn = float(self.dynamic.signed_distance(np.array([x_m]), np.array([y_m]))[0])
        return min(d_static, d_dyn) - self.robot_radius_m

    def obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The active obstacles for the lidar: circles (K, 3) ``[x_m, y_m, radius_m]`` and boxes (J, 5)
        ``[x_m, y_m, width_m, height_m, yaw_rad]``."""
        circles, boxes = [], []
        for o in self.dynamic.as_dicts():
            if o["shape"] == "circle":
                circles.append((o["x_m"], o["y_m"], o["radius_m"]))
            else:
                boxes.append((o["x_m"], o["y_m"], o["width_m"], o["height_m"], o["yaw_rad"]))
        return np.array(circles, dtype=float).reshape(-1, 3), np.array(boxes, dtype=float).reshape(-1, 5)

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


__all__ = ["SimulatedWorld"]
