"""Known-answer tests for study.metrics on synthetic signals."""

import math

import numpy as np
import pytest

from study import metrics


def _signals(ep_x, t, theta_err=None, torque=(2.0, 1.0)):
    k = t.size
    ref = np.zeros((k, 9))
    ref[:, 0] = 0.25 * t
    ref[:, 1] = 0.25 * t
    ref[:, 2] = math.pi / 4
    state = np.zeros((k, 5))
    state[:, 0] = ref[:, 0] + ep_x
    state[:, 1] = ref[:, 1]
    state[:, 2] = ref[:, 2] + (0.0 if theta_err is None else theta_err)
    tq = np.tile(np.asarray(torque, float), (k, 1))
    return state, ref, tq


def test_exponential_decay_settling_iae_and_effort():
    t = np.linspace(0.0, 20.0, 20001)
    e = 0.5 * np.exp(-t)
    state, ref, tq = _signals(e, t)
    m = metrics.run_metrics(t, state, ref, tq)
    # band = max(2 % of 0.5 m, 5 mm) = 1 cm -> 0.5 e^{-t} = 0.01 at t = ln 50
    assert m["settling_time_s"] == pytest.approx(math.log(50.0), abs=1e-3)
    assert m["iae_position_m_s"] == pytest.approx(0.5 * (1 - math.exp(-20.0)), rel=1e-6)
    # constant torques 2 and 1 N m for 20 s -> (4 + 1) * 20
    assert m["control_effort"] == pytest.approx(100.0, rel=1e-9)
    assert m["peak_torque_nm"] == pytest.approx(2.0)
    ts = m["settling_time_s"]
    after = t >= ts - 1e-12
    assert m["max_abs_error_x_m"] == pytest.approx(np.max(e[after]))
    assert m["max_abs_error_y_m"] == pytest.approx(0.0)
    assert m["rms_position_after_settling_m"] == pytest.approx(np.sqrt(np.mean(e[after] ** 2)))
    assert m["final_position_error_m"] == pytest.approx(0.5 * math.exp(-20.0))
    assert m["diverged"] is False


def test_small_initial_error_uses_5mm_floor():
    t = np.linspace(0.0, 10.0, 10001)
    e = 0.02 * np.exp(-t)  # 2 % of 2 cm = 0.4 mm < 5 mm floor -> settle at 0.02 e^-t = 0.005
    state, ref, tq = _signals(e, t)
    m = metrics.run_metrics(t, state, ref, tq)
    assert m["settling_time_s"] == pytest.approx(math.log(4.0), abs=1e-3)


def test_error_that_leaves_the_band_late_is_not_settled_early():
    t = np.linspace(0.0, 10.0, 1001)
    e = np.full_like(t, 0.001)
    e[0] = 0.1
    e[700] = 0.05  # a late excursion at t = 7 s
    state, ref, tq = _signals(e, t)
    m = metrics.run_metrics(t, state, ref, tq)
    assert m["settling_time_s"] == pytest.approx(7.01)


def test_never_settled_gives_none():
    t = np.linspace(0.0, 5.0, 501)
    state, ref, tq = _signals(0.1 + 0.01 * t, t)
    m = metrics.run_metrics(t, state, ref, tq)
    assert m["settling_time_s"] is None
    assert m["rms_position_after_settling_m"] is None
    assert m["max_abs_error_theta_rad"] is None
    assert m["iae_position_m_s"] == pytest.approx(0.1 * 5 + 0.005 * 25)


def test_heading_error_is_wrapped():
    t = np.linspace(0.0, 1.0, 101)
    state, ref, tq = _signals(np.zeros_like(t), t)
    ref[:, 2] = -3.1
    state[:, 2] = 3.1
    m = metrics.run_metrics(t, state, ref, tq)
    assert m["max_abs_error_theta_rad"] == pytest.approx(2 * math.pi - 6.2)


