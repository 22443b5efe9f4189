"""Bridge from the study's descriptions (scenario files, study grid, Monte Carlo draws) to the engine.

This is the only module of :mod:`study` that knows the engine's :class:`sim.engine.RunSpec`
fields; everything else speaks in trajectories, parameter overrides and labels.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from controller.gains import max_control_period_s, sampled_conditions
from sim.dynamics import RobotParams
from sim.trajectories import LineTrajectory, SineTrajectory, WaypointSplineTrajectory
from study.scenario import ScenarioConfig, ScenarioError, check_dataclass_overrides

#: control period [s] of each plant mode when a file/grid does not say (1 kHz ideal, 100 Hz realistic)
DEFAULT_CONTROL_DT_S = {"paper": 0.001, "realistic": 0.01}


def default_control_dt_s(mode: str) -> float:
    """Default control period [s] of a plant mode."""
    return DEFAULT_CONTROL_DT_S[mode]


def make_trajectory(kind: str, waypoints_m=None, speed_mps: float | None = None):
    """The paper's line q_r1 / sinusoid q_r2 (§6.1), or a waypoint spline."""
    if kind == "line":
        return LineTrajectory()
    if kind == "sine":
        return SineTrajectory()
    if kind == "waypoints":
        return WaypointSplineTrajectory(np.asarray(waypoints_m, dtype=float), speed_m_s=speed_mps or 0.3)
    raise ValueError(f"unknown trajectory kind {kind!r}; use line, sine or waypoints")


