"""The firmware's C law against the Python kernel (``controller._kernels.control_step``).

The C law is built with gcc into a temporary directory (float64 and float32, fast path and the
straightforward port) and driven through ctypes with the same inputs and state as the Python kernel:
1,000 random states per law, variant and (ABHSMC) adaptation, covering both RBF input modes, both hidden
layers (eq. 31 as printed and the normalised one), projection on and off, 1..64 neurons, the heading-first
gate, the actuator allocation and the projection bounds, and for the lumped adaptation the predictor's start,
the adapted b2 and its projection.
"""

from __future__ import annotations

import math

import claw
import gen_firmware_headers
import numpy as np
import pytest

from controller import kernel_abi as K
from controller.gains import gains_from_dict
from controller.model import NominalModel

LAWS = {"bhsmc": K.KIND_BHSMC, "abhsmc": K.KIND_ABHSMC, "rbfn_sosmc": K.KIND_SOSMC}
VARIANTS = {"literal": K.VARIANT_LITERAL, "corrected": K.VARIANT_CORRECTED}
#: (law, ABHSMC adaptation) pairs: every law, ABHSMC with both adaptations
CASES = [("bhsmc", "paper"), ("abhsmc", "paper"), ("abhsmc", "lumped"), ("rbfn_sosmc", "paper")]
N_STATES = 1000


@pytest.fixture(scope="module")
def libs(tmp_path_factory):
    d = tmp_path_factory.mktemp("law")
    return {
        "f64": claw.CLaw(claw.build(d)),
        "f64_straight": claw.CLaw(claw.build(d, defines=("LAW_STRAIGHT",))),
        "f32": claw.CLaw(claw.build(d, float32=True), float32=True),
        "f32_straight": claw.CLaw(claw.build(d, float32=True, defines=("LAW_STRAIGHT",)), float32=True),
        "f32_exact_exp": claw.CLaw(claw.build(d, float32=True, defines=("LAW_EXACT_EXP",)), float32=True),
        "f32_float_dist": claw.CLaw(claw.build(d, float32=True, defines=("LAW_FLOAT_DIST",)), float32=True),
    }


def random_case(rng: np.random.Generator, cid: str, variant: str, operating: bool = False,
                adaptation: str = "paper") -> dict:
    """One random input: gains, measured state, reference, period and controller state.

    ``operating``: a state of normal operation (positions within a few metres, heading errors below
    90 deg, moderate weights); otherwise wide ranges reaching every branch (gate, floors, clips).
    ``adaptation`` (ABHSMC): ``"lumped"`` draws its rates, leakage and b2 adaptation (on in half the
    cases), and a predictor state that is started in 3 of 4 cases."""
    values = {}
    if cid != "bhsmc":
        values["n_neurons"] = int(rng.integers(1, 65))
        values["rbf_inputs"] = str(rng.choice(["paper", "heading_velocity"]))
        values["rbf_layer"] = str(rng.choice(["auto", "printed", "normalised"]))
        values["projection"] = str(rng.choice(["auto", "on", "off"]))
    if adaptation == "lumped":
        values.update(adaptation="lumped", gamma_dv=float(rng.uniform(0.0, 300.0)),
                      gamma_dw=float(rng.uniform(0.0, 3000.0)), predictor_rate_per_s=float(rng.uniform(0.0, 50.0)),
                      sliding_weight=float(rng.uniform(0.0, 1.0)), sigma_per_s=float(rng.uniform(0.0, 1.0)),
                      gamma_b2=float(rng.choice([0.0, rng.uniform(0.1, 50.0)])),
                      b2_min_fraction=float(rng.uniform(0.1, 0.9)))
        if not operating:
            values["w_max"] = float(rng.choice([20.0, 2.0]))  # 2: the projection acts often
    G = gains_from_dict(cid, values).to_array(variant)
    if cid != "bhsmc":  # the switches reach the vector the C law reads, "auto" resolved by variant and adaptation
        layer = K.resolved_rbf_layer(values["rbf_layer"], variant, adaptation)
        assert G[K.G_RBF_LAYER] == (K.RBF_LAYER_PRINTED if layer == "printed" else K.RBF_LAYER_NORMALISED)
        assert G[K.G_PROJECTION] == (1.0 if K.resolved_projection(values["projection"], variant, adaptation) == "on"
                                     else 0.0)
    if rng.random() < 0.5:
        G[K.G_TLIM] = rng.uniform(0.5, 10.0)
    m = max(int(G[K.G_N_NEURONS]), 1)
    span = 3.0 if operating else 20.0
    x, y = rng.uniform(-span, span, 2)
    th = rng.uniform(-math.pi, math.pi)
    xm = np.array([x, y, th, rng.uniform(-1, 1), rng.uniform(-2, 2)])
    perr = 0.05 if operating else 0.5
    herr = 0.5 if operating else math.pi
    ref = np.array([x + rng.normal(0, perr), y + rng.normal(0, perr), th + rng.uniform(-herr, herr),
                    *rng.uniform(-0.5, 0.5, 2), rng.normal(0, 1), *rng.normal(0, 1, 3)])
    W = rng.normal(0, 0.5 if operating else 4.0, (2, m))
    C = np.zeros((K.D_MAX, m))
    C[:, :] = rng.uniform(-1.5, 1.5, (K.D_MAX, m))
    B = rng.uniform(0.3, 3.0, m)
    if not operating:
        hot = rng.random(m) < 0.3
        C[:, hot] = rng.choice([-1, 1], (K.D_MAX, int(hot.sum()))) * rng.uniform(9.9, 10.0, (K.D_MAX, int(hot.sum())))
        B[rng.random(m) < 0.2] = rng.choice([0.1, 10.0, 0.1001, 9.999])
    st = np.zeros(K.N_ST)
    st[[K.ST_V_POS, K.ST_V_HEAD]] = rng.normal(0, 5.0, 2)
    if adaptation == "lumped" and rng.random() < 0.75:
        st[K.ST_V_HAT] = xm[3] + rng.normal(0, 0.05 if operating else 0.5)
        st[K.ST_W_HAT] = xm[4] + rng.normal(0, 0.05 if operating else 0.5)
        st[K.ST_B2_HAT] = rng.uniform(0.2, 2.0) if rng.random() < 0.5 else 1.0
        st[K.ST_STARTED] = 1.0
    dt = float(rng.choice([0.001, 0.01, 0.02]))
    return {"G": G, "xm": xm, "ref": ref, "dt": dt, "W": W, "C": C, "B": B, "st": st, "m": m}


