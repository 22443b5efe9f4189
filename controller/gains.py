"""The gains of the three controllers: one validated, frozen pydantic model per controller.

Each model (:class:`BHSMCGains`, :class:`ABHSMCGains`, :class:`RBFNSOSMCGains`) is THE specification of
its controller's gains: every field carries its default (paper Table 2), its single-gain bounds
(``gt`` / ``lt`` / ``ge`` / ``le``), a description, and in ``json_schema_extra`` its ``unit``, its value in
the paper's Table 2 (``paper``, None for the gains the paper does not give) and its symbol. The spec the
robot announces (:mod:`controller.specs`), the service's check and the documentation's gain table are
derived from ``model_json_schema()``. Conditions that tie gains together are model validators
(``b_min <= width0 <= b_max``); the conditions at a control period are :func:`sampled_conditions`.

Construction raises :class:`GainError` naming the gain, the broken condition and the value;
:func:`gains_from_dict` builds one from a plain mapping, refusing unknown keys with a "did you mean" hint.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal, get_args

import numpy as np
from pydantic import AllowInfNan, Field, Strict, TypeAdapter, ValidationError, model_validator

from common.config import StrictModel
from common.hints import did_you_mean
from controller import kernel_abi as K
from controller.errors import GainError


def _gain(default: Any, description: str, *, unit: str | None = None, paper: float | None = None,
          symbol: str | None = None, **bounds: float) -> Any:
    """A gain field: its default, bounds (``gt``, ``ge``, ``lt``, ``le``), description and, in the JSON
    schema, its ``unit``, ``paper`` (Table 2) value and ``symbol``."""
    return Field(default, description=description, json_schema_extra={"unit": unit, "paper": paper, "symbol": symbol},
                 **bounds)


def levant_gains(lipschitz: float) -> tuple[float, float]:
    """Super-twisting gains from Levant's sufficient condition.

    For ``s' = u + phi`` with ``|phi'| <= C`` the law ``u = -k1 |s|^(1/2) sgn s + v``,
    ``v' = -k2 sgn s`` converges in finite time with Levant's (2003) recommended choice
    ``k1 = 1.5 sqrt(C)``, ``k2 = 1.1 C``.

    Returns
    -------
    (k1, k2) : tuple of float
    """
    return K.levant(lipschitz)


def disturbance_lipschitz(
    tone_amp_nm: float = 0.15,
    tone_freqs_hz: tuple[float, ...] = (2.0, 5.0, 9.0),
    noise_std_nm: float = 0.1,
    noise_rms_freq_hz: float = 19.7,
    input_gain: float = 5.5 / (0.07 * 10.0),
) -> float:
    """Bound C on the time derivative of a wheel-torque disturbance as it enters a surface.

    ``C = input_gain * 2 wheels * (sum_k A 2 pi f_k + 3 sigma_noise 2 pi f_rms)``: tones at their
    peak slope plus the band-limited noise's slope at three standard deviations.  Defaults are
    those of :class:`sim.disturbance.DisturbanceSpec` (rms frequency of a uniform 5-30 Hz band is
    19.7 Hz) and ``input_gain = lambda1 b2`` of the nominal robot, i.e. the position surface S2.
    """
    slope = sum(tone_amp_nm * 2.0 * math.pi * f for f in tone_freqs_hz)
    slope += 3.0 * noise_std_nm * 2.0 * math.pi * noise_rms_freq_hz
    return input_gain * 2.0 * slope


#: Default Lipschitz bounds of the reconstruction (S2: lambda1 b2; heading surface z2: b1 = L/(rJ)).
DEFAULT_LIPSCHITZ_POS = disturbance_lipschitz()
DEFAULT_LIPSCHITZ_HEAD = disturbance_lipschitz(input_gain=0.19 / (0.07 * 3.818))

#: the values of ``rbf_inputs``
RBF_INPUTS = ("auto", "paper", "heading_velocity")
#: the values of ``rbf_layer``
RBF_LAYERS = ("auto", "printed", "normalised")
#: the values of ``projection``
PROJECTIONS = ("auto", "on", "off")
#: the largest heading correction [rad]: with Table 2's lambda1, beta1 the position-loop denominator
#: vanishes at atan(lambda1/beta1) = 84.8 deg
STEER_MAX_LIMIT_RAD = math.radians(84.0)

_OPS = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}


def _bounds_of(model: type, name: str) -> list[tuple[str, float]]:
    """``[(operator, bound), ...]`` of field ``name`` of ``model`` (from its ``gt``/``ge``/``lt``/``le``)."""
    out = []
    for meta in model.model_fields[name].metadata:
        for key, op in _OPS.items():
            bound = getattr(meta, key, None)
            if bound is not None:
                out.append((op, bound))
    return out


def _condition_text(model: type, name: str) -> str:
    return " and ".join(f"{name} {op} {bound:g}" for op, bound in _bounds_of(model, name)) or f"{name} valid"


def _gain_error(model: type, exc: ValidationError) -> GainError:
    """The first error of a validation of ``model`` as a :class:`GainError` naming the gain."""
    names = list(model.model_fields)
    err = exc.errors()[0]
    kind, value, ctx = err["type"], err.get("input"), err.get("ctx") or {}
    original = ctx.get("error")
    if isinstance(original, GainError):
        return original
    name = str(err["loc"][0]) if err["loc"] else None
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        return GainError(f"unknown gain {name!r} for {model.__name__}{did_you_mean(name, names)}; "
                         f"known gains: {', '.join(names)}", name)
    if name is None:  # pragma: no cover - a model-level error other than a GainError
        return GainError(str(exc))
    field = model.model_fields[name]
    unit = (field.json_schema_extra or {}).get("unit")
    cond = _condition_text(model, name)
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        key = {"greater_than": "gt", "greater_than_equal": "ge", "less_than": "lt", "less_than_equal": "le"}[kind]
        bound = ctx.get(key)
        unit_text = f" {unit}" if unit and bound != 0 else ""
        what = "stability condition" if (key == "gt" and bound == 0) else "condition"
        return GainError(f"gain {name} = {value!r} violates the {what} {name} {_OPS[key]} {bound:g}{unit_text} "
                         f"({field.description})", name)
    if kind == "literal_error":
        choices = tuple(str(c) for c in get_args(field.annotation)) or RBF_INPUTS
        return GainError(f"gain {name} must be one of {', '.join(choices)}, got {value!r}"
                         f"{did_you_mean(value, choices)}", name)
    if field.annotation is int:
        return GainError(f"gain {name} must be a whole number ({cond}), got {value!r}", name)
    return GainError(f"gain {name} must be a finite number ({cond}), got {value!r}", name)


class _GainsModel(StrictModel):
    """Base of the gain models: errors as :class:`GainError`, plain-dict round trip, validated copies."""

    def __init__(self, **values: Any):
        try:
            super().__init__(**values)
        except ValidationError as exc:
            raise _gain_error(type(self), exc) from None

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the gains in field order (round-trips through :func:`gains_from_dict`)."""
        return self.model_dump()

    def replace(self, **changes: Any) -> _GainsModel:
        """Copy with some gains changed (validated again; :class:`GainError` if a change breaks a condition)."""
        return type(self)(**{**self.model_dump(), **changes})

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"gains are frozen: {type(self).__name__}.replace({name}=...) makes a validated copy")


