"""Min/max-preserving downsampling of time series for plotting.

A series of ``n`` points is reduced to at most ``max_points`` by splitting the time span into
``B = max_points // 2`` equal-width buckets and keeping, for every non-empty bucket, the point with the
smallest and the point with the largest value (in time order; one point if they coincide). Every local
extreme that is the extreme of its bucket — in particular any spike — survives, and the envelope of the
plot is exactly that of the full series at bucket resolution (the "min/max" decimation used by plotting
libraries for dense signals).
"""

from __future__ import annotations

import numpy as np


def minmax_downsample(t: np.ndarray, v: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Downsample ``(t, v)`` to at most ``max_points`` points keeping per-bucket min and max.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Times, non-decreasing [s].
    v : ndarray, shape (n,)
        Finite values (drop missing ones before calling).
    max_points : int
        Upper bound on the returned length (>= 2).

    Returns
    -------
    t_out, v_out : ndarray
        The kept points, in time order (a subsequence of the input).
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    n = t.size
    if max_points < 2:
        raise ValueError("max_points must be at least 2")
    if n <= max_points:
        return t, v
    n_buckets = max_points // 2
    t0, t1 = t[0], t[-1]
    span = t1 - t0
    if span <= 0:
        b = (np.arange(n) * n_buckets) // n  # all at one instant: equal-count buckets
    else:
        b = np.minimum(((t - t0) / span * n_buckets).astype(np.int64), n_buckets - 1)
    # sort by (bucket, value, index): first of each bucket = min, last = max
    order = np.lexsort((np.arange(n), v, b))
    bs = b[order]
    starts = np.flatnonzero(np.r_[True, bs[1:] != bs[:-1]])
    ends = np.r_[starts[1:], n] - 1
    keep = np.unique(np.concatenate([order[starts], order[ends]]))  # sorted indices = time order
    return t[keep], v[keep]


def row_stride_indices(n: int, max_points: int) -> np.ndarray:
    """Indices of at most ``max_points`` of ``n`` rows, evenly spread, the first and the last included.

    Unlike :func:`minmax_downsample`, which picks each series' own extremes, this picks whole rows: the
    same indices serve every field, so the i-th points of all series are one sample (a pose, its time).
    """
    if max_points < 2:
        raise ValueError("max_points must be at least 2")
    if n <= max_points:
        return np.arange(n)
    return np.unique(np.rint(np.linspace(0.0, n - 1.0, max_points)).astype(np.int64))