def python_step(kind, variant, case, b1n, b2n):
    W, C, B, st = case["W"].copy(), case["C"].copy(), case["B"].copy(), case["st"].copy()
    out = np.zeros(K.N_OUT)
    K.compiled_law().control_step(kind, variant, case["G"], b1n, b2n, case["xm"].copy(), case["ref"].copy(), case["dt"],
                   W, C, B, st, np.zeros(2 * K.M_MAX), np.zeros(K.D_MAX), out)
    return out, {"W": W, "C": C, "B": B, "st": st}


def c_step(lib: claw.CLaw, kind, variant, case, b1n, b2n):
    s = lib.new_state(case["W"], case["C"], case["B"], case["st"])
    rc, out = lib.step(kind, variant, case["G"], b1n, b2n, case["xm"], case["ref"], case["dt"], s)
    assert rc == 0
    return out, lib.read_state(s, case["m"], int(case["G"][K.G_N_INPUTS]))


def as_float32(case: dict) -> dict:
    """The case with every number rounded to float32 (what the chip's build is given)."""
    return {k: (v.astype(np.float32).astype(float) if isinstance(v, np.ndarray) else
                (float(np.float32(v)) if isinstance(v, float) else v)) for k, v in case.items()}


def rel_err(c: np.ndarray, p: np.ndarray) -> float:
    """max |c - p| / max(1, |p|) over finite entries; NaN where exactly one side is NaN counts as inf."""
    c, p = np.asarray(c, float), np.asarray(p, float)
    if np.any(np.isnan(c) != np.isnan(p)):
        return math.inf
    ok = ~np.isnan(p)
    return float(np.max(np.abs(c[ok] - p[ok]) / np.maximum(1.0, np.abs(p[ok])), initial=0.0))


