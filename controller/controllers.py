"""Controller objects: BHSMC, ABHSMC and the RBFN-SOSMC reconstruction, and their registry by id.

Each satisfies :class:`controller.interface.TrackingController` (Nav2's controller plugins):
``step(state, reference)`` -> wheel torques ``[T1 (right), T2 (left)]`` [N m], ``reset()``,
``set_gains()``, explicit inspectable state.  They are registered in :mod:`controller.registry`
(:data:`CONTROLLERS`: id -> class; :func:`controller.registry.register` adds another) and
:func:`make_controller` creates one by id.  The arithmetic is the compiled law's ``control_step``
(:mod:`controller.kernel_abi` gives the layout of its arrays), which the simulator's batch loop inlines.

Laws (see docs/controllers.md for the full derivation):

* heading loop, backstepping (eq. 11): ``z1 = theta - theta_c``, ``alpha1 = -a1 z1 + theta_c'``,
  ``z2 = theta' - alpha1``, ``u1 = (-z1 - a2 z2 + alpha1') / b1``;
* position loop, hierarchical sliding mode (eqs. 18-25): ``S1 = c1 e1 + e2``, ``s2 = c2 e3 + e4``,
  ``S2 = lambda1 S1 + beta1 s2``, ``u2 = -[lambda1 (f1 + c1 e2 - x_r'') + beta1 (f2 + c2 e4 - y_r'')
  + k2 S2 + eta2 sat(S2)] / (lambda1 g1 + beta1 g2)``;
* ABHSMC: f1, f2 replaced by RBF estimates (eqs. 31-32) adapted by eq. 43, with projection;
* RBFN-SOSMC (**reconstruction**): super-twisting reaching laws on S2 and z2.

``variant="literal"``: the paper as written (world-frame errors, theta_c = theta_r).
``variant="corrected"``: errors expressed in the frame rotated with the reference heading
(the denominator becomes ``b2 (lambda1 cos(theta - theta_r) + beta1 sin(theta - theta_r))``,
non-zero at every reference heading) and a cross-track heading reference
``theta_c = theta_r - sgn(v_r) (2 steer_max / pi) atan(k_lat e_lat)``, and a heading-first gate: for a
large heading error (small or negative denominator, or |z1| beyond 30..60 deg, e.g. after a reference-
heading step) u2 blends into a speed brake so the robot turns before the position loop acts again.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from common.hints import did_you_mean
from controller import _kernels as law
from controller import kernel_abi as K
from controller import registry
from controller.errors import GainError
from controller.gains import (
    ABHSMCGains,
    BHSMCGains,
    RBFNSOSMCGains,
    check_sampled,
    gains_from_dict,
)
from controller.model import NominalModel
from controller.registry import CONTROLLERS, PAPER_CONTROLLER_IDS

VARIANTS = ("corrected", "literal")


def _check_variant(variant: str) -> str:
    if variant not in VARIANTS:
        raise GainError(f"unknown variant {variant!r}{did_you_mean(variant, VARIANTS)}; choose 'corrected' or 'literal'")
    return variant


def _as_reference(reference) -> np.ndarray:
    if isinstance(reference, tuple | list) and len(reference) == 3:
        ref = np.concatenate([np.asarray(r, dtype=float).reshape(3) for r in reference])
    else:
        ref = np.asarray(reference, dtype=float).reshape(-1)
    if ref.shape != (9,):
        raise ValueError("reference must be (q_r, dq_r, ddq_r), each of 3 values, or a (9,) array")
    return ref


class Controller:
    """Base class of the tracking controllers (one robot).

    Parameters
    ----------
    gains : gain object, dict or None
        Validated gains (Table 2 defaults if None).
    variant : {"corrected", "literal"}
        Corrected law (well-defined at every heading, removes cross-track error) or the paper's.
    robot_params : NominalModel, object with ``nominal_model()`` or None
        Nominal robot the controller is designed for: its input gains b1, b2 (paper eq. 2); e.g.
        ``sim.dynamics.RobotParams``; None = the paper's Table 1.
    control_dt_s : float
        Default control period [s] used by :meth:`step` when ``dt_s`` is not given (integrates
        the adaptation laws and the super-twisting integrators).
    torque_limit_nm : float or None
        Known per-wheel actuator limit [N m].  If given, the output is allocated with heading
        priority (``|u1| + |u2| <= 2 T_max``: the steering input u1 is kept, u2 gets what remains)
        and the super-twisting integrators are frozen while clipped.  None (default) = the
        paper's law, unlimited.  The batch engine sets it for the corrected variant in realistic
        mode.
    """

    controller_id = ""
    _kind = -1
    _gains_cls: type = BHSMCGains

    def __init__(self, gains=None, variant: str = "corrected", robot_params: object | None = None,
                 control_dt_s: float = 0.01, torque_limit_nm: float | None = None):
        self.variant = _check_variant(variant)
        self.model = NominalModel.of(robot_params)
        if not (control_dt_s > 0 and np.isfinite(control_dt_s)):
            raise ValueError(f"control_dt_s must be > 0, got {control_dt_s}")
        self.control_dt_s = float(control_dt_s)
        if torque_limit_nm is not None and not torque_limit_nm > 0:
            raise ValueError(f"torque_limit_nm must be > 0 or None, got {torque_limit_nm}")
        self.torque_limit_nm = None if torque_limit_nm is None else float(torque_limit_nm)
        self._gains = self._checked(self._coerce(gains))
        self._G = self._gain_vector(self._gains)
        self._h = np.zeros(2 * K.M_MAX)
        self._z = np.zeros(K.D_MAX)
        self._out = np.zeros(K.N_OUT)
        self._xm = np.zeros(5)
        self.reset()

    # -- gains ---------------------------------------------------------------------------------
    def _coerce(self, gains):
        if gains is None:
            return self._gains_cls()
        if isinstance(gains, dict):
            return gains_from_dict(self.controller_id, gains)
        if type(gains) is not self._gains_cls:
            raise GainError(f"controller {self.controller_id!r} needs {self._gains_cls.__name__}, got {type(gains).__name__}")
        return gains

    def _checked(self, gains):
        """``gains`` if they meet the sampled-data conditions at this controller's period and actuator
        limit (:func:`controller.gains.check_sampled`), else :class:`GainError` with the gain's range."""
        check_sampled(gains, self.control_dt_s, b1=self.model.b1, b2=self.model.b2,
                      torque_limit_nm=self.torque_limit_nm)
        return gains

    def _gain_vector(self, gains) -> np.ndarray:
        return K.gain_vector(self.controller_id, gains, self.variant, self.torque_limit_nm)

    @property
    def gains(self):
        """The frozen gain object."""
        return self._gains

    def set_gains(self, gains) -> None:
        """Replace the gains in place (e.g. live tuning); the adaptive state is kept.

        Invalid gains raise :class:`GainError` and leave the controller unchanged.  A different
        RBF size, other inputs or another ``adaptation`` (the weights then mean other quantities) resets
        the network.
        """
        new = self._checked(self._coerce(gains))
        old_m = int(self._G[K.G_N_NEURONS])
        old_inputs = self._G[K.G_INPUTS]
        old_adapt = self._G[K.G_ADAPT]
        self._gains = new
        self._G = self._gain_vector(new)
        if (int(self._G[K.G_N_NEURONS]) != old_m or self._G[K.G_INPUTS] != old_inputs
                or self._G[K.G_ADAPT] != old_adapt):
            self.reset()

    # -- state ---------------------------------------------------------------------------------
    def reset(self) -> None:
        """Reset the adaptive/integrator state to its initial value."""
        m = max(int(self._G[K.G_N_NEURONS]), 1)
        self._W = np.zeros((2, m))
        if isinstance(self._gains, ABHSMCGains | RBFNSOSMCGains):
            C, B = self._gains.initial_network(self.variant)
            self._C = np.zeros((K.D_MAX, m))
            self._C[: C.shape[1]] = C.T
            self._B = B.copy()
        else:
            self._C = np.zeros((K.D_MAX, m))
            self._B = np.ones(m)
        self._st = np.zeros(K.N_ST)
        self._out[:] = 0.0
        self._out[K.OUT_F1] = self._out[K.OUT_F2] = np.nan
        self._out[K.OUT_DV] = self._out[K.OUT_DW] = np.nan

    @property
    def state(self) -> dict[str, Any]:
        """Copy of the internal state: RBF weights (2, M), centres (M, D), widths (M,),
        super-twisting integrators (2,), the lumped adaptation's predicted ``[v, omega]`` and adapted
        ``b2 / b2n`` (zeros before the first step; unused by the other laws), last S2, z1, denominator."""
        d = int(self._G[K.G_N_INPUTS])
        return {
            "rbf_weights": self._W.copy(),
            "rbf_centres": self._C[:d].T.copy(),
            "rbf_widths": self._B.copy(),
            "st_integrators": self._st[K.ST_V_POS:K.ST_V_HEAD + 1].copy(),
            "predictor": self._st[K.ST_V_HAT:K.ST_W_HAT + 1].copy(),
            "b2_ratio": float(self._st[K.ST_B2_HAT]),
            "S2": float(self._out[K.OUT_S2]),
            "z1_rad": float(self._out[K.OUT_Z1]),
            "denominator": float(self._out[K.OUT_DEN]),
        }

    def estimates(self) -> np.ndarray:
        """Last estimates ``[f1_hat, f2_hat]`` [m/s^2] (NaN for BHSMC, which uses the model)."""
        return self._out[K.OUT_F1:K.OUT_F2 + 1].copy()

    def lumped_estimates(self) -> np.ndarray:
        """Last estimates ``[dv_hat [m/s^2], dw_hat [rad/s^2]]`` of the lumped unknowns of
        ``v' = b2n u2 + dv``, ``omega' = b1n u1 + dw`` (NaN unless ABHSMC with ``adaptation: lumped``)."""
        return self._out[K.OUT_DV:K.OUT_DW + 1].copy()

    # -- law -----------------------------------------------------------------------------------
    def step(self, state, reference, dt_s: float | None = None) -> np.ndarray:
        """One control period.

        Parameters
        ----------
        state : array (5,)
            Measured ``[x_m, y_m, theta_rad, v_m_s, omega_rad_s]``.
        reference : (q_r, dq_r, ddq_r) or array (9,)
            Reference pose, velocity and acceleration at this instant.
        dt_s : float, optional
            Control period [s]; default ``control_dt_s``.

        Returns
        -------
        ndarray (2,)
            Wheel torques ``[T1 (right), T2 (left)]`` [N m].
        """
        xm = self._xm
        xm[:] = np.asarray(state, dtype=float).reshape(5)
        ref = _as_reference(reference)
        dt = self.control_dt_s if dt_s is None else float(dt_s)
        if not (dt > 0 and np.isfinite(dt)):  # a negative period would run the adaptation laws backwards
            raise ValueError(f"dt_s must be a finite control period > 0 [s], got {dt_s!r}")
        model = self.model
        law.control_step(self._kind, K.VARIANT_OF[self.variant],
                       self._G, model.b1, model.b2, xm, ref, dt, self._W, self._C, self._B, self._st,
                       self._h, self._z, self._out)
        return self._out[:2].copy()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(variant={self.variant!r}, gains={self._gains!r})"


