"""Batch closed-loop simulation engine and the closed-loop core's Python face.

:func:`simulate` runs a list of :class:`RunSpec` as one batch through the compiled kernel
(:mod:`sim._kernels`): a leading batch axis through plant and controllers, one run per thread
iteration.  References are sampled once per distinct trajectory at the control rate.  The
control law is zero-order held over ``control_dt_s / plant_dt_s`` RK4 plant steps.

One closed-loop core: measure, control, hold, saturate, integrate.  The batch kernel runs its
compiled stages (:func:`sim._kernels.measure`, :func:`sim._kernels.hold`) around the compiled law;
:class:`ClosedLoop` runs the same compiled stages for loops whose control step is a Python object:
:func:`simulate_reference` (a :class:`controller.interface.TrackingController` from the registry) and
the navigation simulation (the navigator).  :func:`simulate_reference` is slow and exists to check
that the batch kernel's bookkeeping (RBF padding, records, divergence, one run per thread) gives the
closed loop of the controller objects; the plant stages themselves are checked against
:func:`sim.dynamics.dynamics`, :func:`sim.integrate.rk4_step` and
:meth:`sim.disturbance.DisturbanceSpec.torque` in the tests.

Divergence: a run stops (its remaining records are NaN, ``diverged=True``) as soon as the state
or the torque is non-finite or the position error exceeds ``RunSpec.divergence_error_m`` (default
:data:`DIVERGENCE_POSITION_ERROR_M`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numba import parallel_chunksize

from common.angles import wrap_angle
from controller import kernel_abi as CK
from controller.controllers import KIND_OF, VARIANTS, make_controller
from controller.gains import gains_from_dict, gains_type
from sim import _kernels as SK
from sim.disturbance import DisturbanceSpec
from sim.dynamics import RobotParams, unknown_terms
from sim.trajectories import reference_array

#: position error [m] beyond which a run counts as diverged and is stopped
DIVERGENCE_POSITION_ERROR_M = 10.0
MODES = ("paper", "realistic")
#: runs per kernel call between progress updates
_CHUNK = 64


@dataclass(frozen=True, eq=False)
class RunSpec:
    """One closed-loop run.

    Parameters
    ----------
    controller_id : {"bhsmc", "abhsmc", "rbfn_sosmc"}
    variant : {"corrected", "literal"}
    gains : gain object, dict or None
        None = Table 2 defaults; a dict goes through :func:`controller.gains_from_dict`.
    true_params : RobotParams
        Simulated robot.
    nominal_params : RobotParams
        Robot the controller is designed for (b1, b2).
    mode : {"paper", "realistic"}
        ``realistic`` adds torque saturation, wheel friction and measurement noise (parameters
        from ``true_params``).
    disturbance : DisturbanceSpec or None
        External wheel-torque disturbance.
    x0 : array (5,)
        Initial state ``[x_m, y_m, theta_rad, v_m_s, omega_rad_s]``.
    trajectory : object with ``sample(t_s)`` and ``cache_key()``
    duration_s : float
        Run length [s]; the run covers ``round(duration_s / control_dt_s)`` control periods (so a
        duration that is not a whole multiple of the period ends up to half a period early or late).
    plant_dt_s : float
        RK4 step [s].
    control_dt_s : float
        Control period [s], a whole multiple of ``plant_dt_s`` (paper 1e-3, realistic 1e-2).
    seed : int
        Seed of the measurement noise (realistic mode).
    record_every : int
        Record every n-th control step.
    divergence_error_m : float
        Position error [m] beyond which the run counts as diverged and is stopped.
    """

    controller_id: str
    variant: str = "corrected"
    gains: object = None
    true_params: RobotParams = field(default_factory=RobotParams)
    nominal_params: RobotParams = field(default_factory=RobotParams)
    mode: str = "paper"
    disturbance: DisturbanceSpec | None = None
    x0: np.ndarray = field(default_factory=lambda: np.zeros(5))
    trajectory: object = None
    duration_s: float = 20.0
    plant_dt_s: float = 1e-3
    control_dt_s: float = 1e-3
    seed: int = 0
    record_every: int = 1
    divergence_error_m: float = DIVERGENCE_POSITION_ERROR_M

    def __post_init__(self) -> None:
        gains_type(self.controller_id)
        if self.variant not in VARIANTS:
            raise ValueError(f"RunSpec.variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.mode not in MODES:
            raise ValueError(f"RunSpec.mode must be one of {MODES}, got {self.mode!r}")
        g = self.gains
        if g is None or isinstance(g, dict):
            g = gains_from_dict(self.controller_id, g)
        elif type(g) is not gains_type(self.controller_id):
            raise ValueError(f"RunSpec.gains for {self.controller_id!r} must be {gains_type(self.controller_id).__name__}")
        object.__setattr__(self, "gains", g)
        x0 = np.array(self.x0, dtype=float).reshape(-1)
        if x0.shape != (5,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"RunSpec.x0 must be 5 finite numbers [x, y, theta, v, omega], got {self.x0!r}")
        x0.setflags(write=False)
        object.__setattr__(self, "x0", x0)
        if self.trajectory is None or not hasattr(self.trajectory, "sample"):
            raise ValueError("RunSpec.trajectory must be a trajectory object with sample(t_s)")
        for name in ("duration_s", "plant_dt_s", "control_dt_s", "divergence_error_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"RunSpec.{name} must be a finite number > 0, got {v!r}")
        ratio = self.control_dt_s / self.plant_dt_s
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"RunSpec.control_dt_s ({self.control_dt_s}) must be a whole multiple of "
                             f"plant_dt_s ({self.plant_dt_s})")
        if int(self.record_every) != self.record_every or self.record_every < 1:
            raise ValueError(f"RunSpec.record_every must be an integer >= 1, got {self.record_every!r}")

    @property
    def n_sub(self) -> int:
        """Plant steps per control period."""
        return int(round(self.control_dt_s / self.plant_dt_s))

    @property
    def n_ctrl(self) -> int:
        """Control periods in the run."""
        return int(round(self.duration_s / self.control_dt_s))

    def control_times_s(self) -> np.ndarray:
        return np.arange(self.n_ctrl + 1) * self.control_dt_s

    @property
    def controller_torque_limit_nm(self) -> float | None:
        """Actuator limit the controller allocates within: the nominal robot's limit for the
        corrected variant in realistic mode (heading priority), None otherwise (paper's law)."""
        if self.mode == "realistic" and self.variant == "corrected":
            return self.nominal_params.torque_limit_nm
        return None

    def measurement_noise(self) -> np.ndarray | None:
        """Noise added to the fed-back state at each control step (realistic mode), (n_ctrl+1, 5)."""
        if self.mode != "realistic":
            return None
        rng = np.random.default_rng(self.seed)
        return rng.standard_normal((self.n_ctrl + 1, 5)) * np.asarray(self.true_params.noise_std)


@dataclass
class SimResult:
    """Recorded closed-loop run (samples every ``record_every`` control steps).

    Attributes
    ----------
    spec : RunSpec
    t_s : (K,) time [s]
    state : (K, 5) true state [x, y, theta, v, omega]
    reference : (K, 9) [q_r, dq_r, ddq_r]
    torque : (K, 2) commanded wheel torques [T1, T2] [N m] (before saturation)
    f_true : (K, 2) true f1, f2 [m/s^2] (eq. 2) at the true state
    f_hat : (K, 2) RBF estimates (NaN for BHSMC)
    rbf_param_norm : (K,) Frobenius norm of the RBF weights (0 for BHSMC)
    diverged : bool
    diverged_at_s : float or None
        Time of the last valid record if diverged.
    delta_hat : (K, 2) or None
        The law's estimates ``[dv_hat, dw_hat]`` of the lumped unknowns of ``v' = b2n u2 + dv`` [m/s^2],
        ``omega' = b1n u1 + dw`` [rad/s^2] (NaN unless ABHSMC with ``adaptation: lumped``).
    delta_true : (K, 2) or None
        The true ``[dv, dw]`` over the control period after each record (``sim._kernels.run_one``): the
        velocity change of the true plant minus the nominal model's, per second (NaN at the last record).
    control : dict or None
        Control-rate figures over the held control periods (:func:`control_rate_stats`), whatever
        ``record_every`` is: ``control_effort`` [N^2 m^2 s], ``torque_saturation_fraction``,
        ``peak_commanded_torque_nm``, ``peak_applied_torque_nm``.
    signals : (K, 9) or None
        The law's signals at each record, columns :attr:`SIGNAL_NAMES` (NaN where the law has none).
    """

    spec: RunSpec
    t_s: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    torque: np.ndarray
    f_true: np.ndarray
    f_hat: np.ndarray
    rbf_param_norm: np.ndarray
    diverged: bool
    diverged_at_s: float | None = None
    control: dict | None = None
    delta_hat: np.ndarray | None = None
    delta_true: np.ndarray | None = None
    signals: np.ndarray | None = None

    #: names of the columns of ``signals`` (``sim._kernels.SIG_*``)
    SIGNAL_NAMES = ("S1_mps", "s2_mps", "S2_mps", "z1_rad", "rbf_centre_mean_abs", "rbf_centre_max_abs",
                    "rbf_width_min", "rbf_width_mean", "rbf_width_max")

    def torque_limit_nm(self) -> float | None:
        """The per-wheel limit [N m] the plant clips to (realistic mode), None without one."""
        return self.spec.true_params.torque_limit_nm if self.spec.mode == "realistic" else None

    @property
    def applied_torque(self) -> np.ndarray:
        """Wheel torques the actuators apply [N m] (K, 2): the commanded ones clipped to the plant's limit
        in realistic mode (friction and the disturbance act beside them), the commanded ones otherwise."""
        lim = self.torque_limit_nm()
        return self.torque.copy() if lim is None else np.clip(self.torque, -lim, lim)

    @property
    def disturbance_torque(self) -> np.ndarray:
        """External disturbance torque on each wheel [N m] (K, 2) at the record times (zeros without one)."""
        if self.spec.disturbance is None:
            return np.zeros((self.t_s.shape[0], 2))
        d = np.asarray(self.spec.disturbance.torque(self.t_s), dtype=float)
        return np.where(np.isfinite(self.state[:, :1]), d, np.nan)

    @property
    def u(self) -> np.ndarray:
        """The law's inputs ``[u1, u2] = [T1 − T2, T1 + T2]`` [N m] (K, 2) of the commanded torques."""
        return np.column_stack([self.torque[:, 0] - self.torque[:, 1], self.torque[:, 0] + self.torque[:, 1]])

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``q - q_r`` (K, 3) (heading error wrapped to [-pi, pi))."""
        e = self.state[:, :3] - self.reference[:, :3]
        e[:, 2] = wrap_angle(e[:, 2])
        return e


def record_times(n_rec: int, record_dt_s: float) -> np.ndarray:
    """The record times ``k record_dt_s`` [s], k = 0..n_rec-1, each snapped to the nearest multiple of 1e-9 s
    when that is within 1e-12 s (relative) of the product: ``481 * 0.01`` is 4.8100000000000005, the time
    meant is 4.81, and the trace files write the shortest form that reads back to the same float."""
    t = np.arange(n_rec) * record_dt_s
    snapped = np.round(t, 9)
    return np.where(np.abs(snapped - t) <= 1e-12 * np.maximum(1.0, np.abs(t)), snapped, t)


def plant_row(p: RobotParams, realistic: bool) -> np.ndarray:
    """The compiled plant's parameter row (``sim._kernels.P_*``, length ``sim._kernels.NP``) of robot
    ``p``; friction and torque saturation only if ``realistic``."""
    row = np.zeros(SK.NP)
    row[SK.P_B1], row[SK.P_B2], row[SK.P_R], row[SK.P_L] = p.b1, p.b2, p.wheel_radius_m, p.half_track_m
    row[SK.P_VISC], row[SK.P_COUL], row[SK.P_TLIM] = p.viscous_nm_s_rad, p.coulomb_nm, p.torque_limit_nm
    row[SK.P_REAL] = 1.0 if realistic else 0.0
    return row


#: the former private name, kept for callers not yet moved to :func:`plant_row`
_plant_row = plant_row


def control_rate_stats(torque_nm: np.ndarray, control_dt_s: float, torque_limit_nm: float | None) -> dict:
    """Figures of the commanded wheel torques of every held control period.

    Parameters
    ----------
    torque_nm : (n, 2) array
        Commanded torques ``[T1, T2]`` [N m] of the control periods that were held (zero-order hold).
    control_dt_s : float
        Control period [s].
    torque_limit_nm : float or None
        Actuator limit [N m] the plant clips to (realistic mode), None when nothing is clipped.

    Returns
    -------
    dict
        ``control_effort = sum_k (T1_k^2 + T2_k^2) control_dt_s`` of the commanded torques,
        ``torque_saturation_fraction`` (share of periods with a wheel at the limit or beyond it: capped by
        the controller's allocation or to be clipped by the plant),
        ``peak_commanded_torque_nm`` and ``peak_applied_torque_nm`` (after clipping); None if no period.
    """
    T = np.asarray(torque_nm, dtype=float).reshape(-1, 2)
    if T.shape[0] == 0 or not np.all(np.isfinite(T)):
        return dict.fromkeys(("control_effort", "torque_saturation_fraction", "peak_commanded_torque_nm",
                              "peak_applied_torque_nm"))
    peak = float(np.max(np.abs(T)))
    if torque_limit_nm is None:
        sat, applied = 0.0, peak
    else:
        sat = float(np.mean(np.any(np.abs(T) >= torque_limit_nm * SK.AT_LIMIT, axis=1)))
        applied = min(peak, float(torque_limit_nm))
    return {"control_effort": float(np.sum(T[:, 0] ** 2 + T[:, 1] ** 2) * control_dt_s),
            "torque_saturation_fraction": sat, "peak_commanded_torque_nm": peak,
            "peak_applied_torque_nm": applied}


def _control_figures(acc: np.ndarray, control_dt_s: float, torque_limit_nm: float | None) -> dict:
    """:func:`control_rate_stats` from the kernel's accumulators (``sim._kernels.CTL_*``) of one run."""
    held = int(acc[SK.CTL_N_HELD])
    if held == 0:
        return dict.fromkeys(("control_effort", "torque_saturation_fraction", "peak_commanded_torque_nm",
                              "peak_applied_torque_nm"))
    peak = float(acc[SK.CTL_PEAK])
    return {"control_effort": float(acc[SK.CTL_SQ_SUM]) * control_dt_s,
            "torque_saturation_fraction": 0.0 if torque_limit_nm is None else float(acc[SK.CTL_N_SAT]) / held,
            "peak_commanded_torque_nm": peak,
            "peak_applied_torque_nm": peak if torque_limit_nm is None else min(peak, float(torque_limit_nm))}


def _progress_update(progress, n: int, total: int) -> None:
    if progress is None:
        return
    if hasattr(progress, "update"):
        if getattr(progress, "total", None) != total:
            progress.total = total
            if hasattr(progress, "refresh"):
                progress.refresh()
        progress.update(n)
    else:
        progress(n, total)


def _run_group(specs: list[RunSpec], progress, done: list[int], total: int) -> list[SimResult]:
    s0 = specs[0]
    n = len(specs)
    n_ctrl, n_sub, rec_every = s0.n_ctrl, s0.n_sub, int(s0.record_every)
    t_ctrl = s0.control_times_s()
    # references: once per distinct trajectory
    keys: dict = {}
    traj_idx = np.empty(n, dtype=np.int64)
    ref_list = []
    for i, sp in enumerate(specs):
        key = sp.trajectory.cache_key() if hasattr(sp.trajectory, "cache_key") else id(sp.trajectory)
        if key not in keys:
            keys[key] = len(ref_list)
            ref_list.append(reference_array(sp.trajectory, t_ctrl))
        traj_idx[i] = keys[key]
    refs = np.ascontiguousarray(np.stack(ref_list))
    kind = np.array([KIND_OF[sp.controller_id] for sp in specs], dtype=np.int64)
    variant = np.array([CK.VARIANT_CORRECTED if sp.variant == "corrected" else CK.VARIANT_LITERAL for sp in specs],
                       dtype=np.int64)
    # gain vectors and initial networks: once per distinct (gains, variant), not per run (each costs ~0.2 ms
    # of Python, as much as ~1 s of simulated time at 1 kHz)
    laws: dict = {}
    law_idx = np.empty(n, dtype=np.int64)
    for i, sp in enumerate(specs):
        law_idx[i] = laws.setdefault((type(sp.gains), tuple(sp.gains.__dict__.items()), sp.variant), len(laws))
    law_specs = [None] * len(laws)
    for i, sp in enumerate(specs):
        law_specs[law_idx[i]] = sp
    law_G = [sp.gains.to_array(sp.variant) for sp in law_specs]
    G = np.stack([law_G[j] for j in law_idx])
    for i, sp in enumerate(specs):
        lim = sp.controller_torque_limit_nm
        G[i, CK.G_TLIM] = np.inf if lim is None else lim
    models = [sp.nominal_params.nominal_model() for sp in specs]
    b1n = np.array([m.b1 for m in models])
    b2n = np.array([m.b2 for m in models])
    P = np.stack([plant_row(sp.true_params, sp.mode == "realistic") for sp in specs])
    x0 = np.stack([sp.x0 for sp in specs])
    noise_idx = np.full(n, -1, dtype=np.int64)
    noises = []
    for i, sp in enumerate(specs):
        nz = sp.measurement_noise()
        if nz is not None:
            noise_idx[i] = len(noises)
            noises.append(nz)
    noise = np.stack(noises) if noises else np.zeros((1, n_ctrl + 1, 5))
    comps = [sp.disturbance.components() if sp.disturbance is not None else None for sp in specs]
    kd = max([c[1].shape[0] for c in comps if c is not None] or [1])
    amp = np.zeros((n, kd, 2))
    freq = np.zeros((n, kd))
    phase = np.zeros((n, kd, 2))
    n_dist = np.zeros(n, dtype=np.int64)
    for i, c in enumerate(comps):
        if c is not None:
            kk = c[1].shape[0]
            amp[i, :kk], freq[i, :kk], phase[i, :kk] = c
            n_dist[i] = kk
    n_neur = np.array([int(g[CK.G_N_NEURONS]) for g in G], dtype=np.int64)
    mm = max(int(n_neur.max()), 1)
    C0 = np.zeros((n, CK.D_MAX, mm))
    B0 = np.ones((n, mm))
    nets = [sp.gains.initial_network(sp.variant) if int(law_G[j][CK.G_N_NEURONS]) > 0 else None
            for j, sp in enumerate(law_specs)]
    for i in range(n):
        if n_neur[i] > 0:
            C, B = nets[law_idx[i]]
            C0[i, : C.shape[1], : n_neur[i]] = C.T
            B0[i, : n_neur[i]] = B
    n_rec = n_ctrl // rec_every + 1
    rec_state = np.full((n, n_rec, 5), np.nan)
    rec_torque = np.full((n, n_rec, 2), np.nan)
    rec_fhat = np.full((n, n_rec, 2), np.nan)
    rec_wnorm = np.full((n, n_rec), np.nan)
    rec_delta = np.full((n, n_rec, 4), np.nan)
    rec_sig = np.full((n, n_rec, SK.N_SIG), np.nan)
    status = np.zeros(n, dtype=np.int64)
    # control-rate figures accumulated by the kernel at every held control period, whatever record_every is
    limits = [sp.true_params.torque_limit_nm if sp.mode == "realistic" else None for sp in specs]
    tlim = np.array([np.inf if lim is None else float(lim) for lim in limits])
    ctl = np.zeros((n, SK.N_CTL))
    for a in range(0, n, _CHUNK):
        b = min(n, a + _CHUNK)
        # the runs go to the threads one at a time (chunk size 1), not in one static block per thread: a
        # run is milliseconds of work, and on a shared machine a static split leaves one thread spinning
        # idle while the other, preempted, still has its block to finish
        with parallel_chunksize(1):
            SK.run_batch(kind[a:b], variant[a:b], G[a:b], b1n[a:b], b2n[a:b], P[a:b], traj_idx[a:b], refs, x0[a:b],
                         noise_idx[a:b], noise, n_dist[a:b], amp[a:b], freq[a:b], phase[a:b], n_neur[a:b], C0[a:b],
                         B0[a:b], n_sub, s0.plant_dt_s, s0.control_dt_s, n_ctrl, rec_every,
                         float(s0.divergence_error_m), tlim[a:b], rec_state[a:b], rec_torque[a:b], rec_fhat[a:b],
                         rec_wnorm[a:b], rec_delta[a:b], rec_sig[a:b], ctl[a:b], status[a:b])
        steps = (b - a) * n_ctrl
        done[0] += steps
        _progress_update(progress, steps, total)
    control = [_control_figures(ctl[i], s0.control_dt_s, limits[i]) for i in range(n)]
    t_rec = record_times(n_rec, rec_every * s0.control_dt_s)
    out = []
    for i, sp in enumerate(specs):
        st = int(status[i])
        diverged = st < 0
        valid = -st - 1 if diverged else st
        ref = refs[traj_idx[i], ::rec_every][:n_rec]
        out.append(SimResult(
            spec=sp, t_s=t_rec, state=rec_state[i], reference=ref, torque=rec_torque[i],
            f_true=unknown_terms(rec_state[i]), f_hat=rec_fhat[i], rbf_param_norm=rec_wnorm[i],
            diverged=diverged, diverged_at_s=float(t_rec[max(valid - 1, 0)]) if diverged else None,
            control=control[i], delta_hat=rec_delta[i, :, :2], delta_true=rec_delta[i, :, 2:],
            signals=rec_sig[i],
        ))
    return out


def simulate(specs: list[RunSpec], progress: object | Callable[[int, int], None] | None = None) -> list[SimResult]:
    """Simulate all specs as one batch; results in the order of ``specs``.

    Parameters
    ----------
    specs : list of RunSpec
    progress : tqdm-like (``update(n)``, ``total``) or callable ``(n_new_steps, total_steps)``
        Progress sink, updated in control steps.

    Returns
    -------
    list of SimResult
    """
    specs = list(specs)
    if not specs:
        return []
    for sp in specs:
        if not isinstance(sp, RunSpec):
            raise TypeError(f"simulate() takes RunSpec objects, got {type(sp).__name__}")
    groups: dict[tuple, list[int]] = {}
    for i, sp in enumerate(specs):
        key = (sp.plant_dt_s, sp.control_dt_s, sp.n_ctrl, int(sp.record_every), float(sp.divergence_error_m))
        groups.setdefault(key, []).append(i)
    total = sum(sp.n_ctrl for sp in specs)
    done = [0]
    results: list[SimResult | None] = [None] * len(specs)
    for idx in groups.values():
        for i, r in zip(idx, _run_group([specs[i] for i in idx], progress, done, total), strict=True):
            results[i] = r
    return results  # type: ignore[return-value]


class ClosedLoop:
    """The closed-loop core for a control step computed outside the compiled batch loop.

    One control period: :meth:`measure` the true state (the measurement noise row added), let the
    caller's controller compute the wheel torques from it, then :meth:`advance`: saturate (realistic
    mode), hold over ``n_sub`` RK4 plant steps with the disturbance, integrate.  Both stages are the
    compiled ones of the batch loop (:func:`sim._kernels.measure`, :func:`sim._kernels.hold`).

    Parameters
    ----------
    plant_row : ndarray (NP,)
        The true plant (:func:`plant_row`): input gains, friction, torque limit, realistic flag.
    plant_dt_s : float
        RK4 step [s].
    n_sub : int
        Plant steps per control period.
    disturbance : DisturbanceSpec or None
        External wheel-torque disturbance.  Its tones advance with every :meth:`advance`, so with a
        disturbance call :meth:`advance` once per control period, in order.
    actuator_limit_nm : float or None
        Per-wheel torque limit [N m] of the robot's actuators applied by :meth:`saturate` in every
        mode (the navigation simulation's robot); None (default): the plant row alone decides, as in
        the batch loop (clipped in realistic mode, the ideal actuator of paper eqs. 1-2 otherwise).
    """

    def __init__(self, plant_row: np.ndarray, plant_dt_s: float, n_sub: int,
                 disturbance: DisturbanceSpec | None = None, actuator_limit_nm: float | None = None):
        self.plant_row = np.ascontiguousarray(plant_row, dtype=float)
        self.actuator_limit_nm = None if actuator_limit_nm is None else float(actuator_limit_nm)
        self.plant_dt_s = float(plant_dt_s)
        self.n_sub = int(n_sub)
        if disturbance is not None:
            amp, freq, phase = disturbance.components()
        else:
            amp, freq, phase = np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2))
        self._nd = freq.shape[0]
        self._table = np.empty((self._nd, SK.ND_COLS))
        SK.disturbance_table(amp, freq, phase, self._nd, self.plant_dt_s, self._table)
        self._steps = 0

    def measure(self, x: np.ndarray, noise_row: np.ndarray | None = None) -> np.ndarray:
        """The fed-back state: ``x`` itself without noise, else a new array ``x + noise_row``."""
        if noise_row is None:
            return x
        xm = np.empty(5)
        SK.measure(np.asarray(x, dtype=float), np.asarray(noise_row, dtype=float).reshape(1, 5), 0, True, xm)
        return xm

    def saturate(self, torque: np.ndarray) -> np.ndarray:
        """The torques [N m] the actuators apply: ``torque`` clipped to ``actuator_limit_nm`` per wheel,
        or ``torque`` itself when no actuator limit was given."""
        if self.actuator_limit_nm is None:
            return torque
        return np.clip(torque, -self.actuator_limit_nm, self.actuator_limit_nm)

    def advance(self, x: np.ndarray, torque: np.ndarray, t_s: float) -> np.ndarray:
        """Advance ``x`` (float64 (5,), in place) over the control period starting at ``t_s`` [s] with
        the commanded wheel torques ``torque`` [N m] (saturated here in realistic mode); returns ``x``."""
        self._steps = SK.hold(x, float(torque[0]), float(torque[1]), self.plant_row, float(t_s), self.plant_dt_s,
                              self.n_sub, self._steps, self._nd, self._table)
        return x


