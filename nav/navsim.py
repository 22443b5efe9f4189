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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import nav.follower  # noqa: F401  (registers the path follower as the local planner "path")
from common.angles import wrap_angle
from common.jsonsafe import finite_or_none, json_safe_floats
from nav.config import NavigatorConfig
from nav.faults import Brake, Fault, check_state
from nav.localization import PoseEstimator
from nav.metrics import compute_metrics
from nav.mission import MissionRunner
from nav.navigator import Navigator, NavState
from nav.profiles import HoldReference
from nav.simworld import SimulatedWorld
from nav.world import WorldConfig, check_controller_id, check_localization_map, load_world, load_world_map
from planner.interfaces import LocalPlanner
from planner.registry import make_global_planner, make_local_planner
from planner.teb import TebConfig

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

    return costmap.cost_at_point


def world_local_planner(world: WorldConfig, costmap, planner_id: str) -> LocalPlanner:
    """The local planner registered as ``planner_id`` (:data:`planner.registry.LOCAL_PLANNERS`) for
    ``world`` on ``costmap``: TEB with the navigator's limits, the world's ``teb:`` overrides and the
    costmap lookup; the path follower with the navigator's settings; a planner registered elsewhere with
    no parameters. ValueError with a "did you mean" hint for an unknown id."""
    params = {"teb": lambda: {"config": teb_config(world.navigator, dict(world.teb)), "cost_at": _cost_lookup(costmap)},
              "path": lambda: {"cfg": world.navigator}}
    return make_local_planner(planner_id, **params.get(planner_id, dict)())


def _make_controller(controller_id: str, params, control_dt_s: float, gains: dict | None = None,
                     torque_limit_nm: float | None = None):
    """The tracking controller from the registry, designed on ``params``' nominal model and told the
    navigator's control period (its adaptation and super-twisting integrators are Euler-integrated with it)."""
    import controller as ctl

    check_controller_id(controller_id)
    return ctl.make_controller(controller_id, gains=gains, variant="corrected", robot_params=params.nominal_model(),
                               control_dt_s=control_dt_s, torque_limit_nm=torque_limit_nm)


def _json_gains(gains: dict) -> dict:
    """The scalar gains as JSON-safe values (non-finite floats as None: :mod:`common.jsonsafe`)."""
    out = {}
    for k, v in gains.items():
        if isinstance(v, bool | int | str):
            out[str(k)] = v
        elif isinstance(v, float | np.floating):
            out[str(k)] = finite_or_none(v)
    return out


def _make_lidar(occ_map, lidar_cfg):
    from sim.lidar import Lidar

    return Lidar(occ_map, lidar_cfg)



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
    _last_gp_id: int | None = field(default=None, repr=False)
    _last_lp_id: int | None = field(default=None, repr=False)

    def add(self, sim: NavSimulation, ref, torque) -> None:
        """Record the step ``sim`` just made: its state after the step, the reference ``ref``
        ``(q, dq, ddq)`` sampled at the same instant, the applied ``torque``; a global or local plan
        when it changed, the obstacles every 50 steps."""
        self.t_s.append(sim.t_s)  # state after the step, reference sampled at the same instant
        self.state.append(sim.state_vector)
        self.measured.append(sim.measured_state)
        if sim.estimator is not None:
            self.odometry.append(sim.estimator.odometry.pose_array)
        self.ref.append(np.asarray(ref[0], dtype=float).copy())
        self.ref_vel.append(np.asarray(ref[1], dtype=float).copy())
        self.torque.append(np.asarray(torque, dtype=float).copy())
        self.nav_state.append(sim.navigator.state.value)
        self.clearance_m.append(sim.clearance_m())
        gp = sim.navigator.global_path
        if gp is not None and id(gp) != self._last_gp_id:
            self._last_gp_id = id(gp)
            self.global_paths.append((sim.t_s, gp.poses.copy()))
        ref_obj = sim.navigator.reference
        if ref_obj is not None and id(ref_obj) != self._last_lp_id and not isinstance(ref_obj, HoldReference):
            self._last_lp_id = id(ref_obj)
            poses, _ = ref_obj.poses_times()
            self.local_plans.append((sim.t_s, np.asarray(poses)))
        if int(round(sim.t_s / sim.control_dt_s)) % 50 == 0:
            self.obstacles.append((sim.t_s, sim.truth.dynamic.as_dicts()))