class _Common(_GainsModel):
    """Gains of the corrected variant shared by all controllers."""

    k_lat_per_m: float = _gain(
        6.0, "cross-track gain k of the heading reference θ_cmd = θ_r − sgn(v_r)(2 steer_max/π) atan(k e_lat) "
        "(corrected law)", unit="1/m", gt=0.0)
    steer_max_rad: float = _gain(
        math.pi / 3.0, "largest heading correction of the corrected law; below 84° (1.466 rad), where the "
        "position-loop denominator vanishes with Table 2's λ₁, β₁ (atan(λ₁/β₁) = 84.8°)", unit="rad",
        gt=0.0, lt=STEER_MAX_LIMIT_RAD)
    den_floor: float = _gain(
        0.1, "floor of the position-loop denominator, as a fraction of b₂√(λ₁² + β₁²) (only reached beyond "
        "~84° of heading error), and the point where the heading-first gate has fully replaced the sliding law "
        "by a speed brake; below 0.5 so the gate can open fully", gt=0.0, lt=0.5)


class BHSMCGains(_Common):
    """BHSMC gains (paper §3, Table 2)."""

    a1: float = _gain(1.0, "backstepping heading-loop gain of α₁ = −a₁z₁ + θ̇_c (eq. 11)", unit="1/s", paper=1.0,
                      symbol="a₁", gt=0.0)
    a2: float = _gain(10.0, "backstepping heading-loop gain of u₁ = (−z₁ − a₂z₂ + α̇₁)/b₁ (eq. 11)", unit="1/s",
                      paper=10.0, symbol="a₂", gt=0.0)
    c1: float = _gain(50.0, "slope of the sliding surface S₁ = c₁e₁ + e₂ (eq. 18)", unit="1/s", paper=50.0,
                      symbol="c₁", gt=0.0)
    c2: float = _gain(25.0, "slope of the sliding surface s₂ = c₂e₃ + e₄ (eq. 19)", unit="1/s", paper=25.0,
                      symbol="c₂", gt=0.0)
    k2: float = _gain(25.0, "proportional reaching gain of S₂ (eq. 25)", unit="1/s", paper=25.0, symbol="k₂",
                      gt=0.0)
    eta2: float = _gain(3.15, "switching gain of the reaching law of S₂ (eq. 25): the constant rate at which it "
                        "drives S₂, a velocity, to zero outside the boundary layer", unit="m/s^2", paper=3.15,
                        symbol="η₂", gt=0.0)
    lam1: float = _gain(5.5, "weight of S₁ in S₂ = λ₁S₁ + β₁s₂ (eq. 20)", paper=5.5, symbol="λ₁", gt=0.0)
    beta1: float = _gain(0.5, "weight of s₂ in S₂ = λ₁S₁ + β₁s₂ (eq. 20)", paper=0.5, symbol="β₁", gt=0.0)
    boundary_layer: float = _gain(1.0, "width φ of the saturation boundary layer sat(S₂/φ)", unit="m/s", paper=1.0,
                                  gt=0.0)

    #: the built-in controller whose compiled law reads these gains
    kernel_id: ClassVar[str] = "bhsmc"

    def to_array(self, variant: str = "corrected") -> np.ndarray:
        """The compiled law's gain vector (:func:`controller.kernel_abi.gain_vector`, no torque limit)."""
        return K.gain_vector(self.kernel_id, self, variant)


