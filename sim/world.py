"""The simulated parts of a world file: obstacles (static and moving) and the plant settings.

The ``obstacles:`` section of a world file (:class:`nav.world.WorldConfig` is the file as a whole) looks
like this::

    obstacles:
      - id: sudden_box
        shape: box                    # circle: radius_m; box: width_m, height_m, yaw_rad
        x_m: 2.0
        y_m: 0.0
        width_m: 0.3
        height_m: 0.3
        appear: {when_goal_distance_m: 3.08}   # or {at_time_s: 5.0}
      - id: walker
        shape: circle
        x_m: 1.0
        y_m: 1.0
        radius_m: 0.2
        motion: {waypoints: [[1, 1], [1, -1]], speed_mps: 0.3, mode: pingpong}  # or {velocity: [vx, vy]}

and ``plant: {mode: realistic}`` selects the realistic plant (see :class:`PlantConfig`).

Unknown keys anywhere are refused with a "did you mean" hint (:mod:`common.config`). This module holds
the simulated parts of a world file (obstacles, plant; the lidar is :class:`sim.lidar.LidarConfig`);
the file as a whole is :class:`nav.world.WorldConfig`. :class:`DynamicObstacles` holds the obstacles
of a running simulation (they can be added, moved and removed by id, appear on triggers and move).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AliasChoices, Field, StringConstraints, ValidationInfo, field_validator, model_validator

from common.config import (
    ConfigError,
    NonNegativeNumber,
    Number,
    PositiveNumber,
    StrictModel,
    problems,
    strict_dataclass,
)
from common.hints import unknown
from controller.registry import PAPER_CONTROLLER_IDS
from sim.dynamics import RobotParams

#: the tracking controllers a world or scenario may name: the paper's, from the registry
CONTROLLER_IDS: tuple[str, ...] = PAPER_CONTROLLER_IDS
ControllerId = Literal[CONTROLLER_IDS]


#: plant modes, as in the study (:data:`sim.engine.MODES`): ideal plant, or torque limit + friction + noise
PLANT_MODES = ("paper", "realistic")
PlantMode = Literal["paper", "realistic"]
#: plant keys that only mean something in realistic mode
REALISTIC_PLANT_KEYS = ("torque_limit_nm", "viscous_nm_s_rad", "coulomb_nm", "noise_std")

#: a non-empty string
Name = Annotated[str, StringConstraints(strict=True, min_length=1)]
Point = tuple[Number, Number]


class WorldConfigError(ConfigError):
    """A world file (or an obstacle spec) is invalid; the message says where and how to fix it."""


# ------------------------------------------------------------------------------------------ config types


@strict_dataclass
class PlantConfig:
    """The simulated robot's true plant, where it differs from the controller's nominal model.

    ``mode: paper`` (default) is the plant of paper eqs. 1-2 (no friction, the navigator and controller see
    the exact state) behind the robot's actuators: the commanded wheel torques are clipped to
    ``torque_limit_nm`` (``saturate_torque: false`` gives the ideal, unlimited actuator of the paper's
    equations; the study's paper mode, :class:`study.scenario.ScenarioPlantConfig`, is that ideal plant
    and is not configured here). ``mode: realistic`` is the study's realistic mode
    (docs/paper-reproduction.md): per-wheel torque saturation, viscous + Coulomb wheel friction and
    white Gaussian measurement noise on the state the navigator and controller receive. The realistic
    defaults are those of :class:`sim.dynamics.RobotParams` (reasons in its docstring).
    """

    mode: PlantMode = "paper"
    """``paper`` (paper eqs. 1-2, no friction, no noise) or ``realistic``."""
    saturate_torque: bool = True
    """Clip the commanded wheel torques to ``torque_limit_nm`` before the plant, as the robot's motors do
    (the controller is told the limit and allocates within it, heading first). ``false`` (paper mode only)
    gives the ideal, unlimited actuator of the paper's equations; the realistic plant always saturates."""
    mass_kg: PositiveNumber = RobotParams.mass_kg
    """True mass [kg]; the controller keeps the nominal 10 kg (paper Table 1). J scales with m."""
    torque_limit_nm: PositiveNumber = RobotParams.torque_limit_nm
    """Per-wheel torque saturation [N m] (the controller allocates within it); set in realistic mode only,
    the paper plant saturates at the default, 5 N m (:class:`sim.dynamics.RobotParams`)."""
    viscous_nm_s_rad: NonNegativeNumber = RobotParams.viscous_nm_s_rad
    """Realistic mode: viscous wheel friction [N m s/rad]."""
    coulomb_nm: NonNegativeNumber = RobotParams.coulomb_nm
    """Realistic mode: Coulomb wheel friction [N m]."""
    noise_std: tuple[NonNegativeNumber, NonNegativeNumber, NonNegativeNumber, NonNegativeNumber,
                     NonNegativeNumber] = RobotParams.noise_std
    """Realistic mode: std of the measurement noise on [x_m, y_m, theta_rad, v_mps, omega_radps]."""

    @field_validator("noise_std", mode="before")
    @classmethod
    def _five_numbers(cls, value: Any) -> Any:
        if not isinstance(value, list | tuple) or len(value) != 5:
            raise ValueError(f"expected 5 numbers [x_m, y_m, theta_rad, v_mps, omega_radps] (std of the "
                             f"measurement noise), got {value!r}")
        return value

    @field_validator("saturate_torque")
    @classmethod
    def _realistic_saturates(cls, value: Any, info: ValidationInfo) -> Any:
        if value is False and info.data.get("mode") == "realistic":
            raise ValueError("the realistic plant always clips the torques to torque_limit_nm; remove "
                             "'saturate_torque: false' or use 'mode: paper' for the ideal actuator")
        return value

    @field_validator(*REALISTIC_PLANT_KEYS)
    @classmethod
    def _realistic_only(cls, value: Any, info: ValidationInfo) -> Any:
        mode = info.data.get("mode")
        if mode is not None and mode != "realistic" and value != getattr(RobotParams, info.field_name):
            raise ValueError("only used with 'mode: realistic' (the paper plant has no friction or measurement "
                             "noise, and saturates at the robot's default limit unless 'saturate_torque: "
                             "false'); add 'mode: realistic' or remove it")
        return value

    @property
    def realistic(self) -> bool:
        return self.mode == "realistic"

    @property
    def torque_limit(self) -> float | None:
        """The per-wheel limit the commanded torques are clipped to [N m], None for the ideal actuator."""
        return float(self.torque_limit_nm) if self.realistic or self.saturate_torque else None

    def true_params(self) -> RobotParams:
        """The simulated robot (:class:`sim.dynamics.RobotParams`): mass (J scaled with m) and, in
        realistic mode, the actuator, friction and noise settings."""
        nominal = RobotParams()
        p = nominal if self.mass_kg == nominal.mass_kg else nominal.with_mass(self.mass_kg)
        if self.realistic:
            p = replace(p, torque_limit_nm=self.torque_limit_nm, viscous_nm_s_rad=self.viscous_nm_s_rad,
                        coulomb_nm=self.coulomb_nm, noise_std=self.noise_std)
        return p


