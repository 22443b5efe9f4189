"""The closed navigation loop in simulation: world + lidar + navigator + controller + plant.

:class:`NavSimulation` is the robot-side API the robot process (:mod:`robot.node`) drives:
one :meth:`~NavSimulation.step` advances one control period (10 ms): the dynamic obstacles move and
fire their triggers, the lidar scans at its rate (10 Hz by default) and feeds the costmap, the
navigator re-plans (TEB/local at 10 Hz, A* at its period and when the path is blocked) and the
tracking controller computes the wheel torques, which are held over ten 1 kHz RK4 plant steps.

The plant is the world's ``plant:`` (:class:`sim.world.PlantConfig`). ``mode: paper`` (default) is the
plant of paper eqs. 1-2: no friction, and the navigator and controller get the exact state; its
actuators clip the commanded torques to the robot's 5 N m per wheel (the corrected law is told the
limit), unless ``saturate_torque: false`` asks for the ideal, unlimited actuator.
``mode: realistic`` is the study's realistic mode (:class:`sim.engine.RunSpec`, same plant row, same
noise model): the commanded torques are clipped to the per-wheel limit before the plant (the corrected
law is told that limit and allocates within it, heading first), the plant has viscous + Coulomb wheel
friction, and the state the navigator and controller receive (goal check, planning start, TEB, lidar
projection, control law) is the true state plus white Gaussian noise drawn once per control step
(``noise_std``, seeded by ``seed``). The true state is what the plant integrates and what is recorded
(``NavRecord.state``: metrics, collisions, clearance, telemetry); the measured one is recorded
alongside (``NavRecord.measured``).

Numeric failures do not stop the simulation: the navigator checks the state it receives, its
reference and the controller's torques against its envelope and enters ``fault`` (brake, hold, gains
rolled back to :attr:`NavSimulation.good_gains`); a plant state that is not finite, or off the map, is
reset to the last good pose at rest, and the ``fault`` event says so (``plant_reset``, ``reset_to``).

:func:`run_navigation` runs a world headless, faster than real time, and returns a
:class:`NavResult` with the recorded signals and the metrics of ``abhsmc nav``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from common.angles import wrap_angle
from common.hints import unknown
from nav.config import NavigatorConfig
from nav.follower import PathFollowerPlanner
from nav.navigator import NAV_STATES, Brake, Fault, Navigator, NavState, check_state, json_numbers
from nav.profiles import HoldReference
from nav.world import WorldConfig, check_controller_id, check_localization_map, load_world, load_world_map
from planner.registry import make_global_planner, make_local_planner
from planner.teb import TebConfig
from sim.world import DynamicObstacles

#: position error of the estimate [m] below which the localisation counts as settled (``settle_time_s``)
SETTLED_POSITION_ERROR_M = 0.02

#: local planner ids of the navigation simulation: TEB (:mod:`planner.teb`) or the path follower
LOCAL_PLANNER_IDS = ("teb", "path")

#: navigator states in which the controller drives toward a goal (time in them makes gains trusted)
_DRIVING = frozenset({NavState.PLANNING, NavState.FOLLOWING, NavState.BLOCKED, NavState.REPLANNING,
                      NavState.RECOVERY})


def teb_config(cfg: NavigatorConfig, overrides: dict | None = None) -> TebConfig:
    """The TEB settings of a navigator: its speed, acceleration, obstacle-distance and look-ahead limits,
    then the world's ``teb:`` overrides (:class:`planner.teb.TebConfig` fields)."""
    base = dict(max_vel_x_mps=cfg.max_vel_x_mps, max_vel_x_backwards_mps=cfg.max_vel_x_backwards_mps,
                max_vel_theta_radps=cfg.max_vel_theta_radps, acc_lim_x_mps2=cfg.acc_lim_x_mps2,
                acc_lim_theta_radps2=cfg.acc_lim_theta_radps2, min_obstacle_dist_m=cfg.min_obstacle_dist_m,
                lookahead_dist_m=cfg.lookahead_m)
    return TebConfig.from_mapping({**base, **(overrides or {})})


def _cost_lookup(costmap):
    """``cost_at(x_m, y_m) -> int`` on the live costmap (TEB's feasibility check of its first poses)."""

    def cost_at(x_m: float, y_m: float) -> int:
        return int(costmap.cost_at(x_m, y_m))

    return cost_at


def _make_controller(controller_id: str, params, control_dt_s: float, gains: dict | None = None,
                     torque_limit_nm: float | None = None):
    """The tracking controller from the registry, designed on ``params``' nominal model and told the
    navigator's control period (its adaptation and super-twisting integrators are Euler-integrated with it)."""
    import controller as ctl

    check_controller_id(controller_id)
    return ctl.make_controller(controller_id, gains=gains, variant="corrected", robot_params=params.nominal_model(),
                               control_dt_s=control_dt_s, torque_limit_nm=torque_limit_nm)


def _json_gains(gains: dict) -> dict:
    """Gains as JSON-safe scalars (floats through :func:`nav.navigator.json_numbers`)."""
    out = {}
    for k, v in gains.items():
        if isinstance(v, bool | int | str):
            out[str(k)] = v
        elif isinstance(v, float | np.floating):
            out[str(k)] = json_numbers([v])[0]
    return out