class _RBF(_GainsModel):
    """RBF network settings (paper eqs. 31-32, 43) with our projection bounds."""

    gamma1: float = _gain(1.5, "adaptation rate of the RBF output weights W₁ (eq. 43)", paper=1.5, symbol="γ₁",
                          gt=0.0)
    gamma2: float = _gain(0.25, "adaptation rate of the RBF output weights W₂ (eq. 43)", paper=0.25, symbol="γ₂",
                          gt=0.0)
    gamma_c: float = _gain(0.25, "adaptation rate of the RBF centres (eq. 43)", symbol="γ_c", gt=0.0)
    gamma_b: float = _gain(0.25, "adaptation rate of the RBF widths (eq. 43)", symbol="γ_b", gt=0.0)
    n_neurons: int = _gain(30, "hidden neurons of the RBF network", paper=30, ge=1, le=K.M_MAX)
    rbf_inputs: Literal["auto", "paper", "heading_velocity"] = _gain(
        "auto", "network inputs: paper = [x, y, θ, ẋ, ẏ, θ̇] raw (eq. 31); heading_velocity = [cos θ, sin θ, v, ω] "
        "scaled (bounded, translation invariant: f₁, f₂ depend only on these); auto = paper for the literal law, "
        "heading_velocity for the corrected one")
    rbf_layer: Literal["auto", "printed", "normalised"] = _gain(
        "auto", "hidden layer: printed = h_j = exp(−‖z − c_j‖²/b_j²), eq. 31 as printed; normalised = "
        "exp(−‖z − c_j‖²/(2b_j²)) / Σ_k exp(−‖z − c_k‖²/(2b_k²)), a softmax that sums to 1 for any input; "
        "auto = printed for the literal law, normalised for the corrected one and for adaptation: lumped")
    projection: Literal["auto", "on", "off"] = _gain(
        "auto", "after each step of eq. 43, project the weights onto |W_i| <= w_max, the centres onto "
        "|c| <= c_max and the widths onto [b_min, b_max] (on), or not (off: eq. 43 as printed); with "
        "adaptation: lumped the weights' norm projection |W_i| <= w_max likewise; "
        "auto = off for the literal law, on for the corrected one and for adaptation: lumped")
    width0: float = _gain(1.0, "initial width b of every neuron (within [b_min, b_max])", gt=0.0)
    w_max: float = _gain(20.0, "projection bound on the norm of each weight vector |W_i| <= w_max", unit="m/s^2",
                         gt=0.0)
    c_max: float = _gain(10.0, "projection bound on each centre coordinate |c_ji| <= c_max", gt=0.0)
    b_min: float = _gain(0.1, "lower projection bound on the widths", gt=0.0)
    b_max: float = _gain(10.0, "upper projection bound on the widths", gt=0.0)
    v_scale_m_s: float = _gain(1.0, "scale of v in the heading_velocity inputs", unit="m/s", gt=0.0)
    omega_scale_rad_s: float = _gain(1.0, "scale of ω in the heading_velocity inputs", unit="rad/s", gt=0.0)

    @model_validator(mode="after")
    def _width_inside(self) -> _RBF:
        if not self.b_min <= self.width0 <= self.b_max:
            raise GainError(f"gain width0 = {self.width0} must lie in [b_min, b_max] = [{self.b_min}, {self.b_max}]",
                            "width0")
        return self

    def resolved_inputs(self, variant: str) -> str:
        """``"paper"`` or ``"heading_velocity"``: what ``rbf_inputs`` means for ``variant``."""
        return K.resolved_inputs(self.rbf_inputs, variant)

    def resolved_rbf_layer(self, variant: str) -> str:
        """``"printed"`` or ``"normalised"``: what ``rbf_layer`` means for ``variant`` (and the adaptation)."""
        return K.resolved_rbf_layer(self.rbf_layer, variant, getattr(self, "adaptation", "paper"))

    def resolved_projection(self, variant: str) -> str:
        """``"on"`` or ``"off"``: what ``projection`` means for ``variant`` (and the adaptation)."""
        return K.resolved_projection(self.projection, variant, getattr(self, "adaptation", "paper"))

    def initial_network(self, variant: str) -> tuple[np.ndarray, np.ndarray]:
        """Initial centres ``(M, D)`` and widths ``(M,)``.

        Paper inputs: centres evenly spaced on the diagonal, ``c_j = linspace(-1.5, 1.5, M)_j`` in
        every input (the usual layout of this RBF-SMC literature).  heading_velocity inputs:
        the first M points of the Halton sequence (bases 2, 3, 5, 7) mapped to [-1, 1]^4.
        """
        m = int(self.n_neurons)
        if self.resolved_inputs(variant) == "paper":
            C = np.repeat(np.linspace(-1.5, 1.5, m)[:, None], 6, axis=1)
        else:
            C = np.empty((m, 4))
            for i, base in enumerate((2, 3, 5, 7)):
                for j in range(m):
                    f, r, n = 1.0, 0.0, j + 1
                    while n > 0:
                        f /= base
                        r += f * (n % base)
                        n //= base
                    C[j, i] = 2.0 * r - 1.0
        return C, np.full(m, float(self.width0))


