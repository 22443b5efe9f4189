"""The law on the simulated ATmega2560 in the loop with the plant (``abhsmc firmware pil``)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pil.loop import PilError
from pil.report import pil_record
from study.runspec import scenario_spec
from study.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "examples" / "scenarios"
REQUIRED = ("mcu", "f_cpu_hz", "control_dt_s", "controller", "neurons", "step_cycles_max", "step_us_max", "load_max",
            "flash_bytes", "sram_bytes", "frames_bad", "final_position_error_m", "python_final_position_error_m",
            "max_torque_diff_nm")


def short(name: str, duration_s: float, **sim):
    cfg = load_scenario(SCENARIOS / f"{name}.yaml")
    cfg = cfg.model_copy(update={"simulation": cfg.simulation.model_copy(update={"duration_s": duration_s, **sim})})
    return cfg, scenario_spec(cfg)


def test_the_line_on_the_chip_ends_within_1_mm_of_the_python_law(mega_build):
    cfg, spec = short("line_firmware_bhsmc", 4.0)
    rec, fig = pil_record(cfg, spec, mega_build.elf.parent.parent)
    assert set(REQUIRED) <= set(rec)
    assert rec["mcu"] == "atmega2560" and rec["f_cpu_hz"] == 16_000_000 and rec["control_dt_s"] == 0.01
    assert rec["steps"] == 401 and rec["frames_bad"] == 0 and rec["overruns"] == 0 and rec["resets"] == 0
    # the run: the law in float32 on the chip against the float64 kernel in the same loop
    assert rec["final_position_difference_m"] < 1e-3
    assert abs(rec["final_position_error_m"] - rec["python_final_position_error_m"]) < 1e-3
    assert rec["max_torque_diff_rel"] < 2e-4
    # the chip's own figures hang together
    assert 0 < rec["load_max"] < 1 and rec["step_us_max"] == pytest.approx(rec["step_cycles_max"] / 16, rel=1e-12)
    assert rec["torque_delay_us_max"] < rec["step_us_max"]
    assert 8192 > rec["sram_bytes"] == rec["sram_static_bytes"] + rec["stack_peak_bytes"] > rec["stack_peak_bytes"] > 0
    assert 0 < rec["flash_bytes"] < 256 * 1024
    # encoders: one count per period at most (2 pi / 2400 / 10 ms = 0.26 rad/s), plus the trapezoid's error
    assert rec["encoder_speed_error_max_rad_s"] < 0.4
    # telemetry to the ESP32: 10 Hz, three frames per sample
    assert rec["i2c_transactions"] == 3 * (401 // 10) and rec["i2c_errors"] == 0
    assert len(fig["data"]) >= 8


def test_the_lumped_adaptation_on_the_chip_ends_within_1_mm_of_the_python_law(mega_build):
    """ABHSMC with the lumped adaptation (b2 adapted too) on the chip: the CONFIG frame carries its slots,
    the chip runs the predictor and the composite update, and ends where the Python law in the same loop does."""
    cfg, spec = short("line_firmware_abhsmc", 4.0)
    gains = spec.gains.model_copy(update={"adaptation": "lumped", "gamma_dw": 500.0, "gamma_b2": 2.0})
    spec = dataclasses.replace(spec, gains=gains)
    rec, _ = pil_record(cfg, spec, mega_build.elf.parent.parent)
    assert rec["steps"] == spec.n_ctrl + 1 and rec["frames_bad"] == 0 and rec["overruns"] == 0 and rec["resets"] == 0
    assert rec["final_position_difference_m"] < 1e-3
    assert rec["max_torque_diff_rel"] < 2e-4
    assert 8192 > rec["sram_bytes"]


def test_a_period_too_short_for_the_link_fails_the_run_and_says_why(mega_build):
    """At 2 ms a STATE frame (0.84 ms on the line) and the steps after the CONFIG's check do not fit: the run
    stops at period 0 and names what the chip's status bits say, not a law too slow (its step is 0.6 ms)."""
    cfg, spec = short("line_firmware_bhsmc", 0.2, control_dt_s=0.002, plant_dt_s=0.001)
    with pytest.raises(PilError, match=r"period 0: the chip's answer says status 0x0b: braked, overrun: no fresh "
                                       r"STATE frame had come .* 0\.84 ms on the line .* the period is 2 ms.*use a "
                                       r"longer control_dt_s") as ei:
        pil_record(cfg, spec, mega_build.elf.parent.parent)
    assert "too slow" not in str(ei.value)


