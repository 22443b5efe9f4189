"""The recorded controller signals and the torque-saturation share."""

from __future__ import annotations

import numpy as np
import pytest

from sim.disturbance import DisturbanceSpec
from sim.dynamics import RobotParams
from sim.engine import RunSpec, simulate, simulate_reference
from sim.trajectories import CircleTrajectory, LineTrajectory


@pytest.mark.parametrize("cid", ["abhsmc", "bhsmc"])
def test_batch_signals_equal_the_object_path(cid):
    spec = RunSpec(cid, "corrected", true_params=RobotParams().with_mass(15.0), mode="realistic",
                   disturbance=DisturbanceSpec(seed=4), x0=np.array([-0.2, 0.2, 0.0, 0.0, 0.0]),
                   trajectory=LineTrajectory(), control_dt_s=1e-2, duration_s=4.0, seed=3, record_every=1)
    (b,) = simulate([spec])
    r = simulate_reference(spec)
    if cid == "bhsmc":
        assert np.all(np.isnan(b.signals[:, 4:])) and np.all(np.isnan(r.signals[:, 4:]))
        np.testing.assert_allclose(b.signals[:, :4], r.signals[:, :4], rtol=0, atol=1e-9)
    else:
        np.testing.assert_allclose(b.signals, r.signals, rtol=0, atol=1e-9)
        assert np.all(b.signals[:, 7] > 0)  # widths recorded
    # S2 = lambda1 S1 + beta1 s2 (eq. 20, Table 2)
    np.testing.assert_allclose(b.signals[:, 2], 5.5 * b.signals[:, 0] + 0.5 * b.signals[:, 1], atol=1e-12)
    # the disturbance column is the spec's signal at the record times
    np.testing.assert_allclose(b.disturbance_torque, DisturbanceSpec(seed=4).torque(b.t_s), atol=1e-12)


def test_saturation_fraction_counts_torques_capped_by_the_allocation():
    """Corrected law, realistic mode: the law's own allocation caps |T| at 5 N m, so no torque is ever
    beyond the limit, yet the wheels sit at it; the share counts those periods."""
    spec = RunSpec("bhsmc", "corrected", mode="realistic", x0=np.array([1.2, -0.2, 1.0, 0.0, 0.0]),
                   trajectory=CircleTrajectory(radius_m=1.0, speed_m_s=0.25), control_dt_s=1e-2, duration_s=8.0, seed=1, record_every=1)
    (res,) = simulate([spec])
    T = res.torque[:-1]  # the held periods (the last record is not held)
    assert np.max(np.abs(T)) <= 5.0 + 1e-12  # never beyond: the allocation capped them
    at_limit = np.mean(np.any(np.abs(T) >= 5.0 * (1 - 1e-9), axis=1))
    assert at_limit > 0.0
    assert res.control["torque_saturation_fraction"] == pytest.approx(at_limit, abs=1e-12)
    np.testing.assert_array_equal(res.applied_torque, np.clip(res.torque, -5.0, 5.0))


def test_sweep_with_traces_and_compare(repo_root):
    import abhsmc

    f = repo_root / "examples" / "scenarios" / "line_nominal_abhsmc.yaml"
    runs = abhsmc.sweep(f, {"controller.gains.k2": [10, 50], "simulation.duration_s": [2.0]}, traces=True)
    records = abhsmc.sweep(f, {"controller.gains.k2": [10, 50], "simulation.duration_s": [2.0]})
    assert [r.metrics["params"] for r in runs] == [r["params"] for r in records]
    for run, rec in zip(runs, records, strict=True):
        assert run.metrics["iae_position_m_s"] == rec["iae_position_m_s"]
        assert run.t_s.shape == (201,) and run.trace()["S2_mps"].shape == (201,)
    prov = runs[0].metrics["provenance"]
    assert prov["gain_sets"][0]["gains"]["k2"] == 10 and prov["seeds"] == [0] and len(prov["commit"]) == 40
    fig = abhsmc.compare(runs)
    names = [d.name for d in fig.data]
    assert names[0] == "reference" and "k2=10, duration_s=2.0" in names and "k2=50, duration_s=2.0" in names
    assert len(fig.data) == 1 + 4 * len(runs)
    with pytest.raises(ValueError, match="one label per run"):
        abhsmc.compare(runs, labels=["only one"])