class MotionConfig(StrictModel):
    """Motion of a dynamic obstacle: constant velocity, or along waypoints at a speed."""

    velocity_mps: Point | None = Field(None, validation_alias=AliasChoices("velocity_mps", "velocity"))
    """Constant velocity ``[vx, vy]`` [m/s] (the file may call it ``velocity``) ..."""
    waypoints: tuple[Point, ...] | None = None
    """... or ``[[x, y], ...]`` [m] the obstacle travels (it starts at its ``x_m, y_m``) ..."""
    speed_mps: PositiveNumber = 0.3
    """... at this speed [m/s] ..."""
    mode: Literal["loop", "pingpong", "once"] = "pingpong"
    """... back and forth (``pingpong``), round (``loop``) or to the last one (``once``)."""

    @model_validator(mode="after")
    def _one_kind(self) -> MotionConfig:
        if (self.velocity_mps is None) == (self.waypoints is None):
            raise ValueError("give exactly one of 'velocity_mps: [vx, vy]' or 'waypoints: [[x, y], ...]'")
        if self.waypoints is not None and not self.waypoints:
            raise ValueError("waypoints: need a list of [x, y] points (the obstacle starts at x_m, y_m)")
        return self


class AppearConfig(StrictModel):
    """When a dynamic obstacle appears (absent until then): at a time, or when the robot nears the goal."""

    at_time_s: NonNegativeNumber | None = None
    """Simulation time at which the obstacle appears [s] ..."""
    when_goal_distance_m: NonNegativeNumber | None = None
    """... or: the obstacle appears once the robot is within this distance of the goal [m]."""

    @model_validator(mode="after")
    def _one_trigger(self) -> AppearConfig:
        if (self.at_time_s is None) == (self.when_goal_distance_m is None):
            raise ValueError("give exactly one trigger: 'at_time_s' or 'when_goal_distance_m'")
        return self