def _make_lidar(occ_map, lidar_cfg):
    from sim.lidar import Lidar

    return Lidar(occ_map, lidar_cfg)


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

    @property
    def scan_match_hz(self) -> float | None:
        """Scans matched per second of thread CPU time, the first scan (kernel compilation) left out
        (None before the second scan)."""
        return (self.scans - 1) / self.match_cpu_s if self.scans > 1 and self.match_cpu_s > 0 else None


@dataclass
class NavRecord:
    """Signals recorded at the control rate (arrays of length K) plus planning snapshots."""

    t_s: list = field(default_factory=list)
    state: list = field(default_factory=list)             # true state (after the step)
    measured: list = field(default_factory=list)          # state the next control step receives
    ref: list = field(default_factory=list)
    ref_vel: list = field(default_factory=list)
    torque: list = field(default_factory=list)
    nav_state: list = field(default_factory=list)
    clearance_m: list = field(default_factory=list)
    global_paths: list = field(default_factory=list)      # (t_s, poses)
    local_plans: list = field(default_factory=list)       # (t_s, poses)
    scan_hits: list = field(default_factory=list)         # (t_s, points (M, 2))
    obstacles: list = field(default_factory=list)         # (t_s, list of dicts)
    events: list = field(default_factory=list)
    odometry: list = field(default_factory=list)          # dead-reckoned pose (localisation modes only)


