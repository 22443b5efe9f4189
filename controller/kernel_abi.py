"""The public layout of the compiled control law: the arrays it reads and writes, index by index.

The compiled law (:func:`controller._kernels.control_step`) takes its gains as one float64 vector and
writes its result into another; the batch engine (:mod:`sim._kernels`), the study, the navigation
simulation and the C port of the law (``firmware/``) all use the same layout. This module is that
layout, and the only place it is written:

* the gain vector: length :data:`NG`, float64; slot ``G_X`` holds what :data:`GAIN_SLOTS` says;
  :func:`gain_vector_layout` lists the slots one controller fills, in index order, with the C type of
  each; :func:`gain_vector` fills the vector from a gains model (:mod:`controller.gains`);
* the output vector: length :data:`N_OUT`, slots ``OUT_*``;
* the enumerations the law branches on: ``KIND_*`` (which law), ``VARIANT_*`` (paper or corrected),
  ``INPUTS_*`` (which RBF inputs);
* the array sizes: :data:`M_MAX` neurons, :data:`D_MAX` RBF inputs;
* :data:`FASTMATH`, the compile flags of the law, which a compiled caller that inlines it uses too;
* :func:`compiled_law`, the module of the compiled law, for a compiled caller (it declares that module's
  file for numba's cache, :func:`common.jitcache.stamp_covers`, and calls ``control_step``).

For code generation (a C header)::

    from controller import kernel_abi as abi
    for slot in abi.gain_vector_layout("abhsmc"):
        print(f"#define G_{slot.name.upper()} {slot.index}  /* {slot.ctype}: {slot.description} */")
    print(f"#define NG {abi.NG}")

The constants are plain Python integers; :func:`c_defines` returns every one of them as
``(macro name, value, comment)`` so a generator needs no knowledge of this module's names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

# -- enumerations -----------------------------------------------------------------------------------

#: which law :func:`control_step` evaluates (its ``kind`` argument)
KIND_BHSMC = 0
KIND_ABHSMC = 1
KIND_SOSMC = 2
#: the paper's law as written (world-frame errors, theta_c = theta_r) (the ``variant`` argument)
VARIANT_LITERAL = 0
#: the corrected law: errors in the reference-heading frame, cross-track heading reference, heading gate
VARIANT_CORRECTED = 1
#: RBF inputs [x, y, theta, x', y', theta'] (paper eq. 31, raw); the value of slot ``G_INPUTS``
INPUTS_PAPER = 0
#: RBF inputs [cos theta, sin theta, v/v_scale, omega/omega_scale]; the value of slot ``G_INPUTS``
INPUTS_HEADING_VELOCITY = 1
#: ABHSMC adaptation (the value of slot ``G_ADAPT``): the paper's eq. 43 (the network estimates f1, f2,
#: its weights, centres and widths driven by S2)
ADAPT_PAPER = 0
#: ABHSMC adaptation: the network estimates the lumped unknowns dv, dw of v' = b2n u2 + dv,
#: omega' = b1n u1 + dw (fixed centres and widths), its weights driven by the errors of a state predictor
#: and by S2, z2 (composite adaptation, docs/controllers.md "The lumped adaptation")
ADAPT_LUMPED = 1
#: the ``adaptation`` gain's values
ADAPT_OF: Mapping[str, int] = MappingProxyType({"paper": ADAPT_PAPER, "lumped": ADAPT_LUMPED})
#: hidden layer exp(-|z - c_j|^2 / (2 b_j^2)) / sum_k exp(-|z - c_k|^2 / (2 b_k^2)); the value of slot ``G_RBF_LAYER``
RBF_LAYER_NORMALISED = 0
#: hidden layer exp(-|z - c_j|^2 / b_j^2), eq. 31 as printed (not normalised); the value of slot ``G_RBF_LAYER``
RBF_LAYER_PRINTED = 1

#: kernel law (``KIND_*``) of each built-in controller id
KIND_OF: Mapping[str, int] = MappingProxyType({"abhsmc": KIND_ABHSMC, "bhsmc": KIND_BHSMC, "rbfn_sosmc": KIND_SOSMC})
#: ``VARIANT_*`` of each variant name
VARIANT_OF: Mapping[str, int] = MappingProxyType({"corrected": VARIANT_CORRECTED, "literal": VARIANT_LITERAL})

# -- gain vector ------------------------------------------------------------------------------------

G_A1, G_A2, G_C1, G_C2, G_K2, G_ETA2, G_LAM1, G_BETA1 = 0, 1, 2, 3, 4, 5, 6, 7
G_GAMMA1, G_GAMMA2, G_GAMMA_C, G_GAMMA_B = 8, 9, 10, 11
G_K_LAT, G_STEER_MAX = 12, 13
G_W_MAX, G_C_MAX, G_B_MIN, G_B_MAX = 14, 15, 16, 17
G_ST_K1_POS, G_ST_K2_POS, G_ST_K1_HEAD, G_ST_K2_HEAD = 18, 19, 20, 21
G_BOUNDARY, G_INPUTS, G_N_NEURONS, G_N_INPUTS, G_DEN_FLOOR, G_V_SCALE, G_W_SCALE = 22, 23, 24, 25, 26, 27, 28
#: known per-wheel actuator limit [N m] for heading-priority allocation (inf = none, the paper's law)
G_TLIM = 29
#: the lumped adaptation (ABHSMC, ``adaptation: lumped``): mode, rates, predictor, sliding weight, leakage,
#: input-gain adaptation rate and its lower projection bound
G_ADAPT, G_GAMMA_DV, G_GAMMA_DW, G_PRED_RATE, G_SLIDE_W, G_SIGMA, G_GAMMA_B2, G_B2_MIN = 30, 31, 32, 33, 34, 35, 36, 37
#: hidden-layer form of the RBF network: RBF_LAYER_NORMALISED or RBF_LAYER_PRINTED (eq. 31 as printed)
G_RBF_LAYER = 38
#: 1: project the adapted RBF parameters onto w_max, c_max, [b_min, b_max] after eq. 43; 0: eq. 43 as printed
G_PROJECTION = 39
#: length of the gain vector
NG = 40

# -- output vector ----------------------------------------------------------------------------------

#: length of the ``out`` vector written by :func:`control_step`
N_OUT = 13
OUT_T1, OUT_T2, OUT_F1, OUT_F2, OUT_WNORM, OUT_S2, OUT_Z1, OUT_DEN = 0, 1, 2, 3, 4, 5, 6, 7
OUT_DV, OUT_DW, OUT_B2 = 8, 9, 10
OUT_S1, OUT_S2LAT = 11, 12

#: what each output slot holds (name -> (index, meaning with unit))
OUT_SLOTS: Mapping[str, tuple[int, str]] = MappingProxyType({
    "t1": (OUT_T1, "right-wheel torque T1 [N m]"),
    "t2": (OUT_T2, "left-wheel torque T2 [N m]"),
    "f1": (OUT_F1, "estimate of f1 [m/s^2] (NaN for BHSMC, which uses the model)"),
    "f2": (OUT_F2, "estimate of f2 [m/s^2] (NaN for BHSMC)"),
    "wnorm": (OUT_WNORM, "Frobenius norm of the RBF output weights |W|_F"),
    "s2": (OUT_S2, "position sliding surface S2 = lambda1 S1 + beta1 s2 [m/s] (eq. 20)"),
    "z1": (OUT_Z1, "heading-loop error z1 = theta - theta_c [rad] (eq. 11)"),
    "den": (OUT_DEN, "position-loop denominator b2 (lambda1 cos e + beta1 sin e)"),
    "dv": (OUT_DV, "estimate of the lumped unknown dv of v' = b2n u2 + dv [m/s^2] (NaN unless lumped)"),
    "dw": (OUT_DW, "estimate of the lumped unknown dw of omega' = b1n u1 + dw [rad/s^2] (NaN unless lumped)"),
    "b2": (OUT_B2, "input gain b2 the position loop used [m/(s^2 N m)] (b2n unless it is adapted)"),
    "s1": (OUT_S1, "along-track sliding surface S1 = c1 e1 + e2 [m/s] (eq. 18)"),
    "s2lat": (OUT_S2LAT, "lateral sliding surface s2 = c2 e3 + e4 [m/s] (eq. 19)"),
})

#: length of the controller-state vector ``st`` of :func:`control_step`
N_ST = 6
#: slots of ``st``: super-twisting integrators (RBFN-SOSMC), predicted v and omega and the adapted b2
#: (lumped adaptation), and the flag that the predictor has been started from a measurement
ST_V_POS, ST_V_HEAD, ST_V_HAT, ST_W_HAT, ST_B2_HAT, ST_STARTED = 0, 1, 2, 3, 4, 5

# -- fixed constants of the law ---------------------------------------------------------------------

#: heading-first gate of the corrected position loop on the heading-loop error z1: full sliding law
#: for |z1| <= 30 deg (cos z1 >= GATE_COS_ON), pure speed brake for |z1| >= 60 deg (cos z1 <= GATE_COS_OFF);
#: the gate is evaluated only when |z1| > GATE_Z_ON [rad]
GATE_COS_ON = math.cos(math.radians(30.0))
GATE_COS_OFF = math.cos(math.radians(60.0))
GATE_Z_ON = math.radians(30.0)
#: rate of the gate's speed brake v' = -BRAKE_RATE_PER_S v [1/s] (same for all three laws; the SOSMC has
#: no k2; 25 /s = Table 2's reaching rate k2): time constant 40 ms, 10 m/s^2 at 0.4 m/s
BRAKE_RATE_PER_S = 25.0

# -- sizes and compile flags ------------------------------------------------------------------------

#: most RBF neurons the compiled law supports (rows of the weight / centre / width arrays)
M_MAX = 64
#: most RBF inputs (rows of the centre array ``C``: (D_MAX, M))
D_MAX = 6
#: LLVM fast-math flags of the kernels: reassociation/contraction/reciprocals (lets the neuron loops
#: vectorise) but NOT "nnan"/"ninf", so non-finite values still propagate and divergence is detected
#: (a set, the type numba's ``fastmath=`` takes; never modified)
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


@dataclass(frozen=True)
class GainSlot:
    """One slot of the gain vector.

    Attributes
    ----------
    name : str
        The slot's name; its index constant is ``"G_" + name.upper()`` (``"c1"`` -> ``G_C1``).
    index : int
        Position in the float64 vector of length :data:`NG`.
    ctype : str
        The C type of the value in a gain struct: ``"double"``, or ``"int32_t"`` for a whole number
        (the vector stores it as a float64 either way).
    description : str
        What the slot holds, with its unit.
    source : str
        Where its value comes from in :func:`gain_vector`: the name of a gain of the controller's gains
        model, ``"=<number>"`` for a fixed value, or a formula over the gains (``"levant(lipschitz_pos)[0]"``,
        ``"6 if inputs is INPUTS_PAPER else 4"``, the ``torque_limit_nm`` argument).
    """

    name: str
    index: int
    ctype: str
    description: str
    source: str = ""

    @property
    def gain(self) -> str | None:
        """The gain the slot copies unchanged (its source is a gain's name), or None for a fixed or derived
        value: what a C generator maps a gain struct's field to."""
        return self.source if self.source.isidentifier() else None


#: every slot of the gain vector: name -> (index, C type, description)
GAIN_SLOTS: Mapping[str, tuple[int, str, str]] = MappingProxyType({
    "a1": (G_A1, "double", "heading-loop gain a1 [1/s] (eq. 11)"),
    "a2": (G_A2, "double", "heading-loop gain a2 [1/s] (eq. 11)"),
    "c1": (G_C1, "double", "slope c1 [1/s] of S1 = c1 e1 + e2 (eq. 18)"),
    "c2": (G_C2, "double", "slope c2 [1/s] of s2 = c2 e3 + e4 (eq. 19)"),
    "k2": (G_K2, "double", "proportional reaching gain k2 [1/s] (eq. 25)"),
    "eta2": (G_ETA2, "double", "switching gain eta2 [m/s^2] (eq. 25)"),
    "lam1": (G_LAM1, "double", "weight lambda1 of S1 in S2 (eq. 20)"),
    "beta1": (G_BETA1, "double", "weight beta1 of s2 in S2 (eq. 20)"),
    "gamma1": (G_GAMMA1, "double", "adaptation rate of the RBF weights W1 (eq. 43)"),
    "gamma2": (G_GAMMA2, "double", "adaptation rate of the RBF weights W2 (eq. 43)"),
    "gamma_c": (G_GAMMA_C, "double", "adaptation rate of the RBF centres (eq. 43)"),
    "gamma_b": (G_GAMMA_B, "double", "adaptation rate of the RBF widths (eq. 43)"),
    "k_lat": (G_K_LAT, "double", "cross-track gain k [1/m] of the corrected heading reference"),
    "steer_max": (G_STEER_MAX, "double", "largest heading correction [rad] of the corrected law"),
    "w_max": (G_W_MAX, "double", "projection bound on each RBF weight vector's norm [m/s^2]"),
    "c_max": (G_C_MAX, "double", "projection bound on each RBF centre coordinate"),
    "b_min": (G_B_MIN, "double", "lower projection bound on the RBF widths"),
    "b_max": (G_B_MAX, "double", "upper projection bound on the RBF widths"),
    "st_k1_pos": (G_ST_K1_POS, "double", "super-twisting k1 of the position surface S2"),
    "st_k2_pos": (G_ST_K2_POS, "double", "super-twisting k2 of the position surface S2"),
    "st_k1_head": (G_ST_K1_HEAD, "double", "super-twisting k1 of the heading error z2"),
    "st_k2_head": (G_ST_K2_HEAD, "double", "super-twisting k2 of the heading error z2"),
    "boundary": (G_BOUNDARY, "double", "width of the saturation boundary layer sat(S2/boundary)"),
    "inputs": (G_INPUTS, "int32_t", "RBF inputs: INPUTS_PAPER or INPUTS_HEADING_VELOCITY"),
    "n_neurons": (G_N_NEURONS, "int32_t", "hidden neurons M of the RBF network (0: no network)"),
    "n_inputs": (G_N_INPUTS, "int32_t", "RBF inputs D (6 paper, 4 heading_velocity)"),
    "den_floor": (G_DEN_FLOOR, "double", "floor of the position-loop denominator (a fraction)"),
    "v_scale": (G_V_SCALE, "double", "scale of v in the heading_velocity inputs [m/s]"),
    "w_scale": (G_W_SCALE, "double", "scale of omega in the heading_velocity inputs [rad/s]"),
    "tlim": (G_TLIM, "double", "known per-wheel actuator limit [N m] (inf: none)"),
    "adapt": (G_ADAPT, "int32_t", "ABHSMC adaptation: ADAPT_PAPER (eq. 43) or ADAPT_LUMPED"),
    "gamma_dv": (G_GAMMA_DV, "double", "adaptation rate of the weights of the lumped unknown dv"),
    "gamma_dw": (G_GAMMA_DW, "double", "adaptation rate of the weights of the lumped unknown dw"),
    "pred_rate": (G_PRED_RATE, "double", "rate a_p [1/s] of the state predictor of v, omega"),
    "slide_w": (G_SLIDE_W, "double", "weight k_s of the sliding variables S2, z2 in the composite adaptation"),
    "sigma": (G_SIGMA, "double", "sigma-modification leakage [1/s] of the lumped weights"),
    "gamma_b2": (G_GAMMA_B2, "double", "adaptation rate of the input gain b2 (0: b2 = b2n, not adapted)"),
    "b2_min": (G_B2_MIN, "double", "lower projection bound of the adapted b2, a fraction of b2n"),
    "rbf_layer": (G_RBF_LAYER, "int32_t", "RBF hidden layer: RBF_LAYER_NORMALISED or RBF_LAYER_PRINTED (eq. 31)"),
    "projection": (G_PROJECTION, "int32_t", "1: project W, c, b onto their bounds after eq. 43; 0: none"),
})

_COMMON = {"k_lat": "k_lat_per_m", "steer_max": "steer_max_rad", "den_floor": "den_floor", "tlim": "argument torque_limit_nm (inf if None)"}
_SMC = {"a1": "a1", "a2": "a2", "c1": "c1", "c2": "c2", "k2": "k2", "eta2": "eta2", "lam1": "lam1",
        "beta1": "beta1", "boundary": "boundary_layer"}
_RBF = {"gamma1": "gamma1", "gamma2": "gamma2", "gamma_c": "gamma_c", "gamma_b": "gamma_b", "w_max": "w_max",
        "c_max": "c_max", "b_min": "b_min", "b_max": "b_max", "n_neurons": "n_neurons",
        "inputs": "rbf_inputs (resolved by the variant)", "n_inputs": "6 if inputs is INPUTS_PAPER else 4",
        "v_scale": "v_scale_m_s", "w_scale": "omega_scale_rad_s",
        "rbf_layer": "rbf_layer (resolved by the variant)", "projection": "projection (resolved by the variant)"}
_LUMPED = {"adapt": "adaptation (ADAPT_OF)", "gamma_dv": "gamma_dv", "gamma_dw": "gamma_dw",
           "pred_rate": "predictor_rate_per_s", "slide_w": "sliding_weight", "sigma": "sigma_per_s",
           "gamma_b2": "gamma_b2", "b2_min": "b2_min_fraction"}
_SOSMC = {"a1": "a1", "c1": "c1", "c2": "c2", "lam1": "lam1", "beta1": "beta1", "a2": "=1", "k2": "=0",
          "eta2": "=0", "boundary": "=1", "st_k1_pos": "levant(lipschitz_pos)[0]",
          "st_k2_pos": "levant(lipschitz_pos)[1]", "st_k1_head": "levant(lipschitz_head)[0]",
          "st_k2_head": "levant(lipschitz_head)[1]"}
#: the slots each law fills and where each value comes from (slots not listed are zero)
_SOURCES: Mapping[int, Mapping[str, str]] = MappingProxyType({
    KIND_BHSMC: MappingProxyType({**_SMC, **_COMMON, "n_neurons": "=0"}),
    KIND_ABHSMC: MappingProxyType({**_SMC, **_COMMON, **_RBF, **_LUMPED}),
    KIND_SOSMC: MappingProxyType({**_SOSMC, **_COMMON, **_RBF}),
})


def kind_of(controller_id: str) -> int:
    """The kernel law ``KIND_*`` of a built-in controller id; ``KeyError`` naming the ids for another."""
    try:
        return KIND_OF[controller_id]
    except (KeyError, TypeError):
        raise KeyError(f"{controller_id!r} has no compiled law; the compiled laws are those of "
                       f"{', '.join(KIND_OF)}") from None


def gain_vector_layout(controller_id: str) -> tuple[GainSlot, ...]:
    """The slots of the gain vector the law of ``controller_id`` reads, in index order.

    Parameters
    ----------
    controller_id : str
        ``"bhsmc"``, ``"abhsmc"`` or ``"rbfn_sosmc"`` (the controllers with a compiled law).

    Returns
    -------
    tuple of GainSlot
        ``(name, index, ctype, description, source)`` of every slot :func:`gain_vector` writes for this
        controller; the other slots of the vector (length :data:`NG`) are zero.
    """
    sources = _SOURCES[kind_of(controller_id)]
    slots = [GainSlot(name, *GAIN_SLOTS[name], source=src) for name, src in sources.items()]
    return tuple(sorted(slots, key=lambda s: s.index))


def levant(lipschitz: float) -> tuple[float, float]:
    """Super-twisting gains ``(k1, k2) = (1.5 sqrt(C), 1.1 C)`` of a Lipschitz bound C (Levant 2003)."""
    return 1.5 * math.sqrt(lipschitz), 1.1 * lipschitz


def resolved_inputs(rbf_inputs: str, variant: str) -> str:
    """The RBF inputs ``"paper"`` or ``"heading_velocity"`` that the setting ``rbf_inputs`` means for
    ``variant``: ``"auto"`` is the paper's for the literal law, heading_velocity for the corrected one."""
    if rbf_inputs != "auto":
        return rbf_inputs
    return "paper" if variant == "literal" else "heading_velocity"


def resolved_rbf_layer(rbf_layer: str, variant: str, adaptation: str = "paper") -> str:
    """``"printed"`` or ``"normalised"``: what the setting ``rbf_layer`` means for ``variant``
    (``"auto"``: eq. 31 as printed for the literal law, the normalised layer for the corrected one and for
    ``adaptation: "lumped"``, whose network is not the paper's in either variant)."""
    if rbf_layer != "auto":
        return rbf_layer
    return "printed" if variant == "literal" and adaptation != "lumped" else "normalised"


def resolved_projection(projection: str, variant: str, adaptation: str = "paper") -> str:
    """``"on"`` or ``"off"``: what the setting ``projection`` means for ``variant``
    (``"auto"``: off for the literal law, which is eq. 43 as printed, on for the corrected one and for
    ``adaptation: "lumped"``, whose stability argument bounds its weights by ``w_max``)."""
    if projection != "auto":
        return projection
    return "off" if variant == "literal" and adaptation != "lumped" else "on"


def gain_vector(controller_id: str, gains: Any, variant: str = "corrected",
                torque_limit_nm: float | None = None) -> np.ndarray:
    """The float64 gain vector (length :data:`NG`) the compiled law reads, filled from a gains model.

    Parameters
    ----------
    controller_id : str
        The controller whose law reads the vector (:func:`gain_vector_layout`).
    gains : gains model
        Its validated gains (:func:`controller.gains.gains_type`); read by attribute, one per slot source.
    variant : {"corrected", "literal"}
        Decides the RBF inputs, hidden layer and projection when ``gains.rbf_inputs``,
        ``gains.rbf_layer``, ``gains.projection`` are ``"auto"`` (the latter two with ``gains.adaptation``,
        :func:`resolved_rbf_layer`).
    torque_limit_nm : float, optional
        Known per-wheel actuator limit [N m] (slot ``G_TLIM``); None: inf (the paper's unlimited law).

    Returns
    -------
    ndarray (NG,)
    """
    G = np.zeros(NG)
    for slot in gain_vector_layout(controller_id):
        src = slot.source
        if slot.name == "tlim":
            value = np.inf if torque_limit_nm is None else float(torque_limit_nm)
        elif src.startswith("="):
            value = float(src[1:])
        elif src.startswith("levant("):
            gain, part = src[len("levant("):].split(")")
            value = levant(getattr(gains, gain))[int(part.strip("[]"))]
        elif slot.name == "inputs":
            value = INPUTS_PAPER if resolved_inputs(gains.rbf_inputs, variant) == "paper" else INPUTS_HEADING_VELOCITY
        elif slot.name == "adapt":
            value = ADAPT_OF[gains.adaptation]
        elif slot.name == "rbf_layer":
            layer = resolved_rbf_layer(gains.rbf_layer, variant, getattr(gains, "adaptation", "paper"))
            value = RBF_LAYER_PRINTED if layer == "printed" else RBF_LAYER_NORMALISED
        elif slot.name == "projection":
            on = resolved_projection(gains.projection, variant, getattr(gains, "adaptation", "paper")) == "on"
            value = 1.0 if on else 0.0
        elif slot.name == "n_inputs":
            value = 6 if resolved_inputs(gains.rbf_inputs, variant) == "paper" else 4
        else:
            value = getattr(gains, src)
        G[slot.index] = value
    return G


def compiled_law():
    """The module of the compiled law (its ``control_step``, ``rbf_hidden_padded``, ...).

    A compiled caller that inlines the law declares the module's file and this one for numba's cache
    (``stamp_covers(__file__, compiled_law().__file__, kernel_abi.__file__)``), so an edit of either
    recompiles it.
    """
    from controller import _kernels

    return _kernels


def c_defines() -> list[tuple[str, int, str]]:
    """Every integer constant of the layout as ``(C macro name, value, comment)``, in a stable order:
    ``G_*`` slots and ``NG``, ``OUT_*`` and ``N_OUT``, ``KIND_*``, ``VARIANT_*``, ``INPUTS_*``,
    ``M_MAX``, ``D_MAX``."""
    out = [(f"G_{name.upper()}", index, desc) for name, (index, _, desc) in
           sorted(GAIN_SLOTS.items(), key=lambda kv: kv[1][0])]
    out.append(("NG", NG, "length of the gain vector"))
    out += [(f"OUT_{name.upper()}", index, desc) for name, (index, desc) in OUT_SLOTS.items()]
    out.append(("N_OUT", N_OUT, "length of the output vector"))
    out += [(f"ST_{name}", index, desc) for name, index, desc in (
        ("V_POS", ST_V_POS, "super-twisting integrator of S2"), ("V_HEAD", ST_V_HEAD, "super-twisting integrator of z2"),
        ("V_HAT", ST_V_HAT, "predicted v [m/s]"), ("W_HAT", ST_W_HAT, "predicted omega [rad/s]"),
        ("B2_HAT", ST_B2_HAT, "adapted input gain b2"), ("STARTED", ST_STARTED, "predictor started (1) or not (0)"))]
    out.append(("N_ST", N_ST, "length of the controller-state vector"))
    out += [("KIND_BHSMC", KIND_BHSMC, "law: BHSMC"), ("KIND_ABHSMC", KIND_ABHSMC, "law: ABHSMC"),
            ("KIND_SOSMC", KIND_SOSMC, "law: RBFN-SOSMC"),
            ("VARIANT_LITERAL", VARIANT_LITERAL, "the paper's law as written"),
            ("VARIANT_CORRECTED", VARIANT_CORRECTED, "the corrected law"),
            ("INPUTS_PAPER", INPUTS_PAPER, "RBF inputs [x, y, theta, x', y', theta'] (eq. 31)"),
            ("INPUTS_HEADING_VELOCITY", INPUTS_HEADING_VELOCITY, "RBF inputs [cos, sin theta, v, omega] scaled"),
            ("ADAPT_PAPER", ADAPT_PAPER, "ABHSMC adaptation of eq. 43"),
            ("ADAPT_LUMPED", ADAPT_LUMPED, "ABHSMC lumped composite adaptation"),
            ("RBF_LAYER_NORMALISED", RBF_LAYER_NORMALISED, "RBF layer exp(-d^2/(2b^2)) / sum (softmax)"),
            ("RBF_LAYER_PRINTED", RBF_LAYER_PRINTED, "RBF layer exp(-d^2/b^2), eq. 31 as printed"),
            ("M_MAX", M_MAX, "most RBF neurons"), ("D_MAX", D_MAX, "most RBF inputs")]
    return out


__all__ = [
    "ADAPT_LUMPED", "ADAPT_OF", "ADAPT_PAPER", "D_MAX", "FASTMATH", "GAIN_SLOTS", "INPUTS_HEADING_VELOCITY",
    "INPUTS_PAPER", "KIND_ABHSMC", "KIND_BHSMC",
    "KIND_OF", "KIND_SOSMC", "M_MAX", "NG", "N_OUT", "OUT_S1", "OUT_S2LAT", "OUT_SLOTS", "VARIANT_CORRECTED", "VARIANT_LITERAL",
    "VARIANT_OF", "GainSlot", "c_defines", "compiled_law", "gain_vector", "gain_vector_layout", "kind_of",
    "levant", "resolved_inputs",
    "G_A1", "G_A2", "G_C1", "G_C2", "G_K2", "G_ETA2", "G_LAM1", "G_BETA1", "G_GAMMA1", "G_GAMMA2", "G_GAMMA_C",
    "G_GAMMA_B", "G_K_LAT", "G_STEER_MAX", "G_W_MAX", "G_C_MAX", "G_B_MIN", "G_B_MAX", "G_ST_K1_POS",
    "G_ST_K2_POS", "G_ST_K1_HEAD", "G_ST_K2_HEAD", "G_BOUNDARY", "G_INPUTS", "G_N_NEURONS", "G_N_INPUTS",
    "G_DEN_FLOOR", "G_V_SCALE", "G_W_SCALE", "G_TLIM", "G_ADAPT", "G_GAMMA_DV", "G_GAMMA_DW", "G_PRED_RATE",
    "G_SLIDE_W", "G_SIGMA", "G_GAMMA_B2", "G_B2_MIN", "G_RBF_LAYER", "G_PROJECTION",
    "RBF_LAYER_NORMALISED", "RBF_LAYER_PRINTED", "resolved_projection", "resolved_rbf_layer",
    "OUT_T1", "OUT_T2", "OUT_F1", "OUT_F2", "OUT_WNORM", "OUT_S2", "OUT_Z1", "OUT_DEN", "OUT_DV", "OUT_DW", "OUT_B2",
    "N_ST", "ST_V_POS", "ST_V_HEAD", "ST_V_HAT", "ST_W_HAT", "ST_B2_HAT", "ST_STARTED",
]
