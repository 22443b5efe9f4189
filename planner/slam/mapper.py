"""Online Hector SLAM (scan matching + map update) and scan-matching localisation on a known map.

One step of :class:`HectorSlam` (Kohlbrecher et al., SSRR 2011, sections IV.B-IV.C):

1. *Prediction.* The odometry increment since the previous scan,
   ``delta = odom_prev^{-1} * odom_now`` (SE(2) composition), is applied to the last estimate:
   ``xi_pred = xi_prev * delta``. Without odometry the prediction is the last estimate.
2. *Matching.* The scan end points are aligned to the map built so far, coarsest level first, from
   ``xi_pred`` (:class:`~planner.slam.matcher.ScanMatcher`). Level ``k`` sees the end points within
   ``[min_range_m, max_range_m * 2**k]`` (hector_mapping's ``laser_min_dist`` / ``laser_max_dist``,
   scaled with the level's cell so that each level keeps the end points whose range noise is about
   one of its cells or less).
3. *Map update.* When the matched pose has moved more than ``map_update_distance_m`` or turned
   more than ``map_update_angle_rad`` since the last update, the scan is written into every level
   of the :class:`~planner.slam.grid.MultiResolutionGrid` from the matched pose, each level with
   the end points of step 2.

A lost match (too few points on the map, a high residual or a wide covariance) keeps the
prediction as the estimate, skips the map update and is reported in :class:`SlamStep`.

:class:`MapLocalizer` runs steps 1-2 against :func:`~planner.slam.grid.static_match_levels` of a
fixed :class:`~planner.maps.OccupancyMap`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from common.angles import wrap_angle
from planner.maps import OccupancyMap
from planner.slam.grid import MultiResolutionGrid, static_match_levels
from planner.slam.matcher import MatcherConfig, MatchResult, ScanMatcher, scan_to_points


def compose(a, b) -> np.ndarray:
    """SE(2) composition ``a * b`` of poses ``(x_m, y_m, theta_rad)``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], float(wrap_angle(a[2] + b[2]))])


