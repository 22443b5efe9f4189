"""The navigator's numeric envelope: the checks that put it into ``fault`` and the brake law it uses there.

Every control period the navigator checks the state it receives, the reference it samples and the torques
its controller returns (:func:`check_state`, :func:`check_reference`, :func:`check_torque`); the first
one outside the envelope (a non-finite component, a speed, yaw rate or torque beyond a ``fault_*`` field
of :class:`nav.config.NavigatorConfig`, a position off the map) is a :class:`Fault`. Its ``detail`` is
JSON-safe: the offending values by name, non-finite ones as ``None`` (JSON ``null``, the product's one
policy: :mod:`common.jsonsafe`), and the limit they broke. In ``fault`` the wheel torques come from
:class:`Brake`. Pure numpy, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from common.jsonsafe import json_safe_floats
from nav.config import NavigatorConfig
from sim.dynamics import RobotParams, wheel_torques

#: names of the state components ``[x_m, y_m, theta_rad, v_mps, omega_radps]`` in fault events
STATE_NAMES = ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps")
#: names of the reference components ``q_r, dq_r, ddq_r`` in fault events
REFERENCE_NAMES = ("x_r_m", "y_r_m", "theta_r_rad", "dx_r_mps", "dy_r_mps", "omega_r_radps",
                   "ddx_r_mps2", "ddy_r_mps2", "domega_r_radps2")
#: names of the torque components in fault events
TORQUE_NAMES = ("torque_right_nm", "torque_left_nm")


def _named(names, values) -> dict[str, float | None]:
    return dict(zip(names, json_safe_floats(values), strict=True))


class Fault(Exception):
    """A numeric failure the navigator cannot steer through: ``reason`` (a short identifier such as
    ``torque_non_finite``) and ``detail`` (JSON-safe: offending values, the limit they broke)."""

    def __init__(self, reason: str, message: str, **detail):
        super().__init__(message)
        self.reason = reason
        self.detail = {"message": message, **detail}


def _all_finite(values: list[float]) -> bool:
    return all(math.isfinite(v) for v in values)


def check_state(cfg: NavigatorConfig, x, bounds=None, what: str = "state", speeds: bool = True) -> Fault | None:
    """The fault of a state ``[x_m, y_m, theta_rad, v_mps, omega_radps]``, or None if it is inside the
    envelope: every component finite, ``|v| <= fault_max_speed_mps``, ``|ω| <= fault_max_yaw_rate_radps``
    (unless ``speeds`` is False) and the position within ``fault_map_margin_m`` of ``bounds``
    ``(x_min, y_min, x_max, y_max)`` [m]; ``what`` prefixes the reason (``<what>_non_finite``,
    ``<what>_out_of_envelope``). The offending values are built only for a fault (this runs every
    control period)."""
    xs = np.asarray(x, dtype=float).reshape(-1).tolist()
    if len(xs) != 5:
        return Fault(f"{what}_non_finite", f"{what} must have the 5 components {', '.join(STATE_NAMES)}, got "
                     f"{len(xs)}", quantity=what, values={what: json_safe_floats(xs)})
    if not _all_finite(xs):
        values = _named(STATE_NAMES, xs)
        bad = [n for n, v in values.items() if v is None]
        return Fault(f"{what}_non_finite", f"{what} has non-finite components {', '.join(bad)}",
                     quantity=what, values=values)
    px, py, _, v, w = xs
    if speeds and abs(v) > cfg.fault_max_speed_mps:
        return Fault(f"{what}_out_of_envelope", f"{what} speed |v| = {abs(v):.3g} m/s exceeds "
                     f"fault_max_speed_mps = {cfg.fault_max_speed_mps:g}", quantity=what,
                     values=_named(STATE_NAMES, xs), limit={"fault_max_speed_mps": cfg.fault_max_speed_mps})
    if speeds and abs(w) > cfg.fault_max_yaw_rate_radps:
        return Fault(f"{what}_out_of_envelope", f"{what} yaw rate |ω| = {abs(w):.3g} rad/s exceeds "
                     f"fault_max_yaw_rate_radps = {cfg.fault_max_yaw_rate_radps:g}", quantity=what,
                     values=_named(STATE_NAMES, xs),
                     limit={"fault_max_yaw_rate_radps": cfg.fault_max_yaw_rate_radps})
    if bounds is not None:
        m = cfg.fault_map_margin_m
        x0, y0, x1, y1 = bounds
        if not (x0 - m <= px <= x1 + m and y0 - m <= py <= y1 + m):
            return Fault(f"{what}_out_of_envelope", f"{what} position ({px:.3g}, {py:.3g}) m is more than "
                         f"fault_map_margin_m = {m:g} outside the map [{x0:g}, {x1:g}] x [{y0:g}, {y1:g}] m",
                         quantity=what, values=_named(STATE_NAMES, xs), limit={"fault_map_margin_m": m})
    return None


def check_reference(cfg: NavigatorConfig, ref, bounds=None) -> Fault | None:
    """The fault of a reference ``(q_r, dq_r, ddq_r)``, or None: every component finite, the reference
    speed ``|(dx_r, dy_r)|`` and yaw rate within the envelope, the position within
    ``fault_map_margin_m`` of the map ``bounds``."""
    flat = [v for r in ref for v in np.asarray(r, dtype=float).reshape(-1).tolist()]
    if len(flat) != 9 or not _all_finite(flat):
        values = _named(REFERENCE_NAMES, flat) if len(flat) == 9 else {"reference": json_safe_floats(flat)}
        bad = [n for n, v in values.items() if v is None or isinstance(v, list)]
        return Fault("reference_non_finite", f"reference has non-finite components {', '.join(bad)}",
                     quantity="reference", values=values)
    qx, qy, _, dx, dy, dth = flat[:6]
    speed = math.hypot(dx, dy)
    if speed > cfg.fault_max_speed_mps or abs(dth) > cfg.fault_max_yaw_rate_radps:
        return Fault("reference_out_of_envelope", f"reference speed {speed:.3g} m/s / yaw rate {abs(dth):.3g} "
                     f"rad/s exceeds fault_max_speed_mps = {cfg.fault_max_speed_mps:g} / fault_max_yaw_rate_radps "
                     f"= {cfg.fault_max_yaw_rate_radps:g}", quantity="reference",
                     values=_named(REFERENCE_NAMES, flat),
                     limit={"fault_max_speed_mps": cfg.fault_max_speed_mps,
                            "fault_max_yaw_rate_radps": cfg.fault_max_yaw_rate_radps})
    if bounds is not None:
        m = cfg.fault_map_margin_m
        x0, y0, x1, y1 = bounds
        if not (x0 - m <= qx <= x1 + m and y0 - m <= qy <= y1 + m):
            return Fault("reference_out_of_envelope", f"reference position ({qx:.3g}, {qy:.3g}) m is more "
                         f"than fault_map_margin_m = {m:g} outside the map", quantity="reference",
                         values=_named(REFERENCE_NAMES, flat), limit={"fault_map_margin_m": m})
    return None


def check_torque(cfg: NavigatorConfig, torque) -> Fault | None:
    """The fault of commanded wheel torques ``[T1, T2]`` [N m], or None: both finite and within
    ``fault_max_torque_nm``."""
    ts = np.asarray(torque, dtype=float).reshape(-1).tolist()
    if len(ts) != 2 or not _all_finite(ts):
        values = _named(TORQUE_NAMES, ts) if len(ts) == 2 else {"torque": json_safe_floats(ts)}
        return Fault("torque_non_finite", f"controller returned non-finite torques {ts}", quantity="torque",
                     values=values)
    peak = max(abs(ts[0]), abs(ts[1]))
    if peak > cfg.fault_max_torque_nm:
        return Fault("torque_out_of_envelope", f"controller asked for {peak:.3g} N m, beyond "
                     f"fault_max_torque_nm = {cfg.fault_max_torque_nm:g}", quantity="torque",
                     values=_named(TORQUE_NAMES, ts), limit={"fault_max_torque_nm": cfg.fault_max_torque_nm})
    return None


class Brake:
    """The brake law of the ``fault`` state: wheel torques that drive the speeds to rest,
    ``v' = -rate v`` and ``ω' = -rate ω``, inverted through the plant's input gains (paper eq. 2:
    ``v' = b2 (T1 + T2)``, ``ω' = b1 (T1 - T2)``) and scaled down together so that neither wheel exceeds
    ``torque_limit_nm`` (the direction of the braking is kept).

    Parameters
    ----------
    b1_radps2_per_nm, b2_mps2_per_nm : float
        Input gains of the nominal model [rad/(s² N m)], [m/(s² N m)].
    torque_limit_nm : float
        Per-wheel actuator limit [N m].
    rate_per_s : float
        Decay rate of v and ω [1/s].
    """

    def __init__(self, b1_radps2_per_nm: float, b2_mps2_per_nm: float, torque_limit_nm: float, rate_per_s: float):
        for name, v in (("b1_radps2_per_nm", b1_radps2_per_nm), ("b2_mps2_per_nm", b2_mps2_per_nm),
                        ("torque_limit_nm", torque_limit_nm), ("rate_per_s", rate_per_s)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"Brake {name} must be a finite number > 0, got {v!r}")
        self.b1 = float(b1_radps2_per_nm)
        self.b2 = float(b2_mps2_per_nm)
        self.torque_limit_nm = float(torque_limit_nm)
        self.rate_per_s = float(rate_per_s)

    @classmethod
    def for_robot(cls, params: RobotParams, rate_per_s: float) -> Brake:
        """The brake of robot ``params`` (its nominal input gains and its ``torque_limit_nm``)."""
        return cls(params.b1, params.b2, params.torque_limit_nm, rate_per_s)

    def __call__(self, x) -> np.ndarray:
        """Torques ``[T1 right, T2 left]`` [N m] for the state ``x`` (zero if its speeds are not finite)."""
        v, w = float(x[3]), float(x[4])
        if not (math.isfinite(v) and math.isfinite(w)):
            return np.zeros(2)
        u2 = -self.rate_per_s * v / self.b2   # T1 + T2
        u1 = -self.rate_per_s * w / self.b1   # T1 - T2
        t = wheel_torques(u1, u2)
        peak = float(np.max(np.abs(t)))
        if peak > self.torque_limit_nm:
            t *= self.torque_limit_nm / peak
        return t



__all__ = ["REFERENCE_NAMES", "STATE_NAMES", "TORQUE_NAMES", "Brake", "Fault", "check_reference",
           "check_state", "check_torque"]
