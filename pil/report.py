"""``abhsmc firmware pil``: one scenario in the loop, its record (``pil.json``) and its figure."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from controller.kernel_abi import G_N_NEURONS
from firmware import link as L
from pil.build import ensure_built
from pil.chip import SimulatedMega
from pil.loop import PilError, elf_memory, run_in_loop, run_python_delayed

MCU = "atmega2560"
F_CPU_HZ = 16_000_000


def _final_error(state: np.ndarray, reference: np.ndarray) -> float:
    return float(math.hypot(state[-1, 0] - reference[-1, 0], state[-1, 1] - reference[-1, 1]))


def pil_record(cfg, spec, build_dir: Path, progress=None, say=None) -> tuple[dict, dict]:
    """Run scenario ``cfg`` (its RunSpec ``spec``) in the loop and with the Python law.

    Returns the ``pil.json`` record and the figure (a plotly dict).
    """
    from sim.engine import simulate

    spec = dataclasses.replace(spec, record_every=1)
    n = int(spec.gains.to_array(spec.variant)[G_N_NEURONS])
    prod = ensure_built(build_dir, max(n, 1) if n else 30, progress=say)
    with SimulatedMega(prod.elf, prod.runner, F_CPU_HZ) as chip:
        run = run_in_loop(spec, chip, progress=progress)
    (ideal,) = simulate([spec])  # the Python law at the same period, no computing time (abhsmc run)
    delays = run.delay_cycles / F_CPU_HZ
    py_state, py_ref, _ = run_python_delayed(spec, delays)  # the Python law, the chip's computing times
    if not np.all(np.isfinite(py_state)):
        raise PilError("the Python run of this scenario diverged; nothing to compare the chip with")
    P_cyc = spec.control_dt_s * F_CPU_HZ
    st: L.Status = run.status
    mem = elf_memory(prod.elf)
    dT = np.abs(run.torque - run.torque_python)
    scale = np.maximum(1.0, np.abs(run.torque_python))
    # the encoders against the plant: the chip's wheel speed at step k is the mean over [t_(k-1), t_k]
    r, lh = spec.true_params.wheel_radius_m, spec.true_params.half_track_m
    wheel = np.column_stack([(run.state[:, 3] + lh * run.state[:, 4]) / r, (run.state[:, 3] - lh * run.state[:, 4]) / r])
    mean = 0.5 * (wheel[1:-1] + wheel[2:])
    enc_err = float(np.max(np.abs(run.enc_wheel_rad_s[3:] - mean[1:]))) if len(wheel) > 4 else None
    rec = {
        "scenario": cfg.name, "mcu": MCU, "f_cpu_hz": F_CPU_HZ, "control_dt_s": spec.control_dt_s,
        "controller": spec.controller_id, "variant": spec.variant, "neurons": n,
        "steps": int(len(run.t_s)),
        "step_cycles_max": int(run.step_cycles.max()),
        "step_us_max": float(run.step_cycles.max() / F_CPU_HZ * 1e6),
        "load_max": float(run.step_cycles.max() / P_cyc),
        "torque_delay_us_max": float(run.delay_cycles.max() / F_CPU_HZ * 1e6),
        "flash_bytes": mem["flash_bytes"],
        "sram_static_bytes": int(st.static_ram_bytes),
        "stack_peak_bytes": int(st.stack_peak_bytes),
        "sram_bytes": int(st.static_ram_bytes + st.stack_peak_bytes),
        "frames_ok": int(st.frames_ok), "frames_bad": int(st.frames_bad),
        "frames_bad_by_kind": {L.ERRORS[i]: int(c) for i, c in enumerate(st.bad) if i},
        "overruns": int(st.overruns), "link_timeouts": int(st.timeouts), "resets": int(st.reset_flags != 1),
        "i2c_transactions": len(run.i2c_frames), "i2c_errors": int(st.i2c_errors),
        "encoder_speed_error_max_rad_s": enc_err,
        "final_position_error_m": _final_error(run.state, run.reference),
        "python_final_position_error_m": _final_error(py_state, py_ref),
        "final_position_difference_m": float(math.hypot(*(run.state[-1, :2] - py_state[-1, :2]))),
        "max_position_difference_m": float(np.max(np.hypot(*(run.state[:, :2] - py_state[:, :2]).T))),
        "python_no_delay_final_position_error_m": (None if ideal.diverged else _final_error(ideal.state,
                                                                                          ideal.reference)),
        "no_delay_final_position_difference_m": (None if ideal.diverged else float(
            math.hypot(*(run.state[-1, :2] - ideal.state[-1, :2])))),
        "max_torque_diff_nm": float(np.max(dT)),
        "max_torque_diff_rel": float(np.max(dT / scale)),
    }
    return rec, pil_figure(run, py_state, py_ref, ideal, rec)


def pil_figure(run, py_state, py_ref, ideal, rec: dict) -> dict:
    """Path, position error, torques (chip and Python) and the step time of every period."""
    from plotly.subplots import make_subplots

    t = run.t_s
    fig = make_subplots(rows=2, cols=2, subplot_titles=(
        "path [m]", "position error [m]", "wheel torques [N m]: chip (solid), Python law (dotted)",
        "control step on the chip [ms]"))
    fig.add_scatter(x=run.reference[:, 0], y=run.reference[:, 1], name="reference", line={"dash": "dash"}, row=1, col=1)
    fig.add_scatter(x=run.state[:, 0], y=run.state[:, 1], name="law on the chip", row=1, col=1)
    fig.add_scatter(x=py_state[:, 0], y=py_state[:, 1], name="Python law", line={"dash": "dot"}, row=1, col=1)
    for name, s, ref, dash in (("chip", run.state, run.reference, None), ("Python", py_state, py_ref, "dot"),
                               ("Python, no computing time", ideal.state, ideal.reference, "dashdot")):
        fig.add_scatter(x=t, y=np.hypot(s[:, 0] - ref[:, 0], s[:, 1] - ref[:, 1]), name=f"error, {name}",
                        line={"dash": dash}, row=1, col=2)
    for i, wheel in enumerate(("T1 right", "T2 left")):
        fig.add_scatter(x=t, y=run.torque[:, i], name=f"{wheel}, chip", row=2, col=1)
        fig.add_scatter(x=t, y=run.torque_python[:, i], name=f"{wheel}, Python", line={"dash": "dot"}, row=2, col=1)
    fig.add_scatter(x=t, y=run.step_cycles / rec["f_cpu_hz"] * 1e3, name="step time", row=2, col=2)
    fig.add_scatter(x=[t[0], t[-1]], y=[rec["control_dt_s"] * 1e3] * 2, name="period", line={"dash": "dash"},
                    row=2, col=2)
    for c in (1, 2):
        fig.update_xaxes(title_text="t [s]", row=2, col=c)
    fig.update_xaxes(title_text="t [s]", row=1, col=2)
    fig.update_layout(title=f"{rec['scenario']}: {rec['controller']} on the simulated {rec['mcu']} "
                            f"at {rec['control_dt_s'] * 1e3:g} ms", height=800)
    return fig.to_dict()
