"""A controller written in Python runs in abhsmc.simulate and abhsmc.sweep on the per-step path."""

from __future__ import annotations

import math

import numpy as np
import pytest

import abhsmc
from controller.interface import TrackingController


class PythonBHSMC:
    """The literal BHSMC (eqs. 2, 11, 18-20, 25) in plain Python: a law outside the compiled kernels."""

    controller_id = "python_bhsmc"

    def __init__(self, k2: float = 25.0):
        self.k2 = k2
        self.steps = 0
        L, r, J, m = 0.19, 0.07, 3.818, 10.0  # Table 1
        self.b1, self.b2 = L / (r * J), 1.0 / (r * m)

    def reset(self) -> None:
        self.steps = 0

    def set_gains(self, gains) -> None:
        self.k2 = float(gains.get("k2", self.k2))

    def step(self, state, reference, dt_s=None):
        self.steps += 1
        x, y, th, v, om = state
        xr, yr, thr, dxr, dyr, dthr, ddxr, ddyr, ddthr = np.asarray(reference, dtype=float).reshape(9)
        a1, a2, c1, c2, eta2, lam1, beta1 = 1.0, 10.0, 50.0, 25.0, 3.15, 5.5, 0.5
        dx, dy = v * math.cos(th), v * math.sin(th)
        f1, f2 = -om * v * math.sin(th), om * v * math.cos(th)
        e1, e2, e3, e4 = x - xr, dx - dxr, y - yr, dy - dyr
        S2 = lam1 * (c1 * e1 + e2) + beta1 * (c2 * e3 + e4)
        u2 = -(lam1 * (f1 + c1 * e2 - ddxr) + beta1 * (f2 + c2 * e4 - ddyr) + self.k2 * S2
               + eta2 * min(max(S2, -1.0), 1.0)) / (self.b2 * (lam1 * math.cos(th) + beta1 * math.sin(th)))
        z1 = th - thr
        z2 = om - (-a1 * z1 + dthr)
        u1 = (-z1 - a2 * z2 + (-a1 * (om - dthr) + ddthr)) / self.b1
        return np.array([(u1 + u2) / 2, (u2 - u1) / 2])


SCENARIO = {"trajectory": {"kind": "sine"}, "initial_state": {"x_m": 0.8, "y_m": 1.2},
            "controller": {"id": "bhsmc", "variant": "literal"}, "plant": {"mode": "realistic"},
            "disturbance": {"enabled": True}, "simulation": {"duration_s": 5.0, "seed": 3}}


def test_python_law_matches_the_compiled_one_in_simulate():
    law = PythonBHSMC()
    assert isinstance(law, TrackingController)
    py = abhsmc.simulate(SCENARIO, controller=law)
    ref = abhsmc.simulate(SCENARIO)
    assert law.steps == 501  # 5 s at 100 Hz, both ends
    np.testing.assert_allclose(py.torque_nm, ref.torque_nm, rtol=0, atol=1e-9)
    np.testing.assert_allclose(py.state, ref.state, rtol=0, atol=1e-9)
    for key in ("iae_position_m_s", "final_position_error_m", "control_effort", "torque_saturation_fraction"):
        assert py.metrics[key] == pytest.approx(ref.metrics[key], rel=1e-9, abs=1e-12), key
    assert py.metrics["python_controller"].endswith("PythonBHSMC")


def test_python_law_in_a_sweep_with_a_factory():
    made = []

    def factory():
        made.append(PythonBHSMC(k2=40.0))
        return made[-1]

    grid = {"plant.true_params.mass_kg": [10.0, 20.0]}
    runs = abhsmc.sweep(SCENARIO, grid, controller=factory, traces=True)
    compiled = abhsmc.sweep({**SCENARIO, "controller": {"id": "bhsmc", "variant": "literal", "gains": {"k2": 40.0}}},
                            grid)
    assert len(made) == 2 and all(m.steps == 501 for m in made)
    for run, rec in zip(runs, compiled, strict=True):
        assert run.metrics["iae_position_m_s"] == pytest.approx(rec["iae_position_m_s"], rel=1e-9)
    with pytest.raises(TypeError, match="TrackingController"):
        abhsmc.simulate(SCENARIO, controller=42)