#: the values of ``adaptation``
ADAPTATIONS = ("paper", "lumped")


class ABHSMCGains(_RBF, BHSMCGains):
    """ABHSMC gains: BHSMC gains plus the RBF network's (paper §4, Table 2) and the choice of adaptation.

    ``adaptation: paper`` is eq. 43 (the network estimates f1, f2, driven by S2). ``adaptation: lumped``
    writes the loops as ``v' = b2n u2 + dv``, ``omega' = b1n u1 + dw`` with the lumped unknowns dv, dw
    (input-gain mismatch, friction, disturbance), estimated by the network with fixed centres and widths;
    its weights are driven by the errors of a state predictor and by S2, z2 (composite adaptation), with
    sigma-modification and the norm projection ``w_max``; optionally b2 itself is adapted
    (``gamma_b2 > 0``). Equations and the Lyapunov argument: ``docs/controllers.md``, "The lumped adaptation".
    """

    adaptation: Literal["paper", "lumped"] = _gain(
        "paper", "what the RBF network learns: paper = f₁, f₂ by eq. 43 (driven by S₂ alone); lumped = the unknown "
        "lumped terms Δv, Δω of v̇ = b₂ₙu₂ + Δv, ω̇ = b₁ₙu₁ + Δω (input-gain mismatch, friction, disturbance), its "
        "weights driven by a state predictor's error and by S₂, z₂ (composite adaptation)")
    gamma_dv: float = _gain(100.0, "lumped adaptation: rate Γ_v of the weights of Δv, Ŵ̇_v = Γ_v h (ṽ + k_s g_v S₂) "
                            "− σŴ_v (0: not adapted)", unit="1/s", symbol="Γ_v", ge=0.0)
    gamma_dw: float = _gain(1000.0, "lumped adaptation: rate Γ_ω of the weights of Δω, Ŵ̇_ω = Γ_ω h (ω̃ + k_s z₂) "
                            "− σŴ_ω (0: not adapted)", unit="1/s", symbol="Γ_ω", ge=0.0)
    predictor_rate_per_s: float = _gain(
        20.0, "lumped adaptation: rate a_p of the state predictor v̂̇ = b₂u₂ + Δ̂v + a_p(v − v̂) (and of ω̂)",
        unit="1/s", symbol="a_p", gt=0.0)
    sliding_weight: float = _gain(
        0.3, "lumped adaptation: weight k_s of the sliding variables S₂, z₂ next to the prediction errors ṽ, ω̃ "
        "(0: pure prediction-error adaptation)", symbol="k_s", ge=0.0)
    sigma_per_s: float = _gain(0.1, "lumped adaptation: σ-modification leakage of the weights (−σŴ)", unit="1/s",
                               symbol="σ", ge=0.0)
    gamma_b2: float = _gain(
        0.0, "lumped adaptation: rate of the input gain b̂₂ (as a fraction of b₂ₙ), "
        "ρ̇ = γ_b u₂ b₂ₙ (ṽ + k_s g_v S₂) projected on [b2_min_fraction, 1/b2_min_fraction]; 0: b₂ = b₂ₙ",
        unit="s^2/m^2", symbol="γ_b", ge=0.0)
    b2_min_fraction: float = _gain(
        0.2, "lumped adaptation: projection bounds of the adapted b̂₂/b₂ₙ, [b2_min_fraction, 1/b2_min_fraction]",
        gt=0.0, lt=1.0)

    kernel_id: ClassVar[str] = "abhsmc"


def _same_as_bhsmc(name: str) -> Any:
    """A copy of the BHSMC field ``name`` (default, bounds, description, unit, paper value, symbol)."""
    return copy.deepcopy(BHSMCGains.model_fields[name])


