"""What the robot process needs of the simulation it runs: :class:`RobotSimulation`.

:class:`nav.navsim.NavSimulation` satisfies it; so may a simulation of another robot, or a driver of a
real one. The robot process (:mod:`robot.node`), its wire messages (:mod:`robot.messages`) and its
commands (:mod:`robot.commands`) use these members and no others.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class RobotSimulation(Protocol):
    """The members of a simulation that the robot process uses.

    Attributes
    ----------
    t_s : float
        Robot time [s] (advances by ``control_dt_s`` per :meth:`step`).
    control_dt_s : float
        Control period [s].
    cfg : nav.config.NavigatorConfig
        The navigator's settings (``max_speed_mps`` bounds the announced gain ranges).
    params : sim.dynamics.RobotParams
        The controller's nominal robot model (``nominal_model()``: input gains ``b1``, ``b2``).
    controller_torque_limit_nm : float
        The per-wheel torque limit the controller is told [N m].
    estimator : object or None
        The localisation estimator; None when the navigator gets the true pose.
    mapping : bool
        Whether the robot builds its map as it drives.
    occupancy_map : planner.maps.OccupancyMap
        The world's map.
    costmap : planner.costmap.Costmap2D
        The planning costmap (its radii go with the served map).
    last_scan : sim.lidar.LaserScan or dict or None
        The newest lidar scan (a new object per scan).
    mission : nav.mission.MissionRunner
        The mission above the navigator: ``start(waypoints, loop, mission_id)`` (raises, state unchanged,
        when the first waypoint cannot be planned), ``cancel(reason)``, ``state()``, ``active``.
    """

    t_s: float
    control_dt_s: float
    cfg: Any
    params: Any
    controller_torque_limit_nm: float
    estimator: Any
    mapping: bool
    occupancy_map: Any
    costmap: Any
    last_scan: Any
    mission: Any

    # -------------------------------------------------------------- state
    @property
    def state_vector(self) -> np.ndarray:
        """The true state ``[x_m, y_m, theta_rad, v_mps, omega_radps]``."""
        ...

    @property
    def estimated_pose(self) -> np.ndarray:
        """The pose the navigator uses ``[x_m, y_m, theta_rad]`` (the estimate, or the truth)."""
        ...

    @property
    def global_path(self) -> np.ndarray | None:
        """The global plan's poses (N, 3), or None."""
        ...

    @property
    def local_plan(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The local plan's poses (N, 3) and times [s], or None."""
        ...

    @property
    def built_map(self) -> Any:
        """The map built so far (a mapping world)."""
        ...

    @property
    def map_revision(self) -> int:
        """The revision of :attr:`built_map` (a mapping world)."""
        ...

    def telemetry(self) -> dict[str, Any]:
        """One telemetry sample (contract names of :class:`protocol.messages.Telemetry`)."""
        ...

    def status(self) -> dict[str, Any]:
        """``nav_state``, ``goal``, ``failure_reason``, ``controller_id``."""
        ...

    def obstacles(self) -> list[dict[str, Any]]:
        """The world's current obstacles, each a dict with an ``id``."""
        ...

    def drain_events(self) -> list[dict[str, Any]]:
        """The events since the last call: ``{"t_s", "kind", "detail"}``."""
        ...

    def current_gains(self) -> dict[str, Any]:
        """The active controller's gains."""
        ...

    # -------------------------------------------------------------- stepping
    def step(self) -> None:
        """Advance one control period."""
        ...

    def fault(self, reason: str, message: str, **detail: Any) -> None:
        """Enter the navigator's ``fault`` state (brake, hold, gains rolled back)."""
        ...

    # -------------------------------------------------------------- commands
    def set_goal(self, x_m: float, y_m: float, theta_rad: float | None = None) -> None:
        """Plan to a new goal; raises (state unchanged) if that fails."""
        ...

    def cancel(self) -> None:
        """Drop the goal (a running mission ends as cancelled) and brake."""
        ...

    def set_gains(self, gains: dict[str, Any]) -> None:
        """Replace some gains of the active controller, all or none."""
        ...

    def set_controller(self, controller_id: str) -> None:
        """Switch the tracking controller."""
        ...

    def add_obstacle(self, spec: dict[str, Any]) -> str:
        """Add an obstacle; returns its id."""
        ...

    def move_obstacle(self, obstacle_id: str, x_m: float, y_m: float) -> None:
        """Move an obstacle (KeyError for an unknown id)."""
        ...

    def remove_obstacle(self, obstacle_id: str) -> None:
        """Remove an obstacle (KeyError for an unknown id)."""
        ...

    def refresh_costmap(self) -> None:
        """Rebuild the costmap from the map built so far (a mapping world)."""
        ...


__all__ = ["RobotSimulation"]
