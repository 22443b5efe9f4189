"""Means with 95 % confidence intervals over seeds, and paired differences between controllers.

The interval of a mean over n independent seeds is Student's: ``mean ± t(0.975, n − 1) s / √n`` with
``s`` the sample standard deviation (n = 1: no interval).  A paired difference A − B is formed per seed
(both controllers faced the same draw: disturbance, noise, sample) and then averaged the same way, so the
variation that both share cancels.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

#: two-sided confidence level of the intervals
LEVEL = 0.95


def t_quantile(df: int, level: float = LEVEL) -> float:
    """The ``(1 + level)/2`` quantile of Student's t with ``df`` degrees of freedom."""
    from scipy.stats import t

    return float(t.ppf(0.5 + level / 2.0, df))


def mean_ci(values: Sequence[float | None]) -> dict[str, Any]:
    """``{"n", "mean", "lo", "hi", "std"}`` of the values that are not None (None/NaN are skipped and
    counted in ``n_missing``); ``lo``/``hi`` are None for fewer than 2 values, everything for none."""
    vals = [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    n = len(vals)
    out: dict[str, Any] = {"n": n, "n_missing": len(values) - n, "mean": None, "lo": None, "hi": None, "std": None}
    if n == 0:
        return out
    mean = math.fsum(vals) / n
    out["mean"] = mean
    if n >= 2:
        std = math.sqrt(math.fsum((v - mean) ** 2 for v in vals) / (n - 1))
        half = t_quantile(n - 1) * std / math.sqrt(n)
        out.update(std=std, lo=mean - half, hi=mean + half)
    return out


def paired_difference(a: Sequence[float | None], b: Sequence[float | None]) -> dict[str, Any]:
    """:func:`mean_ci` of ``a[i] − b[i]`` over the pairs where both are defined."""
    if len(a) != len(b):
        raise ValueError(f"paired samples need equal lengths, got {len(a)} and {len(b)}")
    diffs = [None if (x is None or y is None) else float(x) - float(y) for x, y in zip(a, b, strict=True)]
    return mean_ci(diffs)


def fmt_ci(s: dict[str, Any], spec: str = "{:.2f}", total: int | None = None) -> str:
    """``mean [lo, hi]`` (``mean`` alone without an interval; ``—`` without values); with ``total``, a
    ``(k/total)`` suffix when only k of the seeds have a value."""
    if s["mean"] is None:
        text = "—"
    elif s["lo"] is None:
        text = spec.format(s["mean"])
    else:
        text = f"{spec.format(s['mean'])} [{spec.format(s['lo'])}, {spec.format(s['hi'])}]"
    if total is not None and s["n"] != total:
        text += f" ({s['n']}/{total})"
    return text