NOMINAL = NominalModel.of(None)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize(("cid", "adaptation"), CASES)
@pytest.mark.parametrize("build", ["f64", "f64_straight"])
def test_float64_build_equals_python_kernel(libs, cid, adaptation, variant, build):
    rng = np.random.default_rng([7, CASES.index((cid, adaptation)), list(VARIANTS).index(variant)])
    kind, var = LAWS[cid], VARIANTS[variant]
    lumped = adaptation == "lumped"
    worst = {"out": 0.0, "W": 0.0, "C": 0.0, "B": 0.0, "st": 0.0}
    gated = clipped = projected = started = rho_clipped = 0
    layers = {K.RBF_LAYER_PRINTED: 0, K.RBF_LAYER_NORMALISED: 0}
    projections = {0.0: 0, 1.0: 0}
    for _ in range(N_STATES):
        case = random_case(rng, cid, variant, adaptation=adaptation)
        started += case["st"][K.ST_STARTED] == 0.0
        if cid != "bhsmc":
            layers[int(case["G"][K.G_RBF_LAYER])] += 1
            projections[float(case["G"][K.G_PROJECTION])] += 1
        po, ps = python_step(kind, var, case, NOMINAL.b1, NOMINAL.b2)
        co, cs = c_step(libs[build], kind, var, case, NOMINAL.b1, NOMINAL.b2)
        worst["out"] = max(worst["out"], rel_err(co, po))
        for k in ("W", "C", "B", "st"):
            worst[k] = max(worst[k], rel_err(cs[k], ps[k]))
        gated += variant == "corrected" and abs(po[K.OUT_Z1]) > math.radians(30)
        clipped += abs(max(abs(po[0]), abs(po[1])) - case["G"][K.G_TLIM]) <= 1e-9 * case["G"][K.G_TLIM]
        if lumped:
            # the weight projection (|W_i| = w_max after the step) and the b2 projection's bounds
            projected += bool(np.isclose(np.linalg.norm(ps["W"], axis=1), case["G"][K.G_W_MAX], rtol=1e-12).any())
            rmin = case["G"][K.G_B2_MIN]
            rho_clipped += bool(np.isclose(ps["st"][K.ST_B2_HAT], [rmin, 1.0 / rmin], rtol=1e-12).any())
            assert not np.isnan(po[[K.OUT_DV, K.OUT_DW]]).any()
        else:
            projected += (cid != "bhsmc" and case["G"][K.G_PROJECTION] == 1.0
                          and abs(np.abs(ps["C"]).max() - 10.0) < 1e-12)
            assert np.isnan(po[[K.OUT_DV, K.OUT_DW]]).all() and po[K.OUT_B2] == NOMINAL.b2
    assert max(worst.values()) <= 1e-9, worst
    # the random states reach the branches the comparison is meant to cover
    if variant == "corrected":
        assert gated > 50
    if cid != "bhsmc":
        assert projected > 50
        # both hidden layers and projection on and off, in either variant and adaptation
        assert min(layers.values()) > 200 and min(projections.values()) > 200, (layers, projections)
    if lumped:
        assert started > 50 and rho_clipped > 20
    assert clipped > 50


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize(("cid", "adaptation"), CASES)
@pytest.mark.parametrize("build", ["f64", "f32", "f32_straight"])
def test_output_then_update_is_law_step_bit_for_bit(libs, cid, adaptation, variant, build):
    """The board writes its torques after law_output and adapts after: the torques are law_step's, and
    after law_update every output and the whole state are law_step's to the bit (the lumped adaptation's
    weights, predictor and b2 included)."""
    lib = libs[build]
    rng = np.random.default_rng([11, CASES.index((cid, adaptation)), list(VARIANTS).index(variant)])
    kind, var = LAWS[cid], VARIANTS[variant]
    for _ in range(200):
        case = random_case(rng, cid, variant, adaptation=adaptation)
        if lib.float32:
            case = as_float32(case)
        a = lib.new_state(case["W"], case["C"], case["B"], case["st"])
        b = lib.new_state(case["W"], case["C"], case["B"], case["st"])
        args = (kind, var, case["G"], NOMINAL.b1, NOMINAL.b2, case["xm"], case["ref"], case["dt"])
        rc_a, out_a = lib.step(*args, a)
        for _k in range(3):  # and the following steps, each from the state the split left
            rc_b, first, out_b = lib.step_split(*args, b)
            assert rc_a == rc_b == 0
            wn = K.OUT_WNORM
            np.testing.assert_array_equal(np.delete(first, wn), np.delete(out_a, wn))
            assert first[wn] == 0.0
            np.testing.assert_array_equal(out_b, out_a)
            assert bytes(a) == bytes(b)
            rc_a, out_a = lib.step(*args, a)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize(("cid", "adaptation"), CASES)
