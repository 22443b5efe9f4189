"""One gain specification: the gains models, the spec derived from their JSON schema, the registry of
controller ids, the public kernel layout, and the copies other packages keep of these facts."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path
from typing import get_args

import numpy as np
import pytest
from pydantic import Field

import controller as ctl
from common.config import StrictModel
from controller import gains as G
from controller import kernel_abi as abi
from controller import registry
from controller.errors import GainError
from controller.specs import gain_specs, gain_table_markdown

ROOT = Path(__file__).resolve().parents[1]
IDS = ("abhsmc", "bhsmc", "rbfn_sosmc")


# -- the models are the specification -------------------------------------------------------------------

def test_the_spec_is_the_models_json_schema():
    spec = gain_specs("abhsmc")
    # bounds from the fields' gt / lt / ge / le
    assert (spec["k2"]["minimum"], spec["k2"]["exclusive_minimum"], spec["k2"]["maximum"]) == (0.0, True, None)
    assert spec["steer_max_rad"]["maximum"] == math.radians(84.0) and spec["steer_max_rad"]["exclusive_maximum"]
    assert (spec["den_floor"]["maximum"], spec["den_floor"]["exclusive_maximum"]) == (0.5, True)
    assert (spec["n_neurons"]["type"], spec["n_neurons"]["minimum"], spec["n_neurons"]["maximum"]) == ("integer", 1, 64)
    assert not spec["n_neurons"]["exclusive_minimum"] and not spec["n_neurons"]["exclusive_maximum"]
    assert spec["rbf_inputs"]["choices"] == list(G.RBF_INPUTS) and spec["rbf_inputs"]["type"] == "string"
    # Table 2 and the symbols travel with the spec
    assert {n: s["paper"] for n, s in spec.items() if s["paper"] is not None} == {
        "a1": 1.0, "a2": 10.0, "c1": 50.0, "c2": 25.0, "k2": 25.0, "eta2": 3.15, "lam1": 5.5, "beta1": 0.5,
        "boundary_layer": 1.0, "gamma1": 1.5, "gamma2": 0.25, "n_neurons": 30}
    assert (spec["eta2"]["symbol"], spec["lam1"]["symbol"], spec["gamma_c"]["symbol"]) == ("η₂", "λ₁", "γ_c")
    assert spec["eta2"]["unit"] == "m/s^2" and spec["c1"]["unit"] == "1/s" and spec["lam1"]["unit"] is None
    # every default is the model's, every paper value is the default (the defaults are Table 2's)
    for cid in IDS:
        defaults = G.gains_type(cid)().to_dict()
        specs = gain_specs(cid)
        assert list(specs) == list(defaults)
        assert all(specs[n]["default"] == v for n, v in defaults.items())
        assert all(s["paper"] in (None, s["default"]) for s in specs.values())
        assert all(s["description"] for s in specs.values())


def test_a_value_at_a_bound_of_the_spec_is_what_the_model_decides():
    """The served bounds and the model's checks are one thing: just inside passes, the bound itself fails."""
    for cid in IDS:
        cls = G.gains_type(cid)
        for name, spec in gain_specs(cid).items():
            if spec["type"] != "number":
                continue
            lo, hi = spec["minimum"], spec["maximum"]
            assert lo == 0.0, name  # every number gain is > 0, or >= 0 where 0 switches a term off
            if spec["exclusive_minimum"]:
                with pytest.raises(GainError, match=rf"gain {name} = 0\.0 violates the stability condition {name} > 0"):
                    cls(**{name: 0.0})
            else:
                assert getattr(cls(**{name: 0.0}), name) == 0.0
                with pytest.raises(GainError, match=rf"gain {name} = -1\.0 violates the condition {name} >= 0"):
                    cls(**{name: -1.0})
            if hi is not None:
                with pytest.raises(GainError, match=rf"{name} < {hi:g}") as err:
                    cls(**{name: hi})
                assert err.value.gain == name
                cls(**{name: hi * (1 - 1e-9)})


def test_the_wire_gain_spec_carries_every_key_of_the_spec():
    from protocol.messages import GainSpec

    for cid in IDS:
        for spec in gain_specs(cid, control_period_s=0.01).values():
            wire = GainSpec.model_validate(spec)
            assert wire.model_dump() == {k: spec.get(k, GainSpec.model_fields[k].default) for k in GainSpec.model_fields}
    eta2 = GainSpec.model_validate(gain_specs("bhsmc")["eta2"])
    assert (eta2.paper, eta2.symbol) == (3.15, "η₂")
    assert eta2.problem(-1.0) == "gain eta2 = -1.0 must be > 0 m/s^2 (safe range (0, inf) m/s^2)"
    # a receiver of an older robot's spec (no paper, no symbol) still reads it
    assert GainSpec(name="c1", type="number", default=50.0).paper is None


