"""The one non-finite-to-JSON policy of the product: a NaN or an infinity becomes JSON ``null``.

JSON has no NaN and no infinity. Every writer of the product (the robot's wire messages, the
navigator's fault events, the navigation results, the exported recordings) says "no number here" the
same way, ``null``, as the wire models do (pydantic ``ser_json_inf_nan="null"``). Readers treat a
``null`` where a number is expected as "not available".
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def finite_or_none(value: Any) -> float | None:
    """``float(value)`` if it is finite, else None (NaN, +inf, -inf)."""
    f = float(value)
    return f if math.isfinite(f) else None


def json_safe(value: Any) -> Any:
    """A copy of ``value`` that :func:`json.dumps` writes as strict JSON.

    Dicts (keys become strings), lists, tuples and numpy arrays are copied element by element; numpy
    scalars become Python scalars; a non-finite float becomes None. Any other value is returned as it is.

    Examples
    --------
    >>> json_safe({"a": np.array([1.0, np.nan]), "b": (np.int64(2), float("inf")), "c": "x"})
    {'a': [1.0, None], 'b': [2, None], 'c': 'x'}
    """
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_safe_floats(values: Any) -> list[float | None]:
    """Every element of a flat array as a float, non-finite ones as None."""
    return [finite_or_none(v) for v in np.asarray(values, dtype=float).ravel().tolist()]


__all__ = ["finite_or_none", "json_safe", "json_safe_floats"]
