"""Localisation of the simulated robot: the pose its navigator receives when it does not get the truth.

:class:`PoseEstimator` is wheel odometry between scans and, in ``scan_matching`` mode, a scan matcher
(:mod:`planner.slam.mapper`) anchoring it at every scan; :class:`nav.navsim.NavSimulation` owns one in
the ``odometry`` and ``scan_matching`` localisation modes (``localization:`` of the world file). The
figures of the estimate against the truth are :func:`nav.metrics.localization_metrics`.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from common.angles import wrap_angle
from nav.world import WorldConfig


class PoseEstimator:
    """The pose the navigator receives in the ``odometry`` and ``scan_matching`` localisation modes.

    Wheel odometry (:class:`sim.odometry.WheelOdometry`, fed the true wheel motion) moves the estimate
    between scans: ``xi = xi_scan * (odom_scan^{-1} * odom_now)``. In ``scan_matching`` mode every scan is
    matched, from that prediction, to the world's map (:class:`planner.slam.mapper.MapLocalizer`) or, in
    a mapping world, to the map built so far (:class:`planner.slam.mapper.HectorSlam`); the matched pose
    becomes the new anchor. In ``odometry`` mode the estimate is dead reckoning alone.

    Parameters
    ----------
    world : WorldConfig
    occ_map : OccupancyMap
        The world's map (the known map, or the extent of the map to build).
    true_start : (x_m, y_m, theta_rad)
        The true start pose; the robot believes ``true_start + localization.initial_pose_error``.
    params : sim.dynamics.RobotParams
        Nominal wheel radius and half track of dead reckoning.
    seed : int
        Seed of the odometry's random slip.

    Attributes
    ----------
    pose : ndarray, shape (3,)
        Current estimate ``[x_m, y_m, theta_rad]`` in the map frame.
    odometry : WheelOdometry
        Dead reckoning in the map frame (it starts at the believed start pose).
    slam : HectorSlam or MapLocalizer or None
        The scan matcher (None in ``odometry`` mode).
    """

    def __init__(self, world: WorldConfig, occ_map, true_start, params, seed: int = 0) -> None:
        from planner.slam.mapper import HectorSlam, LocalizerConfig, MapLocalizer, MapperConfig
        from planner.slam.matcher import MatcherConfig
        from sim.odometry import OdometryConfig, WheelOdometry

        loc = world.localization
        self.mode = loc.mode
        believed = np.asarray(true_start, dtype=float) + np.asarray(loc.initial_pose_error, dtype=float)
        believed[2] = float(wrap_angle(believed[2]))
        o = loc.odometry
        cfg = OdometryConfig.from_robot(params, scale_error_right=o.scale_error_right,
                                        scale_error_left=o.scale_error_left,
                                        slip_noise_m_per_sqrt_m=o.slip_noise_m_per_sqrt_m, ticks_per_rev=o.ticks_per_rev)
        self.odometry = WheelOdometry(cfg, believed, rng=np.random.default_rng([seed, 2]))
        lid = world.lidar
        mount = (lid.mount_x_m, lid.mount_y_m, lid.mount_yaw_rad)
        self.slam = None
        self.mapping = world.mapping is not None
        matcher = MatcherConfig() if loc.max_mean_residual is None else \
            replace(MatcherConfig(), max_mean_residual=loc.max_mean_residual)
        if loc.mode == "scan_matching":
            if self.mapping:
                mc = world.mapping
                self.slam = HectorSlam(MapperConfig(size_m=occ_map.size_m, origin_xy_m=tuple(occ_map.origin[:2]),
                                                    resolution_m=mc.resolution_m, n_levels=mc.n_levels,
                                                    max_range_m=math.inf if mc.max_range_m is None else mc.max_range_m,
                                                    mount_pose=mount, matcher=matcher),
                                       initial_pose=believed, initial_odom_pose=believed)
            else:
                self.slam = MapLocalizer(occ_map, LocalizerConfig(n_levels=loc.n_levels,
                                                                  occupied_threshold=lid.occupied_threshold,
                                                                  mount_pose=mount, matcher=matcher),
                                         initial_pose=believed, initial_odom_pose=believed)
        self._anchor = believed.copy()
        self._odom_anchor = believed.copy()
        self.pose = believed.copy()
        self.scans = 0
        self.lost_scans = 0
        self._lost_scans_to_stop = loc.lost_scans_to_stop
        #: lost matches in a row, and whether the track counts as lost (that many in a row, not yet recovered)
        self.lost_streak = 0
        self.lost = False
        self.match_cpu_s = 0.0

    def advance(self, v_m_s: float, omega_rad_s: float, dt_s: float) -> np.ndarray:
        """Let the wheels roll with the true body speeds over ``dt_s``; returns the new estimate."""
        from planner.slam.mapper import compose, relative

        odom = self.odometry.step(v_m_s, omega_rad_s, dt_s).as_array()
        self.pose = compose(self._anchor, relative(self._odom_anchor, odom))
        return self.pose

    def on_scan(self, scan):
        """Match a :class:`sim.lidar.LaserScan` (``scan_matching`` mode); returns the
        :class:`~planner.slam.mapper.SlamStep`, or None without a matcher."""
        if self.slam is None:
            return None
        odom = self.odometry.pose_array
        t0 = time.thread_time()
        step = self.slam.process_scan(scan, odom)
        if self.scans:  # the first call may also compile the matcher's kernels: not counted in the rate
            self.match_cpu_s += time.thread_time() - t0
        self.scans += 1
        self.lost_scans += int(step.lost)
        self._anchor = np.asarray(step.pose, dtype=float).copy()
        self._odom_anchor = odom
        self.pose = self._anchor.copy()
        return step

    def track(self, step) -> str | None:
        """Follow the track through one match ``step``: ``"lost"`` when it is the
        ``localization.lost_scans_to_stop``-th lost match in a row, ``"recovered"`` at the first good
        match after that, else None."""
        self.lost_streak = self.lost_streak + 1 if step.lost else 0
        if self.lost_streak == self._lost_scans_to_stop:
            self.lost = True
            return "lost"
        if not step.lost and self.lost:
            self.lost = False
            return "recovered"
        return None

    @property
    def scan_match_hz(self) -> float | None:
        """Scans matched per second of thread CPU time, the first scan (kernel compilation) left out
        (None before the second scan)."""
        return (self.scans - 1) / self.match_cpu_s if self.scans > 1 and self.match_cpu_s > 0 else None



__all__ = ["PoseEstimator"]
