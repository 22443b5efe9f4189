"""abhsmc.to_nlsys: the plant and the BHSMC closed loop as python-control systems."""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")

import abhsmc  # noqa: E402
from sim.dynamics import RobotParams  # noqa: E402


def test_plant_linearised_at_rest_has_the_input_gains():
    sys = abhsmc.to_nlsys()
    lin = control.linearize(sys, np.zeros(5), np.zeros(2))
    p = RobotParams()
    B = np.zeros((5, 2))
    B[3] = [p.b2, p.b2]  # v' = b2 (T1 + T2)
    B[4] = [p.b1, -p.b1]  # omega' = b1 (T1 - T2)
    np.testing.assert_allclose(lin.B, B, atol=1e-9)
    A = np.zeros((5, 5))
    A[0, 3] = 1.0  # x' = v cos(0)
    A[2, 4] = 1.0  # theta' = omega
    np.testing.assert_allclose(lin.A, A, atol=1e-9)


def test_bhsmc_closed_loop_heading_poles_and_a_response():
    sys = abhsmc.to_nlsys("bhsmc", variant="literal")
    lin = control.linearize(sys, np.zeros(5), np.zeros(9))
    poles = np.sort(np.linalg.eigvals(lin.A).real)
    # heading loop (eq. 11): z1' = -a1 z1 + z2, z2' = -z1 - a2 z2 -> s^2 + 11 s + 11 with Table 2's a1 = 1, a2 = 10
    for want in np.roots([1.0, 11.0, 11.0]):
        assert np.min(np.abs(poles - want)) < 1e-6
    # a small heading error at rest decays; step_info of the heading response settles
    t = np.linspace(0.0, 8.0, 801)
    resp = control.input_output_response(sys, t, np.zeros((9, t.size)), X0=[0, 0, 0.1, 0, 0])
    assert abs(resp.outputs[2, -1]) < 1e-3
    info = control.step_info(resp.outputs[2], t)
    assert info["SettlingTime"] < 8.0
    with pytest.raises(ValueError, match="only the static law 'bhsmc'"):
        abhsmc.to_nlsys("abhsmc")
