"""World files: a static map, dynamic obstacles, one robot, its navigator and planner settings, in YAML.

A world file looks like this (paths are relative to the YAML file)::

    map: maps/linorobot_lab.yaml
    map_crop: [-6.0, 0.0, 4.0, 10.0]  # optional [x_min, y_min, x_max, y_max] [m]
    robot:
      start: [0.0, 0.0, 0.0]          # x_m, y_m, theta_rad
      initial_velocity: [0.25, 0.0]   # v_mps, omega_radps (the robot may already be moving)
    goal: [4.39, 0.0, 0.0]            # x_m, y_m[, theta_rad]; optional
    controller: abhsmc
    lidar: {rate_hz: 10.0, noise_std_m: 0.01}
    navigator: {xy_goal_tolerance_m: 0.05}
    plant: {mode: realistic}          # optional: paper (default; torques clipped at 5 N m unless
                                      # saturate_torque: false) | realistic; see sim.world.PlantConfig
    teb: {weight_obstacle: 50.0}      # optional planner.teb.TebConfig overrides
    localization:                     # optional; see LocalizationConfig
      mode: scan_matching             # ground_truth (default) | odometry | scan_matching
      initial_pose_error: [0.3, 0.0, 0.2]
      odometry: {scale_error_right: 0.02, scale_error_left: -0.01, slip_noise_m_per_sqrt_m: 0.005}
    mapping:                          # optional: build the map while driving (``abhsmc map``)
      route: [[0.0, 0.0], [4.0, 0.0]]
    max_time_s: 40
    obstacles:                        # see sim.world (obstacle specs)
      - {id: sudden_box, shape: box, x_m: 2.0, y_m: 0.0, width_m: 0.3, height_m: 0.3,
         appear: {when_goal_distance_m: 3.08}}

Unknown keys anywhere are refused with a "did you mean" hint, and every problem of a file is reported at
once, one line each, naming its key (:mod:`common.config`). :class:`WorldConfig` is the immutable parsed
file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from common.config import (
    NonNegativeNumber,
    Number,
    PositiveNumber,
    problems,
    report,
    strict_dataclass,
    unknown_key_line,
    unknown_key_problems,
)
from common.hints import did_you_mean
from common.yamlio import read_yaml_file
from nav.config import NavigatorConfig
from planner.teb import TebConfig
from sim.lidar import LidarConfig
from sim.world import CONTROLLER_IDS, ControllerId, ObstacleConfig, PlantConfig, WorldConfigError

#: the longest ``max_time_s`` of a world [s]: a day of robot time (some hours of computing a run)
MAX_TIME_S = 86_400.0

#: the keys of a world file; each is the field of :class:`WorldConfig` of the same name, except ``map``
#: (the path as written in the file), which becomes ``map_path`` (resolved against the file's folder)
TOP_KEYS = ("map", "map_crop", "robot", "goal", "controller", "lidar", "navigator", "plant", "teb", "obstacles",
            "localization", "mapping", "max_time_s", "name", "description")


#: fewest lidar beams per revolution scan matching accepts: the matcher needs at least
#: ``MatcherConfig.min_points`` (20) end points on the map, and in a room a third of the beams or
#: fewer may return within range
MIN_MATCH_BEAMS = 90


def _padded(value: Any, length: int, last: Any, shape: str) -> Any:
    """``value`` (a list of ``length`` items, or one fewer: then ``last`` is appended), else ``ValueError``."""
    if not isinstance(value, list | tuple) or len(value) not in (length - 1, length):
        raise ValueError(f"expected {shape}, got {value!r}")
    return (*value, last) if len(value) == length - 1 else value


@strict_dataclass
class RobotConfig:
    """The robot's start: pose and velocity."""

    start: tuple[Number, Number, Number] = (0.0, 0.0, 0.0)
    """Start pose [x_m, y_m, theta_rad]; ``[x_m, y_m]`` starts with theta 0."""
    initial_velocity: tuple[Number, Number] = (0.0, 0.0)
    """Initial [v_mps, omega_radps]; ``[v_mps]`` starts with omega 0."""

    @field_validator("start", mode="before")
    @classmethod
    def _pose(cls, value: Any) -> Any:
        return _padded(value, 3, 0.0, "[x_m, y_m] or [x_m, y_m, theta_rad]")

    @field_validator("initial_velocity", mode="before")
    @classmethod
    def _velocity(cls, value: Any) -> Any:
        return _padded(value, 2, 0.0, "[v_mps] or [v_mps, omega_radps]")


