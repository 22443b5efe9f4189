"""The nesting check run before a body is parsed: exact without a stop, and with one it tells exactly
whether the depth exceeds it (brackets inside strings never count)."""

from __future__ import annotations

import json
import random

from backend.core.strictjson import json_depth


def _nested(rng: random.Random, depth: int):
    if depth == 0:
        return rng.choice([1, "a[b{c", "}]", None, 2.5])
    inner = [_nested(rng, depth - 1) for _ in range(rng.randrange(1, 3))]
    return inner if rng.random() < 0.5 else {f"k{i}[": v for i, v in enumerate(inner)}


def test_depth_exact_and_against_a_stop():
    rng = random.Random(5)
    for _ in range(400):
        depth = rng.randrange(0, 12)
        text = json.dumps(_nested(rng, depth))
        assert json_depth(text) == depth, text
        for stop in range(0, 14):
            assert (json_depth(text, stop=stop) > stop) == (depth > stop), (text, stop)
    samples = json.dumps([{"t": i, "v": 0.2, "note": "[[[[{{{{"} for i in range(5)])
    assert json_depth(samples) == 2 and json_depth(samples, stop=32) <= 32
    assert json_depth("[" * 40 + "]" * 40, stop=32) > 32
