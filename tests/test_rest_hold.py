"""At rest is at rest: once the goal is reached the navigator applies the brake law, so RBFN-SOSMC's
discrete super-twisting no longer alternates v about zero (the plot's solid band); the law itself still
chatters at a held pose, which is why the hold is there. A new goal after the hold is driven as before."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from nav.navigator import Navigator, NavState
from nav.navsim import NavSimulation
from nav.world import load_world

WORLD = Path(__file__).resolve().parents[1] / "examples" / "worlds" / "paper_experiment.yaml"
REST_S = 5.0


def _reach_and_rest(controller_id: str) -> tuple[NavSimulation, np.ndarray]:
    world = load_world(WORLD)
    world = replace(world, obstacles=(), goal=(-1.275, 4.975, 0.0))  # 2 m ahead of the start
    sim = NavSimulation(world, controller_id=controller_id, seed=0)
    sim.set_goal(*world.goal)
    while sim.t_s < 30 and sim.navigator.state is not NavState.GOAL_REACHED:
        sim.step()
    assert sim.navigator.state is NavState.GOAL_REACHED
    for _ in range(int(1.0 / sim.control_dt_s)):  # the speeds left at arrival decay
        sim.step()
    speeds = []
    for _ in range(int(REST_S / sim.control_dt_s)):
        sim.step()
        speeds.append(sim._x[3:5].copy())
    return sim, np.array(speeds)


@pytest.mark.slow
def test_rbfn_sosmc_at_rest_after_the_goal():
    sim, vw = _reach_and_rest("rbfn_sosmc")
    assert sim.navigator.holding
    v, w = vw[:, 0], vw[:, 1]
    assert np.abs(vw).max() < 1e-3  # [m/s], [rad/s]: a tenth of the band it replaces, and falling:
    # no sign change, v' = -rate v (the brake law on the ideal plant): each period multiplies v by exp(-rate dt)
    assert np.all(np.sign(v) == np.sign(v[0])) and np.all(np.sign(w[np.abs(w) > 1e-12]) == np.sign(w[0]))
    rate, dt = sim.cfg.fault_brake_rate_per_s, sim.control_dt_s
    big = np.abs(v[:-1]) > 1e-9
    np.testing.assert_allclose(v[1:][big] / v[:-1][big], np.exp(-rate * dt), rtol=1e-3)
    assert abs(v[-1]) < 1e-8
    # and the next goal is driven to as usual
    sim.set_goal(-2.275, 4.975)
    assert not sim.navigator.holding
    while sim.t_s < 60 and sim.navigator.state not in (NavState.GOAL_REACHED, NavState.FAILED):
        sim.step()
    assert sim.navigator.state is NavState.GOAL_REACHED


@pytest.mark.slow
def test_without_the_hold_the_law_chatters_at_rest(monkeypatch):
    monkeypatch.setattr(Navigator, "holding", property(lambda self: False))
    _, vw = _reach_and_rest("rbfn_sosmc")
    assert np.ptp(vw[:, 0]) > 5e-3  # the band the page showed (about 0.025 m/s peak to peak)