def test_models_are_frozen_and_copies_are_validated():
    g = G.ABHSMCGains()
    with pytest.raises(AttributeError, match="frozen"):
        g.k2 = 1.0
    assert g.replace(k2=30.0).k2 == 30.0 and g.k2 == 25.0
    with pytest.raises(GainError, match="k2 = -1.0 violates") as err:
        g.replace(k2=-1.0)
    assert err.value.gain == "k2"
    with pytest.raises(GainError, match="width0 = 20.0 must lie in"):
        g.replace(width0=20.0)
    with pytest.raises(GainError, match=r"rbf_inputs must be one of auto, paper, heading_velocity, got 'papr'"):
        g.replace(rbf_inputs="papr")
    with pytest.raises(GainError, match=r"n_neurons must be a whole number .* got 3\.5"):
        g.replace(n_neurons=3.5)
    with pytest.raises(GainError, match="did you mean 'eta2'"):
        G.ABHSMCGains(eta_2=1.0)
    assert hash(g) == hash(G.ABHSMCGains()) and g == G.gains_from_dict("abhsmc", g.to_dict())


# -- the documentation's table ------------------------------------------------------------------------

def test_the_committed_gain_table_is_the_generated_one():
    doc = (ROOT / "docs" / "controllers.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- BEGIN GENERATED: gains -->\n(.*?)<!-- END GENERATED: gains -->", doc, re.S)
    assert block, "docs/controllers.md needs its generated gain table"
    assert block.group(1) == gain_table_markdown(), "stale: run scripts/gaintable.py docs/controllers.md"
    out = subprocess.run([sys.executable, "scripts/gaintable.py", "--check", "docs/controllers.md"], cwd=ROOT,
                         capture_output=True, text=True, env={"PYTHONPATH": str(ROOT)}, timeout=120, check=False)
    assert out.returncode == 0, out.stderr


def test_the_gain_table_has_one_row_per_gain_with_its_range():
    rows = gain_table_markdown().splitlines()[2:]
    names = [r.split("|")[1].strip().strip("`") for r in rows]
    assert names == list(dict.fromkeys(n for cid in IDS for n in G.gains_type(cid).model_fields))
    k2 = next(r for r in rows if r.startswith("| `k2`"))
    assert [c.strip() for c in k2.split("|")[2:8]] == ["k₂", "1/s", "25", "25", "(0, ∞)", "abhsmc, bhsmc"]


# -- the registry ---------------------------------------------------------------------------------------

class _PGains(StrictModel):  # a researcher's model: a plain strict model, not one of ours
    kp: float = Field(2.0, gt=0, description="proportional gain", json_schema_extra={"unit": "1/s", "paper": None,
                                                                                        "symbol": "k_p"})


class _PController:
    controller_id = "p_only"

    def __init__(self, gains=None, variant="corrected", robot_params=None, control_dt_s=0.01, torque_limit_nm=None):
        self.gains = gains if isinstance(gains, _PGains) else G.gains_from_dict("p_only", gains)

    def step(self, state, reference, dt_s=None):
        return -self.gains.kp * (np.asarray(state)[:2] - np.asarray(reference)[:2])

    def reset(self):
        pass

    def set_gains(self, gains):
        self.gains = G.gains_from_dict("p_only", gains)


def test_a_registered_controller_is_made_by_id_with_its_gains_and_spec():
    registry.register("p_only", _PGains, _PController, label="P only")
    try:
        c = ctl.make_controller("p_only", {"kp": 3.0})
        assert isinstance(c, ctl.TrackingController)
        assert np.allclose(c.step([1.0, 2.0, 0, 0, 0], [0.0, 0.0]), [-3.0, -6.0])
        assert "p_only" in ctl.CONTROLLERS and "p_only" in G.GAINS_TYPES and registry.label("p_only") == "P only"
        assert gain_specs("p_only")["kp"] == {
            "name": "kp", "unit": "1/s", "description": "proportional gain", "default": 2.0, "type": "number",
            "minimum": 0.0, "maximum": None, "exclusive_minimum": True, "exclusive_maximum": False,
            "paper": None, "symbol": "k_p"}
        with pytest.raises(GainError, match="did you mean 'kp'"):
            ctl.make_controller("p_only", {"kpp": 1.0})
        with pytest.raises(GainError, match=r"gain kp = -1\.0 violates the stability condition kp > 0") as err:
            ctl.make_controller("p_only", {"kp": -1.0})
        assert err.value.gain == "kp"
        with pytest.raises(GainError, match="already registered"):
            registry.register("p_only", _PGains, _PController)
        assert registry.controller_ids()[:3] == registry.PAPER_CONTROLLER_IDS
    finally:
        registry.unregister("p_only")
    with pytest.raises(GainError, match="did you mean 'p_only'|unknown controller id 'p_only'"):
        ctl.make_controller("p_only")
    assert list(ctl.CONTROLLERS) == list(IDS)