def read_timed_waypoints_csv(path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Times [s], points [m] (n, 2) and headings [rad] (or None) of a CSV with the header ``t,x,y[,theta]``.

    Raises ScenarioError naming the row (1 = the first data row) of a bad or non-increasing time.
    """
    from pathlib import Path

    p = Path(path)
    where = f"trajectory.csv {p}"
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ScenarioError(f"{where}: cannot read the file ({exc.strerror or exc}); give the path of a CSV with "
                            "columns t,x,y[,theta] (relative to the scenario file)") from None
    rows = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise ScenarioError(f"{where}: the file is empty; it needs a header t,x,y[,theta] and at least 2 rows")
    header = [h.strip() for h in rows[0].split(",")]
    if header not in (["t", "x", "y"], ["t", "x", "y", "theta"]):
        raise ScenarioError(f"{where}: the header is {rows[0]!r}; it must be t,x,y or t,x,y,theta")
    data = []
    for i, ln in enumerate(rows[1:], start=1):
        cells = [c.strip() for c in ln.split(",")]
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise ScenarioError(f"{where}: row {i} ({ln!r}) is not {len(header)} numbers") from None
        if len(vals) != len(header) or not all(math.isfinite(v) for v in vals):
            raise ScenarioError(f"{where}: row {i} ({ln!r}) must be {len(header)} finite numbers "
                                f"({','.join(header)})")
        if data and vals[0] <= data[-1][0]:
            raise ScenarioError(f"{where}: row {i} has t = {vals[0]:g} s, not after row {i - 1} (t = "
                                f"{data[-1][0]:g} s); times must be strictly increasing")
        data.append(vals)
    if len(data) < 2:
        raise ScenarioError(f"{where}: needs at least 2 data rows, got {len(data)}")
    arr = np.array(data)
    return arr[:, 0], arr[:, 1:3], (arr[:, 3] if arr.shape[1] == 4 else None)


def trajectory_from_config(tc, duration_s: float = 20.0):
    """The trajectory object of a scenario's ``trajectory`` section (:class:`study.scenario.TrajectoryConfig`).

    ``duration_s`` is the run length [s], over which an expression's speed is checked for zeros.
    """
    from sim import trajectories as T

    k = tc.kind
    if k in ("line", "sine", "waypoints") and all(getattr(tc, f) is None for f in ("start", "heading_rad",
                                                                                    "speed_m_s")):
        return make_trajectory(k, tc.waypoints_m, tc.speed_mps)
    if k == "line":
        x0, y0 = tc.start if tc.start is not None else (0.0, 0.0)
        h = tc.heading_rad if tc.heading_rad is not None else math.pi / 4
        sp = tc.speed_m_s if tc.speed_m_s is not None else 0.25 * math.sqrt(2.0)
        return T.LineTrajectory.at_heading(h, sp, x0, y0)
    if k == "expression":
        return T.ExpressionTrajectory(tc.x, tc.y, tc.theta, tc.params, check_until_s=duration_s)
    if k == "timed_waypoints":
        t, xy, th = read_timed_waypoints_csv(tc.csv)
        if duration_s > t[-1] + 1e-9 and (tc.after_end or "refuse") == "refuse":
            raise ScenarioError(f"trajectory.csv {tc.csv}: the run lasts {duration_s:g} s but the file's last point "
                                f"is at t = {t[-1]:g} s; shorten simulation.duration_s to <= {t[-1]:g}, add rows "
                                "up to the run's end, or set trajectory.after_end: hold to stay at the last point")
        return T.WaypointSplineTrajectory(xy, times_s=t, theta_rad=th)
    if k == "circle":
        cx, cy = tc.center if tc.center is not None else (0.0, 0.0)
        return T.CircleTrajectory(tc.radius_m if tc.radius_m is not None else 1.0,
                                  tc.speed_m_s if tc.speed_m_s is not None else 0.25, cx, cy,
                                  tc.start_angle_rad if tc.start_angle_rad is not None else -math.pi / 2)
    if k == "lemniscate":
        cx, cy = tc.center if tc.center is not None else (0.0, 0.0)
        return T.lemniscate_trajectory(tc.size_m or 1.5, tc.period_s or 31.4, cx, cy, check_until_s=duration_s)
    if k == "spin":
        x0, y0 = tc.start if tc.start is not None else (0.0, 0.0)
        return T.SpinTrajectory(tc.omega_rad_s if tc.omega_rad_s is not None else 0.5, x0, y0, tc.theta0_rad or 0.0)
    raise ValueError(f"unknown trajectory kind {k!r}")


def reference_pose0(kind_or_traj) -> np.ndarray:
    """Reference pose ``[x_r, y_r, theta_r]`` at t = 0."""
    traj = make_trajectory(kind_or_traj) if isinstance(kind_or_traj, str) else kind_or_traj
    q, _, _ = traj.sample(np.array([0.0]))
    return q[0]


def robot_params(overrides: dict[str, float], loc: str) -> RobotParams:
    """Table 1 parameters with overrides; a ``mass_kg`` (or ``m``) override scales J with m.

    Raises ScenarioError naming the field on unknown names or invalid values.
    """
    ov = dict(overrides)
    mass = ov.pop("m", None)
    if "mass_kg" in ov:
        mass = ov.pop("mass_kg")
    problems = check_dataclass_overrides(RobotParams, ov, loc)
    if problems:
        raise ScenarioError("invalid scenario:\n  " + "\n  ".join(problems))
    try:
        p = dataclasses.replace(RobotParams(), **ov)
        if mass is not None:
            # the paper's mass-change cases: J scales with m unless the file sets J explicitly
            p = p.with_mass(float(mass), scale_inertia="inertia_kg_m2" not in ov)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{loc}: {exc}") from None
    return p


def make_spec(*, trajectory, controller_id: str, variant: str, gains, true_overrides: dict,
              nominal_overrides: dict, mode: str, disturbance: bool, disturbance_params: dict,
              x0: np.ndarray, duration_s: float, plant_dt_s: float, control_dt_s: float, seed: int,
              record_every: int, divergence_error_m: float | None = None):
    """Build one :class:`sim.engine.RunSpec` (``divergence_error_m`` None: the engine's default)."""
    from sim.disturbance import DisturbanceSpec

    true_params = robot_params(true_overrides, "plant.true_params")
    nominal_params = robot_params(nominal_overrides, "plant.nominal_params")
    dist = None
    if disturbance:
        problems = check_dataclass_overrides(DisturbanceSpec, disturbance_params, "disturbance.params")
        if problems:
            raise ScenarioError("invalid scenario:\n  " + "\n  ".join(problems))
        try:
            dist = DisturbanceSpec(**{"seed": seed, **disturbance_params})
        except (ValueError, TypeError) as exc:
            raise ScenarioError(f"disturbance.params: {exc}") from None
    from sim.engine import RunSpec

    return RunSpec(
        controller_id=controller_id, variant=variant, gains=gains,
        true_params=true_params, nominal_params=nominal_params,
        mode=mode, disturbance=dist, x0=np.asarray(x0, dtype=float), trajectory=trajectory,
        duration_s=duration_s, plant_dt_s=plant_dt_s, control_dt_s=control_dt_s, seed=seed,
        record_every=record_every,
        **({} if divergence_error_m is None else {"divergence_error_m": float(divergence_error_m)}),
    )


def make_gains(controller_id: str, overrides: dict[str, Any]):
    """The controller's validated gains object: Table 2 defaults with ``overrides``.

    Raises ScenarioError naming the gain (unknown name with a hint, or violated condition).
    """
    from controller.gains import gains_from_dict

    try:
        return gains_from_dict(controller_id, overrides)
    except ValueError as exc:  # GainError is a ValueError
        raise ScenarioError(f"controller.gains: {exc}") from None


def scenario_spec(cfg: ScenarioConfig):
    """The RunSpec of a scenario file."""
    tc = cfg.trajectory
    try:
        traj = trajectory_from_config(tc, cfg.simulation.duration_s)
    except ScenarioError:
        raise
    except ValueError as exc:
        raise ScenarioError(f"trajectory: {exc}") from None
    ic = cfg.initial_state
    x0 = np.array([ic.x_m, ic.y_m, ic.theta_rad, ic.v_mps, ic.omega_radps])
    if ic.relative_to == "reference":
        q, dq, _ = traj.sample(np.array([0.0]))
        th = q[0, 2]
        x0[:3] += q[0]
        x0[3] += dq[0, 0] * math.cos(th) + dq[0, 1] * math.sin(th)
        x0[4] += dq[0, 2]
    sim = cfg.simulation
    mode = cfg.plant.mode
    dt_c = sim.control_dt_s if sim.control_dt_s is not None else default_control_dt_s(mode)
    gains = make_gains(cfg.controller.id, cfg.controller.gains)
    if dt_c < sim.plant_dt_s - 1e-12 or abs(dt_c / sim.plant_dt_s - round(dt_c / sim.plant_dt_s)) > 1e-6:
        # only the mode's default control period can get here (an explicit one is checked by SimulationConfig)
        bound = min(plant_step_bound_s(robot_params(cfg.plant.true_params, "plant.true_params"),
                                       mode == "realistic"), control_period_bound_s(cfg.controller.id, gains))
        what = "is longer than" if dt_c < sim.plant_dt_s else "does not divide"
        raise ScenarioError(f"simulation.plant_dt_s: {sim.plant_dt_s:g} s {what} the {mode} mode's default control "
                            f"period {dt_c:g} s, which must be a whole multiple of it; use plant_dt_s {dt_c:g} s "
                            f"(or a whole fraction of it), or set control_dt_s to a whole multiple of plant_dt_s, "
                            f"both at most {bound:.3g} s (the stability bound of the integrator and of the sampled "
                            "law with these gains)")
    n_ctrl = int(round(sim.duration_s / dt_c))
    if sim.record_every > n_ctrl:
        raise ScenarioError(f"simulation.record_every: {sim.record_every} control steps of {dt_c} s is longer than "
                            f"the run ({sim.duration_s} s = {n_ctrl} steps), so nothing after t = 0 would be "
                            f"recorded; use at most {max(n_ctrl, 1)}")
    spec = make_spec(
        trajectory=traj, controller_id=cfg.controller.id, variant=cfg.controller.variant, gains=gains,
        true_overrides=cfg.plant.true_params, nominal_overrides=cfg.plant.nominal_params, mode=mode,
        disturbance=cfg.disturbance.enabled, disturbance_params=cfg.disturbance.params, x0=x0,
        duration_s=sim.duration_s, plant_dt_s=sim.plant_dt_s, control_dt_s=dt_c, seed=sim.seed,
        record_every=sim.record_every, divergence_error_m=cfg.metrics.divergence_m,
    )
    check_steps(spec)
    return spec


#: RK4's stability limit on the negative real axis: |lambda h| <= 2.785
RK4_REAL_STABILITY = 2.785


def plant_step_bound_s(true_params, realistic: bool) -> float:
    """Largest RK4 step [s] that is stable on the plant's fastest mode (inf if it has none).

    In realistic mode the wheel friction (viscous plus smoothed Coulomb, steepest at rest) makes the speed
    and yaw-rate dynamics stiff; their rates ``lambda`` are the eigenvalues of the Jacobian of
    ``(v', omega')`` with respect to ``(v, omega)`` at rest, and RK4 is stable for ``|lambda| h <= 2.785``.
    The ideal plant integrates held torques without feedback of its own: no bound.
    """
    if not realistic:
        return math.inf
    from sim import _kernels as SK
    from sim.engine import plant_row

    row = plant_row(true_params, True)
    eps = 1e-7
    jac = np.zeros((2, 2))
    for j in range(2):
        d = np.zeros(2)
        d[j] = eps
        fp = SK.plant_rates(1.0, 0.0, d[0], d[1], 0.0, 0.0, row)[3:]
        fm = SK.plant_rates(1.0, 0.0, -d[0], -d[1], 0.0, 0.0, row)[3:]
        jac[:, j] = (np.array(fp) - np.array(fm)) / (2 * eps)
    lam = float(np.max(np.abs(np.linalg.eigvals(jac))))
    return math.inf if lam == 0 else RK4_REAL_STABILITY / lam


def control_period_bound_s(controller_id: str, gains) -> float:
    """Largest control period [s] of the sampled law with these gains: the longest period at which the
    zero-order-held loops stay stable (:func:`controller.gains.max_control_period_s`, the conditions of
    ``docs/controllers.md``, "Safe ranges"). With Table 2's gains 0.0256 s for BHSMC/ABHSMC (measured:
    stable at 0.02 s, divergent from 0.03 s)."""
    del controller_id  # the gain object says which law it belongs to
    return max_control_period_s(gains)


def check_steps(spec) -> None:
    """Refuse a plant step beyond RK4's stability bound on the plant, or a control period beyond the law's
    sampling bound, with the bound in the message (ScenarioError)."""
    h = plant_step_bound_s(spec.true_params, spec.mode == "realistic")
    if spec.plant_dt_s > h:
        raise ScenarioError(f"simulation.plant_dt_s: {spec.plant_dt_s:g} s is beyond the RK4 stability bound "
                            f"{h:.3g} s of the plant's wheel friction (|lambda| h <= 2.785); use plant_dt_s <= "
                            f"{h:.3g} s, e.g. 0.001")
    c = control_period_bound_s(spec.controller_id, spec.gains)
    if spec.control_dt_s > c * (1 + 1e-9):
        broken = [cd.formula for cd in sampled_conditions(spec.gains, spec.control_dt_s) if not cd.holds]
        raise ScenarioError(f"simulation: a control period of {spec.control_dt_s:g} s (plant_dt_s "
                            f"{spec.plant_dt_s:g} s) is beyond the sampled law's stability bound {c:.3g} s with "
                            f"these gains (violated: {'; '.join(broken)}, with dt the control period), where "
                            f"it diverges; use control_dt_s (and plant_dt_s) <= {c:.3g} s, or lower those gains")


def scenario_case(cfg: ScenarioConfig, spec=None) -> str:
    """The study's case label of a scenario: ``nominal``, ``disturbance``, ``mass<m>`` or ``mass<m>_disturbance``.

    Named like the paper-study cases (:data:`study.paper.CASES`) from the robot's true mass against
    Table 1's 10 kg and whether the disturbance is on, so ``abhsmc run`` records line up with
    ``abhsmc paper`` records (``mass15``, ``mass25_disturbance``, ...).
    """
    if spec is None:
        spec = scenario_spec(cfg)
    mass_kg = float(spec.true_params.mass_kg)
    base = "nominal" if mass_kg == RobotParams().mass_kg else f"mass{mass_kg:g}"
    if not cfg.disturbance.enabled:
        return base
    return "disturbance" if base == "nominal" else f"{base}_disturbance"


def fresh_controller(controller):
    """A controller ready for a new run from ``controller``: a class or zero-argument factory is called, an
    object with ``step`` is ``reset()`` (when it has ``reset``) and returned."""
    if controller is None:
        return None
    if isinstance(controller, type) or not hasattr(controller, "step"):
        if not callable(controller):
            raise TypeError(f"controller must be an object with step(state, reference, dt_s) (the TrackingController "
                            f"protocol) or a function returning one, got {type(controller).__name__}")
        controller = controller()
        if isinstance(controller, type) or not hasattr(controller, "step"):
            raise TypeError("the controller factory must return an object with step(state, reference, dt_s)")
    elif hasattr(controller, "reset"):
        controller.reset()
    return controller


def simulate_specs(specs: list, progress: Callable | None = None, controller=None) -> list:
    """The engine's results of ``specs``: one compiled batch, or, with a Python ``controller`` (object or
    factory, :func:`fresh_controller`), the per-step path :func:`sim.engine.simulate_controller` run by run."""
    from sim.engine import simulate, simulate_controller

    if controller is None:
        return simulate(specs, progress=progress)
    out = []
    for sp in specs:
        out.append(simulate_controller(sp, fresh_controller(controller)))
        if progress is not None:
            steps = sp.n_ctrl
            if callable(progress) and not hasattr(progress, "update"):
                progress(steps, steps)
            else:
                progress.update(steps)
    return out


def run_scenario(cfg: ScenarioConfig, progress: Callable | None = None, source: str = "",
                 spec=None, with_result: bool = False, controller=None):
    """Run one scenario (``spec`` = its RunSpec if already built) and return its metrics record.

    With ``with_result`` returns ``(record, SimResult)``.  ``controller``: a Python law (an object with the
    ``TrackingController`` ``step``, or a function returning one) run in place of the compiled one of
    ``controller.id`` (whose gains and labels the scenario still gives), on the per-step path.
    """
    if spec is None:
        spec = scenario_spec(cfg)
    (res,) = simulate_specs([spec], progress=progress, controller=controller)
    rec = scenario_record(cfg, spec, res, source)
    if controller is not None:
        rec["python_controller"] = python_controller_label(controller)
    return (rec, res) if with_result else rec


def scenario_record(cfg: ScenarioConfig, spec, res, source: str = "") -> dict[str, Any]:
    """The metrics record of a scenario's simulated run ``res`` (what ``abhsmc run --out`` writes)."""
    from study.metrics import run_metrics

    rec: dict[str, Any] = {"scenario": cfg.name, "source": source, "trajectory": cfg.trajectory.kind,
                           "case": scenario_case(cfg, spec), "mode": cfg.plant.mode,
                           "controller": cfg.controller.id, "variant": cfg.controller.variant}
    rec.update(run_metrics(res.t_s, res.state, res.reference, res.torque, res.diverged, control=res.control,
                           within_m=cfg.metrics.within_m, diverged_at_s=res.diverged_at_s,
                           settling_fraction=cfg.metrics.settling_fraction,
                           settling_floor_m=cfg.metrics.settling_floor_m,
                           final_window_s=cfg.metrics.final_window_s))
    rec["config"] = cfg.model_dump(mode="json")
    from study.provenance import gain_set, provenance

    rec["provenance"] = provenance([gain_set(spec.controller_id, spec.gains, spec.variant)], [spec.seed])
    return rec


def python_controller_label(controller) -> str | None:
    """``module.name`` of a Python controller (its class) or of its factory, for the records."""
    if controller is None:
        return None
    name = getattr(controller, "__qualname__", None) or type(controller).__qualname__
    return f"{getattr(controller, '__module__', None) or type(controller).__module__}.{name}"


TRACE_COLUMNS = ("t_s", "x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "x_r_m", "y_r_m", "theta_r_rad",
                 "torque_right_nm", "torque_left_nm", "f1_mps2", "f2_mps2", "f1_hat_mps2", "f2_hat_mps2",
                 "S1_mps", "s2_mps", "S2_mps", "z1_rad", "u1_nm", "u2_nm",
                 "applied_torque_right_nm", "applied_torque_left_nm",
                 "disturbance_right_nm", "disturbance_left_nm",
                 "rbf_weight_norm", "rbf_centre_mean_abs", "rbf_centre_max_abs",
                 "rbf_width_min", "rbf_width_mean", "rbf_width_max")


def trace_columns(res) -> dict[str, np.ndarray]:
    """A run's recorded signals as named columns (:data:`TRACE_COLUMNS`, NaN after a divergence).

    ``torque_*`` are the commanded torques (after the law's own allocation), ``applied_torque_*`` what the
    actuators apply (clipped to the plant's limit in realistic mode), ``u1 = T1 − T2``, ``u2 = T1 + T2``;
    ``S1, s2, S2, z1`` the sliding surfaces (eqs. 18–20) and heading error (eq. 11) the law computed from
    the measured state; the RBF columns the network after the period's adaptation (NaN for BHSMC, whose
    weight norm is 0).
    """
    sig = res.signals if res.signals is not None else np.full((res.t_s.shape[0], 9), np.nan)
    cols = np.column_stack([res.t_s, res.state, res.reference[:, :3], res.torque, res.f_true, res.f_hat,
                            sig[:, :4], res.u, res.applied_torque, res.disturbance_torque,
                            res.rbf_param_norm, sig[:, 4:]])
    return {name: cols[:, i] for i, name in enumerate(TRACE_COLUMNS)}


def write_trace_csv(res, path) -> None:
    """Write a run's recorded signals as CSV (columns :data:`TRACE_COLUMNS`; NaN after a divergence), each
    number in its shortest form that reads back to the same float (``repr``)."""
    cols = trace_columns(res)
    data = np.column_stack(list(cols.values()))
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write(",".join(cols) + "\n")
        for row in data.tolist():
            f.write(",".join(map(repr, row)) + "\n")