@strict_dataclass
class OdometryErrorConfig:
    """Errors of the simulated wheel encoders (:class:`sim.odometry.OdometryConfig`); none by default."""

    scale_error_right: Number = 0.0
    """Relative distance error of the right encoder (0.02: it reads 2 % long)."""
    scale_error_left: Number = 0.0
    """Relative distance error of the left encoder."""
    slip_noise_m_per_sqrt_m: NonNegativeNumber = 0.0
    """Random slip: standard deviation per square root of the distance a wheel rolls [m/sqrt(m)]."""
    ticks_per_rev: Annotated[int, Field(ge=1)] = 4096
    """Encoder ticks per wheel revolution."""

    @field_validator("scale_error_right", "scale_error_left")
    @classmethod
    def _above_minus_one(cls, value: float) -> float:
        if value <= -1.0:
            raise ValueError(f"must be > -1 (a wheel that reports no distance at all), got {value}")
        return value


@strict_dataclass
class LocalizationConfig:
    """Where the navigator's pose comes from (``localization:`` of a world file).

    ``ground_truth`` (default): the plant's state (with the realistic plant's measurement noise).
    ``odometry``: dead reckoning from the wheel encoders (:class:`sim.odometry.WheelOdometry`), which drifts.
    ``scan_matching``: the odometry increment as prediction, then the lidar scan matched to the world's map
    (:class:`planner.slam.mapper.MapLocalizer`), or, in a world with ``mapping:``, to the map built so far
    (:class:`planner.slam.mapper.HectorSlam`). The true pose is kept for the metrics only.
    """

    mode: Literal["ground_truth", "odometry", "scan_matching"] = "ground_truth"
    """``ground_truth``, ``odometry`` or ``scan_matching``."""
    initial_pose_error: tuple[Number, Number, Number] = (0.0, 0.0, 0.0)
    """What the robot believes its start pose to be, minus the true start [x_m, y_m, theta_rad]."""
    odometry: OdometryErrorConfig = field(default_factory=OdometryErrorConfig)
    n_levels: Annotated[int, Field(ge=1, le=6)] = 4
    """Matching levels built from a known map (level ``k``: cells ``2**k`` times the map's)."""
    stop_when_lost: bool = True
    """Stop the robot (navigation fails) when the track is lost, instead of driving on the prediction."""
    max_mean_residual: PositiveNumber | None = None
    """Mean squared residual above which a match is lost (None: the matcher's default,
    :class:`planner.slam.matcher.MatcherConfig`)."""
    lost_scans_to_stop: Annotated[int, Field(ge=1)] = 3
    """Lost matches in a row that make the track lost; fewer are bridged by the odometry prediction
    (a person or a box the map does not have can spoil a scan or two)."""


@strict_dataclass
class MappingConfig:
    """Build the map while driving (``mapping:`` of a world file, used by ``abhsmc map``).

    The world's map is then the simulated world only: the lidar sees it and the metrics compare
    against it, while the navigator plans on the map built so far (unknown cells passable).
    """

    route: tuple[tuple[Number, Number], ...] = ()
    """Waypoints ``[[x_m, y_m], ...]`` driven in order from the start."""
    resolution_m: PositiveNumber = 0.05
    """Finest cell edge of the built map [m]."""
    n_levels: Annotated[int, Field(ge=1, le=6)] = 3
    """Resolution levels of the built map."""
    costmap_period_s: PositiveNumber = 1.0
    """Shortest time between two refreshes of the planning costmap from the built map [s]."""
    max_range_m: PositiveNumber | None = None
    """End points farther than this are neither matched against nor written into the finest level of the
    built map; level ``k`` keeps them up to ``max_range_m * 2**k`` [m] (hector_mapping's ``laser_max_dist``,
    :class:`planner.slam.mapper.MapperConfig`). None: every end point on every level."""