_BOX_KEYS = ("width_m", "height_m", "yaw_rad")


class ObstacleConfig(StrictModel):
    """One obstacle: a circle (``radius_m``) or an oriented box (``width_m``, ``height_m``, ``yaw_rad``)."""

    id: Name
    shape: Literal["circle", "box"]
    x_m: Number
    """Centre [m] (the start of its motion, if it moves)."""
    y_m: Number
    radius_m: PositiveNumber = 0.0
    """Circle radius [m] (0 for a box)."""
    width_m: PositiveNumber = 0.0
    """Box extent along its yaw [m] (0 for a circle)."""
    height_m: PositiveNumber = 0.0
    """Box extent across its yaw [m] (0 for a circle)."""
    yaw_rad: Number = 0.0
    """Box orientation [rad]."""
    motion: MotionConfig | None = None
    appear: AppearConfig | None = None

    @model_validator(mode="after")
    def _shape_keys(self) -> ObstacleConfig:
        given = self.model_fields_set
        if self.shape == "circle":
            if "radius_m" not in given:
                raise ValueError("a circle needs 'radius_m'")
            for bad in _BOX_KEYS:
                if bad in given:
                    raise ValueError(f"'{bad}' is for boxes; a circle takes 'radius_m'")
        else:
            if "width_m" not in given or "height_m" not in given:
                raise ValueError("a box needs 'width_m' and 'height_m' (and optional 'yaw_rad')")
            if "radius_m" in given:
                raise ValueError("'radius_m' is for circles; a box takes 'width_m' and 'height_m'")
        return self


def parse_obstacle(data: Mapping[str, Any], where: str, default_id: str) -> ObstacleConfig:
    """Parse one obstacle (a world-file entry or a run-time ``add_obstacle`` spec).

    Raises
    ------
    WorldConfigError
        Every problem of the spec on one line (a spec may come over the wire), each naming its key
        (``obstacle.radius_m: must be > 0, got -1; obstacle.x_m: missing (required)``).
    """
    if not isinstance(data, Mapping):
        raise WorldConfigError(f"{where}: expected a mapping of keys, got {type(data).__name__}")
    if "id" not in data:
        data = {"id": default_id, **data}
    cfg, found = problems(ObstacleConfig, data, where)
    if found:
        raise WorldConfigError("; ".join(found))
    return cfg


def _finite(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise WorldConfigError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


# ---------------------------------------------------------------------------------- signed distances


def circle_signed_distance(px, py, cx: float, cy: float, r: float):
    """Signed distance [m] from points to a circle (negative inside)."""
    return np.hypot(np.asarray(px) - cx, np.asarray(py) - cy) - r


def box_signed_distance(px, py, cx: float, cy: float, w: float, h: float, yaw: float):
    """Signed distance [m] from points to an oriented box of width ``w`` (along its yaw) and height ``h``."""
    dx = np.asarray(px, dtype=float) - cx
    dy = np.asarray(py, dtype=float) - cy
    c, s = math.cos(yaw), math.sin(yaw)
    lx = np.abs(c * dx + s * dy) - w / 2
    ly = np.abs(-s * dx + c * dy) - h / 2
    outside = np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0))
    inside = np.minimum(np.maximum(lx, ly), 0.0)
    return outside + inside