@pytest.mark.parametrize("build", ["f32", "f32_straight", "f32_exact_exp", "f32_float_dist"])
def test_float32_build_within_2e4_of_float64(libs, cid, adaptation, variant, build):
    rng = np.random.default_rng([11, CASES.index((cid, adaptation)), list(VARIANTS).index(variant)])
    kind, var = LAWS[cid], VARIANTS[variant]
    worst = 0.0
    for _ in range(N_STATES):
        while True:
            case = as_float32(random_case(rng, cid, variant, operating=True, adaptation=adaptation))
            po, _ = python_step(kind, var, case, NOMINAL.b1, NOMINAL.b2)
            # the literal law divides by b2 (lam1 cos th + beta1 sin th), zero at two headings (flaw 1);
            # within 10 % of its largest value the law's own condition number exceeds 10, and float32
            # rounding of the denominator alone moves the torque by more than 2e-4 (measured 3.3e-4 at
            # den = -1.9e-4 for 3.4e5 N m): such states are no operating point
            if abs(po[K.OUT_DEN]) >= 0.1 * NOMINAL.b2 * math.hypot(case["G"][K.G_LAM1], case["G"][K.G_BETA1]):
                break
        co, _ = c_step(libs[build], kind, var, case, float(np.float32(NOMINAL.b1)), float(np.float32(NOMINAL.b2)))
        worst = max(worst, rel_err(co[:2], po[:2]))
    assert worst <= 2e-4, worst


@pytest.mark.parametrize("operating", [True, False])
def test_fixed_point_distances_error_bound(libs, operating):
    """The float32 fast path computes the hidden layer's distances in fixed point (docs/firmware.md): its
    estimates f1, f2 are within 2e-6 of max(1, |f|) of the float64 kernel on 1,000 operating states and
    within 1e-4 on 1,000 states of any kind (centres at the projection bound c_max = 10 with widths down
    to b_min = 0.1, where the 32-bit sum's resolution 2^(2e - 26) with e = 4 limits it), both input modes;
    the same build with float distances (LAW_FLOAT_DIST) differs from it (the fixed-point path is taken)."""
    rng = np.random.default_rng([23, operating])
    worst, differ, paper = 0.0, 0, 0
    for _ in range(N_STATES):
        case = as_float32(random_case(rng, "abhsmc", "corrected", operating=operating))
        paper += int(case["G"][K.G_INPUTS]) == K.INPUTS_PAPER
        a, _ = c_step(libs["f32"], K.KIND_ABHSMC, K.VARIANT_CORRECTED, case, NOMINAL.b1, NOMINAL.b2)
        b, _ = c_step(libs["f32_float_dist"], K.KIND_ABHSMC, K.VARIANT_CORRECTED, case, NOMINAL.b1, NOMINAL.b2)
        p, _ = python_step(K.KIND_ABHSMC, K.VARIANT_CORRECTED, case, NOMINAL.b1, NOMINAL.b2)
        worst = max(worst, rel_err(a[K.OUT_F1:K.OUT_F2 + 1], p[K.OUT_F1:K.OUT_F2 + 1]))
        differ += bool(np.any(a[:4] != b[:4]))
    assert worst <= (2e-6 if operating else 1e-4), worst
    assert differ > N_STATES // 4 and 100 < paper < N_STATES - 100


def test_fast_exp_error_bound(libs):
    """law_exp_nonpos on [-87, 0]: float32 within 1e-6 (1 + |x|) relative of exp (the |x| part is the
    rounding of x log2(e), the same order as exp's own condition |x| eps for a float32 argument); float64
    (the Python kernel's exp_nonpos1) within 3e-14."""
    xs = np.concatenate([-np.geomspace(1e-8, 87.0, 20000), np.linspace(-87.0, 0.0, 20001)])
    xs = xs.astype(np.float32).astype(float)
    e32 = max(abs(libs["f32"].exp_nonpos(x) / math.exp(x) - 1.0) / (1.0 + abs(x)) for x in xs)
    e64 = max(abs(libs["f64"].exp_nonpos(float(x)) / math.exp(float(x)) - 1.0) for x in xs[::7])
    assert e32 <= 1e-6, e32
    assert e64 <= 3e-14, e64
    assert libs["f32"].exp_nonpos(0.0) == 1.0
    assert libs["f32"].exp_nonpos(-1000.0) < 1e-37


@pytest.mark.parametrize("inputs", ["paper", "heading_velocity"])
@pytest.mark.parametrize("m", [1, 2, 7, 30, 64])
def test_init_equals_python_initial_network(libs, inputs, m):
    g = gains_from_dict("abhsmc", {"n_neurons": m, "rbf_inputs": inputs, "width0": 0.7})
    Cp, Bp = g.initial_network("corrected")
    for build in ("f64", "f32"):
        lib = libs[build]
        rc, s = lib.init(K.KIND_ABHSMC, g.to_array("corrected"), 0.7)
        assert rc == 0
        st = lib.read_state(s, m)
        tol = 1e-15 if build == "f64" else 1e-7
        np.testing.assert_allclose(st["C"][: Cp.shape[1]].T, Cp, rtol=0, atol=tol * 2)
        np.testing.assert_allclose(st["B"], Bp, rtol=tol)
        assert not st["W"].any() and not st["st"].any()


