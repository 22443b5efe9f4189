"""The one non-finite-to-JSON policy (common.jsonsafe): NaN and infinities become JSON null."""

import json
import math

import numpy as np
import pytest

from common.jsonsafe import finite_or_none, json_safe, json_safe_floats


@pytest.mark.parametrize(("value", "expected"), [(1.5, 1.5), (np.float32(0.5), 0.5), (3, 3.0), (math.nan, None),
                                                 (math.inf, None), (-math.inf, None), (np.float64("nan"), None)])
def test_finite_or_none(value, expected):
    assert finite_or_none(value) == expected


def test_json_safe_copies_containers_and_numpy_values_into_strict_json():
    doc = {1: np.array([[1.0, np.inf], [np.nan, -2.0]]), "t": (np.int64(7), np.bool_(True), "s", None),
           "n": {"x": -math.inf, "y": [np.float32(0.25)]}}
    out = json_safe(doc)
    assert out == {"1": [[1.0, None], [None, -2.0]], "t": [7, True, "s", None], "n": {"x": None, "y": [0.25]}}
    assert type(out["t"][0]) is int and type(out["t"][1]) is bool
    # strict JSON (no NaN tokens) that reads back to the same value
    assert json.loads(json.dumps(out, allow_nan=False)) == out


def test_json_safe_floats_flattens_and_keeps_the_order():
    assert json_safe_floats(np.array([[1, 2], [np.nan, np.inf]])) == [1.0, 2.0, None, None]
    assert json_safe_floats([]) == []