def telemetry_sample(t_s: float, x, ref, torque, goal, start_xy, controller_id: str, nav_state: str) -> dict:
    """The telemetry sample (contract names) of the state ``x`` [x_m, y_m, theta_rad, v_mps, omega_radps]
    tracking ``ref`` ``(q, dq, ddq)`` with the commanded ``torque`` [N m] at robot time ``t_s`` [s]; the
    reference heading wrapped, its speed along it, the tracking errors, the distance to ``goal`` and from
    ``start_xy`` (where the goal was set) [m]."""
    q, dq, _ = ref
    th_r = float(wrap_angle(q[2]))  # TEB's sampler gives a continuous (unwrapped) heading
    v_r = float(dq[0] * math.cos(th_r) + dq[1] * math.sin(th_r))
    goal_d = None
    if goal is not None:
        goal_d = float(math.hypot(x[0] - goal[0], x[1] - goal[1]))
    return {
        "schema_version": 1, "t_robot_s": float(t_s),
        "x_m": float(x[0]), "y_m": float(x[1]), "theta_rad": float(x[2]), "v_mps": float(x[3]),
        "omega_radps": float(x[4]),
        "x_r_m": float(q[0]), "y_r_m": float(q[1]), "theta_r_rad": th_r, "v_r_mps": v_r,
        "omega_r_radps": float(dq[2]),
        "e_x_m": float(x[0] - q[0]), "e_y_m": float(x[1] - q[1]),
        "e_theta_rad": float(wrap_angle(x[2] - th_r)), "e_v_mps": float(x[3] - v_r),
        "e_omega_radps": float(x[4] - dq[2]),
        "torque_right_nm": float(torque[0]), "torque_left_nm": float(torque[1]),
        "distance_to_goal_m": goal_d,
        "distance_from_start_m": float(math.hypot(x[0] - start_xy[0], x[1] - start_xy[1])),
        "controller_id": controller_id, "nav_state": nav_state,
    }