def test_bad_arguments_are_refused_and_write_nothing(libs):
    lib = libs["f64"]
    G = gains_from_dict("abhsmc").to_array("corrected")
    s = lib.new_state(np.zeros((2, 30)), np.zeros((K.D_MAX, 30)), np.ones(30), np.zeros(K.N_ST))
    xm, ref = np.zeros(5), np.zeros(9)
    for kind, variant, change, code in [(7, 1, {}, -1), (1, 5, {}, -2), (1, 1, {K.G_N_NEURONS: 0}, -3),
                                        (1, 1, {K.G_N_NEURONS: 65}, -3), (2, 1, {K.G_INPUTS: 3}, -4),
                                        (1, 1, {K.G_ADAPT: 2}, -5), (1, 0, {K.G_ADAPT: 0.5}, -5),
                                        (1, 0, {K.G_RBF_LAYER: 2}, -6), (2, 1, {K.G_RBF_LAYER: 0.5}, -6)]:
        Gx = G.copy()
        for i, v in change.items():
            Gx[i] = v
        Gc = np.ascontiguousarray(Gx)
        out = np.full(K.N_OUT, 123.0)
        rc = lib.lib.law_step(kind, variant, lib._ptr(Gc), 1.0, 1.0, lib._ptr(xm), lib._ptr(ref), 0.01,
                              claw.ctypes.byref(s), lib._ptr(out))
        assert rc == code
        assert (out == 123.0).all()
        st_after = lib.read_state(s, 30)["st"]
        assert not st_after.any()  # the predictor is not started by a refused call
    # BHSMC needs no network: any neuron count is accepted
    Gb = gains_from_dict("bhsmc").to_array("corrected")
    assert lib.step(K.KIND_BHSMC, 1, Gb, 1.0, 1.0, xm, ref, 0.01, s)[0] == 0


def test_committed_headers_are_what_the_generator_writes():
    stale = [p.name for p, text in gen_firmware_headers.generate().items()
             if not p.exists() or p.read_text() != text]
    assert not stale, f"{stale} differ from the generator's output: run scripts/gen_firmware_headers.py"


@pytest.mark.parametrize("build", ["f64", "f64_straight", "f32", "f32_straight"])
@pytest.mark.parametrize("cid", ["abhsmc", "rbfn_sosmc"])
def test_printed_layer_and_unprojected_update_are_the_printed_equations(libs, cid, build):
    """Known answers of eq. 31 as printed and of eq. 43 without projection, by hand: f = W exp(-|z - c|^2 / b^2)
    (not normalised) with the paper inputs z = [x, y, theta, x', y', theta'], S1, s2 of eqs. 18, 19, and a
    centre and width left beyond c_max, b_max after the step (scaled by 1 + gamma S2 dt, not clipped)."""
    lib = libs[build]
    G = gains_from_dict(cid, {"n_neurons": 2, "rbf_inputs": "paper", "rbf_layer": "printed", "projection": "off",
                              "gamma_c": 0.5, "gamma_b": 0.5}).to_array("literal")
    xm = np.array([0.25, -0.5, 0.3, 0.4, 0.2])
    ref = np.array([0.0, -0.25, 0.1, 0.3, 0.1, 0.0, 0.0, 0.0, 0.0])
    W = np.array([[1.5, -0.75], [0.5, 2.0]])
    C = np.zeros((K.D_MAX, 2))
    C[:, 0] = [0.5, -0.25, 0.0, 0.5, 0.0, 0.25]
    C[:, 1] = 12.0  # beyond c_max = 10
    B = np.array([1.25, 12.0])  # the second beyond b_max = 10
    s = lib.new_state(W, C, B, np.zeros(K.N_ST))
    rc, out = lib.step(LAWS[cid], K.VARIANT_LITERAL, G, NOMINAL.b1, NOMINAL.b2, xm, ref, 0.01, s)
    assert rc == 0
    z = np.array([xm[0], xm[1], xm[2], xm[3] * math.cos(xm[2]), xm[3] * math.sin(xm[2]), xm[4]])
    h = np.exp(-((z[:, None] - C) ** 2).sum(axis=0) / B**2)  # eq. 31 as printed
    tol = 2e-6 if lib.float32 else 1e-12
    np.testing.assert_allclose(out[[K.OUT_F1, K.OUT_F2]], W @ h, rtol=tol, atol=tol)
    c1, c2 = G[K.G_C1], G[K.G_C2]
    s1 = c1 * (xm[0] - ref[0]) + (xm[3] * math.cos(xm[2]) - ref[3])  # eq. 18
    s2 = c2 * (xm[1] - ref[1]) + (xm[3] * math.sin(xm[2]) - ref[4])  # eq. 19
    np.testing.assert_allclose(out[[K.OUT_S1, K.OUT_S2LAT]], [s1, s2], rtol=tol, atol=tol)
    S2 = out[K.OUT_S2]
    after = lib.read_state(s, 2, 6)
    np.testing.assert_allclose(after["C"][:, 1], 12.0 * (1.0 + 0.5 * S2 * 0.01), rtol=tol)
    np.testing.assert_allclose(after["B"], B * (1.0 + 0.5 * S2 * 0.01), rtol=tol)
    assert after["C"][0, 1] > 10.0 and after["B"][1] > 10.0  # the bounds of the projection were not applied