def test_a_law_slower_than_its_period_is_named_so():
    from firmware import link as L
    from pil.loop import step_refusal

    slow = L.Output(step=1, state_seq=0, status=L.ST_CONFIGURED | L.ST_OVERRUN, age_periods=0, step_cycles=40_000,
                    torque_nm=(0.0, 0.0), enc_counts=(0, 0), wheel_rad_s=(0.0, 0.0), frames_ok=1, frames_bad=0)
    msg = step_refusal(slow, 0.002, 16_000_000, 13_440)
    assert msg.startswith("the control step took 40000 cycles (2.500 ms), over the period of 2 ms") and "too slow" in msg


def test_the_i2c_telemetry_decodes_with_the_esp32_codec(mega_build):
    from firmware.common import i2c_frame as F
    from pil.chip import SimulatedMega
    from pil.loop import run_in_loop

    _cfg, spec = short("sine_firmware_bhsmc", 1.0)
    spec = dataclasses.replace(spec, record_every=1)
    with SimulatedMega(mega_build.elf, mega_build.runner) as chip:
        run = run_in_loop(spec, chip)
    frames = [F.decode(b) for b in run.i2c_frames]
    motion = [f for f in frames if f.kind == F.KIND_MOTION]
    errors = [f for f in frames if f.kind == F.KIND_ERRORS]
    assert len(motion) == len(errors) == 10
    steps = []
    for m, e in zip(motion, errors, strict=True):
        assert m.seq == e.seq and m.t_ms == e.t_ms
        # the step the sample was taken at: its v, omega and position errors, to float32
        got = np.array([m.values[0], m.values[2], e.values[0], e.values[1]])
        want = np.column_stack([run.state[:, 3], run.state[:, 4], run.state[:, 0] - run.reference[:, 0],
                                run.state[:, 1] - run.reference[:, 1]])
        k = int(np.argmin(np.max(np.abs(want - got), axis=1)))
        assert np.max(np.abs(want[k] - got)) < 1e-5
        assert m.values[1] == pytest.approx(math.hypot(run.reference[k, 3], run.reference[k, 4]), abs=1e-5)
        steps.append(k)
    assert np.all(np.diff(steps) == 10)  # 10 Hz at 100 Hz control
    assert np.all(np.diff([m.t_ms for m in motion]) == 100)


def test_cli_writes_pil_json_and_figure(tmp_path, mega_build):
    src = (SCENARIOS / "line_firmware_bhsmc.yaml").read_text().replace("duration_s: 20.0", "duration_s: 1.0")
    scen = tmp_path / "line.yaml"
    scen.write_text(src)
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "abhsmc", "firmware", "pil", str(scen), "--out", str(out), "--quiet",
                          "--build-dir", str(mega_build.elf.parent.parent)], capture_output=True, text=True,
                         timeout=600, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == 0, res.stderr
    rec = json.loads((out / "pil.json").read_text())
    assert set(REQUIRED) <= set(rec) and rec["controller"] == "bhsmc" and math.isfinite(rec["load_max"])
    assert (out / "pil.html").stat().st_size > 1000
    assert "wrote" in res.stdout


def test_cli_names_a_missing_toolchain_with_its_install_line(tmp_path):
    res = subprocess.run([sys.executable, "-m", "abhsmc", "firmware", "build", "--build-dir", str(tmp_path)],
                         capture_output=True, text=True, timeout=120, cwd=REPO,
                         env={"PYTHONPATH": str(REPO), "PATH": str(tmp_path), "HOME": str(tmp_path)})
    assert res.returncode == 1
    assert "the AVR C compiler avr-gcc is missing: sudo apt-get install gcc-avr avr-libc binutils-avr" in res.stderr
    assert "Traceback" not in res.stderr


