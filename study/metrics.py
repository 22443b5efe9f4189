"""Tracking metrics of one closed-loop run (the columns of ``metrics.json``).

All functions are pure numpy functions of recorded arrays, so they can be tested on synthetic
signals with known answers.  Conventions (see ``docs/paper-reproduction.md``):

* position error ``e_p(t) = ||[x - x_r, y - y_r]||`` [m]; heading error
  ``e_theta = wrap(theta - theta_r)`` [rad] (the error convention of the wire messages, protocol/messages.py);
* settling time: the earliest recorded time after which ``e_p`` stays within
  ``max(2 % of e_p(0), 5 mm)`` up to the end of the run (a scenario's ``metrics.settling_fraction`` and
  ``metrics.settling_floor_m`` change the 2 % and the 5 mm); ``None`` if the last sample is outside;
* integrals over time use the trapezoidal rule on the recorded samples, except the control effort
  whose torques are zero-order held: ``sum_k (T1_k^2 + T2_k^2) * (t_{k+1} - t_k)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from common.angles import wrap_angle

SETTLING_FRACTION = 0.02
SETTLING_FLOOR_M = 0.005

#: the per-run metric keys, in the order the Markdown table shows them
METRIC_KEYS = (
    "settling_time_s",
    "iae_position_m_s",
    "rms_position_after_settling_m",
    "max_abs_error_x_m",
    "max_abs_error_y_m",
    "max_abs_error_theta_rad",
    "control_effort",
    "peak_torque_nm",
    "final_position_error_m",
    "diverged",
)

#: the keys :func:`run_metrics` adds when it is given the control-rate figures (``abhsmc run``, sweeps,
#: the Monte Carlo); the paper study keeps :data:`METRIC_KEYS` with the record-rate effort
RESEARCH_METRIC_KEYS = (
    "time_to_within_s",
    "within_m",
    "diverged_at_s",
    "torque_saturation_fraction",
    "peak_commanded_torque_nm",
    "peak_applied_torque_nm",
    "final_window_rms_m",
    "final_window_s",
    "torque_total_variation_nm_s",
)
#: default band [m] of ``time_to_within_s``
WITHIN_M = 0.01
#: default length [s] of the final window of ``final_window_rms_m``
FINAL_WINDOW_S = 10.0


def final_window_rms(t_s: np.ndarray, err: np.ndarray, window_s: float = FINAL_WINDOW_S) -> float:
    """RMS of ``err`` over the samples with ``t >= t_end - window_s`` (the whole run if it is shorter).

    The samples are equally spaced in the engine's records, so the plain mean of the squares is the
    time average. NaN if a sample in the window is not finite.
    """
    t = np.asarray(t_s, dtype=float)
    e = np.asarray(err, dtype=float)
    sel = t >= t[-1] - window_s - 1e-9 * max(1.0, abs(t[-1]))
    w = e[sel]
    return float(np.sqrt(np.mean(w * w))) if np.all(np.isfinite(w)) else math.nan


def torque_total_variation(t_s: np.ndarray, torque: np.ndarray) -> float:
    """Total variation of the wheel torques per second [N m/s]: ``sum_k (|T1_{k+1} - T1_k| + |T2_{k+1} - T2_k|)
    / (t_end - t_0)`` (the chattering figure: a smooth torque of amplitude A at frequency f gives about
    ``4 A f`` per wheel, a torque that flips sign every period of dt about ``2 A / dt``).

    Computed on the samples given: at the control rate (records every control period) it is the law's
    chattering; at a coarser recording it under-counts. NaN if a torque is not finite.
    """
    t = np.asarray(t_s, dtype=float)
    T = np.asarray(torque, dtype=float).reshape(-1, 2)
    span = t[-1] - t[0]
    if T.shape[0] < 2 or not span > 0 or not np.all(np.isfinite(T)):
        return math.nan
    return float(np.sum(np.abs(np.diff(T, axis=0))) / span)


def time_to_within_index(err: np.ndarray, within_m: float) -> int | None:
    """Index of the first sample after which ``err`` stays below ``within_m`` to the end (None if the last
    sample is not below it; non-finite samples count as outside)."""
    err = np.asarray(err, dtype=float)
    if err.size == 0:
        return None
    outside = ~(np.isfinite(err) & (err < within_m))
    if outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    return 0 if idx.size == 0 else int(idx[-1]) + 1


def tracking_errors(state: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World-frame errors ``e_x, e_y`` [m] and wrapped ``e_theta`` [rad].

    Parameters
    ----------
    state : (K, >=3) array
        ``[x, y, theta, ...]`` per sample.
    reference : (K, >=3) array
        ``[x_r, y_r, theta_r, ...]`` per sample.
    """
    state = np.asarray(state, dtype=float)
    reference = np.asarray(reference, dtype=float)
    ex = state[:, 0] - reference[:, 0]
    ey = state[:, 1] - reference[:, 1]
    eth = wrap_angle(state[:, 2] - reference[:, 2])
    return ex, ey, eth


def settling_index(err: np.ndarray, fraction: float = SETTLING_FRACTION,
                   floor_m: float = SETTLING_FLOOR_M) -> int | None:
    """Index of the first sample after which ``err`` stays within the settling band.

    The band is ``max(fraction * err[0], floor_m)`` (defaults :data:`SETTLING_FRACTION`,
    :data:`SETTLING_FLOOR_M` [m]).  Non-finite samples count as outside.  Returns ``None`` when the final
    sample is outside the band (never settled).
    """
    err = np.asarray(err, dtype=float)
    if err.size == 0:
        return None
    e0 = err[0] if np.isfinite(err[0]) else np.inf
    band = max(fraction * e0, floor_m)
    outside = ~(np.isfinite(err) & (err <= band))
    if outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    return 0 if idx.size == 0 else int(idx[-1]) + 1