def test_register_refuses_what_it_cannot_use():
    with pytest.raises(GainError, match="must be 1-32 letters"):
        registry.register("bad id", _PGains, _PController)
    with pytest.raises(GainError, match="pydantic model class"):
        registry.register("x1", dict, _PController)
    with pytest.raises(GainError, match="must be callable"):
        registry.register("x1", _PGains, 3)
    with pytest.raises(GainError, match="stays registered"):
        registry.unregister("abhsmc")
    with pytest.raises(GainError, match="did you mean 'abhsmc'"):
        registry.entry("abhsm")


# -- one definition of the ids and the nav states -------------------------------------------------------

def test_the_copies_of_the_controller_ids_are_the_registry():
    from protocol import messages
    from sim import world
    from study import figures, montecarlo, paper

    assert messages.CONTROLLER_IDS == registry.PAPER_CONTROLLER_IDS == registry.controller_ids()
    assert world.CONTROLLER_IDS == get_args(world.ControllerId) == registry.PAPER_CONTROLLER_IDS
    assert montecarlo.CONTROLLERS == paper.CONTROLLERS == registry.PAPER_CONTROLLER_IDS
    assert tuple(figures.CONTROLLER_LABELS) == tuple(figures.CONTROLLER_COLORS) == registry.PAPER_CONTROLLER_IDS
    assert figures.CONTROLLER_LABELS["rbfn_sosmc"] == registry.label("rbfn_sosmc") == "RBFN-SOSMC (reconstruction)"
    assert tuple(abi.KIND_OF) == registry.PAPER_CONTROLLER_IDS


def test_the_wire_nav_states_are_the_navigators():
    from nav.navigator import NavState
    from protocol import messages

    assert messages.NAV_STATES == tuple(s.value for s in NavState)
    assert get_args(messages.NavState) == messages.NAV_STATES


# -- the public kernel layout ---------------------------------------------------------------------------

def test_the_layout_names_each_slot_once_and_fits_the_vector():
    slots = {name: idx for name, (idx, _, _) in abi.GAIN_SLOTS.items()}
    assert len(set(slots.values())) == len(slots) and max(slots.values()) < abi.NG
    for name, idx in slots.items():
        assert getattr(abi, f"G_{name.upper()}") == idx
    assert sorted(idx for idx, _ in abi.OUT_SLOTS.values()) == list(range(abi.N_OUT))
    defines = abi.c_defines()
    assert len({n for n, _, _ in defines}) == len(defines)
    assert all(getattr(abi, n) == v for n, v, _ in defines)
    # the law compiled with this layout: its module reads the same constants
    law = abi.compiled_law()
    assert (law.G_TLIM, law.OUT_DEN, law.KIND_SOSMC, law.FASTMATH) == (abi.G_TLIM, abi.OUT_DEN, abi.KIND_SOSMC,
                                                                        abi.FASTMATH)