def test_nan_run_is_diverged_with_null_metrics():
    t = np.linspace(0.0, 1.0, 101)
    state, ref, tq = _signals(np.zeros_like(t), t)
    state[50:, 0] = np.nan
    m = metrics.run_metrics(t, state, ref, tq)
    assert m["diverged"] is True
    assert all(m[k] is None for k in metrics.METRIC_KEYS if k != "diverged")


def test_percentiles_skip_none():
    p = metrics.percentiles([1.0, None, 2.0, 3.0, float("nan")], qs=(50.0,))
    assert p == {"n": 3, "p50": 2.0}
    assert metrics.percentiles([None])["p50"] is None


# ---------------------------------------------------------------- control-rate and research metrics

def test_time_to_within_and_research_keys():
    t = np.linspace(0.0, 20.0, 20001)
    e = 0.5 * np.exp(-t)
    state, ref, tq = _signals(e, t)
    ctl = {"control_effort": 1.0, "torque_saturation_fraction": 0.25, "peak_commanded_torque_nm": 7.0,
           "peak_applied_torque_nm": 5.0}
    m = metrics.run_metrics(t, state, ref, tq, control=ctl, within_m=0.001)
    # 0.5 e^{-t} < 1 mm from t = ln 500 on
    assert m["time_to_within_s"] == pytest.approx(math.log(500.0), abs=1e-3)
    assert m["control_effort"] == 1.0 and m["torque_saturation_fraction"] == 0.25
    assert m["peak_applied_torque_nm"] == 5.0 and m["diverged_at_s"] is None
    assert set(metrics.RESEARCH_METRIC_KEYS) <= set(m)
    assert "time_to_within_s" not in metrics.run_metrics(t, state, ref, tq)  # the paper study's keys as they were


def test_control_rate_stats_known_answers():
    from sim.engine import control_rate_stats

    T = np.array([[1.0, 2.0], [6.0, 0.0], [-7.0, 1.0], [0.0, 0.0]])
    s = control_rate_stats(T, 0.01, 5.0)
    assert s["control_effort"] == pytest.approx((5 + 36 + 50) * 0.01)
    assert s["torque_saturation_fraction"] == 0.5
    assert s["peak_commanded_torque_nm"] == 7.0 and s["peak_applied_torque_nm"] == 5.0
    assert control_rate_stats(T, 0.01, None)["torque_saturation_fraction"] == 0.0


def test_control_effort_does_not_depend_on_record_every():
    from sim.engine import RunSpec, simulate
    from sim.trajectories import LineTrajectory

    specs = [RunSpec("abhsmc", trajectory=LineTrajectory(), x0=np.array([-0.2, 0.2, 0, 0, 0]), duration_s=4.0,
                     record_every=r) for r in (1, 10)]
    fine, coarse = simulate(specs)
    old = metrics.run_metrics(fine.t_s, fine.state, fine.reference, fine.torque)["control_effort"]
    assert fine.control["control_effort"] == pytest.approx(old, rel=1e-12)
    assert coarse.control["control_effort"] == pytest.approx(old, rel=1e-12)
    assert np.array_equal(coarse.state, fine.state[::10]) and np.array_equal(coarse.torque, fine.torque[::10])


def test_divergence_threshold_is_configurable():
    from sim.engine import RunSpec, simulate
    from sim.trajectories import LineTrajectory

    sp = RunSpec("bhsmc", trajectory=LineTrajectory(), x0=np.array([-0.5, 0.5, 0, 0, 0]), duration_s=2.0,
                 record_every=10, divergence_error_m=0.1)
    (r,) = simulate([sp])
    assert r.diverged and r.diverged_at_s == 0.0
    m = metrics.run_metrics(r.t_s, r.state, r.reference, r.torque, r.diverged, control=r.control,
                            diverged_at_s=r.diverged_at_s)
    assert m["diverged"] and m["diverged_at_s"] == 0.0