class NavSimulation:
    """Simulated robot navigating a world (the API :mod:`robot.node` drives).

    Parameters
    ----------
    world : WorldConfig
    controller_id : str
        ``"abhsmc"`` (default), ``"bhsmc"`` or ``"rbfn_sosmc"``.
    seed : int
        Seed of the lidar range noise and (realistic plant) of the measurement noise (separate streams).
    local_planner : {"teb", "path"} or None
        Local planner id (:data:`LOCAL_PLANNER_IDS`); ``None`` takes TEB.
    """

    def __init__(self, world: WorldConfig, controller_id: str = "abhsmc", seed: int = 0,
                 local_planner: str | None = None, record: bool = True):
        from scipy import ndimage

        from planner.costmap import Costmap2D
        from sim.dynamics import RobotParams

        self.world = world
        cfg = world.navigator
        self.cfg = cfg
        self.control_dt_s = cfg.control_period_s
        self._substeps = int(round(cfg.control_period_s / cfg.plant_dt_s))
        self.plant_dt_s = cfg.control_period_s / self._substeps
        self.rng = np.random.default_rng(seed)
        self.occupancy_map = load_world_map(world)
        check_localization_map(world, self.occupancy_map)
        from sim.engine import ClosedLoop, _plant_row

        self.params = RobotParams()  # the controller's nominal model (paper Table 1)
        self.realistic = world.plant.realistic
        self.true_params = world.plant.true_params()
        # the study engine's plant row: friction only in realistic mode (P_REAL)
        self._plant_row = _plant_row(self.true_params, self.realistic)
        # as RunSpec.controller_torque_limit_nm: the corrected law allocates within the known actuator
        # limit (heading priority); the plant clips to it (PlantConfig.saturate_torque, always in realistic
        # mode); only the ideal actuator (saturate_torque: false) has no limit
        self.torque_limit_nm = world.plant.torque_limit
        # the closed-loop core of the study engine: measure, (navigator and controller), hold, saturate, integrate
        self._loop = ClosedLoop(self._plant_row, self.plant_dt_s, self._substeps,
                                actuator_limit_nm=self.torque_limit_nm)
        self.controller_torque_limit_nm = self.torque_limit_nm
        self._noise_std = np.asarray(self.true_params.noise_std, dtype=float) if self.realistic else None
        # own stream, so the lidar noise (self.rng) is the same in both modes
        self._meas_rng = np.random.default_rng([seed, 1]) if self.realistic else None
        sx, sy, sth = world.robot.start
        # the pose the navigator receives, unless it is the true one (ground_truth: None)
        self.estimator = None if world.localization.mode == "ground_truth" else \
            PoseEstimator(world, self.occupancy_map, (sx, sy, sth), self.params, seed)
        self.mapping = world.mapping is not None
        if self.mapping:
            # plan on the map built so far; unknown cells are passable, the lidar obstacle layer keeps it safe
            plan_map, unknown_as = self.estimator.slam.occupancy_map(), "free"
        else:
            plan_map, unknown_as = self.occupancy_map, "lethal"
        self.costmap = Costmap2D(plan_map, robot_radius_m=cfg.robot_radius_m,
                                 inflation_radius_m=max(cfg.inflation_radius_m, cfg.robot_radius_m),
                                 cost_scaling_factor=cfg.cost_scaling_factor, unknown_as=unknown_as)
        self._costmap_refreshed_t_s = 0.0
        self._map_dirty = False
        self._lost = False
        self._lost_streak = 0
        self._map_revision = 0
        self._static_costs = self.costmap.costs.copy()
        # exact clearance to the static map: distance from each cell centre to the nearest occupied cell
        occ = self.occupancy_map.occupied_mask
        if world.lidar.unknown_is_obstacle:  # the world says its unknown cells are solid: they count for contact too
            occ = occ | self.occupancy_map.unknown_mask
        self._static_dist_m = ndimage.distance_transform_edt(~occ, sampling=self.occupancy_map.resolution_m) \
            if occ.any() else np.full(occ.shape, np.inf)
        self.controller_id = check_controller_id(controller_id)
        self._controller = _make_controller(self.controller_id, self.params, self.control_dt_s,
                                            torque_limit_nm=self.controller_torque_limit_nm)
        self._local_kind = local_planner or "teb"
        local = self._make_local_planner(self._local_kind)
        # the fault brake: the nominal input gains, within the robot's actuator limit in every mode
        brake = Brake(self.params.b1, self.params.b2, self.true_params.torque_limit_nm, cfg.fault_brake_rate_per_s)
        self.navigator = Navigator(cfg, self.costmap, make_global_planner("astar", self.costmap, alpha=cfg.astar_alpha),
                                   local, self._controller,
                                   fallback_planner=PathFollowerPlanner(cfg) if self._local_kind == "teb" else None,
                                   brake=brake)
        self.navigator.on_fault = self._on_fault
        # the gain set a fault rolls back to, and how long the current set has driven without a fault
        self._good_gains = self.current_gains()
        self._gains_driven_s = 0.0
        self._dynamic = DynamicObstacles(world.obstacles)
        self.lidar = _make_lidar(self.occupancy_map, world.lidar)
        v0, w0 = world.robot.initial_velocity
        self._x = np.array([sx, sy, sth, v0, w0], dtype=float)
        self._last_good_x = self._x.copy()
        self._xm = self._estimated(self._measure(self._x))
        self.t_s = 0.0
        self._k = 0
        self._scan_every = max(1, int(round(1.0 / (world.lidar.rate_hz * self.control_dt_s))))
        self.last_scan: dict | None = None
        self._torque = np.zeros(2)
        self._ref = (self._x[:3].copy(), np.zeros(3), np.zeros(3))
        self._events: list[dict] = []
        self._goal_start_xy = self._x[:2].copy()
        self._record_on = record
        self.rec = NavRecord()
        self._last_gp_id = None
        self._last_lp_id = None
        self.navigator.reference = None
        if world.goal is not None:
            self.set_goal(*world.goal)

    # ------------------------------------------------------------------ construction helpers
    def _make_local_planner(self, kind: str):
        """The local planner ``kind`` (one of :data:`LOCAL_PLANNER_IDS`) on this world's costmap."""
        if kind == "teb":
            return make_local_planner("teb", config=teb_config(self.cfg, dict(self.world.teb)),
                                      cost_at=_cost_lookup(self.costmap))
        if kind == "path":
            return PathFollowerPlanner(self.cfg)
        raise ValueError(unknown("local planner", kind, LOCAL_PLANNER_IDS))

    @classmethod
    def from_file(cls, path, **kwargs) -> NavSimulation:
        world = load_world(path)
        kwargs.setdefault("controller_id", world.controller)
        return cls(world, **kwargs)

    # ------------------------------------------------------------------ properties of the contract
    @property
    def state_vector(self) -> np.ndarray:
        """Plant state ``[x_m, y_m, theta_rad, v_mps, omega_radps]`` (a copy)."""
        return self._x.copy()

    @property
    def measured_state(self) -> np.ndarray:
        """The state the navigator and controller receive (a copy): the true state plus measurement
        noise in realistic mode, the true state in paper mode."""
        return self._xm.copy()

    @property
    def estimated_pose(self) -> np.ndarray:
        """The pose the navigator uses ``[x_m, y_m, theta_rad]`` (a copy): the localisation estimate, or the
        (measured) true pose in ``ground_truth`` mode."""
        return self._xm[:3].copy()

    @property
    def localization_lost(self) -> bool:
        """The track is lost (``lost_scans_to_stop`` lost matches in a row, not yet recovered)."""
        return self._lost

    @property
    def built_map(self):
        """The map built so far (a :class:`planner.maps.OccupancyMap`, -1 unknown / 0 free / 100 occupied) in
        a mapping world, else None. Built on each call; :attr:`map_revision` says when it changed."""
        return self.estimator.slam.occupancy_map() if self.mapping else None

    @property
    def map_revision(self) -> int:
        """How many times the built map has been handed to the planning costmap (at most once per
        ``mapping.costmap_period_s``): a publisher of the map sends it again when this changes."""
        return self._map_revision

    @property
    def global_path(self) -> np.ndarray | None:
        """The global plan's poses ``(N, 3)`` of ``[x_m, y_m, theta_rad]`` (a copy), or None."""
        return None if self.navigator.global_path is None else self.navigator.global_path.poses.copy()

    @property
    def local_plan(self) -> tuple[np.ndarray, np.ndarray] | None:
        return self.navigator.local_plan

    @property
    def local_planner_kind(self) -> str:
        return self._local_kind

    def obstacles(self) -> list[dict]:
        """Current (active) dynamic obstacles, each with its ``id``."""
        return self._dynamic.as_dicts()

    # ------------------------------------------------------------------ commands
    def set_goal(self, x_m, y_m, theta_rad=None) -> None:
        """Plan to a goal now; raises ``planner.errors.*`` (e.g. GoalOccupied) or ``ValueError``."""
        self.navigator.set_goal(self.t_s, self._xm, x_m, y_m, theta_rad)
        self._goal_start_xy = self._x[:2].copy()  # distance_from_start_m counts from here
        # the controller keeps its adaptive state (RBF weights) across goals: that is what it learned

    def cancel(self) -> None:
        self.navigator.cancel(self.t_s, self._xm)

    def set_gains(self, gains: dict) -> None:
        """Apply new controller gains atomically between control steps.

        Missing gains keep their current values; invalid gains raise ``controller.GainError`` (a
        ``ValueError`` naming the gain and the condition) and leave the controller unchanged. The
        adaptive state (RBF weights) is kept.
        """
        if not isinstance(gains, dict):
            raise ValueError(f"gains must be a mapping of gain name -> value, got {type(gains).__name__}")
        merged = {**self.current_gains(), **gains}
        self._controller.set_gains(merged)
        self._gains_driven_s = 0.0  # not trusted until they have driven fault_gains_trust_s
        self._event("gains", gains=self.current_gains())
        self.navigator.clear_fault(self.t_s, self._xm, "new_gains")

    def current_gains(self) -> dict:
        """The controller's gains as a plain dict (names as in :mod:`controller.gains`)."""
        return dict(self._controller.gains.to_dict())

    def set_controller(self, controller_id: str) -> None:
        check_controller_id(controller_id)
        new = _make_controller(controller_id, self.params, self.control_dt_s,
                               torque_limit_nm=self.controller_torque_limit_nm)
        self.controller_id = controller_id
        self._controller = new
        self.navigator.controller = new
        self._good_gains = self.current_gains()  # the new controller's own set
        self._gains_driven_s = 0.0
        self._event("controller", controller_id=controller_id)
        self.navigator.clear_fault(self.t_s, self._xm, "new_controller")

    @property
    def good_gains(self) -> dict:
        """The gain set a fault rolls back to: the last one that drove the robot for
        ``fault_gains_trust_s`` without a fault (at the start: the controller's initial set)."""
        return dict(self._good_gains)

    def fault(self, reason: str, message: str, **detail) -> None:
        """Put the robot into ``fault`` from outside (e.g. the robot process after a failed step):
        brake, hold, roll the gains back; ``detail`` must be JSON-safe."""
        self.navigator.fault(self.t_s, self._xm, Fault(reason, message, **detail))

    def _on_fault(self, fault: Fault) -> dict:
        """Roll the controller's gains back to :attr:`good_gains` (the adaptive state was reset by the
        navigator); the returned detail goes into the ``fault`` event."""
        current = self.current_gains()
        good = self._good_gains
        rolled = current != good
        if rolled:
            self._controller.set_gains(dict(good))
            self._event("gains", gains=self.current_gains())
        self._gains_driven_s = 0.0
        return {"controller_id": self.controller_id, "controller_reset": True, "gains_rolled_back": rolled,
                "gains": _json_gains(self.current_gains()),
                "faulty_gains": {k: v for k, v in _json_gains(current).items() if good.get(k) != current[k]}}

    def _refuse_on_robot(self, obstacle_id: str, verb: str, at: tuple[float, float] | None = None) -> None:
        """Raise ValueError if the obstacle (at ``at`` if given) would overlap the robot's footprint: a
        simulated obstacle dropped onto the robot is a collision nobody could avoid, not a test of the stack."""
        x, y = float(self._x[0]), float(self._x[1])
        gap = self._dynamic.distance_of(obstacle_id, x, y, at=at) - self.cfg.robot_radius_m
        if gap < 0:
            raise ValueError(f"cannot {verb} obstacle '{obstacle_id}' there: it would overlap the robot at "
                             f"({x:.2f}, {y:.2f}) m by {-gap:.2f} m (footprint radius {self.cfg.robot_radius_m:.2f} m); "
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

    def add_obstacle(self, spec: dict) -> str:
        """Add a run-time obstacle (refused, and nothing added, if it would overlap the robot or lies
        outside the map)."""
        oid = self._dynamic.add(spec, t_s=self.t_s)
        try:
            o = next(o for o in self._dynamic.as_dicts(include_inactive=True) if o["id"] == oid)
            self._refuse_off_map(oid, "drop", o["x_m"], o["y_m"])
            self._refuse_on_robot(oid, "drop")
        except ValueError:
            self._dynamic.remove(oid)
            raise
        self._event("obstacle_added", id=oid, spec=dict(spec))
        return oid

    def move_obstacle(self, obstacle_id, x_m, y_m) -> None:
        """Move an obstacle (refused, and left where it was, if it would overlap the robot there or the
        point is outside the map)."""
        if obstacle_id in self._dynamic:  # an unknown id is refused by the move itself, with its hint
            self._refuse_off_map(obstacle_id, "move", x_m, y_m)
        self._refuse_on_robot(obstacle_id, "move", at=(x_m, y_m))
        self._dynamic.move(obstacle_id, x_m, y_m)
        self._event("obstacle_moved", id=obstacle_id, x_m=float(x_m), y_m=float(y_m))

    def remove_obstacle(self, obstacle_id) -> None:
        self._dynamic.remove(obstacle_id)
        self._event("obstacle_removed", id=obstacle_id)

    # ------------------------------------------------------------------ events / status
    def _event(self, kind: str, **detail) -> None:
        self._events.append({"t_s": self.t_s, "kind": kind, "detail": detail})

    def drain_events(self) -> list[dict]:
        ev = self.navigator.drain_events() + self._events
        self._events = []
        ev.sort(key=lambda e: e["t_s"])
        return ev

    def status(self) -> dict:
        nav = self.navigator
        return {"nav_state": nav.state.value, "goal": None if nav.goal is None else list(nav.goal),
                "failure_reason": nav.failure_reason, "controller_id": self.controller_id}

    def telemetry(self) -> dict:
        x = self._x
        q, dq, _ = self._ref
        th_r = float(wrap_angle(q[2]))  # TEB's sampler gives a continuous (unwrapped) heading
        v_r = float(dq[0] * math.cos(th_r) + dq[1] * math.sin(th_r))
        nav = self.navigator
        goal_d = None
        if nav.goal is not None:
            goal_d = float(math.hypot(x[0] - nav.goal[0], x[1] - nav.goal[1]))
        return {
            "schema_version": 1, "t_robot_s": float(self.t_s),
            "x_m": float(x[0]), "y_m": float(x[1]), "theta_rad": float(x[2]), "v_mps": float(x[3]),
            "omega_radps": float(x[4]),
            "x_r_m": float(q[0]), "y_r_m": float(q[1]), "theta_r_rad": th_r, "v_r_mps": v_r,
            "omega_r_radps": float(dq[2]),
            "e_x_m": float(x[0] - q[0]), "e_y_m": float(x[1] - q[1]),
            "e_theta_rad": float(wrap_angle(x[2] - th_r)), "e_v_mps": float(x[3] - v_r),
            "e_omega_radps": float(x[4] - dq[2]),
            "torque_right_nm": float(self._torque[0]), "torque_left_nm": float(self._torque[1]),
            "distance_to_goal_m": goal_d,
            "distance_from_start_m": float(math.hypot(x[0] - self._goal_start_xy[0], x[1] - self._goal_start_xy[1])),
            "controller_id": self.controller_id, "nav_state": nav.state.value,
        }

    # ------------------------------------------------------------------ clearance
    def clearance_m(self, x_m: float | None = None, y_m: float | None = None) -> float:
        """Closest approach [m] of the footprint circle to the static map's occupied cells (cell squares)
        and to the active dynamic obstacles; negative = overlap (a collision)."""
        if x_m is None:
            x_m, y_m = float(self._x[0]), float(self._x[1])
        m = self.occupancy_map
        ix, iy = m.world_to_cell(x_m, y_m)
        if m.in_bounds(ix, iy):
            # distance between cell centres, minus half a cell for the occupied square's extent
            d_static = float(self._static_dist_m[int(iy), int(ix)]) - 0.5 * m.resolution_m
        else:
            d_static = 0.0
        d_dyn = float(self._dynamic.signed_distance(np.array([x_m]), np.array([y_m]))[0])
        return min(d_static, d_dyn) - self.cfg.robot_radius_m

    def _plant_advance(self, x: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """The state one control period after ``x`` under the applied ``torque`` (clipped by the core's
        :meth:`sim.engine.ClosedLoop.saturate` in :meth:`step` unless the actuator is ideal): the closed-loop core's hold, saturate,
        integrate (:meth:`sim.engine.ClosedLoop.advance`, held over ``substeps`` RK4 steps of the plant,
        paper eqs. 1-2)."""
        return self._loop.advance(np.array(x, dtype=float), torque, self.t_s)

    def _measure(self, x: np.ndarray) -> np.ndarray:
        """The fed-back state: ``x`` itself (paper mode) or ``x`` plus one draw of the study's white
        measurement noise, ``N(0, noise_std)`` per component (:meth:`sim.engine.RunSpec.measurement_noise`)."""
        if self._meas_rng is None:
            return x
        return self._loop.measure(x, self._meas_rng.standard_normal(5) * self._noise_std)

    def _estimated(self, xm: np.ndarray) -> np.ndarray:
        """``xm`` with its pose replaced by the localisation estimate (``xm`` itself in ground_truth mode)."""
        if self.estimator is None:
            return xm
        out = np.array(xm, dtype=float)
        out[:3] = self.estimator.pose
        return out

    def _on_slam_step(self, step) -> None:
        """React to one match: a lost track stops the robot; a grown map refreshes the planning costmap."""
        if step is None:
            return
        loc = self.world.localization
        self._lost_streak = self._lost_streak + 1 if step.lost else 0
        if self._lost_streak == loc.lost_scans_to_stop:
            self._lost = True
            self._event("localization_lost", reason=step.reason, scans=self._lost_streak,
                        pose=[float(v) for v in step.pose])
            if loc.stop_when_lost:
                self.navigator.stop(self.t_s, self._xm, f"localization lost: {step.reason} "
                                                        f"({self._lost_streak} scans in a row)")
        elif not step.lost and self._lost:
            self._lost = False
            self._event("localization_recovered", pose=[float(v) for v in step.pose])
        if self.mapping and step.map_updated:
            self._map_dirty = True
        if self._map_dirty and self.t_s - self._costmap_refreshed_t_s >= self.world.mapping.costmap_period_s:
            self.refresh_costmap()

    def refresh_costmap(self) -> None:
        """Hand the map built so far to the planning costmap (mapping worlds; the obstacle layer stays)."""
        if not self.mapping:
            return
        self.costmap.set_static_map(self.estimator.slam.occupancy_map())
        self._costmap_refreshed_t_s = self.t_s
        self._map_dirty = False
        self._map_revision += 1

    def _obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        circles, boxes = [], []
        for o in self._dynamic.as_dicts():
            if o["shape"] == "circle":
                circles.append((o["x_m"], o["y_m"], o["radius_m"]))
            else:
                boxes.append((o["x_m"], o["y_m"], o["width_m"], o["height_m"], o["yaw_rad"]))
        return np.array(circles, dtype=float).reshape(-1, 3), np.array(boxes, dtype=float).reshape(-1, 5)

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """Advance one control period (plant at 1 kHz inside)."""
        nav = self.navigator
        goal_xy = None if nav.goal is None else (nav.goal[0], nav.goal[1])
        appeared = self._dynamic.update(self.t_s, (float(self._x[0]), float(self._x[1])), goal_xy)
        for oid in appeared:
            self._event("obstacle_appeared", id=oid)
        if self._k % self._scan_every == 0:
            circles, boxes = self._obstacle_arrays()
            scan_obj = self.lidar.scan(self._x[:3], circles, boxes, rng=self.rng, stamp_s=self.t_s)
            scan = scan_obj.to_dict()
            if self.estimator is not None:
                step = self.estimator.on_scan(scan_obj)
                self._xm = self._estimated(self._xm)
                self._on_slam_step(step)
            if self._xm is not self._x:
                # the rays are cast from the true pose; the robot projects them from the pose it measures
                scan["pose"] = [float(v) for v in self.lidar.sensor_pose(self._xm[:3])]
            self.last_scan = scan
            nav.on_scan(scan)
            if self._record_on:
                self.rec.scan_hits.append((self.t_s, nav.obstacle_points.copy()))
        # the navigator checks the state it gets, its reference and the torques (fault: brake law instead)
        torque, ref = nav.control(self.t_s, self._xm)
        self._torque = torque
        torque = self._loop.saturate(torque)  # the actuators (the realistic plant row clips the same way again)
        x_prev = self._x
        x_new = self._plant_advance(self._x, torque)
        # too fast but finite and on the map is left to the navigator (the brake of the fault state slows it)
        bad = check_state(self.cfg, x_new, nav.map_bounds(), what="plant_state", speeds=False)
        if bad is not None:
            # a non-finite plant state (or one off the map) cannot be braked: back to the last good pose, at rest
            x_new = self._last_good_x.copy()
            x_new[3:] = 0.0
            bad.detail.update(plant_reset=True, reset_to=json_numbers(x_new))
            self._x = x_new
            x_prev = x_new
            nav.fault(self.t_s, x_new, bad)  # holds the pose it was put back to
        else:
            self._x = x_new
            self._last_good_x = x_new.copy()
        if self.estimator is not None:  # the wheels roll with the true motion (mean speeds of the period)
            self.estimator.advance(0.5 * (x_prev[3] + self._x[3]), 0.5 * (x_prev[4] + self._x[4]), self.control_dt_s)
        if nav.state in _DRIVING and bad is None:
            self._gains_driven_s += self.control_dt_s
            if self._gains_driven_s >= self.cfg.fault_gains_trust_s:
                self._good_gains = self.current_gains()
        self._xm = self._estimated(self._measure(self._x))  # what the next control step will see
        self._k += 1
        self.t_s = self._k * self.control_dt_s
        # the reference at the new time, so that state, reference and t_s always belong together
        # (telemetry errors e = x - x_r and the recorded tracking errors compare like with like)
        ref_obj = nav.reference
        self._ref = ref_obj.sample(self.t_s - nav.ref_t0) if ref_obj is not None else ref
        if self._record_on:
            self._record(self._ref, torque)

    def _record(self, ref, torque) -> None:
        r = self.rec
        r.t_s.append(self.t_s)  # state after the step, reference sampled at the same instant
        r.state.append(self._x.copy())
        r.measured.append(self._xm.copy())
        if self.estimator is not None:
            r.odometry.append(self.estimator.odometry.pose_array)
        r.ref.append(np.asarray(ref[0], dtype=float).copy())
        r.ref_vel.append(np.asarray(ref[1], dtype=float).copy())
        r.torque.append(np.asarray(torque, dtype=float).copy())
        r.nav_state.append(self.navigator.state.value)
        r.clearance_m.append(self.clearance_m())
        gp = self.navigator.global_path
        if gp is not None and id(gp) != self._last_gp_id:
            self._last_gp_id = id(gp)
            r.global_paths.append((self.t_s, gp.poses.copy()))
        ref_obj = self.navigator.reference
        if ref_obj is not None and id(ref_obj) != self._last_lp_id and not isinstance(ref_obj, HoldReference):
            self._last_lp_id = id(ref_obj)
            poses, _ = ref_obj.poses_times()
            r.local_plans.append((self.t_s, np.asarray(poses)))
        if self._k % 50 == 0:
            r.obstacles.append((self.t_s, self._dynamic.as_dicts()))

    def run_until_done(self, max_time_s: float, progress=None) -> None:
        """Step until the goal is reached, navigation failed, or ``max_time_s`` of simulated time."""
        n = int(round(max_time_s / self.control_dt_s))
        for _ in range(n):
            self.step()
            if progress is not None:
                progress.update(1)
            if self.navigator.state in (NavState.GOAL_REACHED, NavState.FAILED, NavState.IDLE, NavState.FAULT):
                break


# ------------------------------------------------------------------------------------------ results


@dataclass
class NavResult:
    """A finished headless run: recorded signals, metrics and the objects needed for the figure."""

    world: WorldConfig
    metrics: dict[str, Any]
    record: NavRecord
    sim: NavSimulation

    def arrays(self) -> dict[str, np.ndarray]:
        r = self.record
        return {"t_s": np.asarray(r.t_s), "state": np.asarray(r.state).reshape(-1, 5),
                "ref": np.asarray(r.ref).reshape(-1, 3), "torque": np.asarray(r.torque).reshape(-1, 2),
                "clearance_m": np.asarray(r.clearance_m)}


def compute_metrics(sim: NavSimulation, timed_out: bool) -> dict[str, Any]:
    """The ``abhsmc nav`` metrics from a simulation's record (see the module docstring of nav)."""
    r = sim.rec
    nav = sim.navigator
    t = np.asarray(r.t_s)
    xs = np.asarray(r.state).reshape(-1, 5)
    refs = np.asarray(r.ref).reshape(-1, 3)
    states = np.asarray(r.nav_state)
    clear = np.asarray(r.clearance_m)
    reached = nav.state is NavState.GOAL_REACHED
    goal = nav.goal
    m: dict[str, Any] = {"world": sim.world.name, "controller_id": sim.controller_id,
                         "local_planner": sim.local_planner_kind, "plant_mode": sim.world.plant.mode,
                         "reached_goal": bool(reached)}
    first_reached = np.flatnonzero(states == "goal_reached")
    m["time_to_goal_s"] = float(t[first_reached[0]]) if len(first_reached) else None
    if goal is not None and len(xs):
        m["final_goal_distance_m"] = float(math.hypot(xs[-1, 0] - goal[0], xs[-1, 1] - goal[1]))
        m["final_heading_error_rad"] = float(wrap_angle(xs[-1, 2] - goal[2])) if goal[2] is not None else None
        # overshoot: how far the robot ever went past the goal along the final approach direction
        d_goal = np.hypot(xs[:, 0] - goal[0], xs[:, 1] - goal[1])
        m["min_goal_distance_m"] = float(d_goal.min())
        # overshoot: how far the robot went past the goal along its final approach direction (the
        # direction from where it first came within 0.5 m of the goal to the goal)
        near = np.flatnonzero(d_goal <= 0.5)
        if len(near):
            p0 = xs[near[0], :2]
            u = np.array([goal[0], goal[1]]) - p0
            u = u / max(float(np.hypot(*u)), 1e-9)
            along = (xs[near[0]:, :2] - np.array([goal[0], goal[1]])) @ u
            m["overshoot_m"] = float(max(0.0, along.max()))
        else:
            m["overshoot_m"] = None
    else:
        m["final_goal_distance_m"] = None
        m["final_heading_error_rad"] = None
    m["goal"] = None if goal is None else list(goal)
    # null when nothing was ever within reach (an obstacle-free map: the distance field is inf, not JSON)
    m["min_clearance_m"] = float(clear.min()) if len(clear) and np.isfinite(clear.min()) else None
    contact = clear < 0.0
    m["collisions"] = int(np.sum(contact[1:] & ~contact[:-1]) + (1 if len(contact) and contact[0] else 0))
    m["path_length_m"] = float(np.sum(np.hypot(*np.diff(xs[:, :2], axis=0).T))) if len(xs) > 1 else 0.0
    moving = np.isin(states, ("following", "blocked", "replanning", "recovery", "planning"))
    if moving.any():
        e = xs[moving, :3] - refs[moving]
        e[:, 2] = wrap_angle(e[:, 2])
        m["max_tracking_error_x_m"] = float(np.max(np.abs(e[:, 0])))
        m["max_tracking_error_y_m"] = float(np.max(np.abs(e[:, 1])))
        m["max_tracking_error_theta_rad"] = float(np.max(np.abs(e[:, 2])))
        m["rms_tracking_error_position_m"] = float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))
        p95 = np.percentile(np.abs(e), 95, axis=0)
        m["p95_tracking_error_x_m"] = float(p95[0])
        m["p95_tracking_error_y_m"] = float(p95[1])
        m["p95_tracking_error_theta_rad"] = float(p95[2])
        m["time_of_max_tracking_error_theta_s"] = float(t[moving][int(np.argmax(np.abs(e[:, 2])))])
    else:
        m["max_tracking_error_x_m"] = m["max_tracking_error_y_m"] = m["max_tracking_error_theta_rad"] = None
    m["replans"] = int(nav.replans)
    m["recoveries"] = int(nav.recoveries)
    m["path_blocked_events"] = [e["kind"] for e in r.events].count("path_blocked")
    m["local_plan_fallbacks"] = int(nav.fallbacks)
    m["failure_reason"] = nav.failure_reason if not reached else None
    if not reached and m["failure_reason"] is None:
        m["failure_reason"] = "timeout" if timed_out else nav.state.value
    m["final_speed_mps"] = float(xs[-1, 3]) if len(xs) else None
    m["sim_time_s"] = float(sim.t_s)
    m["max_speed_mps"] = float(np.max(np.abs(xs[:, 3]))) if len(xs) else None
    kinds = [e["kind"] for e in r.events]
    m["obstacles_appeared"] = kinds.count("obstacle_appeared")
    if sim.estimator is not None:
        m.update(localization_metrics(sim))
    return m