def _f(x: float) -> float | None:
    """A JSON-safe float: ``None`` for NaN/inf."""
    x = float(x)
    return x if math.isfinite(x) else None


def run_metrics(
    t_s: np.ndarray,
    state: np.ndarray,
    reference: np.ndarray,
    torque: np.ndarray,
    diverged: bool = False,
    control: dict[str, Any] | None = None,
    within_m: float = WITHIN_M,
    diverged_at_s: float | None = None,
    settling_fraction: float = SETTLING_FRACTION,
    settling_floor_m: float = SETTLING_FLOOR_M,
    final_window_s: float = FINAL_WINDOW_S,
) -> dict[str, Any]:
    """Metrics of one run, as a JSON-ready dict (keys :data:`METRIC_KEYS`).

    Parameters
    ----------
    t_s : (K,) array
        Sample times [s], increasing.
    state : (K, 5) array
        ``[x, y, theta, v, omega]``.
    reference : (K, >=3) array
        ``[x_r, y_r, theta_r, ...]``.
    torque : (K, 2) array
        Wheel torques ``[T1, T2]`` [N m] applied from each sample to the next (zero-order hold).
    diverged : bool
        The engine's divergence flag.  A diverged run gets ``None`` for every tracking metric (numbers
        over the part before the blow-up would be misleading) and ``diverged = True``.
    control : dict, optional
        The engine's control-rate figures (:attr:`sim.engine.SimResult.control`).  Given, ``control_effort``
        is theirs (independent of the recording interval) and the keys :data:`RESEARCH_METRIC_KEYS` are
        added: ``time_to_within_s`` (first time after which the position error stays below ``within_m``
        [m]), ``within_m``, ``diverged_at_s``, the fraction of control periods in torque saturation, the
        peak commanded and applied torques [N m], ``final_window_rms_m`` (:func:`final_window_rms` of the
        position error over the last ``final_window_s``, also reported) and ``torque_total_variation_nm_s``
        (:func:`torque_total_variation` of the recorded commanded torques).
    within_m : float
        Band [m] of ``time_to_within_s``.
    diverged_at_s : float or None
        The engine's time of divergence (reported as it is).
    settling_fraction, settling_floor_m : float
        The settling band ``max(settling_fraction * e_p(0), settling_floor_m)`` [m] of ``settling_time_s``
        and of the after-settling metrics (:func:`settling_index`).
    final_window_s : float
        Length [s] of the final window of ``final_window_rms_m``.
    """
    t = np.asarray(t_s, dtype=float)
    torque = np.asarray(torque, dtype=float)
    ex, ey, eth = tracking_errors(state, reference)
    ep = np.hypot(ex, ey)
    finite = bool(np.all(np.isfinite(ep)) and np.all(np.isfinite(eth)) and np.all(np.isfinite(torque)))
    diverged = bool(diverged) or not finite
    out: dict[str, Any] = dict.fromkeys(METRIC_KEYS)
    out["diverged"] = diverged
    if control is not None:
        out.update(dict.fromkeys(RESEARCH_METRIC_KEYS))
        out["within_m"] = float(within_m)
        out["final_window_s"] = float(final_window_s)
        out["diverged_at_s"] = diverged_at_s if diverged else None
        if diverged and diverged_at_s is None and t.size:
            bad = np.flatnonzero(~(np.isfinite(ep) & np.isfinite(eth)))
            out["diverged_at_s"] = _f(t[max(int(bad[0]) - 1, 0)]) if bad.size else None
    if diverged or t.size < 2:
        return out
    k = settling_index(ep, settling_fraction, settling_floor_m)
    if k is not None:
        out["settling_time_s"] = _f(t[k] - t[0])
        out["rms_position_after_settling_m"] = _f(np.sqrt(np.mean(ep[k:] ** 2)))
        out["max_abs_error_x_m"] = _f(np.max(np.abs(ex[k:])))
        out["max_abs_error_y_m"] = _f(np.max(np.abs(ey[k:])))
        out["max_abs_error_theta_rad"] = _f(np.max(np.abs(eth[k:])))
    out["iae_position_m_s"] = _f(np.trapezoid(ep, t))
    dt = np.diff(t)
    out["control_effort"] = _f(np.sum((torque[:-1, 0] ** 2 + torque[:-1, 1] ** 2) * dt))
    out["peak_torque_nm"] = _f(np.max(np.abs(torque)))
    out["final_position_error_m"] = _f(ep[-1])
    if control is not None:
        kw = time_to_within_index(ep, within_m)
        out["time_to_within_s"] = None if kw is None else _f(t[kw] - t[0])
        for key in ("torque_saturation_fraction", "peak_commanded_torque_nm", "peak_applied_torque_nm"):
            v = control.get(key)
            out[key] = None if v is None else _f(v)
        if control.get("control_effort") is not None:
            out["control_effort"] = _f(control["control_effort"])
        out["final_window_rms_m"] = _f(final_window_rms(t, ep, final_window_s))
        out["torque_total_variation_nm_s"] = _f(torque_total_variation(t, torque))
    return out


def percentiles(values: list[float | None], qs: tuple[float, ...] = (50.0, 90.0, 99.0)) -> dict[str, Any]:
    """Percentiles of the finite entries of ``values`` (``None``/NaN skipped), keyed ``p50`` etc.

    Also returns ``n`` (how many finite values entered).  Empty input gives ``None`` percentiles.
    """
    arr = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    out: dict[str, Any] = {"n": int(arr.size)}
    for q in qs:
        out[f"p{q:g}"] = float(np.percentile(arr, q)) if arr.size else None
    return out
