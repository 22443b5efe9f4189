"""Per-key token buckets: the per-robot and per-token ingest rate limits shared by the HTTP and Firebase
ingest."""

from __future__ import annotations

import threading
import time


class TokenBucket:
    """Per-key token buckets (``rate_hz`` tokens/s, ``burst`` capacity); thread-safe.

    ``rate_hz <= 0`` turns the limit off. Memory stays bounded by the keys seen in the last
    ``burst / rate_hz`` seconds: a bucket that has refilled is the same as no bucket, so such entries are
    dropped whenever the table has doubled since the last sweep (a client cycling through fresh robot
    ids cannot grow it without bound).
    """

    #: the table is swept once it holds this many keys (and then at twice what the sweep left)
    MIN_SWEEP_AT = 1024

    def __init__(self, rate_hz: float, burst: int):
        self.rate = float(rate_hz)
        self.burst = float(burst)
        self._state: dict[str, tuple[float, float]] = {}
        self._sweep_at = self.MIN_SWEEP_AT
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._state)

    def _sweep(self, now: float) -> None:
        full = [k for k, (tokens, t) in self._state.items() if tokens + (now - t) * self.rate >= self.burst]
        for k in full:
            del self._state[k]
        self._sweep_at = max(self.MIN_SWEEP_AT, 2 * len(self._state))

    def take(self, key: str, n: int = 1) -> float:
        """Take ``n`` tokens; returns 0, or the seconds to wait if not enough (nothing taken then)."""
        if self.rate <= 0:
            return 0.0
        now = time.monotonic()
        with self._lock:
            tokens, t = self._state.get(key, (self.burst, now))
            tokens = min(self.burst, tokens + (now - t) * self.rate)
            if n > self.burst:
                return n / self.rate
            if tokens < n:
                self._state[key] = (tokens, now)
                return (n - tokens) / self.rate
            self._state[key] = (tokens - n, now)
            if len(self._state) >= self._sweep_at:
                self._sweep(now)
            return 0.0

    def wait(self, key: str, n: int = 1) -> float:
        """Seconds until ``n`` tokens are there for ``key`` (0 now); takes nothing."""
        if self.rate <= 0:
            return 0.0
        now = time.monotonic()
        with self._lock:
            tokens, t = self._state.get(key, (self.burst, now))
        tokens = min(self.burst, tokens + (now - t) * self.rate)
        return 0.0 if tokens >= n else (n - tokens) / self.rate

    def refund(self, key: str, n: int) -> None:
        """Give back ``n`` tokens taken by :meth:`take` (another limit refused the request)."""
        if self.rate <= 0:
            return
        with self._lock:
            state = self._state.get(key)
            if state is not None:
                self._state[key] = (min(self.burst, state[0] + n), state[1])