def relative(a, b) -> np.ndarray:
    """The pose of ``b`` in the frame of ``a``: ``a^{-1} * b``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(b[2] - a[2]))])


def _pose3(p, what: str) -> np.ndarray:
    arr = p.as_array() if hasattr(p, "as_array") else np.asarray(p, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be three finite numbers (x_m, y_m, theta_rad), got {p!r}")
    return arr.astype(float)


@dataclass(frozen=True)
class SlamStep:
    """What one scan did.

    Attributes
    ----------
    pose : ndarray, shape (3,)
        Estimated robot pose after the scan ``[x_m, y_m, theta_rad]``.
    predicted_pose : ndarray, shape (3,)
        The odometry prediction the match started from.
    match : MatchResult or None
        None for the first scan of a map (nothing to match against yet).
    map_updated : bool
        The scan was written into the map.
    lost : bool
        The match was not trusted; ``pose`` is the prediction.
    reason : str
        Why it was lost (empty otherwise).
    """

    pose: np.ndarray
    predicted_pose: np.ndarray
    match: MatchResult | None
    map_updated: bool
    lost: bool
    reason: str = ""


@dataclass(frozen=True)
class MapperConfig:
    """Parameters of :class:`HectorSlam` (units in the names).

    Attributes
    ----------
    size_m : (float, float)
        Map extent along x and y [m].
    origin_xy_m : (float, float)
        World position of the map's lower-left corner [m].
    resolution_m : float
        Finest cell edge [m].
    n_levels : int
        Resolution levels (each coarser level doubles the cell edge).
    p_hit, p_miss : float
        Inverse sensor model (hector_mapping's ``update_factor_occupied`` / ``update_factor_free``,
        whose defaults they are).
    log_odds_clamp : float
        Bound of the cell log-odds.
    map_update_distance_m, map_update_angle_rad : float
        Motion since the last map update that triggers the next one (hector_mapping's
        ``map_update_distance_thresh`` / ``map_update_angle_thresh`` defaults).
    mount_pose : (x_m, y_m, yaw_rad)
        Lidar pose in the robot frame.
    min_range_m : float
        End points nearer than this are neither matched nor written into the map (hector_mapping's
        ``laser_min_dist``); the sensor's own ``range_min`` applies as well [m].
    max_range_m : float
        End points farther than this are neither matched against nor written into the *finest* level
        (hector_mapping's ``laser_max_dist``, there one bound for all levels); level ``k``, with cells
        ``2**k`` times larger, takes end points up to ``max_range_m * 2**k`` [m]. Every level thus
        keeps the end points whose range noise is about one of its cells or less (with 6 m and the
        simulated RPLIDAR A1, sigma = 1 % of the range: 6 cm at 6 m for 0.05 m finest cells), and
        far walls, such as the end of a long corridor, still hold the coarse levels. The default
        ``math.inf`` keeps every end point on every level.
    clear_no_return : bool
        Treat a ``+inf`` range (nothing within ``range_max``) as free space up to ``range_max``
        (off by default: glass and black surfaces also give no return).
    matcher : MatcherConfig
        Scan matcher parameters.
    """

    size_m: tuple[float, float] = (40.0, 40.0)
    origin_xy_m: tuple[float, float] = (-20.0, -20.0)
    resolution_m: float = 0.05
    n_levels: int = 3
    p_hit: float = 0.9
    p_miss: float = 0.4
    log_odds_clamp: float = 8.0
    map_update_distance_m: float = 0.4
    map_update_angle_rad: float = 0.9
    mount_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    min_range_m: float = 0.0
    max_range_m: float = math.inf
    clear_no_return: bool = False
    matcher: MatcherConfig = field(default_factory=MatcherConfig)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_range_m) and self.min_range_m >= 0):
            raise ValueError(f"MapperConfig.min_range_m must be a finite number >= 0 [m], got {self.min_range_m!r}")
        if not (self.max_range_m > self.min_range_m):
            raise ValueError(f"MapperConfig.max_range_m must exceed min_range_m ({self.min_range_m} m), got "
                             f"{self.max_range_m!r}; use math.inf to keep every range")
        if len(self.size_m) != 2 or not all(math.isfinite(v) and v > 0 for v in self.size_m):
            raise ValueError(f"size_m must be two positive lengths [m], got {self.size_m!r}")
        if len(self.origin_xy_m) != 2 or not all(math.isfinite(v) for v in self.origin_xy_m):
            raise ValueError(f"origin_xy_m must be two finite numbers [m], got {self.origin_xy_m!r}")
        for name in ("map_update_distance_m", "map_update_angle_rad"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"MapperConfig.{name} must be a finite number >= 0, got {val!r}")
        if len(self.mount_pose) != 3 or not all(math.isfinite(v) for v in self.mount_pose):
            raise ValueError(f"mount_pose must be three finite numbers, got {self.mount_pose!r}")


def _scan_fields(scan):
    return scan.ranges, scan.angles, scan.range_min, scan.range_max


class HectorSlam:
    """Online 2D SLAM: multi-resolution Gauss-Newton scan matching and log-odds map update.

    Parameters
    ----------
    config : MapperConfig, optional
    initial_pose : (x_m, y_m, theta_rad)
        Robot pose in the map frame at the start (when ``initial_odom_pose`` was read, or at the
        first scan when it is not given).
    initial_odom_pose : (x_m, y_m, theta_rad), optional
        Odometry reading at ``initial_pose``: the motion before the first scan is then predicted too.

    Attributes
    ----------
    grid : MultiResolutionGrid
        The map being built.
    pose : ndarray, shape (3,)
        Current estimate.
    """

    def __init__(self, config: MapperConfig | None = None, initial_pose=(0.0, 0.0, 0.0),
                 initial_odom_pose=None) -> None:
        self.config = config or MapperConfig()
        cfg = self.config
        self.grid = MultiResolutionGrid(cfg.size_m, cfg.resolution_m, cfg.origin_xy_m, cfg.n_levels, cfg.p_hit,
                                        cfg.p_miss, cfg.log_odds_clamp)
        self.matcher = ScanMatcher(cfg.matcher)
        self.pose = _pose3(initial_pose, "initial_pose")
        self._odom_prev: np.ndarray | None = (
            None if initial_odom_pose is None else _pose3(initial_odom_pose, "initial_odom_pose"))
        self._last_update_pose: np.ndarray | None = None
        self.scans = 0
        self.map_updates = 0

    def process_scan(self, scan, odom_pose=None) -> SlamStep:
        """:meth:`process` for an object with ``ranges``, ``angles``, ``range_min`` and ``range_max``
        (e.g. ``sim.lidar.LaserScan``)."""
        return self.process(*_scan_fields(scan), odom_pose=odom_pose)

    def process(self, ranges, angles_rad, range_min_m: float, range_max_m: float, odom_pose=None) -> SlamStep:
        """Match one scan, update the estimate and (if it moved enough) the map.

        Parameters
        ----------
        ranges : array (N,)
            Ranges [m], REP-117 (``+inf``: no return, ``-inf``: too close).
        angles_rad : array (N,)
            Beam angles in the sensor frame [rad].
        range_min_m, range_max_m : float
            The sensor's valid interval [m].
        odom_pose : (x_m, y_m, theta_rad), optional
            Odometry pose at the scan time (any odometry frame; only increments are used).
        """
        cfg = self.config
        pts, level_pts = self._level_points(ranges, angles_rad, range_min_m, range_max_m)
        predicted = self.pose.copy()
        if odom_pose is not None:
            odom = _pose3(odom_pose, "odom_pose")
            if self._odom_prev is not None:
                predicted = compose(self.pose, relative(self._odom_prev, odom))
            self._odom_prev = odom
        self.scans += 1
        if self._last_update_pose is None:
            self.pose = predicted
            self._update_map(ranges, angles_rad, range_max_m, level_pts)
            return SlamStep(self.pose.copy(), predicted, None, True, False)
        result = self.matcher.match(self.grid.match_levels(), pts, predicted, level_points=level_pts[::-1])
        if result.lost:
            self.pose = predicted
            return SlamStep(self.pose.copy(), predicted, result, False, True, result.reason)
        self.pose = result.pose.copy()
        moved = relative(self._last_update_pose, self.pose)
        updated = False
        if math.hypot(moved[0], moved[1]) >= cfg.map_update_distance_m or abs(moved[2]) >= cfg.map_update_angle_rad:
            self._update_map(ranges, angles_rad, range_max_m, level_pts)
            updated = True
        return SlamStep(self.pose.copy(), predicted, result, updated, False)

    def _level_points(self, ranges, angles_rad, range_min_m: float, range_max_m: float):
        """End points in the robot frame within the sensor's and the mapper's range limits, and per level
        (finest first) those within that level's ``max_range_m * 2**k``."""
        cfg = self.config
        lo = max(range_min_m, cfg.min_range_m)
        pts = scan_to_points(ranges, angles_rad, lo, range_max_m, cfg.mount_pose)
        r = np.asarray(ranges, dtype=float)
        r = r[np.isfinite(r) & (r >= lo) & (r <= range_max_m)]
        level_pts = [pts if cfg.max_range_m * 2**k >= range_max_m else np.ascontiguousarray(pts[r <= cfg.max_range_m * 2**k])
                     for k in range(cfg.n_levels)]
        return level_pts[0], level_pts

    def _update_map(self, ranges, angles_rad, range_max_m: float, level_pts: list[np.ndarray]) -> None:
        cfg = self.config
        sensor = compose(self.pose, cfg.mount_pose)
        c, s = math.cos(self.pose[2]), math.sin(self.pose[2])
        for k, (grid, pts) in enumerate(zip(self.grid.levels, level_pts, strict=True)):
            ends = np.column_stack([self.pose[0] + c * pts[:, 0] - s * pts[:, 1],
                                    self.pose[1] + s * pts[:, 0] + c * pts[:, 1]])
            hit = np.ones(len(ends), dtype=bool)
            if cfg.clear_no_return:
                reach = min(range_max_m, cfg.max_range_m * 2**k)
                r = np.asarray(ranges, dtype=float)
                a = np.asarray(angles_rad, dtype=float)[np.isposinf(r)] + sensor[2]
                far = np.column_stack([sensor[0] + reach * np.cos(a), sensor[1] + reach * np.sin(a)])
                ends = np.vstack([ends, far])
                hit = np.concatenate([hit, np.zeros(len(far), dtype=bool)])
            grid.update(sensor[:2], ends, hit)
        self._last_update_pose = self.pose.copy()
        self.map_updates += 1

    def occupancy_map(self) -> OccupancyMap:
        """The finest level as an :class:`~planner.maps.OccupancyMap` (-1 unknown, 0 free, 100 occupied)."""
        return self.grid.to_occupancy_map()


@dataclass(frozen=True)
class LocalizerConfig:
    """Parameters of :class:`MapLocalizer`.

    Attributes
    ----------
    n_levels : int
        Matching levels built from the map (level ``k``: spacing ``res * 2**k``); 4 levels of a
        0.05 m map reach 0.4 m, enough for a start 0.3 m / 0.2 rad off.
    occupied_threshold : int
        Map cells with value >= this are obstacles.
    mount_pose : (x_m, y_m, yaw_rad)
        Lidar pose in the robot frame.
    matcher : MatcherConfig
    """

    n_levels: int = 4
    occupied_threshold: int = 50
    mount_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    matcher: MatcherConfig = field(default_factory=MatcherConfig)


class MapLocalizer:
    """Scan-matching localisation on a fixed map (the matcher of :class:`HectorSlam`, no map updates).

    Parameters
    ----------
    occ_map : OccupancyMap
        The known map (origin yaw 0).
    config : LocalizerConfig, optional
    initial_pose : (x_m, y_m, theta_rad)
        Rough start pose in the map frame.
    initial_odom_pose : (x_m, y_m, theta_rad), optional
        Odometry reading at ``initial_pose``.
    """

    def __init__(self, occ_map: OccupancyMap, config: LocalizerConfig | None = None,
                 initial_pose=(0.0, 0.0, 0.0), initial_odom_pose=None) -> None:
        self.config = config or LocalizerConfig()
        self.levels = static_match_levels(occ_map, self.config.n_levels, self.config.occupied_threshold)
        self.matcher = ScanMatcher(self.config.matcher)
        self.pose = _pose3(initial_pose, "initial_pose")
        self._odom_prev: np.ndarray | None = (
            None if initial_odom_pose is None else _pose3(initial_odom_pose, "initial_odom_pose"))
        self.scans = 0

    def process_scan(self, scan, odom_pose=None) -> SlamStep:
        """:meth:`process` for an object with ``ranges``, ``angles``, ``range_min`` and ``range_max``."""
        return self.process(*_scan_fields(scan), odom_pose=odom_pose)

    def process(self, ranges, angles_rad, range_min_m: float, range_max_m: float, odom_pose=None) -> SlamStep:
        """Predict with the odometry increment and match the scan to the map (see :meth:`HectorSlam.process`)."""
        pts = scan_to_points(ranges, angles_rad, range_min_m, range_max_m, self.config.mount_pose)
        predicted = self.pose.copy()
        if odom_pose is not None:
            odom = _pose3(odom_pose, "odom_pose")
            if self._odom_prev is not None:
                predicted = compose(self.pose, relative(self._odom_prev, odom))
            self._odom_prev = odom
        self.scans += 1
        result = self.matcher.match(self.levels, pts, predicted)
        if result.lost:
            self.pose = predicted
            return SlamStep(self.pose.copy(), predicted, result, False, True, result.reason)
        self.pose = result.pose.copy()
        return SlamStep(self.pose.copy(), predicted, result, False, False)


__all__ = ["HectorSlam", "LocalizerConfig", "MapLocalizer", "MapperConfig", "SlamStep", "compose", "relative"]