@strict_dataclass
class WorldConfig:
    """A parsed world file (immutable). Use :func:`load_world` or :meth:`from_dict`."""

    map_path: Path
    """The map YAML (the file's ``map:``, resolved against the world file's folder)."""
    map_crop: tuple[Number, Number, Number, Number] | None = None
    """Optional ``[x_min_m, y_min_m, x_max_m, y_max_m]``: simulate only this part of the map (a smaller
    costmap makes every inflation update cheaper)."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    goal: tuple[Number, Number, Number | None] | None = None
    """Goal ``[x_m, y_m]`` or ``[x_m, y_m, theta_rad]`` (without a heading: None)."""
    controller: ControllerId = "abhsmc"
    """Tracking controller id (:data:`sim.world.CONTROLLER_IDS`)."""
    lidar: LidarConfig = field(default_factory=LidarConfig)
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    obstacles: tuple[ObstacleConfig, ...] = ()
    plant: PlantConfig = field(default_factory=PlantConfig)
    localization: LocalizationConfig = field(default_factory=LocalizationConfig)
    mapping: MappingConfig | None = None
    """Present in a mapping world (see :class:`MappingConfig`)."""
    teb: tuple[tuple[str, Any], ...] = ()
    """Overrides of :class:`planner.teb.TebConfig` fields (``teb:`` mapping in the file), validated at load."""
    max_time_s: Annotated[float, Field(gt=0, le=MAX_TIME_S)] = 60.0
    """Robot time a navigation run (``abhsmc nav``) may take before it stops [s], at most a day."""
    name: str = "world"
    description: str = ""
    source_path: Path | None = None
    """The world file read by :func:`load_world` (None for a world built in code)."""

    @field_validator("map_path", mode="before")
    @classmethod
    def _map_file(cls, value: Any, info: ValidationInfo) -> Any:
        if isinstance(value, Path):
            return value
        if not isinstance(value, str) or not value:
            raise ValueError(f"expected the path of a ROS map_server YAML, got {value!r}")
        path = Path(value)
        if not path.is_absolute():
            path = (Path((info.context or {}).get("base_dir", ".")) / path).resolve()
        if not path.is_file():
            raise ValueError(f"map file not found: {path}")
        return path

    @field_validator("map_crop")
    @classmethod
    def _crop_order(cls, crop: tuple | None) -> tuple | None:
        if crop is not None and not (crop[0] < crop[2] and crop[1] < crop[3]):
            raise ValueError(f"need [x_min_m, y_min_m, x_max_m, y_max_m] with min < max, got {list(crop)}")
        return crop

    @field_validator("goal", mode="before")
    @classmethod
    def _goal(cls, value: Any) -> Any:
        return None if value is None else _padded(value, 3, None, "[x_m, y_m] or [x_m, y_m, theta_rad]")

    @field_validator("teb", mode="before")
    @classmethod
    def _teb_overrides(cls, value: Any) -> Any:
        if isinstance(value, tuple):
            value = dict(value)
        if not isinstance(value, Mapping):
            raise ValueError(f"expected a mapping of planner.teb.TebConfig fields, got {value!r}")
        _, found = problems(TebConfig, value)
        if found:
            raise ValueError("; ".join(found))
        return tuple(sorted(value.items()))

    @field_validator("obstacles", mode="before")
    @classmethod
    def _default_ids(cls, value: Any) -> Any:
        if not isinstance(value, list | tuple):
            raise ValueError(f"expected a list of obstacles, got {value!r}")
        return [{"id": f"obs{i}", **o} if isinstance(o, Mapping) and "id" not in o else o
                for i, o in enumerate(value)]

    @field_validator("obstacles")
    @classmethod
    def _unique_ids(cls, obstacles: tuple[ObstacleConfig, ...]) -> tuple[ObstacleConfig, ...]:
        ids = [o.id for o in obstacles]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"duplicate obstacle ids {dup}; give every obstacle its own id")
        return obstacles

    @model_validator(mode="after")
    def _localization_fits(self) -> WorldConfig:
        mode = self.localization.mode
        if self.mapping is not None and mode != "scan_matching":
            raise ValueError(f"localization.mode '{mode}' does not fit a world with 'mapping:': the map is built "
                             "from scan-matched poses; set localization: {mode: scan_matching} or remove 'mapping:'")
        if mode == "scan_matching" and self.lidar.n_beams < MIN_MATCH_BEAMS:
            raise ValueError(f"lidar.angle_increment_deg {self.lidar.angle_increment_deg:g} gives "
                             f"{self.lidar.n_beams} beams per scan, too few to match (scan_matching needs at least "
                             f"{MIN_MATCH_BEAMS}: angle_increment_deg <= {360 / MIN_MATCH_BEAMS:g})")
        return self

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base_dir: Path | str = ".", name: str = "world") -> WorldConfig:
        return parse_world(data, Path(base_dir), name=name)

    def with_goal(self, x_m: float, y_m: float, theta_rad: float | None = None) -> WorldConfig:
        return replace(self, goal=(float(x_m), float(y_m), None if theta_rad is None else float(theta_rad)))


def check_controller_id(controller_id: str) -> str:
    """``controller_id`` if it names one of :data:`sim.world.CONTROLLER_IDS`, else ``ValueError`` with a hint."""
    if controller_id not in CONTROLLER_IDS:
        hint = did_you_mean(controller_id, CONTROLLER_IDS, cutoff=0.4)
        raise ValueError(f"unknown controller id '{controller_id}'{hint} (choose one of {', '.join(CONTROLLER_IDS)})")
    return controller_id


def parse_world(data: Mapping[str, Any], base_dir: Path, name: str = "world",
                source: str = "world file") -> WorldConfig:
    """Parse a world mapping (as read from YAML); relative map paths are resolved against ``base_dir``.

    An empty section (``lidar:`` with nothing under it) means its defaults.

    Raises
    ------
    WorldConfigError
        With every problem of the file, one line each, naming the key.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise WorldConfigError(f"{source}: expected a mapping of keys at the top level, got {type(data).__name__}")
    data = {k: v for k, v in data.items() if v is not None}
    fields = {("map_path" if k == "map" else k): v for k, v in data.items() if k in TOP_KEYS}
    found = [unknown_key_line(str(k), k, TOP_KEYS) for k in data if k not in TOP_KEYS]
    found += unknown_key_problems(WorldConfig, fields)
    if isinstance(fields.get("teb"), Mapping):
        teb_found = problems(TebConfig, fields["teb"], "teb")[1]
        if teb_found:
            found += teb_found
            del fields["teb"]  # reported line by line, not again as one line by WorldConfig
    if "map" not in data:
        found.append("map: missing (the path of a ROS map_server YAML, relative to the world file)")
        fields["map_path"] = Path(base_dir)  # placeholder: the other keys are still checked
    fields.setdefault("name", name)
    world, more = problems(WorldConfig, fields, context={"base_dir": Path(base_dir)})
    found += ["map" + line[len("map_path"):] if line.startswith("map_path") else line for line in more]
    if not found:
        return world
    raise WorldConfigError(report(source, "world file", list(dict.fromkeys(found))))


