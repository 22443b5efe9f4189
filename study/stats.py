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


#: metrics compared pairwise in the Monte Carlo (record key, label, format)
PAIRED_METRICS: tuple[tuple[str, str, str], ...] = (
    ("success", "success", "{:+.3f}"),
    ("final_window_max_error_m", "final-window err [m]", "{:+.2e}"),
    ("iae_position_m_s", "IAE [m·s]", "{:+.3f}"),
    ("settling_time_s", "settling [s]", "{:+.2f}"),
)


def monte_carlo_paired(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Paired differences A − B between every two controllers of a Monte Carlo, per reference.

    Runs are paired by their ``sample`` (the same draw of mass, disturbance, offsets and noise); for each
    metric of :data:`PAIRED_METRICS` the result is :func:`paired_difference` over the samples where both
    define it (``success`` as 0/1, so its mean is the difference of the success rates on the same draws).
    Keys ``"A − B"`` (``"reference/A − B"`` with several references).
    """
    refs = list(dict.fromkeys(r.get("trajectory", "") for r in records))
    names = list(dict.fromkeys(r["controller"] for r in records))
    out: dict[str, Any] = {}
    for ref in refs:
        by = {c: {r["sample"]: r for r in records if r["controller"] == c and r.get("trajectory", "") == ref}
              for c in names}
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                common = sorted(set(by[a]) & set(by[b]))
                if not common:
                    continue
                entry: dict[str, Any] = {"pairs": len(common)}
                for key, _, _ in PAIRED_METRICS:
                    def val(r, key=key):
                        v = r.get(key)
                        return None if v is None else float(v)
                    entry[key] = paired_difference([val(by[a][s]) for s in common], [val(by[b][s]) for s in common])
                out[f"{a} − {b}" if len(refs) == 1 else f"{ref}/{a} − {b}"] = entry
    return out


def paired_table(paired: dict[str, Any]) -> str:
    """The paired differences as a Markdown table (mean [95 % interval], pairs that define the metric)."""
    from study.tables import markdown_table

    header = ["pair (same draws)", "pairs"] + [f"Δ {label}" for _, label, _ in PAIRED_METRICS]
    rows = [[name, str(e["pairs"])] + [fmt_ci(e[key], spec, total=e["pairs"]) for key, _, spec in PAIRED_METRICS]
            for name, e in paired.items()]
    return markdown_table(rows, header)
