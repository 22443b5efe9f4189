"""The per-key token buckets: the rate and burst they enforce, and bounded memory under fresh keys."""

from __future__ import annotations

import pytest

import backend.core.ratelimit as R


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def clock(monkeypatch):
    c = Clock()
    monkeypatch.setattr(R.time, "monotonic", c)
    return c


def test_burst_then_rate(clock):
    b = R.TokenBucket(rate_hz=10.0, burst=5)
    assert [b.take("r1") for _ in range(5)] == [0.0] * 5
    assert b.take("r1") == pytest.approx(0.1)  # one token short: 1 / 10 Hz
    clock.t += 0.25  # 2.5 tokens back
    assert b.take("r1", 2) == 0.0 and b.take("r1") == pytest.approx(0.05)
    assert b.take("r2") == 0.0  # another key has its own bucket
    assert b.take("r3", 6) == pytest.approx(0.6)  # more than the burst can never pass


def test_refilled_buckets_are_dropped_so_fresh_keys_cannot_grow_the_table(clock):
    b = R.TokenBucket(rate_hz=100.0, burst=10)
    for i in range(20_000):
        b.take(f"robot{i}")
        clock.t += 0.001  # a bucket refills in 0.1 s: about 100 keys are not yet full at any time
    assert len(b) < 2 * R.TokenBucket.MIN_SWEEP_AT
    # a key still short of tokens is kept through a sweep (its debt is not forgiven)
    for _ in range(10):
        b.take("busy")
    for i in range(3 * R.TokenBucket.MIN_SWEEP_AT):
        b.take(f"other{i}")
    assert b.take("busy") > 0.0