class BHSMC(Controller):
    """Backstepping hierarchical sliding-mode controller (paper §3, eqs. 11, 18-25)."""

    controller_id = "bhsmc"
    _kind = K.KIND_BHSMC
    _gains_cls = BHSMCGains


class ABHSMC(Controller):
    """Adaptive BHSMC: f1, f2 estimated by an RBF network (paper §4, eqs. 31-32, 43 + projection)."""

    controller_id = "abhsmc"
    _kind = K.KIND_ABHSMC
    _gains_cls = ABHSMCGains


class RBFNSOSMC(Controller):
    """RBF-network super-twisting SOSMC — our **reconstruction** of the paper's baseline [23].

    Same surfaces and estimator as ABHSMC; super-twisting reaching laws with Levant gains.
    """

    controller_id = "rbfn_sosmc"
    _kind = K.KIND_SOSMC
    _gains_cls = RBFNSOSMCGains


for _cls, _label in ((ABHSMC, "ABHSMC"), (BHSMC, "BHSMC"), (RBFNSOSMC, "RBFN-SOSMC (reconstruction)")):
    registry.register(_cls.controller_id, _cls._gains_cls, _cls, label=_label, replace=True)
#: kernel law (``KIND_*`` of :mod:`controller.kernel_abi`) of each controller id with a compiled law
KIND_OF = K.KIND_OF


def make_controller(controller_id: str, gains=None, variant: str = "corrected",
                    robot_params: object | None = None, control_dt_s: float = 0.01,
                    torque_limit_nm: float | None = None) -> Controller:
    """Create a controller by id from the registry :data:`CONTROLLERS` (``"bhsmc"``, ``"abhsmc"``,
    ``"rbfn_sosmc"`` and any added by :func:`controller.registry.register`); the result satisfies
    :class:`controller.interface.TrackingController`.

    See :class:`Controller` for the arguments (``torque_limit_nm``: optional heading-priority
    allocation within a known actuator limit).

    Raises
    ------
    GainError
        Unknown id (with a hint), unknown variant, or invalid gains.
    """
    factory = registry.entry(controller_id).factory
    return factory(gains, variant, robot_params, control_dt_s, torque_limit_nm)


__all__ = ["ABHSMC", "BHSMC", "CONTROLLERS", "KIND_OF", "PAPER_CONTROLLER_IDS", "RBFNSOSMC", "VARIANTS",
           "Controller", "make_controller"]