class NavSimulation:
    """Simulated robot navigating a world (the API :mod:`robot.node` drives).

    Parameters
    ----------
    world : WorldConfig
    controller_id : str
        ``"abhsmc"`` (default), ``"bhsmc"`` or ``"rbfn_sosmc"``.
    seed : int
        Seed of the lidar range noise and (realistic plant) of the measurement noise (separate streams).
    local_planner : str or None
        Local planner id in :data:`planner.registry.LOCAL_PLANNERS` (``"teb"``, ``"path"``: the path
        follower, which :mod:`nav.follower` registers); ``None`` takes TEB. Beside any local planner but
        the path follower, the path follower is the fallback.
    """

    def __init__(self, world: WorldConfig, controller_id: str = "abhsmc", seed: int = 0,
                 local_planner: str | None = None, record: bool = True):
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
        self._map_revision = 0
        self._static_costs = self.costmap.costs.copy()
        self.truth = SimulatedWorld(self.occupancy_map, world.obstacles, cfg.robot_radius_m,
                                    world.lidar.unknown_is_obstacle)
        self._dynamic = self.truth.dynamic
        self.controller_id = check_controller_id(controller_id)
        self._controller_factory = None  # use_controller_factory
        self._controller = _make_controller(self.controller_id, self.params, self.control_dt_s,
                                            torque_limit_nm=self.controller_torque_limit_nm)
        self._local_kind = local_planner or "teb"
        local = world_local_planner(world, self.costmap, self._local_kind)
        # the fault brake: the nominal input gains, within the robot's actuator limit in every mode
        brake = Brake(self.params.b1, self.params.b2, self.true_params.torque_limit_nm, cfg.fault_brake_rate_per_s)
        self.navigator = Navigator(cfg, self.costmap, make_global_planner("astar", self.costmap, alpha=cfg.astar_alpha),
                                   local, self._controller,
                                   fallback_planner=None if self._local_kind == "path" else
                                   world_local_planner(world, self.costmap, "path"),
                                   brake=brake)
        self.navigator.on_fault = self._on_fault
        # the gain set a fault rolls back to, and how long the current set has driven without a fault
        self._good_gains = self.current_gains()
        self._gains_driven_s = 0.0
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
        self.navigator.reference = None
        self.mission = MissionRunner(self.set_goal, self._event)  # the waypoints above the navigator
        if world.goal is not None:
            self.set_goal(*world.goal)

    # ------------------------------------------------------------------ construction helpers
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
        """The state the navigator and controller receive (a copy): the truth (+ noise in realistic mode)."""
        return self._xm.copy()

    @property
    def estimated_pose(self) -> np.ndarray:
        """The pose the navigator uses ``[x_m, y_m, theta_rad]`` (a copy): the localisation estimate, or the
        (measured) true pose in ``ground_truth`` mode."""
        return self._xm[:3].copy()

    @property
    def localization_lost(self) -> bool:
        """The track is lost (``lost_scans_to_stop`` lost matches in a row, not yet recovered)."""
        return self.estimator is not None and self.estimator.lost

    @property
    def built_map(self):
        """The map built so far (a :class:`planner.maps.OccupancyMap`, -1 unknown / 0 free / 100 occupied) in
        a mapping world, else None. Built on each call; :attr:`map_revision` says when it changed."""
        return self.estimator.slam.occupancy_map() if self.mapping else None

    @property
    def map_revision(self) -> int:
        """How often the built map went to the costmap (a publisher of the map resends it when it changes)."""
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
        self.mission.cancel()  # a running mission ends as cancelled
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

    def use_controller_factory(self, factory) -> None:
        """Make the controllers with ``factory(controller_id, params, control_dt_s, gains, torque_limit_nm)``
        (e.g. the law on a simulated board; None: the registry's), the active one first, with its gains."""
        self._controller_factory = factory
        self._controller = self.navigator.controller = self._new_controller(self.controller_id, self.current_gains())

    def _new_controller(self, controller_id: str, gains: dict | None = None):
        make = self._controller_factory or _make_controller
        return make(controller_id, self.params, self.control_dt_s, gains,
                    torque_limit_nm=self.controller_torque_limit_nm)

    def set_controller(self, controller_id: str) -> None:
        check_controller_id(controller_id)
        new = self._new_controller(controller_id)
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

    def add_obstacle(self, spec: dict) -> str:
        """Add a run-time obstacle (refused, and nothing added, if it would overlap the robot or lies
        outside the map)."""
        oid = self.truth.add_obstacle(spec, self.t_s, self._x[:2])
        self._event("obstacle_added", id=oid, spec=dict(spec))
        return oid

    def move_obstacle(self, obstacle_id, x_m, y_m) -> None:
        """Move an obstacle (refused, and left where it was, if it would overlap the robot there or the
        point is outside the map)."""
        self.truth.move_obstacle(obstacle_id, x_m, y_m, self._x[:2])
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
        """One telemetry sample of now (:func:`telemetry_sample`)."""
        nav = self.navigator
        return telemetry_sample(self.t_s, self._x, self._ref, self._torque, nav.goal, self._goal_start_xy,
                                self.controller_id, nav.state.value)

    # ------------------------------------------------------------------ clearance
    def clearance_m(self, x_m: float | None = None, y_m: float | None = None) -> float:
        """Closest approach [m] of the footprint circle (at the robot, or at ``(x_m, y_m)``) to the static
        map's occupied cells and the active dynamic obstacles; negative = overlap (a collision)."""
        if x_m is None:
            x_m, y_m = float(self._x[0]), float(self._x[1])
        return self.truth.clearance_m(x_m, y_m)

    def _plant_advance(self, x: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """The state one control period after ``x`` under the applied ``torque``: the closed-loop core's hold
        and integration (:meth:`sim.engine.ClosedLoop.advance`, ``substeps`` RK4 steps of paper eqs. 1-2)."""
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
        change = self.estimator.track(step)
        if change == "lost":
            self._event("localization_lost", reason=step.reason, scans=self.estimator.lost_streak,
                        pose=[float(v) for v in step.pose])
            if self.world.localization.stop_when_lost:
                self.navigator.stop(self.t_s, self._xm, f"localization lost: {step.reason} "
                                                        f"({self.estimator.lost_streak} scans in a row)")
        elif change == "recovered":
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

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """Advance one control period (plant at 1 kHz inside)."""
        nav = self.navigator
        goal_xy = None if nav.goal is None else (nav.goal[0], nav.goal[1])
        appeared = self.truth.update(self.t_s, self._x, goal_xy)  # obstacles move; a shared world learns the pose
        for oid in appeared:
            self._event("obstacle_appeared", id=oid)
        if self._k % self._scan_every == 0:
            circles, boxes = self.truth.obstacle_arrays()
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
            bad.detail.update(plant_reset=True, reset_to=json_safe_floats(x_new))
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
            self.rec.add(self, self._ref, torque)
        self.mission.tick(self.t_s, nav.state.value, nav.failure_reason)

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


__all__ = ["NavRecord", "NavResult", "NavSimulation", "run_navigation", "teb_config", "telemetry_sample",
           "world_local_planner"]
