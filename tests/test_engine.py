"""Batch engine: kernel == object interface, divergence handling, grouping, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.disturbance import DisturbanceSpec
from sim.dynamics import RobotParams
from sim.engine import DIVERGENCE_POSITION_ERROR_M, RunSpec, simulate, simulate_reference
from sim.trajectories import LineTrajectory, SineTrajectory, WaypointSplineTrajectory


def _specs():
    out = []
    lumped = {"adaptation": "lumped"}
    for cid, gains in (("bhsmc", None), ("abhsmc", None), ("rbfn_sosmc", None), ("abhsmc", lumped),
                       ("abhsmc", {**lumped, "gamma_b2": 0.02})):
        for variant in ("literal", "corrected"):
            for mode in ("paper", "realistic"):
                out.append(RunSpec(
                    cid, variant, gains, RobotParams().with_mass(15.0), RobotParams(), mode,
                    DisturbanceSpec(seed=3), np.array([0.9, 1.1, 0.5, 0.0, 0.0]), SineTrajectory(),
                    duration_s=1.5, control_dt_s=1e-3 if mode == "paper" else 1e-2, seed=5, record_every=1))
    return out


def test_kernel_matches_object_interface():
    """The compiled batch and Controller.step + sim.integrate.rk4_step compute the same closed loop."""
    specs = _specs()
    for sp, res in zip(specs, simulate(specs), strict=True):
        ref = simulate_reference(sp)
        assert res.diverged == ref.diverged
        assert np.max(np.abs(res.state - ref.state)) < 1e-9, (sp.controller_id, sp.variant, sp.mode)
        assert np.max(np.abs(res.torque - ref.torque)) < 1e-7
        assert np.allclose(res.f_hat, ref.f_hat, atol=1e-9, equal_nan=True)
        assert np.allclose(res.rbf_param_norm, ref.rbf_param_norm, atol=1e-9)
        # the lumped estimates (NaN but for the lumped adaptation) and the true lumped terms of each period
        assert np.allclose(res.delta_hat, ref.delta_hat, atol=1e-7, equal_nan=True)
        assert np.allclose(res.delta_true, ref.delta_true, atol=1e-6, equal_nan=True)
        assert np.isfinite(res.delta_hat).all() == (sp.gains.model_dump().get("adaptation") == "lumped")


def test_result_shapes_and_reference_layout():
    traj = SineTrajectory()
    sp = RunSpec("abhsmc", x0=np.array([1.0, 1.0, 0.6, 0.2, 0.0]), trajectory=traj, duration_s=2.0, record_every=10)
    (r,) = simulate([sp])
    assert r.t_s.shape == (201,) and r.state.shape == (201, 5) and r.reference.shape == (201, 9)
    assert r.torque.shape == (201, 2) and r.f_true.shape == (201, 2) and r.f_hat.shape == (201, 2)
    q, dq, ddq = traj.sample(r.t_s)
    assert np.allclose(r.reference, np.concatenate((q, dq, ddq), axis=1))
    assert np.allclose(r.state[0], sp.x0)
    assert np.allclose(r.f_true[:, 0], -r.state[:, 4] * r.state[:, 3] * np.sin(r.state[:, 2]))


def test_divergent_run_stops_alone_and_groups_mixed_rates():
    head = math.atan2(0.5, 5.5) + math.pi / 2
    specs = [
        RunSpec("bhsmc", "literal", x0=np.array([0, 0, head, 0, 0]), trajectory=LineTrajectory.at_heading(head),
                duration_s=4.0),
        RunSpec("bhsmc", "corrected", x0=np.array([0, 0, head, 0, 0]), trajectory=LineTrajectory.at_heading(head),
                duration_s=4.0),
        RunSpec("abhsmc", "corrected", mode="realistic", control_dt_s=1e-2, x0=np.zeros(5),
                trajectory=WaypointSplineTrajectory([[0, 0], [1, 1], [2, 0]]), duration_s=4.0),
    ]
    calls = []
    res = simulate(specs, progress=lambda n, total: calls.append((n, total)))
    assert res[0].diverged and not res[1].diverged and not res[2].diverged
    assert np.isnan(res[0].state[-1]).all() and np.isfinite(res[1].state).all()
    assert res[2].t_s[1] == pytest.approx(1e-2)
    assert sum(n for n, _ in calls) == calls[0][1] == 4000 + 4000 + 400
    assert DIVERGENCE_POSITION_ERROR_M == 10.0


def test_tqdm_like_progress():
    class Bar:
        total = None
        n = 0

        def update(self, k):
            self.n += k

    bar = Bar()
    simulate([RunSpec("bhsmc", x0=np.zeros(5), trajectory=LineTrajectory(), duration_s=0.5)], progress=bar)
    assert bar.n == bar.total == 500


@pytest.mark.parametrize("kwargs,match", [
    ({"controller_id": "abhsm"}, "did you mean 'abhsmc'"),
    ({"variant": "paper"}, "variant"),
    ({"mode": "ideal"}, "mode"),
    ({"x0": np.zeros(4)}, "x0"),
    ({"control_dt_s": 1.5e-3}, "whole multiple"),
    ({"duration_s": -1.0}, "duration_s"),
    ({"record_every": 0}, "record_every"),
    ({"gains": {"k2": -3.0}}, "k2"),
])
def test_runspec_validation(kwargs, match):
    base = {"controller_id": "bhsmc", "x0": np.zeros(5), "trajectory": LineTrajectory()}
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        RunSpec(**base)
