"""Controllers: gain validation, the paper's laws, the two flaws and the corrected variant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller import (
    ABHSMCGains,
    BHSMCGains,
    GainError,
    RBFNSOSMCGains,
    gains_from_dict,
    levant_gains,
    make_controller,
)
from controller import _kernels as K
from controller import kernel_abi as abi
from sim.disturbance import DisturbanceSpec
from sim.dynamics import RobotParams
from sim.engine import RunSpec, simulate
from sim.trajectories import LineTrajectory, SineTrajectory

IDS = ("bhsmc", "abhsmc", "rbfn_sosmc")
SINGULAR_HEADING = math.atan2(0.5, 5.5) + math.pi / 2  # lambda1 cos + beta1 sin = 0 (about 95 deg)


@pytest.mark.parametrize("name", ["a1", "a2", "c1", "c2", "k2", "eta2", "lam1", "beta1"])
@pytest.mark.parametrize("value", [0.0, -2.0])
def test_invalid_bhsmc_gains_refused_with_message(name, value):
    with pytest.raises(GainError, match=rf"{name} = {value} violates the stability condition {name} > 0"):
        BHSMCGains(**{name: value})


@pytest.mark.parametrize("name", ["gamma1", "gamma2", "gamma_c", "gamma_b", "lam1", "beta1"])
def test_invalid_adaptive_gains_refused(name):
    for cls in (ABHSMCGains, RBFNSOSMCGains):
        with pytest.raises(GainError, match=f"{name} > 0"):
            cls(**{name: -1.0})


def test_gain_error_is_value_error_and_dict_path():
    assert issubclass(GainError, ValueError)
    with pytest.raises(GainError, match="did you mean 'eta2'"):
        gains_from_dict("abhsmc", {"eta_2": 3.0})
    with pytest.raises(GainError, match="did you mean 'abhsmc'"):
        gains_from_dict("abhsm", {})
    with pytest.raises(GainError, match="k2"):
        make_controller("bhsmc", {"k2": 0})
    g = gains_from_dict("abhsmc", {"k2": 30.0})
    assert g.k2 == 30.0 and g.a1 == 1.0 and gains_from_dict("abhsmc", g.to_dict()) == g
    with pytest.raises(AttributeError):
        g.k2 = 1.0  # frozen


def test_table2_defaults():
    g = ABHSMCGains()
    assert (g.a1, g.a2, g.c1, g.c2, g.k2, g.eta2, g.lam1, g.beta1) == (1, 10, 50, 25, 25, 3.15, 5.5, 0.5)
    assert (g.gamma1, g.gamma2, g.gamma_c, g.gamma_b, g.n_neurons) == (1.5, 0.25, 0.25, 0.25, 30)


def test_levant_rule():
    k1, k2 = levant_gains(100.0)
    assert (k1, k2) == (15.0, pytest.approx(110.0))
    g = RBFNSOSMCGains(lipschitz_pos=400.0)
    assert g.st_pos == (30.0, pytest.approx(440.0))


def test_literal_bhsmc_is_paper_eq25_by_hand():
    """One step of the literal law against eqs. 11 and 18-25 written out."""
    p = RobotParams()
    g = BHSMCGains()
    c = make_controller("bhsmc", g, "literal", p)
    x = np.array([0.1, -0.05, 0.7, 0.3, 0.1])
    q, dq, ddq = SineTrajectory().sample(2.3)
    T = c.step(x, (q, dq, ddq))
    th, v, w = x[2], x[3], x[4]
    f1, f2 = -w * v * math.sin(th), w * v * math.cos(th)
    e1, e2 = x[0] - q[0], v * math.cos(th) - dq[0]
    e3, e4 = x[1] - q[1], v * math.sin(th) - dq[1]
    S2 = g.lam1 * (g.c1 * e1 + e2) + g.beta1 * (g.c2 * e3 + e4)
    u2 = -(g.lam1 * (f1 + g.c1 * e2 - ddq[0]) + g.beta1 * (f2 + g.c2 * e4 - ddq[1]) + g.k2 * S2
           + g.eta2 * np.clip(S2, -1, 1)) / (g.lam1 * p.b2 * math.cos(th) + g.beta1 * p.b2 * math.sin(th))
    z1 = th - q[2]
    a1 = -g.a1 * z1 + dq[2]
    z2 = w - a1
    u1 = (-z1 - g.a2 * z2 + (-g.a1 * (w - dq[2]) + ddq[2])) / p.b1
    assert np.allclose(T, [(u1 + u2) / 2, (u2 - u1) / 2], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("variant", ["literal", "corrected"])
@pytest.mark.parametrize("traj", [LineTrajectory(), SineTrajectory()], ids=["line", "sine"])
def test_bhsmc_from_on_track_start_error_below_1mm(variant, traj):
    q, dq, _ = traj.sample(0.0)
    v0 = dq[0] * math.cos(q[2]) + dq[1] * math.sin(q[2])
    x0 = np.array([q[0], q[1], q[2], v0, dq[2]])
    (res,) = simulate([RunSpec("bhsmc", variant, x0=x0, trajectory=traj, duration_s=20.0, record_every=10)])
    assert not res.diverged
    err = np.hypot(res.error[:, 0], res.error[:, 1])
    assert err.max() < 1e-3


def _lateral_start(offset_m=0.3):
    th = math.pi / 4
    return np.array([-offset_m * math.sin(th), offset_m * math.cos(th), th, 0.25 * math.sqrt(2), 0.0])


def test_corrected_mode_removes_lateral_offset_literal_keeps_it():
    """Flaw 2: a 0.3 m offset beside the line with theta0 = theta_r."""
    specs = [RunSpec(c, v, x0=_lateral_start(), trajectory=LineTrajectory(), duration_s=8.0, record_every=10)
             for c in IDS for v in ("corrected", "literal")]
    for sp, res in zip(specs, simulate(specs), strict=True):
        assert not res.diverged
        err = np.hypot(res.error[:, 0], res.error[:, 1])
        after5 = err[res.t_s >= 5.0]
        if sp.variant == "corrected":
            assert after5.max() < 0.01, sp.controller_id
        else:
            assert after5.min() > 0.25, sp.controller_id  # the literal law never removes it


@pytest.mark.parametrize("cid", IDS)
def test_no_nan_at_any_reference_heading_corrected(cid):
    """Flaw 1: sweep the line's heading over the full circle (incl. the literal law's singular heading)."""
    heads = np.concatenate((np.linspace(-math.pi, math.pi, 24, endpoint=False),
                            [SINGULAR_HEADING, SINGULAR_HEADING - math.pi]))
    specs = [RunSpec(cid, "corrected", x0=np.array([0.0, 0.05, h + 0.1, 0.0, 0.0]),
                     trajectory=LineTrajectory.at_heading(h), duration_s=6.0, record_every=20) for h in heads]
    for res in simulate(specs):
        assert not res.diverged
        assert np.all(np.isfinite(res.state)) and np.all(np.isfinite(res.torque))
        assert np.hypot(*res.error[-1, :2]) < 0.02


def test_literal_law_is_singular_at_95_degrees_and_reported_not_crashed():
    ok = RunSpec("bhsmc", "literal", x0=np.zeros(5), trajectory=LineTrajectory(), duration_s=3.0)
    bad = RunSpec("bhsmc", "literal", x0=np.array([0.0, 0.0, SINGULAR_HEADING, 0.0, 0.0]),
                  trajectory=LineTrajectory.at_heading(SINGULAR_HEADING), duration_s=3.0)
    r_ok, r_bad = simulate([ok, bad])
    assert r_bad.diverged and r_bad.diverged_at_s is not None
    assert not r_ok.diverged and np.all(np.isfinite(r_ok.state))
    c = make_controller("bhsmc", variant="literal")
    q, dq, ddq = LineTrajectory.at_heading(SINGULAR_HEADING).sample(0.0)
    c.step(np.array([0.0, 0.0, SINGULAR_HEADING, 0.0, 0.0]), (q, dq, ddq))
    assert abs(c.state["denominator"]) < 1e-12


@pytest.mark.parametrize("variant", ["corrected", "literal"])
@pytest.mark.parametrize("cid", ["abhsmc", "rbfn_sosmc"])
def test_rbf_parameters_stay_in_bounds_200s_disturbed(cid, variant):
    """200 s, 25 kg, disturbance: network finite and inside the projection bounds; tracking holds
    (the literal law projects only when told to: eq. 43 as printed has no bounds)."""
    g = gains_from_dict(cid, {"projection": "on"})
    c = make_controller(cid, g, variant, control_dt_s=1e-3)
    spec = RunSpec(cid, variant, g, true_params=RobotParams().with_mass(25.0), x0=np.array([0, 0, math.pi / 4, 0, 0]),
                   disturbance=DisturbanceSpec(seed=11), trajectory=LineTrajectory(), duration_s=200.0,
                   record_every=100)
    (res,) = simulate([spec])
    assert not res.diverged
    assert np.all(np.isfinite(res.f_hat)) and np.all(res.rbf_param_norm <= math.sqrt(2) * g.w_max + 1e-9)
    assert np.hypot(*res.error[-1, :2]) < 0.05
    # the object interface over the same 200 s (compiled plant step, same disturbance) -> centres and
    # widths as well, checked every 0.1 s along the run, not only at the end
    from sim import _kernels as SK
    from sim.engine import _plant_row

    n = 200_000
    t = np.arange(n) * 1e-3
    ref = np.concatenate(LineTrajectory().sample(t), axis=1)
    dist = DisturbanceSpec(seed=11).torque(t)
    P = _plant_row(RobotParams().with_mass(25.0), False)
    x = np.array([0, 0, math.pi / 4, 0, 0.0])
    for k in range(n):
        u = c.step(x, ref[k])
        SK.rk4(x, u[0] + dist[k, 0], u[1] + dist[k, 1], P, 1e-3)
        if k % 100 == 99:
            st = c.state
            assert np.all(np.abs(st["rbf_centres"]) <= g.c_max), k
            assert np.all((st["rbf_widths"] >= g.b_min) & (st["rbf_widths"] <= g.b_max)), k
            assert np.all(np.linalg.norm(st["rbf_weights"], axis=1) <= g.w_max + 1e-12), k
    assert np.all(np.isfinite(c.estimates()))
    assert np.hypot(x[0] - 50.0, x[1] - 50.0) < 0.05  # still tracking q_r1(200 s) = (50, 50)


def test_normalised_rbf_is_stable_for_huge_inputs():
    """eq. 31 via log-sum-exp: finite, sums to 1, even 1e4 m from every centre (naive form gives 0/0)."""
    C = np.zeros((abi.D_MAX, 30))
    C[0] = np.linspace(-1, 1, 30)
    B = np.full(30, 0.5)
    h = np.zeros(2 * abi.M_MAX)
    z = np.array([1e4, 0, 0, 0, 0, 0.0])
    K.rbf_hidden(z, 6, C, B, 30, h)
    assert np.all(np.isfinite(h[:30])) and h[:30].sum() == pytest.approx(1.0)
    assert np.argmax(h[:30]) == 29  # the nearest centre takes all the weight
    naive = np.exp(-np.sum((z[:, None] - C) ** 2, 0) / (2 * 0.25))
    assert naive.sum() == 0.0


def test_object_interface_state_and_gains():
    c = make_controller("abhsmc", variant="corrected", control_dt_s=1e-3)
    ref = LineTrajectory().sample(0.5)
    x = np.array([0.1, 0.2, 0.7, 0.1, 0.0])
    T = c.step(x, ref)
    assert T.shape == (2,) and np.all(np.isfinite(T))
    assert c.state["rbf_weights"].shape == (2, 30) and c.state["rbf_centres"].shape == (30, 4)
    assert np.any(c.state["rbf_weights"] != 0)
    w_before = c.state["rbf_weights"]
    c.set_gains(c.gains.replace(k2=30.0))
    assert c.gains.k2 == 30.0 and np.array_equal(c.state["rbf_weights"], w_before)  # adaptive state kept
    with pytest.raises(GainError):
        c.set_gains({"k2": -1.0})
    assert c.gains.k2 == 30.0
    c.reset()
    assert not np.any(c.state["rbf_weights"])
    assert np.all(np.isnan(make_controller("bhsmc").estimates()))
    lit = make_controller("abhsmc", variant="literal")
    assert lit.state["rbf_centres"].shape == (30, 6)
    with pytest.raises(GainError, match="did you mean 'literal'"):
        make_controller("bhsmc", variant="litteral")


def test_heading_priority_allocation_respects_limit_and_keeps_steering():
    c = make_controller("bhsmc", variant="corrected", torque_limit_nm=5.0, control_dt_s=1e-2)
    free = make_controller("bhsmc", variant="corrected", control_dt_s=1e-2)
    x = np.array([-0.2, 0.2, 0.0, 0.0, 0.0])
    ref = LineTrajectory().sample(0.0)
    T, Tf = c.step(x, ref), free.step(x, ref)
    assert np.max(np.abs(Tf)) > 5.0  # unlimited law asks for more than the actuators have
    assert np.max(np.abs(T)) <= 5.0 + 1e-12
    u1, u1f = T[0] - T[1], Tf[0] - Tf[1]
    assert np.sign(u1) == np.sign(u1f)  # steering direction kept


@pytest.mark.parametrize("traj", [LineTrajectory(), SineTrajectory()], ids=["line", "sine"])
def test_realistic_mode_corrected_converges(traj):
    """Saturation 5 N m, friction, noise, 100 Hz control; start 0.28 m off, heading 0 (paper-study start)."""
    q0 = traj.sample(0.0)[0]
    x0 = np.array([q0[0] - 0.2, q0[1] + 0.2, 0.0, 0.0, 0.0])
    specs = [RunSpec(c, "corrected", true_params=RobotParams().with_mass(25.0), mode="realistic",
                     disturbance=DisturbanceSpec(seed=1), x0=x0, trajectory=traj, control_dt_s=1e-2,
                     duration_s=20.0, seed=3) for c in IDS]
    for sp, res in zip(specs, simulate(specs), strict=True):
        assert not res.diverged, sp.controller_id
        err = np.hypot(res.error[:, 0], res.error[:, 1])
        assert err[res.t_s >= 15.0].max() < 0.01, sp.controller_id


def test_vectorised_exp_matches_math_exp():
    x = np.concatenate((np.linspace(-700.0, 0.0, 101), -np.random.default_rng(0).random(27) * 3.0))
    y = np.array([K.exp_nonpos1(v) for v in x])
    assert np.max(np.abs(y - np.exp(x)) / np.exp(x)) < 3e-14
    big = np.array([K.exp_nonpos1(v) for v in (-1e9, -745.0)])
    assert np.all(big < 1e-300) and np.all(big >= 0)


def test_projection_engages_when_bounds_are_tight():
    """With tight bounds the adaptation hits them: the norms sit ON the bound, never beyond it."""
    g = gains_from_dict("abhsmc", {"w_max": 0.02, "b_min": 0.98, "gamma_c": 5.0, "gamma_b": 5.0})
    c = make_controller("abhsmc", g, "corrected", control_dt_s=1e-3)
    traj = SineTrajectory()
    from sim.dynamics import dynamics
    from sim.integrate import rk4_step
    x = np.array([0.8, 1.2, 0.0, 0.0, 0.0])
    p = RobotParams()
    norms, cmax, bmin = [], [], []
    for k in range(3000):
        t = k * 1e-3
        u = c.step(x, traj.sample(t))
        x = rk4_step(dynamics, t, x, u, 1e-3, p)
        st = c.state
        norms.append(np.linalg.norm(st["rbf_weights"], axis=1).max())
        cmax.append(np.abs(st["rbf_centres"]).max())
        bmin.append(st["rbf_widths"].min())
    assert max(norms) == pytest.approx(0.02, rel=1e-9) and max(norms) <= 0.02 + 1e-15
    assert min(bmin) == pytest.approx(0.98, rel=1e-12) and min(bmin) >= 0.98
    assert max(cmax) <= g.c_max
    assert np.all(np.isfinite(x))


@pytest.mark.parametrize("dt_s", [0.0, -0.01, float("nan")])
def test_step_refuses_a_bad_control_period(dt_s):
    c = make_controller("abhsmc")
    w_before = c.state["rbf_weights"]
    with pytest.raises(ValueError, match="dt_s"):
        c.step(np.zeros(5), np.zeros(9), dt_s=dt_s)
    assert np.array_equal(c.state["rbf_weights"], w_before)  # nothing adapted
