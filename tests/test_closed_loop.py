"""The closed-loop core's compiled stages (sim._kernels.measure / hold, sim.engine.ClosedLoop) against
the Python plant: sim.dynamics.dynamics, sim.integrate.rk4_step and DisturbanceSpec.torque."""

from __future__ import annotations

import numpy as np
import pytest

from sim import _kernels as SK
from sim.disturbance import DisturbanceSpec
from sim.dynamics import RobotParams, dynamics
from sim.engine import ClosedLoop, _plant_row
from sim.integrate import rk4_step


@pytest.mark.parametrize("realistic", [False, True])
def test_hold_is_rk4_of_the_dynamics_with_the_disturbance_held_per_plant_step(realistic):
    """3 s of 10 ms periods (3000 plant steps: the tones are re-synchronised at 1000 and 2000)."""
    p = RobotParams().with_mass(15.0)
    dist = DisturbanceSpec(seed=4, scale=3.0)
    loop = ClosedLoop(_plant_row(p, realistic), 1e-3, 10, dist)
    x = np.array([0.2, -0.1, 0.4, 0.3, -0.2])
    ref = x.copy()
    rng = np.random.default_rng(0)
    for k in range(300):
        u = rng.uniform(-2.0, 2.0, size=2)  # inside the 5 N m limit: saturation is tested below
        loop.advance(x, u, k * 1e-2)
        for s in range(10):
            t = k * 1e-2 + s * 1e-3
            ref = rk4_step(dynamics, t, ref, u + dist.torque(t), 1e-3, p, realistic=realistic)
    assert np.max(np.abs(x - ref)) < 1e-10


def test_hold_clips_the_commanded_torque_in_realistic_mode_only():
    p = RobotParams(torque_limit_nm=3.0)
    x0 = np.array([0.0, 0.0, 0.3, 0.1, 0.0])
    for realistic, applied in ((True, [3.0, -3.0]), (False, [40.0, -7.0])):
        loop = ClosedLoop(_plant_row(p, realistic), 1e-3, 10)
        held = loop.advance(x0.copy(), np.array([40.0, -7.0]), 0.0)
        exact = x0.copy()
        for s in range(10):
            exact = rk4_step(dynamics, s * 1e-3, exact, np.array(applied), 1e-3, p, realistic=realistic)
        assert np.max(np.abs(held - exact)) < 1e-12


def test_saturate_is_the_actuator_limit_given_to_the_core():
    """The navigation simulation's actuators: clipped per wheel in paper mode too; none given, unchanged."""
    row = _plant_row(RobotParams(), False)
    u = np.array([40.0, -7.0])
    assert ClosedLoop(row, 1e-3, 10).saturate(u) is u
    assert ClosedLoop(row, 1e-3, 10, actuator_limit_nm=5.0).saturate(u).tolist() == [5.0, -5.0]
    assert ClosedLoop(row, 1e-3, 10, actuator_limit_nm=5.0).saturate(np.array([4.0, -4.5])).tolist() == [4.0, -4.5]


def test_measure_adds_the_noise_row_of_the_step():
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    noise = np.arange(15.0).reshape(3, 5) * 0.1
    xm = np.empty(5)
    SK.measure(x, noise, 2, True, xm)
    assert np.array_equal(xm, x + noise[2])
    SK.measure(x, noise, 2, False, xm)
    assert np.array_equal(xm, x)
    loop = ClosedLoop(_plant_row(RobotParams(), False), 1e-3, 1)
    assert loop.measure(x) is x  # the exact state, not a copy
    assert np.array_equal(loop.measure(x, noise[1]), x + noise[1])