def test_generated_layout_matches_the_kernel():
    text = (claw.LAW_DIR / "law_layout.h").read_text()
    for name in ("G_TLIM", "G_N_NEURONS", "OUT_DEN", "NG", "M_MAX", "KIND_SOSMC", "INPUTS_HEADING_VELOCITY",
                 "G_ADAPT", "G_B2_MIN", "OUT_B2", "N_OUT", "N_ST", "ST_V_HAT", "ST_STARTED", "ADAPT_LUMPED",
                 "G_RBF_LAYER", "G_PROJECTION", "OUT_S1", "OUT_S2LAT", "RBF_LAYER_PRINTED", "RBF_LAYER_NORMALISED"):
        assert f"#define LAW_{name} {getattr(K, name)}" in text


def test_generated_defaults_are_the_gain_vectors():
    text = (claw.LAW_DIR / "law_gains.h").read_text()
    block = text.split("LAW_DEFAULT_ABHSMC_CORRECTED[LAW_NG] LAW_ROM = {")[1].split("};")[0]
    vals = [v.strip().rstrip(",") for v in block.strip().splitlines()]
    want = gains_from_dict("abhsmc").to_array("corrected")
    got = [math.inf if v == "LAW_INF" else float(v) for v in vals]
    assert got == list(want)


@pytest.mark.parametrize("inputs", ["paper", "heading_velocity"])
@pytest.mark.parametrize("cid", ["abhsmc", "rbfn_sosmc"])
def test_float64_build_follows_python_over_many_steps(libs, cid, inputs):
    """400 consecutive steps with fast centre/width adaptation (gamma_c = gamma_b = 40), so the scales of
    the fast path grow and shrink over many steps, the clips at c_max, b_min, b_max act on scaled values,
    and the scales are multiplied back in when they leave [2^-20, 2^20]: the torques and the final network
    still equal the Python kernel's."""
    rng = np.random.default_rng(3)
    g = gains_from_dict(cid, {"n_neurons": 12, "rbf_inputs": inputs, "gamma_c": 40.0, "gamma_b": 40.0,
                              "c_max": 2.0, "b_min": 0.5, "b_max": 2.0})
    G = g.to_array("corrected")
    C0, B0 = g.initial_network("corrected")
    C = np.zeros((K.D_MAX, 12))
    C[: C0.shape[1]] = C0.T
    W, B, st = np.zeros((2, 12)), B0.copy(), np.zeros(K.N_ST)
    lib = libs["f64"]
    s = lib.new_state(W, C, B, st)
    kind = LAWS[cid]
    worst, scaled = 0.0, 0
    for k in range(400):
        t = 0.02 * k
        xm = np.array([0.3 * math.sin(t), 0.2 * math.cos(0.7 * t), 0.5 * math.sin(0.3 * t), 0.4 * math.sin(t), 0.3])
        ref = np.array([0.25 * t, 0.1, 0.2, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0]) + rng.normal(0, 0.05, 9)
        out = np.zeros(K.N_OUT)
        K.compiled_law().control_step(kind, K.VARIANT_CORRECTED, G, NOMINAL.b1, NOMINAL.b2, xm, ref, 0.02, W, C, B, st,
                       np.zeros(2 * K.M_MAX), np.zeros(K.D_MAX), out)
        rc, co = lib.step(kind, K.VARIANT_CORRECTED, G, NOMINAL.b1, NOMINAL.b2, xm, ref, 0.02, s)
        assert rc == 0
        worst = max(worst, rel_err(co, out))
        scaled += s.sc != 1.0 or s.sb != 1.0
    nd = int(G[K.G_N_INPUTS])
    got = lib.read_state(s, 12, nd)
    assert worst <= 1e-9, worst
    assert max(rel_err(got["W"], W), rel_err(got["C"], C), rel_err(got["B"], B)) <= 1e-9
    assert scaled > 100  # the scales were in use
    assert np.isclose(np.abs(C[:nd]).max(), 2.0) and (np.isclose(B, 0.5) | np.isclose(B, 2.0)).any()


