"""The law on the simulated Mega behind the navigator's controller protocol (:class:`pil.tracking.ChipController`).

The navigation of the paper's experiment at 50 Hz with the law on the chip follows the same navigation
with the Python law to float32 (known answer: the float64 kernel); gains and a controller switch from
the page reach the board (its torques are then the Python law's with the new gains), and gains out of
range are refused before anything is sent.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pil.build import missing_tools

REPO = Path(__file__).resolve().parents[2]
WORLD = REPO / "examples" / "worlds" / "paper_experiment_mega2560.yaml"
_missing = missing_tools()
pytestmark = pytest.mark.skipif(bool(_missing), reason="; ".join(_missing) or "toolchain present")


@pytest.fixture(scope="module")
def chip():
    from pil.build import ensure_built
    from pil.chip import SimulatedMega

    p = ensure_built()
    with SimulatedMega(p.elf, p.runner) as c:
        yield c


def _on_chip(nav, chip, frames: list):
    from pil.tracking import ChipController

    made = []

    def factory(cid, params, dt, gains=None, torque_limit_nm=None):
        made.append(ChipController(chip, cid, params, dt, gains=gains, torque_limit_nm=torque_limit_nm,
                                   goal=lambda: nav.navigator.goal, i2c_sink=frames.extend))
        return made[-1]

    nav.use_controller_factory(factory)
    return made


def test_navigation_with_the_law_on_the_chip_follows_the_python_law(chip):
    from firmware.common import i2c_frame as F
    from nav.navsim import NavSimulation

    steps = 150  # 3 s at 20 ms
    py = NavSimulation.from_file(WORLD, record=False)
    on = NavSimulation.from_file(WORLD, record=False)
    frames: list = []
    made = _on_chip(on, chip, frames)
    for _ in range(steps):
        py.step()
        on.step()
    ctrl = made[-1]
    assert on.navigator.controller is ctrl and ctrl.steps == steps
    assert ctrl.overruns == 0 and ctrl.late_frames == 0
    assert 5e-3 < ctrl.step_us_max * 1e-6 < 0.02  # ABHSMC, 30 neurons: about 12 ms of the 20 ms
    assert ctrl.torque_diff_max_nm < 1e-3
    assert np.linalg.norm(on.state_vector[:2] - py.state_vector[:2]) < 1e-3
    # the I2C telemetry: 3 frames every 5 periods, each decoded by the ESP32's codec
    dec = [F.decode(f) for f in frames]
    assert len(dec) in (3 * (steps // 5), 3 * (steps // 5) + 3)
    status = [d for d in dec if d.kind == F.KIND_STATUS]
    assert status and all(s.neurons == 30 for s in status)


def test_gains_and_controller_switch_reach_the_board(chip):
    from controller import GainError
    from nav.navsim import NavSimulation

    nav = NavSimulation.from_file(WORLD, record=False)
    made = _on_chip(nav, chip, [])
    for _ in range(10):
        nav.step()
    ctrl = made[-1]
    c2 = nav.current_gains()["c2"]
    with pytest.raises(GainError):
        nav.set_gains({"c2": -1.0})
    assert nav.current_gains()["c2"] == c2
    nav.set_gains({"c2": c2 + 5.0})
    assert ctrl.gains.to_dict()["c2"] == c2 + 5.0
    for _ in range(10):
        nav.step()
    assert ctrl.torque_diff_max_nm < 1e-3  # the chip's torques are the Python law's with the new gain
    nav.set_controller("bhsmc")
    assert len(made) == 2 and made[-1].controller_id == "bhsmc" and nav.navigator.controller is made[-1]
    for _ in range(10):
        nav.step()
    b = made[-1]
    assert b.steps == 10 and b.torque_diff_max_nm < 1e-3 and b.step_us_max < 5e-3 * 1e6


def test_a_board_that_stops_answering_is_reported_and_raises():
    from nav.navsim import NavSimulation
    from pil.build import ensure_built
    from pil.chip import ChipError, SimulatedMega
    from pil.tracking import ChipController

    p = ensure_built()
    nav = NavSimulation.from_file(WORLD, record=False)
    lost: list[str] = []
    with SimulatedMega(p.elf, p.runner) as chip:
        ctrl = ChipController(chip, "bhsmc", nav.params, nav.control_dt_s, on_board_lost=lost.append)
        ref = (np.zeros(3), np.array([0.2, 0.0, 0.0]), np.zeros(3))
        ctrl.step(np.array([0.0, 0.0, 0.0, 0.2, 0.0]), ref)
        chip._p.kill()
        chip._p.wait()
        with pytest.raises(ChipError, match="stopped"):
            ctrl.step(np.array([0.0, 0.0, 0.0, 0.2, 0.0]), ref)
    assert len(lost) == 1 and "stopped" in lost[0]