def simulate_reference(spec: RunSpec) -> SimResult:
    """Simulate one spec through the controller object interface (slow; for cross-checking).

    Same closed loop as the batch kernel: :class:`ClosedLoop` measures the state (+ noise), the
    controller from the registry (``Controller.step``) computes the torques, :class:`ClosedLoop` holds,
    saturates and integrates them over ``n_sub`` RK4 steps with the disturbance.
    """
    ctrl = make_controller(spec.controller_id, spec.gains, spec.variant, spec.nominal_params, spec.control_dt_s,
                           spec.controller_torque_limit_nm)
    return simulate_controller(spec, ctrl)


def simulate_controller(spec: RunSpec, ctrl) -> SimResult:
    """Simulate one spec with the control step of ``ctrl``, any object with the
    :class:`controller.interface.TrackingController` ``step(state, reference, dt_s)`` (a law written in
    Python, say); the per-step path of :func:`simulate_reference`, so the run has the same plant,
    disturbance, noise, records and metrics as a batch run of the spec.

    ``ctrl`` is used as it is (call ``reset()`` first for a fresh run).  Recorded besides the torques when
    ``ctrl`` offers them: ``estimates()`` (f1_hat, f2_hat) and, for the built-in laws, the sliding
    surfaces and the RBF network (NaN otherwise).
    """
    t_ctrl = spec.control_times_s()
    ref = reference_array(spec.trajectory, t_ctrl)
    noise = spec.measurement_noise()
    loop = ClosedLoop(plant_row(spec.true_params, spec.mode == "realistic"), spec.plant_dt_s, spec.n_sub,
                      spec.disturbance)
    x = np.array(spec.x0, dtype=float)
    n_ctrl, rec = spec.n_ctrl, int(spec.record_every)
    n_rec = n_ctrl // rec + 1
    states = np.full((n_rec, 5), np.nan)
    torques = np.full((n_rec, 2), np.nan)
    fhat = np.full((n_rec, 2), np.nan)
    wn = np.full(n_rec, np.nan)
    dhat = np.full((n_rec, 2), np.nan)
    dtrue = np.full((n_rec, 2), np.nan)
    model = spec.nominal_params.nominal_model()
    sig = np.full((n_rec, SK.N_SIG), np.nan)
    held = np.full((n_ctrl, 2), np.nan)
    builtin = hasattr(ctrl, "_out") and hasattr(ctrl, "_G")
    estimates = getattr(ctrl, "estimates", None)
    lumped_estimates = getattr(ctrl, "lumped_estimates", None)
    limit = spec.true_params.torque_limit_nm if spec.mode == "realistic" else None
    diverged = False
    r = 0
    dt = float(spec.control_dt_s)
    for k in range(n_ctrl + 1):
        xm = loop.measure(x, noise[k] if noise is not None else None)
        u = np.asarray(ctrl.step(xm, ref[k], dt), dtype=float).reshape(2)
        recorded = k % rec == 0
        if recorded:
            states[r], torques[r] = x, u
            if estimates is not None:
                fhat[r] = estimates()
            if lumped_estimates is not None:
                dhat[r] = lumped_estimates()
            if builtin:
                wn[r] = float(np.sqrt(np.sum(ctrl.state["rbf_weights"] ** 2)))
                m = int(ctrl._G[CK.G_N_NEURONS])
                SK.record_signals(ctrl._out, ctrl._C, ctrl._B, m, int(ctrl._G[CK.G_N_INPUTS]) if m > 0 else 0,
                                  sig[r])
            r += 1
        if (not np.all(np.isfinite(u)) or not np.all(np.isfinite(x))
                or math.hypot(x[0] - ref[k, 0], x[1] - ref[k, 1]) > spec.divergence_error_m):
            diverged = True
            break
        if k == n_ctrl:
            break
        held[k] = u
        v0, w0 = x[3], x[4]
        loop.advance(x, u, k * spec.control_dt_s)
        if recorded:
            ua = u if limit is None else np.clip(u, -limit, limit)
            dtrue[r - 1] = ((x[3] - v0) / spec.control_dt_s - model.b2 * (ua[0] + ua[1]),
                            (x[4] - w0) / spec.control_dt_s - model.b1 * (ua[0] - ua[1]))
    t_rec = record_times(n_rec, rec * spec.control_dt_s)
    control = control_rate_stats(held[np.all(np.isfinite(held), axis=1)], dt, limit)
    return SimResult(spec=spec, t_s=t_rec, state=states, reference=ref[::rec][:n_rec], torque=torques,
                     f_true=unknown_terms(states), f_hat=fhat, rbf_param_norm=wn, diverged=diverged,
                     diverged_at_s=float(t_rec[max(r - 1, 0)]) if diverged else None, signals=sig,
                     control=control, delta_hat=dhat, delta_true=dtrue)