class RBFNSOSMCGains(_RBF, _Common):
    """Gains of our RBFN-SOSMC **reconstruction** (the paper's reference [23] was unavailable).

    Same surfaces and RBF estimator as ABHSMC; the reaching laws are super-twisting
    ``u_st = -k1 |s|^(1/2) sgn s + v, v' = -k2 sgn s`` on S2 (position) and on the heading
    backstepping error z2, with (k1, k2) from :func:`levant_gains` of the Lipschitz bounds (defaults: the
    default disturbance through :func:`disturbance_lipschitz`).
    """

    a1: float = _gain(1.0, "heading-loop gain of α₁ = −a₁z₁ + θ̇_c (eq. 11, as BHSMC)", unit="1/s", paper=1.0,
                      symbol="a₁", gt=0.0)
    c1: float = _same_as_bhsmc("c1")
    c2: float = _same_as_bhsmc("c2")
    lam1: float = _same_as_bhsmc("lam1")
    beta1: float = _same_as_bhsmc("beta1")
    lipschitz_pos: float = _gain(
        DEFAULT_LIPSCHITZ_POS, "bound C on the derivative of the perturbation of S₂; super-twisting gains "
        "k₁ = 1.5√C, k₂ = 1.1C", gt=0.0)
    lipschitz_head: float = _gain(
        DEFAULT_LIPSCHITZ_HEAD, "bound C on the derivative of the perturbation of the heading error z₂; gains as "
        "for S₂", gt=0.0)

    @property
    def st_pos(self) -> tuple[float, float]:
        """(k1, k2) of the position super-twisting law."""
        return levant_gains(self.lipschitz_pos)

    @property
    def st_head(self) -> tuple[float, float]:
        """(k1, k2) of the heading super-twisting law."""
        return levant_gains(self.lipschitz_head)

    def to_array(self, variant: str = "corrected") -> np.ndarray:
        """The compiled law's gain vector (:func:`controller.kernel_abi.gain_vector`, no torque limit)."""
        return K.gain_vector("rbfn_sosmc", self, variant)

class _GainsTypes(Mapping):
    """Read-only view ``controller id -> gains model`` of the registry (registered ids included)."""

    def __getitem__(self, key: str) -> type:
        from controller import registry

        if key not in registry.controller_ids():
            raise KeyError(key)
        return registry.entry(key).gains_model

    def __iter__(self) -> Iterator[str]:
        from controller import registry

        return iter(registry.controller_ids())

    def __len__(self) -> int:
        from controller import registry

        return len(registry.controller_ids())


GAINS_TYPES: Mapping[str, type] = _GainsTypes()


def gains_type(controller_id: str) -> type:
    """Gains model of a controller id; unknown ids raise :class:`GainError` with a hint."""
    from controller import registry

    return registry.entry(controller_id).gains_model


def gains_from_dict(controller_id: str, values: dict[str, Any] | None = None):
    """Build the validated gain object of ``controller_id`` from a mapping.

    Missing keys take Table 2 defaults; unknown keys raise :class:`GainError` with a
    "did you mean" hint; values are validated by the gains model.
    """
    cls = gains_type(controller_id)
    values = dict(values or {})
    names = list(cls.model_fields)
    for key in values:
        if key not in names:
            raise GainError(f"unknown gain {key!r} for controller {controller_id!r}{did_you_mean(key, names)}; "
                            f"known gains: {', '.join(names)}", str(key))
    try:
        return cls(**values)
    except ValidationError as exc:  # a registered model that is not one of ours: the same message
        raise _gain_error(cls, exc) from None


# -- sampled-data conditions: what the gains must meet at a control period -----------------------------

@dataclass(frozen=True)
class SampledCondition:
    """One condition of the gains at a control period, in the form ``value < 1``.

    Attributes
    ----------
    name : str
        Short identifier (``"position_along"``, ...).
    gains : tuple of str
        The gains the condition involves.
    value : float
        The left-hand side normalised so that the condition reads ``value < 1``.
    formula : str
        The condition as written in ``docs/controllers.md`` (``dt`` = control period [s]).
    reason : str
        Where the condition comes from.
    """

    name: str
    gains: tuple[str, ...]
    value: float
    formula: str
    reason: str

    @property
    def holds(self) -> bool:
        return bool(self.value < 1.0)


def _reaching_rate(g) -> float:
    """The linear rate K = k2 + eta2 / boundary_layer [1/s] of the reaching law inside the boundary layer."""
    return g.k2 + g.eta2 / g.boundary_layer