# ------------------------------------------------------------------------------------ run-time obstacles


@dataclass
class _Obstacle:
    cfg: ObstacleConfig
    x_m: float
    y_m: float
    active: bool
    t_active_s: float = 0.0
    moving: bool = True
    anchor: tuple[float, float] = (0.0, 0.0)

    def as_dict(self) -> dict:
        d = {"id": self.cfg.id, "shape": self.cfg.shape, "x_m": self.x_m, "y_m": self.y_m}
        if self.cfg.shape == "circle":
            d["radius_m"] = self.cfg.radius_m
        else:
            d.update(width_m=self.cfg.width_m, height_m=self.cfg.height_m, yaw_rad=self.cfg.yaw_rad)
        d["moving"] = bool(self.moving and self.cfg.motion is not None)
        return d

    def signed_distance(self, px, py):
        if self.cfg.shape == "circle":
            return circle_signed_distance(px, py, self.x_m, self.y_m, self.cfg.radius_m)
        return box_signed_distance(px, py, self.x_m, self.y_m, self.cfg.width_m, self.cfg.height_m, self.cfg.yaw_rad)


def _waypoint_position(motion: MotionConfig, start: tuple[float, float], dist: float) -> tuple[float, float]:
    pts = np.array([start, *motion.waypoints] if motion.waypoints[0] != start else motion.waypoints, dtype=float)
    if motion.mode == "loop":
        pts = np.vstack([pts, pts[:1]])
    seg = np.hypot(*np.diff(pts, axis=0).T)
    total = float(seg.sum())
    if total <= 0:
        return float(pts[0, 0]), float(pts[0, 1])
    if motion.mode == "loop":
        dist = dist % total
    elif motion.mode == "pingpong":
        dist = dist % (2 * total)
        if dist > total:
            dist = 2 * total - dist
    else:
        dist = min(dist, total)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    i = int(np.clip(np.searchsorted(cum, dist, side="right") - 1, 0, len(seg) - 1))
    f = 0.0 if seg[i] == 0 else (dist - cum[i]) / seg[i]
    p = pts[i] + f * (pts[i + 1] - pts[i])
    return float(p[0]), float(p[1])