def test_cli_without_an_action_says_what_to_do():
    res = subprocess.run([sys.executable, "-m", "abhsmc", "firmware"], capture_output=True, text=True, timeout=120,
                         cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == 2 and "abhsmc firmware build, or abhsmc firmware pil SCENARIO.yaml --out DIR" in res.stderr
    assert "Traceback" not in res.stderr


def test_the_paper_experiment_reaches_its_goal_with_the_law_on_the_chip(tmp_path, mega_build):
    """examples/worlds/paper_experiment.yaml: A*/TEB on the host, ABHSMC with 30 neurons on the simulated
    chip at the firmware's 16 ms; the goal is reached, as with the Python law in the same loop."""
    out = tmp_path / "nav"
    res = subprocess.run([sys.executable, "-m", "abhsmc", "firmware", "pil", "examples/worlds/paper_experiment.yaml",
                          "--out", str(out), "--quiet", "--build-dir", str(mega_build.elf.parent.parent)],
                         capture_output=True, text=True, timeout=1200, cwd=REPO,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == 0, res.stderr + res.stdout
    rec = json.loads((out / "pil_nav.json").read_text())
    assert rec["controller"] == "abhsmc" and rec["neurons"] == 30 and rec["control_dt_s"] == 0.016
    assert rec["goal_reached"] and rec["nav_state"] == "goal_reached" and rec["final_goal_distance_m"] < 0.05
    assert rec["python_goal_reached"] and abs(rec["time_s"] - rec["python_time_s"]) < 0.5
    assert rec["frames_bad"] == 0 and rec["overruns"] == 0 and rec["load_max"] < 1.0
    assert rec["torque_delay_us_max"] < 0.016e6 and rec["steps"] > 500
    assert "goal reached" in res.stdout


def test_cli_refuses_a_control_period_the_timer_cannot_keep(tmp_path):
    res = subprocess.run([sys.executable, "-m", "abhsmc", "firmware", "pil", "examples/worlds/paper_experiment.yaml",
                          "--out", str(tmp_path), "--control-dt", "0.0165"], capture_output=True, text=True,
                         timeout=120, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == 2 and "--control-dt 0.0165" in res.stderr and "Traceback" not in res.stderr


def test_cli_refuses_gains_the_period_breaks_in_one_line(tmp_path):
    """The lumped adaptation's default gamma_dw = 1000 at 20 ms breaks gamma_dw dt < predictor_rate_per_s: the
    command names the file, the gain and the condition on one line, exit status 2, before building anything."""
    src = (SCENARIOS / "line_firmware_abhsmc.yaml").read_text()
    src = src.replace("    n_neurons: 30", "    n_neurons: 30\n    adaptation: lumped").replace(
        "control_dt_s: 0.016", "control_dt_s: 0.02")
    scen = tmp_path / "lumped.yaml"
    scen.write_text(src)
    res = subprocess.run([sys.executable, "-m", "abhsmc", "firmware", "pil", str(scen), "--out", str(tmp_path / "o"),
                          "--quiet", "--build-dir", str(tmp_path / "build")], capture_output=True, text=True,
                         timeout=120, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert str(scen) in res.stderr and "gamma_dw = 1000.0" in res.stderr and "gamma_dw dt < predictor_rate_per_s" in res.stderr
    assert not (tmp_path / "build").exists()


def test_cli_refuses_a_world_whose_gains_the_period_breaks_in_one_line(tmp_path):
    """At 32 ms the default ABHSMC gains break the sampled law's (c1 + k2 + eta2/boundary) dt < 2."""
    res = subprocess.run([sys.executable, "-m", "abhsmc", "firmware", "pil", "examples/worlds/paper_experiment.yaml",
                          "--out", str(tmp_path / "o"), "--quiet", "--control-dt", "0.032", "--build-dir",
                          str(tmp_path / "build")], capture_output=True, text=True, timeout=120, cwd=REPO,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "--control-dt 0.032" in res.stderr and "gain c1 = 50.0" in res.stderr
    assert not (tmp_path / "build").exists()


def test_cli_names_a_file_that_is_not_text(tmp_path, capsys):
    from abhsmc import cli

    junk = tmp_path / "junk.yaml"
    junk.write_bytes(bytes(range(128, 256)) * 20)  # a binary file given by mistake
    assert cli.main(["firmware", "pil", str(junk), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{junk}: cannot read the file" in err and "Traceback" not in err, err
