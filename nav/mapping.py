"""Mapping drives: the robot drives a route through a world it maps as it goes (Hector SLAM).

:func:`run_mapping` is ``abhsmc map``: each waypoint of the route is a goal of the navigation stack on
the map built so far; the result holds the built map and its agreement with the true one.
:func:`parse_route` reads a route from the command line, :func:`check_route` refuses one the robot
cannot drive in the true world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from nav.metrics import clearance_metrics, localization_metrics
from nav.navigator import NavState
from nav.navsim import NavRecord, NavSimulation
from nav.world import WorldConfig, load_world
from planner.registry import make_global_planner


@dataclass
class MappingResult:
    """A finished mapping drive: the built map, the metrics of ``abhsmc map`` and the simulation."""

    world: WorldConfig
    route: tuple[tuple[float, float], ...]
    built_map: Any
    metrics: dict[str, Any]
    record: NavRecord
    sim: NavSimulation


def parse_route(text: str) -> tuple[tuple[float, float], ...]:
    """``"x,y;x,y;..."`` -> ``((x_m, y_m), ...)``; ``ValueError`` naming the bad waypoint."""
    route = []
    for i, part in enumerate(p for p in text.split(";") if p.strip()):
        try:
            xy = tuple(float(v) for v in part.split(","))
        except ValueError:
            xy = ()
        if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
            raise ValueError(f"route waypoint {i + 1} '{part.strip()}': expected 'x_m,y_m' (two finite numbers)")
        route.append(xy)
    if not route:
        raise ValueError("the route is empty: give waypoints as 'x,y;x,y;...'")
    return tuple(route)


def check_route(sim: NavSimulation, route) -> None:
    """Refuse a route the robot cannot drive in the true world: a waypoint off the map, in or too close to
    a wall, or not reachable from the previous one (the route crosses a wall).

    The check plans with A* on the world's true map (unknown cells as walls), which the simulator knows
    and the robot does not.
    """
    from planner.costmap import Costmap2D
    from planner.errors import GoalOccupied, PlannerError
    from planner.types import Pose2D

    cfg = sim.cfg
    truth = sim.occupancy_map
    cm = Costmap2D(truth, robot_radius_m=cfg.robot_radius_m,
                   inflation_radius_m=max(cfg.inflation_radius_m, cfg.robot_radius_m),
                   cost_scaling_factor=cfg.cost_scaling_factor, unknown_as="lethal")
    astar = make_global_planner("astar", cm, alpha=cfg.astar_alpha)
    prev = (float(sim.state_vector[0]), float(sim.state_vector[1]))
    for i, (x, y) in enumerate(route):
        name = f"route waypoint {i + 1} ({x:g}, {y:g})"
        if not bool(truth.contains(x, y)):
            raise ValueError(f"{name} lies outside the world's map")
        c = sim.clearance_m(x, y)
        if c < 0.0:
            raise ValueError(f"{name} is in or next to a wall: the {cfg.robot_radius_m:g} m footprint overlaps it "
                             f"by {-c:.3f} m; move the waypoint into free space")
        try:
            astar.create_plan(Pose2D(prev[0], prev[1], 0.0), Pose2D(x, y, 0.0))
        except GoalOccupied as exc:
            raise ValueError(f"{name} is too close to a wall or to unexplorable (unknown) space of the true map "
                             f"for the {cfg.robot_radius_m:g} m footprint; move the waypoint into open space "
                             f"({exc})") from None
        except PlannerError as exc:
            where = "the start" if i == 0 else f"waypoint {i}"
            raise ValueError(f"{name}: no way from {where} ({prev[0]:g}, {prev[1]:g}) in the true map, the route "
                             f"crosses a wall ({exc})") from None
        prev = (x, y)


def run_mapping(world: WorldConfig | str | Path, route=None, seed: int = 0, max_time_s: float | None = None,
                progress=None) -> MappingResult:
    """Drive a mapping world's route with the navigation stack on the map built so far (Hector SLAM).

    Parameters
    ----------
    world : WorldConfig or path of a world YAML
        Needs ``mapping:`` (and with it ``localization: {mode: scan_matching}``).
    route : sequence of (x_m, y_m), optional
        Overrides ``mapping.route``.
    max_time_s : float, optional
        Simulated-time limit of the whole drive [s] (default: the world's ``max_time_s``).
    progress : callable(i_waypoint, n_waypoints, sim), optional
        Called after each waypoint.

    Returns
    -------
    MappingResult
        ``metrics``: ``reached`` (every waypoint reached), ``waypoints_reached``, ``ate_rms_m``, ``ate_max_m``,
        ``odometry_ate_rms_m``, ``map_agreement``, ``map_agreement_1cell``, ``map_occupied_iou``,
        ``map_occupied_iou_1cell``, ``scans``, ``lost_scans``, ``scan_match_hz``, ``collisions``,
        ``min_clearance_m``, ``path_length_m``, ``sim_time_s``, ``failure_reason``.
    """
    from planner.slam.metrics import map_agreement, occupied_iou

    if not isinstance(world, WorldConfig):
        world = load_world(world)
    if world.mapping is None:
        raise ValueError(f"world '{world.name}' has no 'mapping:' section (route, resolution_m); the map command "
                         "needs one, with localization: {mode: scan_matching}")
    route = tuple(tuple(float(v) for v in p) for p in (route if route is not None else world.mapping.route))
    if not route:
        raise ValueError(f"world '{world.name}' has no mapping.route; give one in the file or with --route")
    world = replace(world, goal=None)
    sim = NavSimulation(world, controller_id=world.controller, seed=seed)
    c0 = sim.clearance_m()
    if c0 < 0.0:
        raise ValueError(f"robot.start overlaps an obstacle by {-c0:.3f} m; start the robot in free space")
    check_route(sim, route)
    limit = float(max_time_s if max_time_s is not None else world.max_time_s)
    done = 0
    failure = None
    for i, (x, y) in enumerate(route):
        sim.refresh_costmap()
        try:
            sim.set_goal(x, y)
        except Exception as exc:  # planner errors on the map built so far: the drive ends there
            failure = f"waypoint {i + 1}: {type(exc).__name__}: {exc}"
            break
        sim.run_until_done(max(limit - sim.t_s, 0.0))
        if sim.navigator.state is not NavState.GOAL_REACHED:
            failure = f"waypoint {i + 1}: {sim.navigator.failure_reason or 'timeout'}"
            break
        done += 1
        if progress is not None:
            progress(i + 1, len(route), sim)
    sim.rec.events.extend(sim.drain_events())
    built = sim.estimator.slam.occupancy_map()
    truth = sim.occupancy_map
    m: dict[str, Any] = {"world": world.name, "reached": done == len(route), "waypoints": len(route),
                         "waypoints_reached": done, "failure_reason": failure}
    m.update(localization_metrics(sim))
    for tol, suffix in ((0, ""), (1, "_1cell")):
        m["map_agreement" + suffix] = float(map_agreement(built, truth, tolerance_cells=tol)[0])
        m["map_occupied_iou" + suffix] = float(occupied_iou(built, truth, tolerance_cells=tol))
    m["map_resolution_m"] = float(built.resolution_m)
    m["map_cells_known"] = int((built.grid >= 0).sum())
    m["map_cells_occupied"] = int(built.occupied_mask.sum())
    m.update(clearance_metrics(sim.rec.clearance_m, sim.rec.state))
    m["sim_time_s"] = float(sim.t_s)
    m["replans"] = int(sim.navigator.replans)
    return MappingResult(world=world, route=route, built_map=built, metrics=m, record=sim.rec, sim=sim)


__all__ = ["MappingResult", "check_route", "parse_route", "run_mapping"]
