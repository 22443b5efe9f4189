"""The control law on the simulated ATmega2560 (avr-gcc, simavr) against the Python kernel in float64.

The chip's torques must be within 2e-4 of max(1, |T|) of the float64 kernel given the same (float32)
inputs; the cycle counts are measured here only to check the harness (the targets are in
``bench/bench_firmware.py``): the counter must see every step, and the fast path and the straightforward
port must agree with each other on the chip as they do on the host.
"""

from __future__ import annotations

import shutil

import avr_law as A
import numpy as np
import pytest

from controller.gains import gains_from_dict
from controller.model import NominalModel

pytestmark = pytest.mark.skipif(
    not (shutil.which("avr-gcc") and shutil.which("simavr")), reason=f"AVR toolchain missing: `{A.APT}`")

NOMINAL = NominalModel.of(None)


@pytest.fixture(scope="module")
def runner(tmp_path_factory):
    return A.build_runner(tmp_path_factory.mktemp("runner"))


@pytest.mark.parametrize(("cid", "variant", "m", "adaptation"), [
    ("abhsmc", "corrected", 30, "paper"), ("abhsmc", "literal", 30, "paper"), ("abhsmc", "corrected", 30, "lumped"),
    ("bhsmc", "corrected", 0, "paper"), ("rbfn_sosmc", "corrected", 30, "paper")])
def test_chip_torques_within_2e4_of_the_float64_kernel(tmp_path, runner, cid, variant, m, adaptation):
    values = {} if cid == "bhsmc" else {"n_neurons": m}
    if adaptation == "lumped":
        values.update(adaptation="lumped", gamma_b2=5.0)
    G = gains_from_dict(cid, values).to_array(variant)
    n, n_wide = 12, 3
    cases = A.make_cases(cid, variant, m, n, seed=5, lumped=adaptation == "lumped")
    ref = A.reference_outputs(cid, variant, G, NOMINAL.b1, NOMINAL.b2, 0.02, cases)
    fast = A.measure(tmp_path / "fast", cid, variant, G, NOMINAL.b1, NOMINAL.b2, 0.02, cases, (), runner)
    assert fast.codes == [0] * n
    assert len(fast.cycles) == n and min(fast.cycles) > 1000
    err = np.abs(fast.outputs[n_wide:, :2] - ref[n_wide:, :2]) / np.maximum(1.0, np.abs(ref[n_wide:, :2]))
    assert err.max() <= 2e-4, err.max()
    # the wide cases (gate, projection) agree too, relative to the torque's own scale
    wide = np.abs(fast.outputs[:n_wide, :2] - ref[:n_wide, :2]) / np.maximum(1.0, np.abs(ref[:n_wide, :2]))
    assert wide.max() <= 2e-3, wide.max()
    assert 0 < fast.stack_bytes < 1024 and fast.sram_bytes < 4096
    if adaptation == "lumped":  # the estimates of the lumped unknowns and the b2 used, as the torques
        from controller import kernel_abi as K

        cols = [K.OUT_DV, K.OUT_DW, K.OUT_B2]
        e = np.abs(fast.outputs[n_wide:, cols] - ref[n_wide:, cols]) / np.maximum(1.0, np.abs(ref[n_wide:, cols]))
        assert e.max() <= 2e-4, e.max()
    if cid == "abhsmc" and variant == "corrected":
        straight = A.measure(tmp_path / "straight", cid, variant, G, NOMINAL.b1, NOMINAL.b2, 0.02, cases,
                             ("LAW_STRAIGHT",), runner)
        d = np.abs(straight.outputs[:, :2] - fast.outputs[:, :2]) / np.maximum(1.0, np.abs(ref[:, :2]))
        assert d.max() <= 2e-4
        assert max(straight.cycles) > max(fast.cycles)