def sampled_conditions(gains, control_period_s: float, b1: float | None = None, b2: float | None = None,
                       torque_limit_nm: float | None = None, max_speed_m_s: float | None = None,
                       ) -> list[SampledCondition]:
    """The conditions ``gains`` must meet when the law runs every ``control_period_s`` (torques held).

    Each loop of the law, linearised about tracking and with the model terms exact, is a double
    integrator ``e'' = u`` closed by a proportional-derivative law whose input is held over the control
    period ``dt`` (zero-order hold). Its exact discretisation has the characteristic polynomial
    ``z^2 - (2 - kp dt^2/2 - kd dt) z + (1 + kp dt^2/2 - kd dt)``, and Jury's test gives the two
    conditions ``kd dt < 2`` and ``kp dt < 2 kd`` (``docs/controllers.md``, "Safe ranges"):

    * position loop, along track (eqs. 18, 20, 25): on ``S2' = -K S2`` with ``K = k2 + eta2/boundary_layer``
      and ``S1 = c1 e1 + e2``: ``kd = c1 + K``, ``kp = c1 K`` (``kp dt < 2 kd`` then follows from the first);
      the lateral surface ``s2 = c2 e3 + e4`` likewise with ``c2``;
    * heading loop (eq. 11): ``z1 = theta - theta_c``, ``z2 = omega - alpha1``: ``kd = a1 + a2``,
      ``kp = 1 + a1 a2`` (RBFN-SOSMC: ``kd = a1``, ``kp = 1``);
    * RBF adaptation (eq. 43, ABHSMC): ``S2' = -K S2 + g f~``, ``f~' = -gamma g S2 |h|^2`` with
      ``g^2 <= lam1^2 + beta1^2`` and ``|h| <= 1``, Euler-integrated at ``dt`` as the kernel does; Jury's
      test on ``I + dt A`` gives ``gamma (lam1^2 + beta1^2) dt < K``;
    * cross-track reference (corrected variant), with the robot's top speed ``v_max`` if given: the
      lateral error decays at the rate ``v_max k_lat (2 steer_max / pi)`` when the heading follows its
      command, a first-order loop sampled at ``dt``: ``v_max k_lat (2 steer_max / pi) dt < 2``;
    * super-twisting integrators (RBFN-SOSMC), with the actuator limit ``T_max`` [N m] and the nominal
      input gains if given: the integrator moves by ``k2_st dt`` per period (``k2_st = 1.1 C``); beyond the
      whole actuator range ``2 T_max`` times the input gain of its surface (``b2 sqrt(lam1^2 + beta1^2)``
      for S2, ``b1`` for z2) it alone flips the torque between its limits every period.

    Parameters
    ----------
    gains : BHSMCGains, ABHSMCGains or RBFNSOSMCGains
    control_period_s : float
        Control period dt [s].
    b1, b2 : float, optional
        Nominal input gains (``controller.model.NominalModel``); needed for the envelope conditions.
    torque_limit_nm : float, optional
        Per-wheel actuator limit [N m]; None (the paper's ideal plant) skips the envelope conditions.
    max_speed_m_s : float, optional
        The robot's top forward speed [m/s]; None skips the cross-track condition.
    """
    dt = float(control_period_s)
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"control_period_s must be a finite period > 0 [s], got {control_period_s!r}")
    out: list[SampledCondition] = []
    zoh = "discrete-time stability of the loop with torques held over dt (Jury's test)"
    if isinstance(gains, BHSMCGains):
        K = _reaching_rate(gains)
        reach = ("k2", "eta2", "boundary_layer")
        out.append(SampledCondition("position_along", ("c1", *reach), (gains.c1 + K) * dt / 2.0,
                                    "(c1 + k2 + eta2/boundary_layer) dt < 2", zoh + ", along-track surface S1"))
        out.append(SampledCondition("position_lateral", ("c2", *reach), (gains.c2 + K) * dt / 2.0,
                                    "(c2 + k2 + eta2/boundary_layer) dt < 2", zoh + ", lateral surface s2"))
        out.append(SampledCondition("heading_damping", ("a1", "a2"), (gains.a1 + gains.a2) * dt / 2.0,
                                    "(a1 + a2) dt < 2", zoh + ", heading loop"))
        out.append(SampledCondition("heading_stiffness", ("a1", "a2"),
                                    (1.0 + gains.a1 * gains.a2) * dt / (2.0 * (gains.a1 + gains.a2)),
                                    "(1 + a1 a2) dt < 2 (a1 + a2)", zoh + ", heading loop"))
        if isinstance(gains, ABHSMCGains) and gains.adaptation == "lumped":
            out.extend(_lumped_conditions(gains, dt, K, reach, b2, torque_limit_nm))
        elif isinstance(gains, _RBF):
            g2 = gains.lam1 ** 2 + gains.beta1 ** 2
            for name in ("gamma1", "gamma2"):
                out.append(SampledCondition(
                    f"adaptation_{name}", (name, "lam1", "beta1", *reach), getattr(gains, name) * g2 * dt / K,
                    f"{name} (lam1^2 + beta1^2) dt < k2 + eta2/boundary_layer",
                    "stability of the sampled adaptation loop (eq. 43) with the reaching law"))
    elif isinstance(gains, RBFNSOSMCGains):
        out.append(SampledCondition("position_along", ("c1",), gains.c1 * dt / 2.0, "c1 dt < 2",
                                    zoh + ", along-track surface S1"))
        out.append(SampledCondition("position_lateral", ("c2",), gains.c2 * dt / 2.0, "c2 dt < 2",
                                    zoh + ", lateral surface s2"))
        out.append(SampledCondition("heading_damping", ("a1",), gains.a1 * dt / 2.0, "a1 dt < 2",
                                    zoh + ", heading loop"))
        out.append(SampledCondition("heading_stiffness", ("a1",), dt / (2.0 * gains.a1), "dt < 2 a1",
                                    zoh + ", heading loop"))
        if torque_limit_nm is not None and b1 is not None and b2 is not None:
            span = 2.0 * float(torque_limit_nm)
            k2p = gains.st_pos[1]
            k2h = gains.st_head[1]
            dnorm = b2 * math.sqrt(gains.lam1 ** 2 + gains.beta1 ** 2)
            out.append(SampledCondition(
                "st_position_step", ("lipschitz_pos", "lam1", "beta1"), k2p * dt / (span * dnorm),
                "1.1 lipschitz_pos dt < 2 T_max b2 sqrt(lam1^2 + beta1^2)",
                "torque envelope: one period of the position super-twisting integrator stays within the actuator range"))
            out.append(SampledCondition(
                "st_heading_step", ("lipschitz_head",), k2h * dt / (span * b1),
                "1.1 lipschitz_head dt < 2 T_max b1",
                "torque envelope: one period of the heading super-twisting integrator stays within the actuator range"))
    if max_speed_m_s is not None:
        rate = float(max_speed_m_s) * gains.k_lat_per_m * (2.0 * gains.steer_max_rad / math.pi)
        out.append(SampledCondition("cross_track", ("k_lat_per_m", "steer_max_rad"), rate * dt / 2.0,
                                    "v_max k_lat_per_m (2 steer_max_rad / pi) dt < 2",
                                    "speed envelope: the sampled cross-track loop at the robot's top speed"))
    return out


