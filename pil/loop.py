"""A scenario in the loop: the plant in Python (:mod:`sim`), the control law on the simulated ATmega2560.

Each control period ``k`` (period ``P = simulation.control_dt_s``):

1. the plant's state at ``t_k = k P`` (with the scenario's measurement noise) and the reference go to
   the chip as one STATE frame, together with the wheel speeds its encoder inputs follow;
2. the chip's timer fires at ``t_k``, the firmware runs the law and answers an OUTPUT frame with the
   torques and the cycles the step took since the tick (``tau_k``);
3. the plant integrates the period with the previous torques for ``tau_k`` (rounded up to whole plant
   steps) and the new ones for the rest: the torques act after the time the chip took.

The frame for period ``k`` is written as soon as the chip has answered period ``k - 1`` (the plant's
state at ``t_k`` depends only on torques applied before it); it must reach the chip before the tick.
A step that ends after its period, an OUTPUT that did not use the STATE frame of its period, or a
refused frame fails the run (:class:`PilError`), never a warning.

The same scenario then runs with the Python law at the same period (:func:`sim.engine.simulate`, no
computing delay), and a Python controller fed the chip's inputs step by step gives the torque
difference of the float32 chip against the float64 kernel.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller.controllers import KIND_OF, make_controller
from controller.kernel_abi import G_N_NEURONS, G_TLIM
from firmware import link as L
from pil.chip import SimulatedMega

#: baud rate of the firmware's serial link [bit/s] (main.c LINK_BAUD); 10 bits per byte (8N1)
LINK_BAUD = 1_000_000
#: encoder counts per wheel revolution the simulated robot has (600-line encoders, x4)
COUNTS_PER_REV = 2400
#: I2C telemetry rate [Hz] (firmware/common/abhsmc_i2c_frame.h ABHSMC_TELEMETRY_RATE_HZ)
TELEMETRY_HZ = 10.0


class PilError(RuntimeError):
    """The run in the loop failed: an overrun, a refused frame, or a chip that stopped answering."""


@dataclass
class PilRun:
    """The records of a run in the loop (one row per control period)."""

    t_s: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    torque: np.ndarray
    torque_python: np.ndarray
    step_cycles: np.ndarray
    delay_cycles: np.ndarray
    enc_wheel_rad_s: np.ndarray
    i2c_frames: list
    status: object


def config_of(spec, flags: int = 0) -> L.Config:
    """The CONFIG frame of a :class:`sim.engine.RunSpec`: its law, gains, period and robot."""
    G = spec.gains.to_array(spec.variant)
    lim = spec.controller_torque_limit_nm
    G[G_TLIM] = math.inf if lim is None else lim
    model = spec.nominal_params.nominal_model()
    n = int(G[G_N_NEURONS])
    period_us = int(round(spec.control_dt_s * 1e6))
    if abs(period_us * 1e-6 - spec.control_dt_s) > 1e-12:
        raise PilError(f"simulation.control_dt_s {spec.control_dt_s} s is not a whole number of microseconds, "
                       "which the firmware's timer needs")
    tp = spec.true_params
    full = tp.torque_limit_nm if math.isfinite(tp.torque_limit_nm) else 10.0
    return L.Config(kind=KIND_OF[spec.controller_id], variant=1 if spec.variant == "corrected" else 0,
                    n_neurons=n, period_us=period_us, gains=tuple(float(g) for g in G), b1=model.b1, b2=model.b2,
                    width0=float(getattr(spec.gains, "width0", 1.0)), flags=flags, timeout_periods=5,
                    telemetry_every=max(1, int(round(1.0 / (TELEMETRY_HZ * spec.control_dt_s)))),
                    torque_full_scale_nm=full, counts_per_rev=COUNTS_PER_REV,
                    wheel_radius_m=tp.wheel_radius_m, half_track_m=tp.half_track_m)


def _f32(x) -> tuple:
    """Values as the chip sees them (float32)."""
    a = np.asarray(x, dtype=np.float32).astype(float)
    return tuple(float(v) for v in a)


def configure(chip: SimulatedMega, cfg: L.Config) -> None:
    """Send CONFIG and check the chip took it (a QUERY's STATUS says configured, no frame refused)."""
    chip.send(cfg, 0)
    s = query_status(chip, 1)
    if not s.configured or s.frames_bad:
        bad = {L.ERRORS[i]: c for i, c in enumerate(s.bad) if c and i}
        raise PilError(f"the firmware refused the configuration (refused frames by kind: {bad}); check the "
                       "gains against their ranges (docs/controllers.md) and the neurons the firmware was built for")


def query_status(chip: SimulatedMega, seq: int) -> L.Status:
    """Send a QUERY and return the chip's STATUS answer (within 1 s of chip time)."""
    chip.send(L.Query(), seq)
    end = None
    while True:
        ev = chip.run_frames(1, max_cycles=chip.f_cpu_hz)
        end = ev.cycle + chip.f_cpu_hz if end is None else end
        st = [m for _, m in ev.messages() if isinstance(m, L.Status)]
        if st:
            return st[-1]
        if ev.result != "ok" or ev.cycle > end:
            raise PilError("the simulated chip did not answer a QUERY within 1 s")


def step_refusal(o, period_s: float, f_cpu_hz: int, frame_cycles: int) -> str:
    """Why a control step's answer ``o`` (:class:`firmware.link.Output`) ends the run, from its status bits
    and its time: the law too slow for the period, a braked step, or a step late after another."""
    took = f"{o.step_cycles} cycles ({o.step_cycles / f_cpu_hz * 1e3:.3f} ms)"
    flags = [name for bit, name in ((L.ST_BRAKE, "braked"), (L.ST_TIMEOUT, "link timed out"),
                                    (L.ST_OVERRUN, "overrun"), (L.ST_NONFINITE, "non-finite torque"))
             if o.status & bit]
    status = f"status 0x{o.status:02x}: {', '.join(flags) or 'none'}"
    longer = "use a longer control_dt_s (the firmware runs the paper's law at 0.016 s)"
    if o.step_cycles >= period_s * f_cpu_hz:
        return (f"the control step took {took}, over the period of {period_s * 1e3:g} ms ({status}); the law "
                f"is too slow for this control_dt_s on a {f_cpu_hz / 1e6:g} MHz chip; {longer}")
    if o.status & L.ST_NONFINITE:
        return f"the law returned a non-finite torque and the chip braked ({status}); the step took {took}"
    why = []
    if o.status & (L.ST_BRAKE | L.ST_TIMEOUT):
        why.append(f"no fresh STATE frame had come when the step ran (one takes "
                   f"{frame_cycles / f_cpu_hz * 1e3:.2f} ms on the line at {LINK_BAUD} baud, the period is "
                   f"{period_s * 1e3:g} ms)")
    if o.status & L.ST_OVERRUN:
        why.append("a step before this one ended after its period (the CONFIG frame's check and the law's "
                   "start count there too)")
    return f"the chip's answer says {status}: {'; '.join(why)}; the step itself took {took}; {longer}"


def run_in_loop(spec, chip: SimulatedMega, progress=None) -> PilRun:
    """Run ``spec`` (:class:`sim.engine.RunSpec`) with the law on ``chip``; the records of every period."""
    from sim.engine import ClosedLoop, _plant_row
    from sim.trajectories import reference_array

    cfg = config_of(spec)
    configure(chip, cfg)
    # in step with the chip's timer: the frame of period 0 goes right after a step's answer
    for _ in range(3):
        ev = chip.run_frames(1, max_cycles=chip.f_cpu_hz)
        if any(isinstance(m, L.Output) for _, m in ev.messages()):
            break
    else:
        raise PilError("the configured chip sent no control step within 3 s")
    start_cycle = ev.cycle
    angle = np.zeros(2)  # wheel angles [rad] since the start
    wheel_prev = np.zeros(2)
    P = spec.control_dt_s
    P_cyc = int(round(P * chip.f_cpu_hz))
    n_ctrl = spec.n_ctrl
    ref = reference_array(spec.trajectory, spec.control_times_s())
    noise = spec.measurement_noise()
    loop = ClosedLoop(_plant_row(spec.true_params, spec.mode == "realistic"), spec.plant_dt_s, spec.n_sub,
                      spec.disturbance)
    shadow = make_controller(spec.controller_id, spec.gains, spec.variant, spec.nominal_params, P,
                             spec.controller_torque_limit_nm)
    r, L_half = spec.true_params.wheel_radius_m, spec.true_params.half_track_m
    x = np.array(spec.x0, dtype=float)
    u_prev = np.zeros(2)
    states = np.full((n_ctrl + 1, 5), np.nan)
    torques = np.full((n_ctrl + 1, 2), np.nan)
    torques_py = np.full((n_ctrl + 1, 2), np.nan)
    step_cyc = np.zeros(n_ctrl + 1, dtype=np.int64)
    delay_cyc = np.zeros(n_ctrl + 1, dtype=np.int64)
    wheels = np.zeros((n_ctrl + 1, 2))
    i2c: list = []
    state_bytes = len(L.encode(L.State(0, (0.0,) * 5, (0.0,) * 9)))
    tx_cyc = state_bytes * 10 * chip.f_cpu_hz // LINK_BAUD
    for k in range(n_ctrl + 1):
        xm = loop.measure(x, noise[k] if noise is not None else None)
        rk = ref[k]
        v_r = float(math.hypot(rk[3], rk[4]))
        msg = L.State(t_ms=int(round(k * P * 1e3)) & 0xFFFFFFFF, xm=_f32(xm), ref=_f32(rk), v_r=v_r, w_r=float(rk[5]),
                      goal=_f32(rk[:2]))
        chip.send(msg, k & 0xFF)
        # the encoders follow the plant's wheels at its rates: from here they aim at the wheel angle one
        # period after the coming tick (the angle at the tick plus a period at today's speed), so they
        # pass the tick close to the plant's angle with edges at the wheels' own rate (no bursts)
        wheel_k = np.array([(x[3] + L_half * x[4]) / r, (x[3] - L_half * x[4]) / r])
        if k > 0:
            angle += 0.5 * P * (wheel_prev + wheel_k)  # trapezoid over the period [rad]
        wheel_prev = wheel_k
        tick_k = chip.rises[-1] + P_cyc  # the tick that serves this frame: a period after the last step began
        chip.encoders_to(tick_k + P_cyc, *((angle + P * wheel_k) * COUNTS_PER_REV / (2 * math.pi)))
        ev = chip.run_frames(1, max_cycles=3 * P_cyc)
        outs = [m for _, m in ev.messages() if isinstance(m, L.Output)]
        i2c.extend(ev.i2c)
        if not outs:
            last = (f"; the step before took {delay_cyc[k - 1] / chip.f_cpu_hz * 1e3:.2f} ms to its torques" if k else "")
            raise PilError(f"period {k}: the chip sent no torques within {3 * P:g} s{last}; the wheels turn at "
                           f"{np.max(np.abs(wheel_k)):.3g} rad/s ({np.sum(np.abs(wheel_k)) * COUNTS_PER_REV / (2 * math.pi):.4g} "
                           "encoder interrupts per second), the position error is "
                           f"{math.hypot(x[0] - rk[0], x[1] - rk[1]):.3g} m: a loop that diverges with the computing "
                           "delay loads the chip with encoder interrupts until its steps miss their period")
        o = outs[-1]
        if o.status & (L.ST_OVERRUN | L.ST_BRAKE | L.ST_TIMEOUT) or o.step_cycles >= P_cyc:
            raise PilError(f"period {k}: " + step_refusal(o, P, chip.f_cpu_hz, tx_cyc))
        if o.state_seq != (k & 0xFF) or o.age_periods != 0:
            prev = (f"the previous step put its torques out {delay_cyc[k - 1] / chip.f_cpu_hz * 1e3:.2f} ms after "
                    f"its tick, then its answer" if k else "the answer of the step before")
            raise PilError(f"period {k}: the frame of this period came after the tick, so the step ran with an old "
                           f"one: {prev} and this frame ({state_bytes} bytes, "
                           f"{tx_cyc / chip.f_cpu_hz * 1e3:.2f} ms at {LINK_BAUD} baud) go over the line, which "
                           f"does not fit in the period of {P * 1e3:g} ms; use a longer control_dt_s (at most "
                           f"the law's stability bound) or a faster law (fewer neurons)")
        if o.frames_bad:
            raise PilError(f"period {k}: the chip refused {o.frames_bad} frame(s)")
        u = np.array(o.torque_nm, dtype=float)
        u_py = shadow.step(np.array(_f32(xm)), np.array(_f32(rk)))
        states[k], torques[k], torques_py[k] = x, u, u_py
        delay_cyc[k] = o.step_cycles
        wheels[k] = o.wheel_rad_s
        if not np.all(np.isfinite(x)) or math.hypot(x[0] - rk[0], x[1] - rk[1]) > spec.divergence_error_m:
            raise PilError(f"period {k}: the run diverged (position error over {spec.divergence_error_m} m)")
        if k == n_ctrl:
            break
        # the old torques until the chip's new ones are out (rounded up to whole plant steps), then the new
        advance_delayed(loop, spec, x, u_prev, u, k, o.step_cycles / chip.f_cpu_hz)
        u_prev = u
        if progress is not None:
            progress(1, n_ctrl)
    status = query_status(chip, 2)  # (runs the chip on: the last step's pulse ends)
    pulses = [p for p in chip.pulses if p[0] > start_cycle]
    if len(pulses) < n_ctrl + 1:
        raise PilError(f"the step pin showed {len(pulses)} control steps for {n_ctrl + 1} answers")
    step_cyc[:] = [b - a for a, b in pulses[:n_ctrl + 1]]
    return PilRun(t_s=spec.control_times_s(), state=states, reference=ref, torque=torques, torque_python=torques_py,
                  step_cycles=step_cyc, delay_cycles=delay_cyc, enc_wheel_rad_s=wheels, i2c_frames=i2c, status=status)


def advance_delayed(loop, spec, x: np.ndarray, u_prev: np.ndarray, u: np.ndarray, k: int, delay_s: float) -> None:
    """Advance the plant ``x`` over period ``k``: ``u_prev`` for ``delay_s`` (rounded up to whole plant
    steps), then ``u`` for the rest of the period."""
    n1 = min(spec.n_sub, int(math.ceil(delay_s / spec.plant_dt_s - 1e-9)))
    t0 = k * spec.control_dt_s
    if n1 > 0:
        loop.n_sub = n1
        loop.advance(x, u_prev, t0)
    if spec.n_sub - n1 > 0:
        loop.n_sub = spec.n_sub - n1
        loop.advance(x, u, t0 + n1 * spec.plant_dt_s)
    loop.n_sub = spec.n_sub


def run_python_delayed(spec, delays_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same loop with the Python law: its torques act after ``delays_s[k]`` in period ``k`` (the chip's).

    Returns the states, references and torques of every period.
    """
    from sim.engine import ClosedLoop, _plant_row
    from sim.trajectories import reference_array

    ctrl = make_controller(spec.controller_id, spec.gains, spec.variant, spec.nominal_params, spec.control_dt_s,
                           spec.controller_torque_limit_nm)
    ref = reference_array(spec.trajectory, spec.control_times_s())
    noise = spec.measurement_noise()
    loop = ClosedLoop(_plant_row(spec.true_params, spec.mode == "realistic"), spec.plant_dt_s, spec.n_sub,
                      spec.disturbance)
    x = np.array(spec.x0, dtype=float)
    u_prev = np.zeros(2)
    n = spec.n_ctrl
    states, torques = np.full((n + 1, 5), np.nan), np.full((n + 1, 2), np.nan)
    for k in range(n + 1):
        u = ctrl.step(loop.measure(x, noise[k] if noise is not None else None), ref[k])
        states[k], torques[k] = x, u
        if k == n or not np.all(np.isfinite(x)):
            break
        advance_delayed(loop, spec, x, u_prev, u, k, float(delays_s[k]))
        u_prev = u
    return states, ref, torques


def elf_memory(elf: Path) -> dict:
    """Flash and static SRAM of the firmware [bytes], from its ELF section headers (as avr-size counts)."""
    data = Path(elf).read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 1:
        raise PilError(f"{elf} is not a 32-bit ELF file")
    shoff, = struct.unpack_from("<I", data, 0x20)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", data, 0x2E)
    secs = []
    for i in range(shnum):
        name, _typ, _flags, _addr, off, size = struct.unpack_from("<IIIIII", data, shoff + i * shentsize)
        secs.append((name, off, size))
    stroff = secs[shstrndx][1]
    sizes = {}
    for name, _off, size in secs:
        end = data.index(b"\0", stroff + name)
        sizes[data[stroff + name:end].decode()] = size
    text, dat, bss = sizes.get(".text", 0), sizes.get(".data", 0), sizes.get(".bss", 0)
    return {"flash_bytes": text + dat, "static_sram_bytes": dat + bss}