def load_world_map(world: WorldConfig):
    """The world's static map (a :class:`planner.maps.OccupancyMap`), cropped to ``map_crop`` if given."""
    from planner.maps import load_map

    m = load_map(world.map_path)
    if world.map_crop is None:
        return m
    if abs(m.origin[2]) > 1e-12:
        raise WorldConfigError("world.map_crop: only maps with origin yaw 0 can be cropped")
    x0, y0, x1, y1 = world.map_crop
    res = m.resolution_m
    ix0 = max(int(math.floor((x0 - m.origin[0]) / res)), 0)
    iy0 = max(int(math.floor((y0 - m.origin[1]) / res)), 0)
    ix1 = min(int(math.ceil((x1 - m.origin[0]) / res)), m.width)
    iy1 = min(int(math.ceil((y1 - m.origin[1]) / res)), m.height)
    if ix1 - ix0 < 2 or iy1 - iy0 < 2:
        raise WorldConfigError(f"world.map_crop {world.map_crop} does not overlap the map")
    from planner.maps import OccupancyMap

    return OccupancyMap(grid=m.grid[iy0:iy1, ix0:ix1], resolution_m=res,
                        origin=(m.origin[0] + ix0 * res, m.origin[1] + iy0 * res, 0.0), negate=m.negate,
                        occupied_thresh=m.occupied_thresh, free_thresh=m.free_thresh, mode=m.mode)


def check_localization_map(world: WorldConfig, occ_map) -> None:
    """Refuse a world whose map cannot serve its ``localization`` mode.

    Scan matching on a known map needs occupied cells to match against and an axis-aligned map (origin
    yaw 0); a mapping world's map is the simulated world, which must be axis aligned as the built map is.

    Raises
    ------
    WorldConfigError
        Naming the map, the mode and the fix.
    """
    if world.localization.mode != "scan_matching":
        return
    where = f"world.map {world.map_path.name}"
    if abs(occ_map.origin[2]) > 1e-12:
        raise WorldConfigError(f"{where}: origin yaw {occ_map.origin[2]:g} rad; localization.mode scan_matching "
                               "needs an axis-aligned map (origin yaw 0): rotate the map image instead")
    if world.mapping is None and not occ_map.occupied_mask.any():
        raise WorldConfigError(f"{where} has no occupied cell, so localization.mode scan_matching has nothing to "
                               "match against; use mode odometry or ground_truth, or a map with walls")


def load_world(path: str | Path) -> WorldConfig:
    """Read and validate a world YAML file.

    Raises
    ------
    WorldConfigError
        The file is missing, not YAML (or gives a key twice), or has invalid content.
    """
    path = Path(path)
    data = read_yaml_file(path, WorldConfigError, "give the path of a world YAML (see examples/worlds/)")
    cfg = parse_world(data, path.parent, name=path.stem, source=str(path))
    return replace(cfg, source_path=path.resolve())
