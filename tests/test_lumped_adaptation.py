"""The lumped composite adaptation of ABHSMC (``adaptation: lumped``): known answers.

* with nothing to learn and the sliding term off, the lumped law is BHSMC (to rounding);
* on a plant whose only unknowns are constant lumped terms the predictor error goes to zero and the
  estimates to the true terms;
* the weights stay inside the projection bound whatever the unknown;
* the engine's true lumped terms are exact on a plant with a known constant mismatch;
* the sampled conditions bound the new gains as the documentation writes them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from controller import kernel_abi as K
from controller.controllers import make_controller
from controller.errors import GainError
from controller.gains import gains_from_dict, sampled_conditions, sampled_range
from sim.dynamics import RobotParams
from sim.engine import RunSpec, simulate
from sim.trajectories import LineTrajectory, SineTrajectory

REPO = Path(__file__).resolve().parents[1]

LUMPED = {"adaptation": "lumped"}


def _euler_plant_run(gains: dict, dv: float, dw: float, duration_s: float = 12.0, dt: float = 0.01):
    """The lumped law on a unicycle integrated by Euler at the control period with
    v' = b2n u2 + dv and omega' = b1n u1 + dw: the nominal model plus constant lumped terms; the paper's
    line from 0.1 m off (once on it, the network's inputs are constant, so a constant is learnt exactly)."""
    ctrl = make_controller("abhsmc", {**LUMPED, **gains}, "corrected", RobotParams(), dt)
    model = RobotParams().nominal_model()
    traj = LineTrajectory()
    x = np.array([-0.1, 0.0, 0.6, 0.0, 0.0])
    est, pred_err, wmax = [], [], []
    for k in range(int(round(duration_s / dt))):
        q, dq, ddq = traj.sample(k * dt)
        T = ctrl.step(x, (q, dq, ddq))
        st = ctrl.state
        u2, u1 = T[0] + T[1], T[0] - T[1]
        est.append(ctrl.lumped_estimates())
        wmax.append(np.linalg.norm(st["rbf_weights"], axis=1).max())
        th, v, om = x[2], x[3], x[4]
        x = x + dt * np.array([v * math.cos(th), v * math.sin(th), om, model.b2 * u2 + dv, model.b1 * u1 + dw])
        # the error of the prediction of the new state (the predictor has advanced over the period)
        pred_err.append((x[3] - st["predictor"][0], x[4] - st["predictor"][1]))
    return np.array(est), np.array(pred_err), np.array(wmax)


def test_without_unknowns_and_without_sliding_term_the_lumped_law_is_bhsmc():
    """Paper plant, nominal robot, no disturbance: the period-average lumped terms are zero (v' = b2 u2 is
    constant over a held period), so the predictor is exact, its error zero and, with the sliding term off,
    the weights stay zero: the torques are BHSMC's."""
    traj = SineTrajectory()
    x0 = np.array([0.8, 1.2, 0.0, 0.0, 0.0])
    common = dict(trajectory=traj, x0=x0, duration_s=4.0, control_dt_s=1e-3, record_every=10)
    specs = [RunSpec("bhsmc", "corrected", **common),
             RunSpec("abhsmc", "corrected", gains={**LUMPED, "sliding_weight": 0.0}, **common),
             RunSpec("abhsmc", "corrected", gains={**LUMPED, "gamma_dv": 0.0, "gamma_dw": 0.0}, **common)]
    bh, lumped, off = simulate(specs)
    for res in (lumped, off):
        assert np.max(np.abs(res.torque - bh.torque)) < 1e-6
        assert np.max(np.abs(res.state - bh.state)) < 1e-9
    assert np.nanmax(np.abs(lumped.delta_true)) < 1e-6  # RK4 of the ideal plant: v' = b2 u2 exactly
    assert np.nanmax(np.abs(lumped.delta_hat)) < 1e-9


def test_adaptation_off_is_bhsmc_on_any_plant():
    """gamma_dv = gamma_dw = 0: the weights never move, whatever the plant (heavy robot, realistic mode
    with friction and noise), so the law is BHSMC's."""
    common = dict(trajectory=SineTrajectory(), x0=np.array([0.8, 1.2, 0.0, 0.0, 0.0]), duration_s=3.0,
                  control_dt_s=1e-2, mode="realistic", true_params=RobotParams().with_mass(25.0), seed=4)
    bh, off = simulate([RunSpec("bhsmc", "corrected", **common),
                        RunSpec("abhsmc", "corrected", gains={**LUMPED, "gamma_dv": 0.0, "gamma_dw": 0.0}, **common)])
    assert np.max(np.abs(off.torque - bh.torque)) < 1e-6
    assert np.nanmax(np.abs(off.delta_hat)) == 0.0


@pytest.mark.parametrize("sliding_weight", [0.0, 0.3])
def test_predictor_error_and_estimates_converge_on_constant_lumped_terms(sliding_weight):
    dv, dw = -0.8, 0.3
    est, err, _ = _euler_plant_run({"sliding_weight": sliding_weight, "sigma_per_s": 0.0, "gamma_dv": 250.0,
                                    "gamma_dw": 1000.0}, dv, dw)
    tail = slice(-200, None)  # the last 2 s
    assert np.max(np.abs(err[tail])) < 1e-3
    assert np.max(np.abs(est[tail, 0] - dv)) < 0.02 * abs(dv)
    assert np.max(np.abs(est[tail, 1] - dw)) < 0.02 * abs(dw)
    # and it starts from nothing: the first estimate is zero, so the first prediction misses the whole unknown
    assert est[0, 0] == 0.0 and est[0, 1] == 0.0
    assert err[0] == pytest.approx([0.01 * dv, 0.01 * dw], rel=1e-9)


def test_weights_stay_inside_the_projection_bound():
    """An unknown far beyond what the weights may represent (|dv| = 50 m/s^2 > w_max = 2): every weight
    row's norm stays <= w_max at every step."""
    _, _, wmax = _euler_plant_run({"w_max": 2.0, "sigma_per_s": 0.0}, 50.0, -40.0, duration_s=3.0)
    assert wmax.max() <= 2.0 * (1 + 1e-12)
    assert wmax.max() > 1.9  # the bound is reached, so the projection acted


def test_sigma_modification_forgets_without_excitation():
    """With sigma > 0 and nothing to learn after the weights were set, they decay like exp(-sigma t)."""
    ctrl = make_controller("abhsmc", {**LUMPED, "gamma_dv": 0.0, "gamma_dw": 0.0, "sigma_per_s": 0.5},
                           "corrected", RobotParams(), 0.01)
    ctrl._W[:] = 1.0  # noqa: SLF001 - set a known estimate
    q, dq, ddq = LineTrajectory().sample(0.0)
    for _ in range(100):  # 1 s
        ctrl.step(np.array([q[0], q[1], q[2], 0.0, 0.0]), (q, dq, ddq))
    assert ctrl.state["rbf_weights"] == pytest.approx(np.full_like(ctrl._W, (1 - 0.5 * 0.01) ** 100), rel=1e-12)  # noqa: SLF001


def test_engine_records_the_true_lumped_terms_of_a_mass_mismatch():
    """Paper plant of 20 kg (J scaled) with a 10 kg controller: dv = (b2 - b2n) u2 and dw = (b1 - b1n) u1
    exactly over each held period."""
    sp = RunSpec("abhsmc", "corrected", gains=LUMPED, true_params=RobotParams().with_mass(20.0),
                 trajectory=SineTrajectory(), x0=np.array([0.8, 1.2, 0.0, 0.0, 0.0]), duration_s=1.0,
                 control_dt_s=1e-3, record_every=1)
    res = simulate([sp])[0]
    tp, nm = RobotParams().with_mass(20.0), RobotParams()
    u2 = res.torque[:-1, 0] + res.torque[:-1, 1]
    u1 = res.torque[:-1, 0] - res.torque[:-1, 1]
    assert np.allclose(res.delta_true[:-1, 0], (tp.b2 - nm.b2) * u2, atol=1e-6)
    assert np.allclose(res.delta_true[:-1, 1], (tp.b1 - nm.b1) * u1, atol=1e-6)


def test_gain_adaptation_moves_b2_towards_the_true_ratio():
    """With gamma_b2 > 0 on the Euler plant whose b2 is half the nominal (a constant mismatch that the
    network is off), the adapted b2 ratio converges to 0.5."""
    dt = 0.01
    gains = {**LUMPED, "gamma_b2": 5.0, "gamma_dv": 0.0, "sliding_weight": 0.0, "sigma_per_s": 0.0}
    ctrl = make_controller("abhsmc", gains, "corrected", RobotParams(), dt)
    model = RobotParams().nominal_model()
    traj = SineTrajectory()
    x = np.array([0.9, 1.1, 0.5, 0.0, 0.0])
    for k in range(2000):
        q, dq, ddq = traj.sample(k * dt)
        T = ctrl.step(x, (q, dq, ddq))
        u2, u1 = T[0] + T[1], T[0] - T[1]
        th, v, om = x[2], x[3], x[4]
        x = x + dt * np.array([v * math.cos(th), v * math.sin(th), om, 0.5 * model.b2 * u2, model.b1 * u1])
    assert abs(ctrl.state["b2_ratio"] - 0.5) < 0.05  # from 1: the nominal b2


def test_lumped_gains_validation_and_gain_vector():
    g = gains_from_dict("abhsmc", {**LUMPED, "gamma_dv": 7.0})
    G = g.to_array()
    assert G[K.G_ADAPT] == K.ADAPT_LUMPED and G[K.G_GAMMA_DV] == 7.0
    assert gains_from_dict("abhsmc").to_array()[K.G_ADAPT] == K.ADAPT_PAPER
    with pytest.raises(GainError, match="adaptation must be one of paper, lumped.*did you mean 'lumped'"):
        gains_from_dict("abhsmc", {"adaptation": "lumpd"})
    with pytest.raises(GainError, match="sigma_per_s"):
        gains_from_dict("abhsmc", {"sigma_per_s": -1.0})


def test_lumped_sampled_conditions_are_the_documented_bounds():
    g = gains_from_dict("abhsmc", LUMPED)
    dt = 0.01
    names = {c.name for c in sampled_conditions(g, dt)}
    assert {"predictor", "adaptation_gamma_dv_predictor", "adaptation_gamma_dv_sliding"} <= names
    assert "adaptation_gamma1" not in names  # eq. 43's rates are not used by the lumped law
    K_ = g.k2 + g.eta2 / g.boundary_layer
    bound = min(g.predictor_rate_per_s / dt, K_ / (g.sliding_weight * (g.lam1 ** 2 + g.beta1 ** 2) * dt))
    lo, hi = sampled_range(g, "gamma_dv", dt)
    assert lo is None and hi == pytest.approx(bound, rel=1e-3) and hi <= bound
    assert sampled_range(g, "predictor_rate_per_s", dt)[1] == pytest.approx(2.0 / dt, rel=1e-3)
    # the paper adaptation keeps its own condition
    assert "adaptation_gamma1" in {c.name for c in sampled_conditions(gains_from_dict("abhsmc"), dt)}


def test_switching_the_adaptation_live_resets_the_network():
    """set_gains keeps the adaptive state, except when the weights change meaning (paper f1, f2 vs lumped)."""
    ctrl = make_controller("abhsmc", None, "corrected", RobotParams(), 0.01)
    q, dq, ddq = SineTrajectory().sample(0.0)
    for _ in range(50):
        ctrl.step(np.array([0.8, 1.2, 0.0, 0.1, 0.0]), (q, dq, ddq))
    assert np.abs(ctrl.state["rbf_weights"]).max() > 0
    ctrl.set_gains(ctrl.gains.replace(k2=30.0))
    assert np.abs(ctrl.state["rbf_weights"]).max() > 0  # kept
    ctrl.set_gains(ctrl.gains.replace(adaptation="lumped"))
    assert np.abs(ctrl.state["rbf_weights"]).max() == 0.0 and ctrl.state["predictor"].tolist() == [0.0, 0.0]
    assert np.isnan(ctrl.lumped_estimates()).all()


@pytest.mark.parametrize("cid", ["bhsmc", "abhsmc", "rbfn_sosmc"])
@pytest.mark.parametrize("variant", ["literal", "corrected"])
def test_the_law_with_the_lumped_additions_is_the_paper_law_for_adaptation_paper(cid, variant):
    """lumped_step (the whole law, the port's one function) equals paper_step (the study's law, kept apart
    for bit-identical results) for every other law: same torques, outputs and adaptive state over a
    sequence of measured states, to rounding."""
    law = K.compiled_law()
    g = gains_from_dict(cid)
    G = g.to_array(variant)
    G[K.G_TLIM] = 5.0
    m = max(int(G[K.G_N_NEURONS]), 1)
    arrays = []
    for _ in range(2):
        C = np.zeros((K.D_MAX, m))
        B = np.ones(m)
        if cid != "bhsmc":
            c0, b0 = g.initial_network(variant)
            C[: c0.shape[1]] = c0.T
            B[:] = b0
        arrays.append([np.zeros((2, m)), C, B, np.zeros(K.N_ST), np.zeros(2 * K.M_MAX), np.zeros(K.D_MAX),
                       np.zeros(K.N_OUT)])
    rng = np.random.default_rng(7)
    model = RobotParams().nominal_model()
    traj = SineTrajectory()
    for k in range(200):
        q, dq, ddq = traj.sample(0.01 * k)
        ref = np.concatenate([q, dq, ddq])
        xm = np.array([q[0], q[1], q[2], 0.25, 0.0]) + rng.normal(0.0, [0.05, 0.05, 0.3, 0.1, 0.2])
        for fn, (W, C, B, st, h, z, out) in zip((law.paper_step, law.lumped_step), arrays, strict=True):
            fn(K.kind_of(cid), K.VARIANT_OF[variant], G, model.b1, model.b2, xm, ref, 0.01, W, C, B, st, h, z, out)
        (Wp, Cp, Bp, sp, _, _, op), (Wl, Cl, Bl, sl, _, _, ol) = arrays
        shared = [*range(8), K.OUT_S1, K.OUT_S2LAT]  # every output paper_step writes
        assert np.allclose(ol[shared], op[shared], rtol=1e-9, atol=1e-9, equal_nan=True)
        assert np.allclose(Wl, Wp, rtol=1e-9, atol=1e-12) and np.allclose(Cl, Cp) and np.allclose(Bl, Bp)
        assert np.allclose(sl[:2], sp[:2], rtol=1e-9, atol=1e-12)


def _lumped_weights(**changes):
    """The lumped network's weights after 100 periods of a start off the sine reference."""
    gains = gains_from_dict("abhsmc").replace(adaptation="lumped", **changes)
    ctrl = make_controller("abhsmc", gains, "corrected", RobotParams(), 0.01)
    traj = SineTrajectory()
    for k in range(100):
        q, dq, ddq = traj.sample(0.01 * k)
        ctrl.step(np.array([q[0] + 0.3, q[1] - 0.2, q[2] + 0.4, 0.6, 0.5]), (q, dq, ddq))
    return np.array(ctrl.state["rbf_weights"])


def test_the_projection_switch_bounds_the_lumped_weights():
    """projection: on keeps each weight row within w_max; off leaves only the sigma-modification, and the
    same run's weights then leave that bound (so the bound is the switch's doing)."""
    bounded = _lumped_weights(w_max=0.05, projection="on")
    assert np.linalg.norm(bounded, axis=1).max() <= 0.05 * (1 + 1e-12)
    free = _lumped_weights(w_max=0.05, projection="off")
    assert np.linalg.norm(free, axis=1).max() > 0.05


def test_the_hidden_layer_switch_reaches_the_lumped_law():
    """rbf_layer: printed (eq. 31's form) and normalised give the lumped network different activations,
    hence different weights from the same run."""
    printed = _lumped_weights(rbf_layer="printed")
    normalised = _lumped_weights(rbf_layer="normalised")
    assert np.abs(printed - normalised).max() > 1e-6


def test_a_default_too_high_for_the_period_gets_the_range_that_holds_there():
    """At 20 ms the lumped default gamma_dw sits on its bound gamma_dw dt < predictor_rate_per_s: the refusal
    gives the interval that holds at that period (searched from a value that meets it), not (0, inf)."""
    from controller.gains import check_sampled

    g = gains_from_dict("abhsmc", {"adaptation": "lumped"})
    dt = 0.02
    bound = g.predictor_rate_per_s / dt
    assert g.gamma_dw * dt >= g.predictor_rate_per_s, "the default is at or past the bound at 20 ms"
    lo, hi = sampled_range(g, "gamma_dw", dt)
    assert lo is None and 0.999 * bound <= hi < bound
    with pytest.raises(GainError) as exc:
        check_sampled(g, dt)
    assert f"(0, {hi:g})" in str(exc.value) and "gamma_dw" in str(exc.value)
    check_sampled(g.replace(gamma_dw=hi, gamma_dv=min(g.gamma_dv, hi)), dt)  # the printed edge holds


def test_run_refuses_the_gains_the_robot_and_the_firmware_refuse(tmp_path, capsys):
    """`abhsmc run` applies the sampled-law check at the scenario's period, as the robot and `firmware pil`
    do: the lumped defaults at 20 ms are refused with the gain's range before anything runs."""
    from abhsmc import cli

    text = (REPO / "examples/scenarios/line_firmware_abhsmc.yaml").read_text(encoding="utf-8")
    text = text.replace("    n_neurons: 30", "    n_neurons: 30\n    adaptation: lumped").replace(
        "control_dt_s: 0.016", "control_dt_s: 0.02")
    assert "adaptation: lumped" in text and "control_dt_s: 0.02" in text
    path = tmp_path / "lumped_20ms.yaml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "metrics.json"
    assert cli.main(["run", str(path), "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "gamma_dw" in err and "(0, 999" in err and "0.02 s" in err and "Traceback" not in err
    assert not out.exists()
    path.write_text(text.replace("control_dt_s: 0.02", "control_dt_s: 0.016"), encoding="utf-8")
    assert cli.main(["run", str(path), "--quiet", "--duration-s", "0.5", "--out", str(out)]) == 0
    assert out.exists()