def _lumped_conditions(g, dt: float, K: float, reach: tuple[str, ...], b2: float | None,
                       torque_limit_nm: float | None) -> list[SampledCondition]:
    """The sampled conditions of the lumped adaptation (docs/controllers.md, "The lumped adaptation").

    Each sub-loop is a second-order loop ``e' = -a e + w~ . h``, ``w~' = -gamma h e`` Euler-integrated at
    ``dt`` as the kernel does; with ``|h| <= 1`` Jury's test on its characteristic polynomial
    ``z^2 + (a dt - 2) z + 1 - a dt + gamma |h|^2 dt^2`` gives ``a dt < 2`` and ``gamma dt < a``:

    * the predictor errors (``a = a_p``): ``a_p dt < 2``, ``gamma_dv dt < a_p``, ``gamma_dw dt < a_p``;
    * the sliding variables: S2 (``a = K``, ``g_v^2 <= lam1^2 + beta1^2``):
      ``gamma_dv k_s (lam1^2 + beta1^2) dt < K``; z2 (``a = a2``): ``gamma_dw k_s dt < a2``;
    * the input-gain adaptation, with a torque limit and b2 given (``|b2n u2| <= 2 T_max b2n``):
      ``gamma_b2 (2 T_max b2n)^2 dt < a_p``.
    """
    zoh = "stability of the sampled lumped adaptation loop"
    g2 = g.lam1 ** 2 + g.beta1 ** 2
    ap = g.predictor_rate_per_s
    out = [
        SampledCondition("predictor", ("predictor_rate_per_s",), ap * dt / 2.0, "predictor_rate_per_s dt < 2",
                         zoh + ": the state predictor"),
        SampledCondition("adaptation_gamma_dv_predictor", ("gamma_dv", "predictor_rate_per_s"), g.gamma_dv * dt / ap,
                         "gamma_dv dt < predictor_rate_per_s", zoh + ": weights of dv with the predictor error"),
        SampledCondition("adaptation_gamma_dw_predictor", ("gamma_dw", "predictor_rate_per_s"), g.gamma_dw * dt / ap,
                         "gamma_dw dt < predictor_rate_per_s", zoh + ": weights of dw with the predictor error"),
        SampledCondition("adaptation_gamma_dv_sliding", ("gamma_dv", "sliding_weight", "lam1", "beta1", *reach),
                         g.gamma_dv * g.sliding_weight * g2 * dt / K,
                         "gamma_dv sliding_weight (lam1^2 + beta1^2) dt < k2 + eta2/boundary_layer",
                         zoh + ": weights of dv with S2 and the reaching law"),
        SampledCondition("adaptation_gamma_dw_sliding", ("gamma_dw", "sliding_weight", "a2"),
                         g.gamma_dw * g.sliding_weight * dt / g.a2, "gamma_dw sliding_weight dt < a2",
                         zoh + ": weights of dw with the heading error z2"),
    ]
    if g.gamma_b2 > 0 and torque_limit_nm is not None and b2 is not None:
        span = 2.0 * float(torque_limit_nm) * b2
        out.append(SampledCondition(
            "adaptation_gamma_b2", ("gamma_b2", "predictor_rate_per_s"), g.gamma_b2 * span * span * dt / ap,
            "gamma_b2 (2 T_max b2)^2 dt < predictor_rate_per_s", zoh + ": the input gain b2 with the predictor error"))
    return out


@functools.cache
def _field_adapter(model: type, name: str) -> TypeAdapter:
    """A validator of field ``name`` of ``model`` alone (its type, finiteness and bounds)."""
    field = model.model_fields[name]
    return TypeAdapter(Annotated[field.annotation, Strict(), AllowInfNan(False), *field.metadata])