def test_init_refuses_an_unknown_adaptation(libs):
    G = gains_from_dict("abhsmc").to_array("corrected")
    G[K.G_ADAPT] = 3.0
    assert libs["f64"].init(K.KIND_ABHSMC, G, 1.0)[0] == -5
    G[K.G_ADAPT] = K.ADAPT_LUMPED
    rc, s = libs["f64"].init(K.KIND_ABHSMC, G, 1.0)
    assert rc == 0 and not libs["f64"].read_state(s, 30)["st"].any()
    G[K.G_RBF_LAYER] = 2.0  # neither hidden layer: refused, not run as the normalised one
    assert libs["f64"].init(K.KIND_SOSMC, G, 1.0)[0] == -6
    G[K.G_RBF_LAYER] = K.RBF_LAYER_PRINTED
    assert libs["f64"].init(K.KIND_SOSMC, G, 1.0)[0] == 0


@pytest.mark.parametrize("gamma_b2", [0.0, 5.0])
@pytest.mark.parametrize("inputs", ["paper", "heading_velocity"])
@pytest.mark.parametrize("build", ["f64", "f64_straight"])
def test_float64_lumped_adaptation_follows_python_over_many_steps(libs, build, inputs, gamma_b2):
    """400 consecutive steps of ABHSMC with the lumped adaptation from the initial network and a zero state:
    the predictor starts at the first measurement, the weights and (gamma_b2 > 0) b2 adapt over the steps,
    and the torques, estimates, weights and the whole controller state still equal the Python kernel's."""
    rng = np.random.default_rng(5)
    g = gains_from_dict("abhsmc", {"n_neurons": 12, "rbf_inputs": inputs, "adaptation": "lumped",
                                   "gamma_b2": gamma_b2, "w_max": 3.0})
    G = g.to_array("corrected")
    C0, B0 = g.initial_network("corrected")
    C = np.zeros((K.D_MAX, 12))
    C[: C0.shape[1]] = C0.T
    W, B, st = np.zeros((2, 12)), B0.copy(), np.zeros(K.N_ST)
    lib = libs[build]
    s = lib.new_state(W, C, B, st)
    worst = 0.0
    for k in range(400):
        t = 0.02 * k
        xm = np.array([0.3 * math.sin(t), 0.2 * math.cos(0.7 * t), 0.5 * math.sin(0.3 * t), 0.4 * math.sin(t), 0.3])
        ref = np.array([0.25 * t, 0.1, 0.2, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0]) + rng.normal(0, 0.05, 9)
        out = np.zeros(K.N_OUT)
        K.compiled_law().control_step(K.KIND_ABHSMC, K.VARIANT_CORRECTED, G, NOMINAL.b1, NOMINAL.b2, xm, ref, 0.02,
                                      W, C, B, st, np.zeros(2 * K.M_MAX), np.zeros(K.D_MAX), out)
        rc, co = lib.step(K.KIND_ABHSMC, K.VARIANT_CORRECTED, G, NOMINAL.b1, NOMINAL.b2, xm, ref, 0.02, s)
        assert rc == 0
        worst = max(worst, rel_err(co, out))
    got = lib.read_state(s, 12, int(G[K.G_N_INPUTS]))
    assert worst <= 1e-9, worst
    assert max(rel_err(got["W"], W), rel_err(got["st"], st), rel_err(got["C"], C), rel_err(got["B"], B)) <= 1e-9
    assert st[K.ST_STARTED] == 1.0 and np.abs(W).max() > 1e-3  # the predictor ran and the weights moved
    assert (st[K.ST_B2_HAT] != 1.0) == (gamma_b2 > 0.0)


