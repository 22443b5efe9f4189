"""A navigation world in the loop: A*/TEB, lidar and plant in Python, the tracking law on the simulated chip.

As the paper's robot: the navigation computer (a ``nav.navsim.NavSimulation``: map, lidar, costmap, A*,
TEB, the reference) sends each control period the measured state and the reference as a STATE frame, and
the simulated ATmega2560 answers the torques. As in :func:`pil.loop.run_in_loop` the torques act after
the cycles the chip took from its tick to them (rounded up to whole plant steps), the encoders follow the
plant's wheels, and a step that overruns its period, a frame that missed its tick or a refused frame
fails the run (:class:`pil.loop.PilError`).

The world runs at the firmware's period (``control_dt_s``, default :data:`NAV_PERIOD_S`) instead of the
navigator's 10 ms, which the chip does not keep with the paper's 30 neurons (a whole step takes up to
15 ms in the loop). The same world then runs with the Python law at the same period and the chip's
computing times, for comparison. This module knows the navigation simulation only by what it calls
(``step``, ``navigator``, ``state_vector``, ...): ``abhsmc firmware pil WORLD.yaml`` makes it
(:func:`delayed_plant_advance` is the plant step its simulation class uses).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from controller.controllers import KIND_OF
from controller.kernel_abi import G_N_NEURONS, G_TLIM
from firmware import link as L
from pil.loop import COUNTS_PER_REV, LINK_BAUD, TELEMETRY_HZ, PilError, configure, step_refusal

#: the firmware's control period for a navigation world [s] (62.5 Hz: ABHSMC with 30 neurons keeps it)
NAV_PERIOD_S = 0.016


class ChipController:
    """The tracking controller of a :class:`nav.navsim.NavSimulation` that runs on the simulated chip.

    ``step(x, ref)`` sends the STATE frame of the period and returns the torques the chip answers;
    :attr:`delay_s` is the time from the chip's tick to them. ``reset()`` configures the chip again (the
    law's initial network, as the Python controller's reset).
    """

    def __init__(self, chip, sim, python_controller):
        self.chip, self.sim, self.py = chip, sim, python_controller
        self.k = 0
        self.delay_s = 0.0
        self.step_delays_s: list[float] = []
        self.angle = np.zeros(2)
        self.wheel_prev = None
        self.P = sim.control_dt_s
        self.P_cyc = int(round(self.P * chip.f_cpu_hz))
        self.cfg = self._config()
        self.reset()

    def _config(self) -> L.Config:
        sim, py = self.sim, self.py
        G = py.gains.to_array("corrected")
        lim = sim.controller_torque_limit_nm
        G[G_TLIM] = math.inf if lim is None else lim
        model = sim.params.nominal_model()
        tp = sim.true_params
        full = tp.torque_limit_nm if math.isfinite(tp.torque_limit_nm) else 10.0
        return L.Config(kind=KIND_OF[sim.controller_id], variant=1, n_neurons=int(G[G_N_NEURONS]),
                        period_us=int(round(self.P * 1e6)), gains=tuple(float(g) for g in G), b1=model.b1,
                        b2=model.b2, width0=float(getattr(py.gains, "width0", 1.0)), flags=0, timeout_periods=5,
                        telemetry_every=max(1, int(round(1.0 / (TELEMETRY_HZ * self.P)))),
                        torque_full_scale_nm=full, counts_per_rev=COUNTS_PER_REV,
                        wheel_radius_m=tp.wheel_radius_m, half_track_m=tp.half_track_m)

    @property
    def gains(self):
        return self.py.gains

    def reset(self) -> None:
        configure(self.chip, self.cfg)
        for _ in range(3):  # in step with the chip's timer: the next frame goes right after a step's answer
            ev = self.chip.run_frames(1, max_cycles=self.chip.f_cpu_hz)
            if any(isinstance(m, L.Output) for _, m in ev.messages()):
                return
        raise PilError("the configured chip sent no control step within 3 s")

    def set_gains(self, gains) -> None:
        self.py.set_gains(gains)
        self.cfg = self._config()
        self.reset()

    def step(self, x, ref, dt_s=None) -> np.ndarray:
        chip, P, k = self.chip, self.P, self.k
        r9 = np.concatenate([np.asarray(a, dtype=float) for a in ref]) if isinstance(ref, tuple | list) else \
            np.asarray(ref, dtype=float)
        f32 = lambda a: tuple(float(v) for v in np.asarray(a, dtype=np.float32))  # noqa: E731
        msg = L.State(t_ms=int(round(k * P * 1e3)) & 0xFFFFFFFF, xm=f32(x), ref=f32(r9),
                      v_r=float(math.hypot(r9[3], r9[4])), w_r=float(r9[5]), goal=f32(r9[:2]))
        chip.send(msg, k & 0xFF)
        xs = self.sim.state_vector  # the true wheels turn the encoders
        r, lh = self.sim.true_params.wheel_radius_m, self.sim.true_params.half_track_m
        wheel = np.array([(xs[3] + lh * xs[4]) / r, (xs[3] - lh * xs[4]) / r])
        if self.wheel_prev is not None:
            self.angle += 0.5 * P * (self.wheel_prev + wheel)
        self.wheel_prev = wheel
        tick = chip.rises[-1] + self.P_cyc
        chip.encoders_to(tick + self.P_cyc, *((self.angle + P * wheel) * COUNTS_PER_REV / (2 * math.pi)))
        ev = chip.run_frames(1, max_cycles=3 * self.P_cyc)
        outs = [m for _, m in ev.messages() if isinstance(m, L.Output)]
        if not outs:
            raise PilError(f"period {k}: the chip sent no torques within {3 * P:g} s")
        o = outs[-1]
        if o.status & (L.ST_OVERRUN | L.ST_BRAKE | L.ST_TIMEOUT) or o.step_cycles >= self.P_cyc:
            frame_cycles = len(L.encode(L.State(0, (0.0,) * 5, (0.0,) * 9))) * 10 * chip.f_cpu_hz // LINK_BAUD
            raise PilError(f"period {k}: " + step_refusal(o, P, chip.f_cpu_hz, frame_cycles))
        if o.state_seq != (k & 0xFF) or o.age_periods != 0:
            raise PilError(f"period {k}: the frame of this period came after the tick")
        if o.frames_bad:
            raise PilError(f"period {k}: the chip refused {o.frames_bad} frame(s)")
        self.delay_s = o.step_cycles / chip.f_cpu_hz
        self.step_delays_s.append(self.delay_s)
        self.k += 1
        return np.array(o.torque_nm, dtype=float)


def delayed_plant_advance(sim, x, torque, delay_s: float) -> np.ndarray:
    """One period of ``sim``'s plant from ``x``: its previous torques for ``delay_s`` (rounded up to whole
    plant steps), then ``torque`` (the chip's, once it has computed them) for the rest of the period."""
    x = np.array(x, dtype=float)
    prev = getattr(sim, "_u_prev", np.zeros(2))
    n = sim._substeps
    n1 = min(n, int(math.ceil(delay_s / sim.plant_dt_s - 1e-9)))
    loop = sim._loop
    if n1 > 0:
        loop.n_sub = n1
        loop.advance(x, prev, sim.t_s)
    if n - n1 > 0:
        loop.n_sub = n - n1
        loop.advance(x, torque, sim.t_s + n1 * sim.plant_dt_s)
    loop.n_sub = n
    sim._u_prev = np.array(torque, dtype=float)
    return x


def world_at_period(world, control_dt_s: float):
    """``world`` with its navigator's control period set to ``control_dt_s`` [s]."""
    return dataclasses.replace(world, navigator=dataclasses.replace(world.navigator, control_period_s=control_dt_s))


#: the navigator states that end a run
DONE_STATES = ("goal_reached", "failed", "idle", "fault")


def _run(sim, n_max: int, progress=None) -> None:
    for _ in range(n_max):
        sim.step()
        if progress is not None:
            progress(1, n_max)
        if str(sim.navigator.state) in DONE_STATES:
            break


def run_world_on_chip(make_sim, summarize, n_neurons: int, max_time_s: float, build_dir: Path,
                      control_dt_s: float = NAV_PERIOD_S, progress=None) -> dict:
    """Run a navigation world with the law on the simulated chip, then with the Python law at the same
    period and the chip's computing times; returns the record of ``pil_nav.json``.

    ``make_sim()`` gives a new navigation simulation of the world at ``control_dt_s`` whose plant step is
    :func:`delayed_plant_advance` with the delay ``sim.delay_of()``; ``summarize(sim)`` its outcome
    (``goal_reached``, ``nav_state``, ``time_s``, ``final_goal_distance_m``, ``metrics``).
    """
    from pil.build import ensure_built
    from pil.chip import SimulatedMega
    from pil.loop import elf_memory, query_status
    from pil.report import F_CPU_HZ, MCU

    sim = make_sim()
    prod = ensure_built(build_dir, max(n_neurons, 1) if n_neurons else 30)
    n_max = int(round(max_time_s / control_dt_s))
    with SimulatedMega(prod.elf, prod.runner, F_CPU_HZ) as chip:
        ctrl = ChipController(chip, sim, sim._controller)
        sim.navigator.controller = ctrl
        sim.delay_of = lambda: ctrl.delay_s
        start = chip.rises[-1] if chip.rises else 0
        _run(sim, n_max, progress)
        status = query_status(chip, 2)
        pulses = [b - a for a, b in chip.pulses if a > start]
    chip_run = summarize(sim)
    delays = list(ctrl.step_delays_s)
    py = make_sim()  # the Python law in the same loop: the chip's computing time of each period
    py.delay_of = lambda: delays[min(py._k, len(delays) - 1)] if delays else 0.0
    _run(py, n_max)
    py_run = summarize(py)
    mem = elf_memory(prod.elf)
    P_cyc = control_dt_s * F_CPU_HZ
    return {
        "mcu": MCU, "f_cpu_hz": F_CPU_HZ, "control_dt_s": control_dt_s,
        "controller": sim.controller_id, "neurons": n_neurons, "steps": len(delays),
        "step_cycles_max": int(max(pulses)) if pulses else None,
        "step_us_max": float(max(pulses) / F_CPU_HZ * 1e6) if pulses else None,
        "load_max": float(max(pulses) / P_cyc) if pulses else None,
        "torque_delay_us_max": float(max(delays) * 1e6) if delays else None,
        "flash_bytes": mem["flash_bytes"], "sram_bytes": int(status.static_ram_bytes + status.stack_peak_bytes),
        "frames_ok": int(status.frames_ok), "frames_bad": int(status.frames_bad), "overruns": int(status.overruns),
        "goal_reached": chip_run["goal_reached"], "nav_state": chip_run["nav_state"], "time_s": chip_run["time_s"],
        "final_goal_distance_m": chip_run["final_goal_distance_m"],
        "python_goal_reached": py_run["goal_reached"], "python_nav_state": py_run["nav_state"],
        "python_time_s": py_run["time_s"], "python_final_goal_distance_m": py_run["final_goal_distance_m"],
        "final_position_difference_m": float(math.hypot(*(sim.state_vector[:2] - py.state_vector[:2]))),
        "metrics": chip_run["metrics"], "python_metrics": py_run["metrics"],
    }