def localization_metrics(sim: NavSimulation) -> dict[str, Any]:
    """Figures of the estimated pose against the true one (localisation modes): ``ate_rms_m``,
    ``ate_max_m``, ``odometry_ate_rms_m`` (dead reckoning over the same drive), ``final_pose_error_m``,
    ``final_heading_error_estimate_rad``, ``settle_time_s`` (from when the position error stays within
    :data:`SETTLED_POSITION_ERROR_M`; None if it never does), ``first_within_2cm_s``,
    ``max_error_after_3s_m``, ``rms_error_after_3s_m``, ``start_pose_error_m``, ``start_heading_error_rad``
    (the error the robot started with, from ``localization.initial_pose_error``), ``scans``,
    ``lost_scans``, ``scan_match_hz`` (None without matching)."""
    from planner.slam.metrics import trajectory_errors

    r = sim.rec
    est = sim.estimator
    xs = np.asarray(r.state).reshape(-1, 5)
    xm = np.asarray(r.measured).reshape(-1, 5)
    od = np.asarray(r.odometry).reshape(-1, 3)
    m: dict[str, Any] = {"localization_mode": est.mode}
    if len(xs):
        te = trajectory_errors(xs[:, :2], xm[:, :2])
        m["ate_rms_m"], m["ate_max_m"] = te["ate_rms_m"], te["ate_max_m"]
        m["odometry_ate_rms_m"] = trajectory_errors(xs[:, :2], od[:, :2])["ate_rms_m"]
        m["final_pose_error_m"] = float(math.hypot(*(xm[-1, :2] - xs[-1, :2])))
        m["final_heading_error_estimate_rad"] = float(abs(wrap_angle(xm[-1, 2] - xs[-1, 2])))
        # settling: the first instant from which the position error stays within 2 cm
        err = np.hypot(*(xm[:, :2] - xs[:, :2]).T)
        above = np.flatnonzero(err > SETTLED_POSITION_ERROR_M)
        t = np.asarray(r.t_s)
        if not len(above):
            m["settle_time_s"] = 0.0
        elif above[-1] + 1 < len(err):
            m["settle_time_s"] = float(t[above[-1] + 1])
        else:
            m["settle_time_s"] = None
        within = np.flatnonzero(err <= SETTLED_POSITION_ERROR_M)
        m["first_within_2cm_s"] = float(t[within[0]]) if len(within) else None
        late = t >= t[0] + 3.0
        m["max_error_after_3s_m"] = float(err[late].max()) if late.any() else None
        m["rms_error_after_3s_m"] = float(np.sqrt(np.mean(err[late] ** 2))) if late.any() else None
    else:
        m["ate_rms_m"] = m["ate_max_m"] = m["odometry_ate_rms_m"] = None
        m["final_pose_error_m"] = m["final_heading_error_estimate_rad"] = None
        m["settle_time_s"] = m["first_within_2cm_s"] = None
        m["max_error_after_3s_m"] = m["rms_error_after_3s_m"] = None
    m["start_pose_error_m"] = float(math.hypot(*sim.world.localization.initial_pose_error[:2]))
    m["start_heading_error_rad"] = float(abs(sim.world.localization.initial_pose_error[2]))
    m["scans"] = int(est.scans)
    m["lost_scans"] = int(est.lost_scans)
    hz = est.scan_match_hz
    m["scan_match_hz"] = None if hz is None else float(hz)
    return m