def test_generated_ranges_name_the_right_gain_vector_entries():
    """Each range row of law_gains.h sits at the vector index the gain class writes the gain to, with the
    bounds of controller.specs (checked on known gains of each controller)."""
    from controller.specs import gain_specs

    text = (claw.LAW_DIR / "law_gains.h").read_text()
    want = {"abhsmc": {"a1": K.G_A1, "k2": K.G_K2, "n_neurons": K.G_N_NEURONS, "steer_max_rad": K.G_STEER_MAX,
                       "w_max": K.G_W_MAX, "gamma_b": K.G_GAMMA_B},
            "bhsmc": {"eta2": K.G_ETA2, "den_floor": K.G_DEN_FLOOR, "boundary_layer": K.G_BOUNDARY},
            "rbfn_sosmc": {"lam1": K.G_LAM1, "omega_scale_rad_s": K.G_W_SCALE}}
    for cid, gains in want.items():
        block = text.split(f"LAW_RANGES_{cid.upper()}[LAW_N_RANGES_{cid.upper()}] LAW_ROM = {{")[1].split("};")[0]
        rows = {ln.split("/* ")[1].split(" */")[0]: ln.strip().split("}")[0].lstrip("{").split(", ")
                for ln in block.strip().splitlines()}
        specs = gain_specs(cid)
        for name, index in gains.items():
            idx, flags, lo, hi = rows[name]
            assert int(idx) == index
            assert float(lo.rstrip("f")) == pytest.approx(specs[name]["minimum"], rel=1e-7)
            if specs[name]["maximum"] is None:
                assert int(flags) & 4
            else:
                assert float(hi.rstrip("f")) == pytest.approx(specs[name]["maximum"], rel=1e-7)
    # gains the vector holds only through a derived value (the Lipschitz bounds -> Levant gains) are not rows
    assert "lipschitz_pos" not in text


def _closed_loop(step, traj, x0, duration_s=20.0, dt=0.02, plant_dt=0.001):
    """RK4 plant (docs/controllers.md eqs. 1-2, the nominal robot) closed by ``step(xm, ref) -> (T1, T2)``
    at period ``dt`` with zero-order hold; returns the final position error [m]."""
    b1, b2 = NOMINAL.b1, NOMINAL.b2

    def f(x, u1, u2):
        return np.array([x[3] * math.cos(x[2]), x[3] * math.sin(x[2]), x[4], b2 * u2, b1 * u1])

    x = np.array(x0, dtype=float)
    n = round(duration_s / dt)
    ts = np.arange(n + 1) * dt
    q, dq, ddq = traj.sample(ts)
    for k in range(n):
        T1, T2 = step(x.copy(), np.concatenate([q[k], dq[k], ddq[k]]))
        u1, u2 = T1 - T2, T1 + T2
        for _ in range(round(dt / plant_dt)):
            k1 = f(x, u1, u2)
            k2 = f(x + 0.5 * plant_dt * k1, u1, u2)
            k3 = f(x + 0.5 * plant_dt * k2, u1, u2)
            k4 = f(x + plant_dt * k3, u1, u2)
            x = x + plant_dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return float(np.hypot(x[0] - q[n][0], x[1] - q[n][1]))


@pytest.mark.parametrize("traj_name", ["line", "sine"])
def test_float32_fast_law_in_closed_loop_ends_within_1mm_of_python(libs, traj_name):
    """ABHSMC (corrected, 30 neurons) at 50 Hz on the paper's line and sine from a 5 cm offset: the float32
    fast path, stepped for 20 s in closed loop, ends within 1 mm of the Python law's final position error."""
    from controller.controllers import make_controller
    from sim.trajectories import LineTrajectory, SineTrajectory

    traj = LineTrajectory() if traj_name == "line" else SineTrajectory()
    q0, _, _ = traj.sample(np.array([0.0]))
    x0 = [q0[0, 0], q0[0, 1] + 0.05, q0[0, 2], 0.0, 0.0]
    py = make_controller("abhsmc", control_dt_s=0.02, robot_params=NOMINAL)
    e_py = _closed_loop(lambda xm, ref: py.step(xm, ref), traj, x0)
    lib = libs["f32"]
    G = py._G
    rc, s = lib.init(K.KIND_ABHSMC, G, 1.0)
    assert rc == 0

    def c_step(xm, ref):
        code, out = lib.step(K.KIND_ABHSMC, K.VARIANT_CORRECTED, G, NOMINAL.b1, NOMINAL.b2, xm, ref, 0.02, s)
        assert code == 0
        return out[0], out[1]

    e_c = _closed_loop(c_step, traj, x0)
    assert e_py < 0.05  # the law tracks
    assert abs(e_c - e_py) <= 1e-3, (e_c, e_py)