class DynamicObstacles:
    """The dynamic obstacles of a running world: triggers, motion, and run-time add/move/remove by id."""

    def __init__(self, configs: tuple[ObstacleConfig, ...] | list[ObstacleConfig] = ()):
        self._obs: dict[str, _Obstacle] = {}
        self._counter = 0
        self._events: list[dict] = []
        for cfg in configs:
            self._insert(cfg, active=cfg.appear is None, t_s=0.0)

    def _insert(self, cfg: ObstacleConfig, active: bool, t_s: float) -> None:
        self._obs[cfg.id] = _Obstacle(cfg=cfg, x_m=cfg.x_m, y_m=cfg.y_m, active=active, t_active_s=t_s,
                                      anchor=(cfg.x_m, cfg.y_m))

    def add(self, spec: Mapping[str, Any], t_s: float = 0.0) -> str:
        """Add an obstacle from a spec dict (``{"shape": "circle", "x_m", "y_m", "radius_m"}`` or a box);
        returns its id. Raises :class:`WorldConfigError` (a ``ValueError``) for an invalid spec."""
        if not isinstance(spec, Mapping):
            raise WorldConfigError(f"obstacle: expected a mapping, got {type(spec).__name__}")
        if "id" in spec and spec["id"] in self._obs:
            raise WorldConfigError(f"obstacle: id '{spec['id']}' is already in use")
        while True:
            self._counter += 1
            default_id = f"obs{self._counter}"
            if default_id not in self._obs:
                break
        cfg = parse_obstacle(spec, "obstacle", default_id)
        self._insert(cfg, active=cfg.appear is None, t_s=t_s)
        return cfg.id

    def _get(self, obstacle_id: str) -> _Obstacle:
        try:
            return self._obs[obstacle_id]
        except KeyError:
            if not self._obs:
                raise ValueError(f"unknown obstacle id '{obstacle_id}' (there are no obstacles)") from None
            raise ValueError(unknown("obstacle id", obstacle_id, sorted(self._obs))) from None

    def move(self, obstacle_id: str, x_m: float, y_m: float) -> None:
        """Put an obstacle at (x_m, y_m); a moving obstacle stops there."""
        x = _finite(x_m, "x_m")
        y = _finite(y_m, "y_m")
        ob = self._get(obstacle_id)
        ob.x_m, ob.y_m, ob.moving = x, y, False

    def remove(self, obstacle_id: str) -> None:
        self._get(obstacle_id)
        del self._obs[obstacle_id]

    def distance_of(self, obstacle_id: str, px: float, py: float, at: tuple[float, float] | None = None) -> float:
        """Signed distance [m] from the point (px, py) to one obstacle (negative inside), as it stands or,
        with ``at = (x_m, y_m)``, as it would stand there; inf while it has not appeared."""
        ob = self._get(obstacle_id)
        if not ob.active:
            return math.inf
        if at is None:
            return float(ob.signed_distance(px, py))
        x0, y0 = ob.x_m, ob.y_m
        ob.x_m, ob.y_m = _finite(at[0], "x_m"), _finite(at[1], "y_m")
        try:
            return float(ob.signed_distance(px, py))
        finally:
            ob.x_m, ob.y_m = x0, y0

    def update(self, t_s: float, robot_xy: tuple[float, float] | None = None,
               goal_xy: tuple[float, float] | None = None) -> list[str]:
        """Fire appearance triggers and move obstacles to time ``t_s``; returns ids that appeared now."""
        appeared = []
        for ob in self._obs.values():
            if not ob.active:
                ap = ob.cfg.appear
                fire = False
                if ap.at_time_s is not None and t_s >= ap.at_time_s:
                    fire = True
                if (ap.when_goal_distance_m is not None and robot_xy is not None and goal_xy is not None
                        and math.hypot(robot_xy[0] - goal_xy[0], robot_xy[1] - goal_xy[1]) <= ap.when_goal_distance_m):
                    fire = True
                if fire:
                    ob.active, ob.t_active_s = True, t_s
                    appeared.append(ob.cfg.id)
            m = ob.cfg.motion
            if ob.active and ob.moving and m is not None:
                dt = max(0.0, t_s - ob.t_active_s)
                if m.velocity_mps is not None:
                    ob.x_m = ob.anchor[0] + m.velocity_mps[0] * dt
                    ob.y_m = ob.anchor[1] + m.velocity_mps[1] * dt
                else:
                    ob.x_m, ob.y_m = _waypoint_position(m, ob.anchor, m.speed_mps * dt)
        return appeared

    def active(self) -> list[_Obstacle]:
        return [o for o in self._obs.values() if o.active]

    def as_dicts(self, include_inactive: bool = False) -> list[dict]:
        out = []
        for o in self._obs.values():
            if o.active or include_inactive:
                d = o.as_dict()
                d["active"] = o.active
                out.append(d)
        return out

    def signed_distance(self, px, py):
        """Smallest signed distance [m] from points to any active obstacle (inf if none)."""
        px = np.asarray(px, dtype=float)
        best = np.full(px.shape, np.inf)
        for o in self.active():
            best = np.minimum(best, o.signed_distance(px, py))
        return best

    def __len__(self) -> int:
        return len(self._obs)

    def __contains__(self, obstacle_id: str) -> bool:
        return obstacle_id in self._obs