def run_navigation(world: WorldConfig | str | Path, goal=None, max_time_s: float | None = None,
                   controller_id: str | None = None, seed: int = 0, local_planner: str | None = None,
                   progress: bool = False) -> NavResult:
    """Run a world headless until the goal is reached, navigation fails, or the time limit.

    Parameters
    ----------
    world : WorldConfig or path of a world YAML
    goal : (x_m, y_m) or (x_m, y_m, theta_rad), optional
        Overrides the world's goal.
    max_time_s : float, optional
        Simulated-time limit [s] (default: the world's ``max_time_s``).
    """
    if not isinstance(world, WorldConfig):
        world = load_world(world)
    if goal is not None:
        g = list(goal)
        world = world.with_goal(g[0], g[1], g[2] if len(g) > 2 else None)
    if world.goal is None:
        raise ValueError("no goal: give one in the world file ('goal: [x, y, theta]') or as an argument")
    cid = controller_id or world.controller
    sim = NavSimulation(world, controller_id=cid, seed=seed, local_planner=local_planner)
    c0 = sim.clearance_m()
    if c0 < 0.0:  # a run that starts in contact would count a collision it never made and may "reach" the goal
        x0, y0 = world.robot.start[:2]
        raise ValueError(f"robot.start ({x0:.3f} m, {y0:.3f} m): the {sim.cfg.robot_radius_m:g} m footprint overlaps "
                         f"an obstacle or occupied map cell by {-c0:.3f} m; start the robot in free space")
    limit = float(max_time_s if max_time_s is not None else world.max_time_s)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=int(round(limit / sim.control_dt_s)), unit="step", desc=f"nav {world.name}",
                   leave=False, mininterval=0.5)
    try:
        sim.run_until_done(limit, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    sim.rec.events.extend(sim.drain_events())
    timed_out = sim.navigator.state not in (NavState.GOAL_REACHED, NavState.FAILED)
    return NavResult(world=world, metrics=compute_metrics(sim, timed_out), record=sim.rec, sim=sim)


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
    clear = np.asarray(sim.rec.clearance_m)
    m["min_clearance_m"] = float(clear.min()) if len(clear) and np.isfinite(clear.min()) else None
    contact = clear < 0.0
    m["collisions"] = int(np.sum(contact[1:] & ~contact[:-1]) + (1 if len(contact) and contact[0] else 0))
    xs = np.asarray(sim.rec.state).reshape(-1, 5)
    m["path_length_m"] = float(np.sum(np.hypot(*np.diff(xs[:, :2], axis=0).T))) if len(xs) > 1 else 0.0
    m["sim_time_s"] = float(sim.t_s)
    m["replans"] = int(sim.navigator.replans)
    return MappingResult(world=world, route=route, built_map=built, metrics=m, record=sim.rec, sim=sim)


__all__ = ["LOCAL_PLANNER_IDS", "NAV_STATES", "MappingResult", "NavResult", "NavSimulation", "PoseEstimator",
           "check_route", "compute_metrics", "localization_metrics", "parse_route", "run_mapping", "run_navigation",
           "teb_config"]