def test_settling_band_is_configurable():
    t = np.linspace(0.0, 20.0, 20001)
    state, ref, tq = _signals(0.5 * np.exp(-t), t)
    # default band max(2 % of 0.5 m, 5 mm) = 1 cm: settled from ln(50); a 5 cm floor: from ln(10)
    assert metrics.run_metrics(t, state, ref, tq)["settling_time_s"] == pytest.approx(math.log(50.0), abs=1e-3)
    m = metrics.run_metrics(t, state, ref, tq, settling_floor_m=0.05)
    assert m["settling_time_s"] == pytest.approx(math.log(10.0), abs=1e-3)
    m = metrics.run_metrics(t, state, ref, tq, settling_fraction=0.5, settling_floor_m=0.001)
    assert m["settling_time_s"] == pytest.approx(math.log(2.0), abs=1e-3)  # band 25 cm


def test_scenario_metrics_section_reaches_the_record():
    """metrics.within_m, the settling band and metrics.divergence_m of a scenario file change its record."""
    from study.runspec import run_scenario
    from study.scenario import parse_scenario

    base = {"initial_state": {"x_m": -0.2, "y_m": 0.2}, "controller": {"id": "bhsmc"},
            "simulation": {"duration_s": 4.0}}
    ref = run_scenario(parse_scenario(base))
    assert ref["within_m"] == 0.01 and ref["diverged"] is False and ref["diverged_at_s"] is None
    wide = run_scenario(parse_scenario({**base, "metrics": {"within_m": 0.05, "settling_floor_m": 0.05,
                                                             "settling_fraction": 0.0}}))
    assert wide["within_m"] == 0.05
    assert wide["time_to_within_s"] < ref["time_to_within_s"] and wide["settling_time_s"] < ref["settling_time_s"]
    # a 5 cm band is both time_to_within_s's and the settling band here: the same first time inside
    assert wide["settling_time_s"] == pytest.approx(wide["time_to_within_s"], abs=0.011)
    # the start is 0.283 m off the line: beyond a 0.1 m threshold the run stops at once
    tight = run_scenario(parse_scenario({**base, "metrics": {"divergence_m": 0.1}}))
    assert tight["diverged"] is True and tight["diverged_at_s"] == 0.0 and tight["iae_position_m_s"] is None


def test_final_window_rms_and_torque_variation_known_answers():
    """A sinusoidal position error of amplitude A over whole periods has RMS A/sqrt(2); a torque square wave
    of amplitude A flipping every sample varies by 2A per sample; a ramp by its slope."""
    t = np.arange(0, 20.0 + 1e-9, 0.01)
    a = 0.004
    err = np.abs(a * np.sin(2 * np.pi * t / 2.5))  # the norm of a sinusoidal error: same RMS
    assert metrics.final_window_rms(t, err, 10.0) == pytest.approx(a / np.sqrt(2), rel=2e-3)
    assert metrics.final_window_rms(t, np.where(t < 10.0 - 1e-9, 1.0, 0.5), 10.0) == pytest.approx(0.5)
    assert math.isnan(metrics.final_window_rms(t, np.where(t > 15, np.nan, 0.0), 10.0))
    sq = np.where(np.arange(t.size) % 2 == 0, 1.5, -1.5)
    T = np.column_stack([sq, np.zeros_like(t)])
    assert metrics.torque_total_variation(t, T) == pytest.approx(3.0 * (t.size - 1) / 20.0)
    ramp = np.column_stack([0.2 * t, -0.1 * t])  # slopes 0.2 and 0.1 N m/s
    assert metrics.torque_total_variation(t, ramp) == pytest.approx(0.3)
    # in every research record (control figures given), not in the paper study's
    state = np.zeros((t.size, 5))
    state[:, 0] = err
    ref = np.zeros((t.size, 3))
    m = metrics.run_metrics(t, state, ref, ramp, control={"control_effort": 1.0}, final_window_s=10.0)
    assert m["final_window_rms_m"] == pytest.approx(a / np.sqrt(2), rel=2e-3)
    assert m["torque_total_variation_nm_s"] == pytest.approx(0.3) and m["final_window_s"] == 10.0
    assert "final_window_rms_m" not in metrics.run_metrics(t, state, ref, ramp)
