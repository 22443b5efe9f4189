"""The law on the simulated Mega 2560 behind :class:`controller.interface.TrackingController`.

:class:`ChipController` is what the navigator sees of the paper's robot board: each control period it
sends the serial link's STATE frame (the measured state, the reference and its derivatives, ``v_r``,
``ω_r`` and the goal) to the firmware on a simulated ATmega2560 (:class:`pil.chip.SimulatedMega`) and
returns the torques of the board's OUTPUT answer. The navigation (A*, TEB, the reference) stays on the
navigation computer, in Python, and does not know that the law runs on the chip.

The chip's I2C writes to the ESP32 (three telemetry frames every ``telemetry_every`` periods) go to
``i2c_sink``, e.g. :class:`pil.esp32.Esp32Link`, which hands them to the ESP32's link logic.

The torques act from the tick on (the robot's plant holds one torque pair over the period); the time
the chip took (``step_us``) is reported, and a step that overruns its period is counted
(:attr:`ChipController.overruns`), not fatal: a robot on the page keeps driving and shows its load.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from controller.controllers import KIND_OF, make_controller
from controller.kernel_abi import G_N_NEURONS, G_TLIM
from firmware import link as L
from pil.chip import ChipError, SimulatedMega
from pil.loop import COUNTS_PER_REV, TELEMETRY_HZ


class ChipController:
    """A tracking controller whose law runs in the firmware on a simulated ATmega2560.

    Parameters
    ----------
    chip : pil.chip.SimulatedMega
        The simulated board, started on the firmware built for ``gains.n_neurons`` neurons (or more).
    controller_id : str
        ``bhsmc``, ``abhsmc`` or ``rbfn_sosmc``.
    robot_params : sim.dynamics.RobotParams
        The nominal model the law is designed on (``b1``, ``b2``) and the wheel radius and half track
        the firmware's encoders use.
    control_dt_s : float
        The control period [s]; the firmware's timer runs at it (a whole number of microseconds, 1–32 ms).
    gains : dict or gains object, optional
        The controller's gains (defaults of :mod:`controller.gains` when None).
    torque_limit_nm : float or None
        The per-wheel actuator limit the corrected law allocates within [N m].
    goal : callable, optional
        ``goal() -> (x_m, y_m) or None``: the goal the STATE frame carries (its distance is telemetry).
    i2c_sink : callable, optional
        Called with the list of I2C write transactions (bytes) of each period.
    on_board_lost : callable, optional
        Called with the reason when the board stops answering (its runner ended or sent nothing for
        twelve periods), before :class:`pil.chip.ChipError` is raised: a robot whose board is gone stops.
    """

    def __init__(self, chip: SimulatedMega, controller_id: str, robot_params, control_dt_s: float, gains=None,
                 torque_limit_nm: float | None = None, goal: Callable[[], object] | None = None,
                 i2c_sink: Callable[[list], None] | None = None, on_board_lost: Callable[[str], None] | None = None):
        self.chip = chip
        self.controller_id = controller_id
        self.control_dt_s = float(control_dt_s)
        self._params = robot_params
        self._goal = goal
        self._sink = i2c_sink
        self._lost = on_board_lost
        # the Python law owns the gains (their checks are the service's) and gives the torques the
        # float64 kernel would have given the same inputs
        self.shadow = make_controller(controller_id, gains=gains, variant="corrected",
                                      robot_params=robot_params.nominal_model(), control_dt_s=control_dt_s,
                                      torque_limit_nm=torque_limit_nm)
        self.variant = self.shadow.variant
        self._limit = torque_limit_nm
        self._period_cyc = int(round(self.control_dt_s * chip.f_cpu_hz))
        self._seq = 0
        #: control steps run on the chip, those over their period, answers that used an older frame
        self.steps = 0
        self.overruns = 0
        self.late_frames = 0
        #: the newest step's time [µs] and the worst so far; the worst |T_chip - T_python| [N m]
        self.step_us = 0.0
        self.step_us_max = 0.0
        self.torque_diff_max_nm = 0.0
        self.last_output: L.Output | None = None
        self._configure()

    # ------------------------------------------------------------------ the TrackingController protocol
    @property
    def gains(self):
        return self.shadow.gains

    @property
    def load(self) -> float:
        """The newest step's time over the period."""
        return self.step_us * 1e-6 / self.control_dt_s

    def set_gains(self, gains) -> None:
        """Check the gains with the Python law's rules (raises ``controller.GainError``), then send them
        to the board in a new CONFIG (the board checks them again against the same ranges)."""
        old = self.shadow.gains
        self.shadow.set_gains(gains)
        try:
            self._configure()
        except ChipError:
            self.shadow.set_gains(old)
            raise

    def reset(self) -> None:
        """The board's law back to its initial state (a CONFIG re-initialises it), and the Python law's."""
        self.shadow.reset()
        self._configure()

    def step(self, state, reference, dt_s: float | None = None) -> np.ndarray:
        """One period on the chip: STATE frame in, the OUTPUT frame's torques ``[T1 right, T2 left]`` [N m] out."""
        try:
            return self._step(state, reference)
        except ChipError as exc:
            if self._lost is not None:
                self._lost(str(exc))
            raise

    def _step(self, state, reference) -> np.ndarray:
        q, dq, ddq = (np.asarray(a, dtype=float).reshape(3) for a in reference)
        xm = np.asarray(state, dtype=float).reshape(5)
        ref = np.concatenate([q, dq, ddq])
        goal = self._goal() if self._goal is not None else None
        gxy = (float(goal[0]), float(goal[1])) if goal is not None else (float(q[0]), float(q[1]))
        v_r = math.hypot(dq[0], dq[1]) * (1.0 if math.cos(q[2]) * dq[0] + math.sin(q[2]) * dq[1] >= 0 else -1.0)
        self._seq = (self._seq + 1) & 0xFF
        t_ms = int(round(self.steps * self.control_dt_s * 1e3)) & 0xFFFFFFFF
        self.chip.send(L.State(t_ms=t_ms, xm=_f32(xm), ref=_f32(ref), v_r=float(np.float32(v_r)),
                               w_r=float(np.float32(dq[2])), goal=_f32(gxy)), self._seq)
        # the encoders follow the wheels: aimed at the angle a period after the coming tick
        p = self._params
        wheel = np.array([(xm[3] + p.half_track_m * xm[4]) / p.wheel_radius_m,
                          (xm[3] - p.half_track_m * xm[4]) / p.wheel_radius_m])
        # (from where the board's encoders are: a controller made later on the same board goes on from there)
        tick = self.chip.rises[-1] + self._period_cyc
        target = np.array(self.chip.encoder_target) + self.control_dt_s * wheel * COUNTS_PER_REV / (2 * math.pi)
        self.chip.encoders_to(tick + self._period_cyc, *target)
        out = None
        for _ in range(4):
            ev = self.chip.run_frames(1, max_cycles=3 * self._period_cyc)
            if self._sink is not None and ev.i2c:
                self._sink(ev.i2c)
            outs = [m for _, m in ev.messages() if isinstance(m, L.Output)]
            if outs:
                out = outs[-1]
                if out.state_seq == self._seq:
                    break
        if out is None:
            raise ChipError(f"the simulated board sent no torques within {12 * self.control_dt_s:g} s")
        self.last_output = out
        self.steps += 1
        if out.state_seq != self._seq or out.age_periods:
            self.late_frames += 1
        self.step_us = out.step_cycles / self.chip.f_cpu_hz * 1e6
        self.step_us_max = max(self.step_us_max, self.step_us)
        if out.step_cycles >= self._period_cyc or out.status & L.ST_OVERRUN:
            self.overruns += 1
        torque = np.array(out.torque_nm, dtype=float)
        py = self.shadow.step(np.array(_f32(xm)), np.array(_f32(ref)).reshape(3, 3))
        if np.all(np.isfinite(py)) and np.all(np.isfinite(torque)):
            self.torque_diff_max_nm = max(self.torque_diff_max_nm, float(np.max(np.abs(torque - py))))
        return torque

    # ------------------------------------------------------------------ the board
    def config(self) -> L.Config:
        """The CONFIG frame of this controller, period and robot."""
        G = self.shadow.gains.to_array(self.variant)
        G[G_TLIM] = math.inf if self._limit is None else self._limit
        model = self._params.nominal_model()
        period_us = int(round(self.control_dt_s * 1e6))
        if abs(period_us * 1e-6 - self.control_dt_s) > 1e-12 or not 1000 <= period_us <= 32000:
            raise ChipError(f"the control period {self.control_dt_s} s must be a whole number of microseconds "
                            "in [1, 32] ms for the firmware's timer")
        lim = self._params.torque_limit_nm if math.isfinite(self._params.torque_limit_nm) else 10.0
        return L.Config(kind=KIND_OF[self.controller_id], variant=1 if self.variant == "corrected" else 0,
                        n_neurons=int(G[G_N_NEURONS]), period_us=period_us, gains=tuple(float(g) for g in G), b1=model.b1,
                        b2=model.b2, width0=float(getattr(self.shadow.gains, "width0", 1.0)), timeout_periods=5,
                        telemetry_every=max(1, int(round(1.0 / (TELEMETRY_HZ * self.control_dt_s)))),
                        torque_full_scale_nm=lim, counts_per_rev=COUNTS_PER_REV,
                        wheel_radius_m=self._params.wheel_radius_m, half_track_m=self._params.half_track_m)

    def _configure(self) -> None:
        from pil.loop import PilError, configure

        try:
            configure(self.chip, self.config())
        except PilError as exc:
            raise ChipError(str(exc)) from None
        # in step with the board's timer: the next frame goes right after a step's answer
        for _ in range(3):
            ev = self.chip.run_frames(1, max_cycles=self.chip.f_cpu_hz)
            if any(isinstance(m, L.Output) for _, m in ev.messages()):
                return
        raise ChipError("the configured board sent no control step within 3 s")

    def status(self) -> dict:
        """The board as the page shows it: firmware, load and counters."""
        o = self.last_output
        return {"mcu": "atmega2560", "f_cpu_hz": self.chip.f_cpu_hz, "controller": self.controller_id,
                "neurons": int(self.shadow.gains.to_array(self.variant)[G_N_NEURONS]), "steps": self.steps,
                "step_us": self.step_us, "step_us_max": self.step_us_max, "load": self.load,
                "overruns": self.overruns, "late_frames": self.late_frames,
                "frames_ok": o.frames_ok if o else 0, "frames_bad": o.frames_bad if o else 0,
                "torque_diff_max_nm": self.torque_diff_max_nm}


def _f32(x) -> tuple:
    """Values as the chip sees them (float32)."""
    return tuple(float(v) for v in np.asarray(x, dtype=np.float32).astype(float).ravel())