def test_gain_vector_of_table2_by_hand():
    g = G.ABHSMCGains()
    v = abi.gain_vector("abhsmc", g, "corrected")
    want = np.zeros(abi.NG)
    want[[abi.G_A1, abi.G_A2, abi.G_C1, abi.G_C2, abi.G_K2, abi.G_ETA2, abi.G_LAM1, abi.G_BETA1]] = (
        1, 10, 50, 25, 25, 3.15, 5.5, 0.5)
    want[[abi.G_GAMMA1, abi.G_GAMMA2, abi.G_GAMMA_C, abi.G_GAMMA_B]] = (1.5, 0.25, 0.25, 0.25)
    want[[abi.G_K_LAT, abi.G_STEER_MAX, abi.G_DEN_FLOOR, abi.G_BOUNDARY]] = (6.0, math.pi / 3, 0.1, 1.0)
    want[[abi.G_W_MAX, abi.G_C_MAX, abi.G_B_MIN, abi.G_B_MAX, abi.G_V_SCALE, abi.G_W_SCALE]] = (20, 10, 0.1, 10, 1, 1)
    want[[abi.G_N_NEURONS, abi.G_INPUTS, abi.G_N_INPUTS, abi.G_TLIM]] = (30, abi.INPUTS_HEADING_VELOCITY, 4, np.inf)
    # the lumped adaptation's gains (read only when G_ADAPT is ADAPT_LUMPED; ADAPT_PAPER is 0)
    want[[abi.G_ADAPT, abi.G_GAMMA_DV, abi.G_GAMMA_DW, abi.G_PRED_RATE, abi.G_SLIDE_W, abi.G_SIGMA, abi.G_GAMMA_B2,
          abi.G_B2_MIN]] = (abi.ADAPT_PAPER, 100.0, 1000.0, 20.0, 0.3, 0.1, 0.0, 0.2)
    want[[abi.G_RBF_LAYER, abi.G_PROJECTION]] = (abi.RBF_LAYER_NORMALISED, 1)
    assert np.array_equal(v, want)
    lit = abi.gain_vector("abhsmc", g, "literal", torque_limit_nm=5.0)
    assert (lit[abi.G_INPUTS], lit[abi.G_N_INPUTS], lit[abi.G_TLIM]) == (abi.INPUTS_PAPER, 6, 5.0)
    # the literal law: eq. 31 as printed, eq. 43 without projection; today's choices by name
    assert (lit[abi.G_RBF_LAYER], lit[abi.G_PROJECTION]) == (abi.RBF_LAYER_PRINTED, 0)
    named = abi.gain_vector("abhsmc", g.replace(rbf_layer="normalised", projection="on"), "literal")
    assert (named[abi.G_RBF_LAYER], named[abi.G_PROJECTION]) == (abi.RBF_LAYER_NORMALISED, 1)
    # the lumped network is not the paper's: auto keeps its normalised layer and its weight bound in both
    # variants; named choices still apply
    lumped = g.replace(adaptation="lumped")
    lit = abi.gain_vector("abhsmc", lumped, "literal")
    assert (lit[abi.G_ADAPT], lit[abi.G_RBF_LAYER], lit[abi.G_PROJECTION]) == (abi.ADAPT_LUMPED,
                                                                               abi.RBF_LAYER_NORMALISED, 1)
    named = abi.gain_vector("abhsmc", lumped.replace(rbf_layer="printed", projection="off"), "literal")
    assert (named[abi.G_RBF_LAYER], named[abi.G_PROJECTION]) == (abi.RBF_LAYER_PRINTED, 0)
    assert (lumped.resolved_rbf_layer("literal"), lumped.resolved_projection("literal")) == ("normalised", "on")
    with pytest.raises(GainError, match=r"projection must be one of auto, on, off, got 'of'"):
        g.replace(projection="of")
    b = abi.gain_vector("bhsmc", G.BHSMCGains(), "corrected")
    assert b[abi.G_N_NEURONS] == 0 and not b[abi.G_GAMMA1:abi.G_GAMMA_B + 1].any()
    s = G.RBFNSOSMCGains(lipschitz_pos=400.0)
    sv = abi.gain_vector("rbfn_sosmc", s, "corrected")
    assert (sv[abi.G_ST_K1_POS], sv[abi.G_ST_K2_POS]) == (30.0, pytest.approx(440.0))
    assert (sv[abi.G_A2], sv[abi.G_K2], sv[abi.G_ETA2], sv[abi.G_BOUNDARY]) == (1.0, 0.0, 0.0, 1.0)
    assert np.array_equal(g.to_array("literal"), abi.gain_vector("abhsmc", g, "literal"))


def test_gain_vector_layout_lists_what_gain_vector_writes():
    for cid in IDS:
        layout = abi.gain_vector_layout(cid)
        assert [s.index for s in layout] == sorted(s.index for s in layout)
        written = {s.index for s in layout}
        g = G.gains_type(cid)().replace(**({"rbf_inputs": "paper"} if cid != "bhsmc" else {}))
        v = abi.gain_vector(cid, g, "literal", torque_limit_nm=1.0)
        assert all(v[i] == 0 for i in range(abi.NG) if i not in written)
        for slot in layout:
            assert slot.ctype in ("double", "int32_t")
            if slot.gain is not None:
                assert slot.gain in G.gains_type(cid).model_fields
                assert v[slot.index] == getattr(g, slot.gain), slot
    with pytest.raises(KeyError, match="no compiled law"):
        abi.gain_vector_layout("p_only")


def test_nothing_outside_controller_imports_the_private_law():
    offenders = []
    for pkg in ("sim", "nav", "study", "robot", "planner", "abhsmc", "backend", "bench", "common"):
        for path in (ROOT / pkg).rglob("*.py"):
            text = path.read_text(encoding="utf-8")
            if re.search(r"from controller import _kernels|from controller\._kernels import|controller\._kernels as",
                         text):
                offenders.append(str(path.relative_to(ROOT)))
    assert not offenders, offenders