def _with_gain(gains, name: str, value: float):
    """``gains`` with one number gain changed, validated as the model would (the field's own bounds, then
    the model's cross-gain validators), or None where the model refuses it. The bisection of
    :func:`sampled_range` makes thousands of these; this is the model's check without rebuilding every field."""
    model = type(gains)
    try:
        _field_adapter(model, name).validate_python(value)
    except ValidationError:
        return None
    trial = gains.model_copy(update={name: value})
    try:
        for dec in model.__pydantic_decorators__.model_validators.values():
            if dec.info.mode == "after":
                dec.func(trial)
    except ValueError:
        return None
    return trial


def _feasible(gains, name: str, value: float, kwargs: dict) -> bool:
    trial = _with_gain(gains, name, value)
    return trial is not None and all(c.holds for c in sampled_conditions(trial, **kwargs))


def _round_inside(x: float, up: bool) -> float:
    """``x`` rounded to 4 significant digits towards the inside of the range (never past the true bound)."""
    if x == 0 or not math.isfinite(x):
        return x
    e = math.floor(math.log10(abs(x))) - 3
    q = 10.0 ** e
    return round((math.ceil(x / q) if up else math.floor(x / q)) * q, max(0, -e))


def sampled_range(gains, name: str, control_period_s: float, **envelope) -> tuple[float | None, float | None]:
    """The interval of gain ``name`` that keeps every :func:`sampled_conditions` true, the other gains
    held at their values in ``gains``: ``(lower, upper)``, each None where no condition bounds it.

    Found by bisection (each condition is monotone in each gain); rounded inwards to 4 significant
    digits, so a value inside the printed range always passes. ``gains`` itself must meet the
    conditions; where its own value of ``name`` does not (e.g. a default too high for a long period), the
    range is searched from the nearest power-of-two multiple of it that does, and ``(None, None)`` means
    that no value meets them with the other gains as they are.
    """
    kwargs = {"control_period_s": control_period_s, **envelope}
    base = float(getattr(gains, name))
    involved = any(name in c.gains for c in sampled_conditions(gains, **kwargs))
    if not involved:
        return None, None
    if not _feasible(gains, name, base, kwargs):
        start = next((base * f for k in range(1, 200) for f in (2.0 ** -k, 2.0 ** k)
                      if _feasible(gains, name, base * f, kwargs)), None)
        if start is None:
            return None, None
        base = start
    def edge(ok: float, bad: float) -> float:
        """The last feasible value between a feasible ``ok`` and an infeasible ``bad`` (bisection)."""
        for _ in range(100):
            mid = 0.5 * (ok + bad)
            if _feasible(gains, name, mid, kwargs):
                ok = mid
            else:
                bad = mid
        return ok

    upper = None
    hi = base * 2.0
    for _ in range(200):  # up to 2^200 times the value: beyond that, no bound
        if not _feasible(gains, name, hi, kwargs):
            upper = _round_inside(edge(base, hi), up=False)
            break
        hi *= 2.0
    lower = None
    if not _feasible(gains, name, base * 1e-12, kwargs):
        lower = _round_inside(edge(base, base * 1e-12), up=True)
    return lower, upper


def check_sampled(gains, control_period_s: float, **envelope) -> None:
    """Raise :class:`GainError` if ``gains`` break a :func:`sampled_conditions` condition at this period.

    The message names the gain, its range with the other gains as they are, the condition and its
    value. ``envelope``: ``b1``, ``b2``, ``torque_limit_nm``, ``max_speed_m_s`` as in
    :func:`sampled_conditions`.
    """
    for cond in sampled_conditions(gains, control_period_s, **envelope):
        if cond.holds:
            continue
        defaults = type(gains)()
        # the gain to blame: the first of the condition's gains that differs from its default
        name = next((n for n in cond.gains if getattr(gains, n) != getattr(defaults, n)), cond.gains[0])
        others = gains.replace(**{name: getattr(defaults, name)})
        lo, hi = sampled_range(others, name, control_period_s, **envelope)
        if lo is None and hi is None:
            raise GainError(
                f"gain {name} = {getattr(gains, name)!r}: no value of it meets {cond.formula} at the control "
                f"period {control_period_s:g} s with the other gains as given ({cond.reason}); change "
                f"{' or '.join(n for n in cond.gains if n != name) or 'the control period'}; see docs/controllers.md, "
                f"'Safe ranges'", name)
        span = f"({'0' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'})"
        raise GainError(
            f"gain {name} = {getattr(gains, name)!r} is outside its safe range {span} at the control period "
            f"{control_period_s:g} s with the other gains as given: {cond.formula} is violated "
            f"({cond.reason}); see docs/controllers.md, 'Safe ranges'", name)


def max_control_period_s(gains, **envelope) -> float:
    """The longest control period [s] at which ``gains`` meet every :func:`sampled_conditions` condition
    (each condition's value is proportional to the period, so this is the smallest ``1 / value`` at 1 s);
    inf if none bounds it. ``envelope`` as in :func:`sampled_conditions`."""
    values = [c.value for c in sampled_conditions(gains, 1.0, **envelope) if c.value > 0]
    return 1.0 / max(values) if values else math.inf
