"""One websocket connection's outbox: the queues, byte budget and telemetry rate limit the hub fans
live messages into (see :mod:`backend.core.hub` for the design), used on the event loop only."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING

from protocol.live import Dropped, dumps

if TYPE_CHECKING:
    from backend.core.hub import Hub

log = logging.getLogger("abhsmc.hub")

#: a client whose never-droppable backlog exceeds this is disconnected
MAX_CONTROL_BACKLOG = 2000


def text_bytes(text: str) -> int:
    """Size of ``text`` on the wire [bytes] (UTF-8)."""
    return len(text) if text.isascii() else len(text.encode())


class Client:
    """One websocket connection's outbox and flow-control state (used on the event loop only).

    Every queued message counts its UTF-8 size in :attr:`queued_bytes`, which never exceeds
    ``settings.ws_queue_bytes`` (the message being sent is no longer counted: it is in the
    websocket's write buffer, at most one message plus the transport's high-water mark).
    """

    def __init__(self, hub: Hub, send_text: Callable, client_id: int):
        s = hub.settings
        self.hub = hub
        self.id = client_id
        self._send_text = send_text
        self.robots: set[str] = set()
        self.all_robots = False
        self.map_encoding = "list"
        #: ``[text, bytes, robot_id or None]``; the robot id marks a snapshot (replaceable while unsent)
        self.control: deque[list] = deque()
        self.latest: dict[tuple[str, str], tuple[str, int]] = {}
        self.telemetry: deque[str] = deque()
        self._telemetry_nb: deque[int] = deque()  # the size of each queued telemetry text [bytes]
        self.queue_len = int(s.ws_queue)
        self.max_bytes = int(getattr(s, "ws_queue_bytes", 4 * 1024 * 1024))
        self.queued_bytes = 0
        self.rate_hz = float(s.ws_telemetry_hz)
        self.overflow_s = float(s.ws_overflow_s)
        self.tokens: dict[str, float] = {}
        self.token_t: dict[str, float] = {}
        self.pending: dict[str, tuple[int, str, int]] = {}
        self.snapshot_n: dict[str, int] = {}
        self.pending_snapshots: dict[str, list] = {}
        self.wake = asyncio.Event()
        self.closed = False
        self.close_code = 1000
        self.close_reason: str | None = None
        self.done = asyncio.Event()
        self.holding: dict[str, list[tuple]] = {}
        self.dropped = 0
        self.coalesced = 0
        self.replaced_snapshots = 0
        self.sent_snapshots = 0
        self.sent = 0
        self.overflow_since: float | None = None
        self._notice_dropped = 0

    # ---------------------------------------------------------------- subscription
    def wants(self, robot_id: str) -> bool:
        return self.all_robots or robot_id in self.robots

    # ---------------------------------------------------------------- byte budget
    def _make_room(self, nbytes: int) -> bool:
        """Drop the oldest queued telemetry until ``nbytes`` more fit the byte budget; False if they cannot."""
        while self.queued_bytes + nbytes > self.max_bytes and self.telemetry:
            self.telemetry.popleft()
            self.queued_bytes -= self._telemetry_nb.popleft()
            self.dropped += 1
        return self.queued_bytes + nbytes <= self.max_bytes

    def _too_slow(self, nbytes: int) -> None:
        self.disconnect(1013, f"client too slow: {self.queued_bytes + nbytes} bytes pending, over the limit "
                              f"of {self.max_bytes} bytes (ABHSMC_WS_QUEUE_BYTES); read faster or reconnect")

    # ---------------------------------------------------------------- enqueue (loop thread)
    def hold(self, robot_id: str) -> None:
        """Hold live messages of ``robot_id`` until :meth:`release` (while its snapshot is built)."""
        self.holding.setdefault(robot_id, [])

    def release(self, robot_id: str, snapshot_text: str, snapshot_n: int,
                catch_up: list[tuple[int, str]] = ()) -> None:
        """Queue the snapshot (replacing an unsent older one of the same robot), then ``catch_up`` (the
        ``(n, text)`` samples newer than a shared snapshot), then the held live messages newer than both.

        A snapshot larger than the whole byte budget is not queued: the client gets an ``error``
        message saying so, and the live messages of the robot flow on.
        """
        held = self.holding.pop(robot_id, [])
        nb = text_bytes(snapshot_text)
        old = self.pending_snapshots.pop(robot_id, None)
        if old is not None:  # a new subscribe's snapshot replaces the one not sent yet
            with contextlib.suppress(ValueError):
                self.control.remove(old)
                self.queued_bytes -= old[1]
            self.replaced_snapshots += 1
        if nb > self.max_bytes:
            from protocol.live import Error

            self.offer_control(dumps(Error(message=(
                f"subscribe: the snapshot of robot {robot_id!r} is {nb} bytes, more than this connection's "
                f"queue limit of {self.max_bytes} bytes (ABHSMC_WS_QUEUE_BYTES); subscribe with a shorter "
                "snapshot_s"))))
        else:
            self.snapshot_n[robot_id] = snapshot_n
            item = [snapshot_text, nb, robot_id]
            if self._offer_control_item(item):
                self.pending_snapshots[robot_id] = item
        now = time.monotonic()
        last = snapshot_n
        for n, text in catch_up:
            if n > last:
                self.offer_telemetry(robot_id, n, text, now)
                last = n
        # the catch-up was read from the ring, whose newest samples may still have their fan-out queued on
        # this loop: those arrive after this release and must not be offered a second time
        if last > self.snapshot_n.get(robot_id, -1):
            self.snapshot_n[robot_id] = last
        for kind, a, b in held:
            if kind == "t":
                if a > last:
                    self.offer_telemetry(robot_id, a, b, now)
            elif kind == "l":
                self.offer_latest(a, b)
            else:
                self.offer_control(b, robot_id)

    def offer_control(self, text: str, robot_id: str | None = None) -> None:
        if self.closed:
            return
        if robot_id is not None and robot_id in self.holding:
            self._hold(robot_id, ("c", None, text))
            return
        self._offer_control_item([text, text_bytes(text), None])

    def _offer_control_item(self, item: list) -> bool:
        if self.closed:
            return False
        if not self._make_room(item[1]):
            self._too_slow(item[1])
            return False
        self.control.append(item)
        self.queued_bytes += item[1]
        if len(self.control) > MAX_CONTROL_BACKLOG:
            self.disconnect(1013, "client too slow: status/event backlog exceeded")
            return False
        self.wake.set()
        return True

    def offer_latest(self, key: tuple[str, str], text: str) -> None:
        if self.closed:
            return
        if key[0] in self.holding:
            self._hold(key[0], ("l", key, text))
            return
        nb = text_bytes(text)
        old = self.latest.pop(key, None)
        if old is not None:
            self.coalesced += 1
            self.queued_bytes -= old[1]
        if not self._make_room(nb):
            self._too_slow(nb)
            return
        self.latest[key] = (text, nb)
        self.queued_bytes += nb
        self.wake.set()

    def _hold(self, robot_id: str, item: tuple) -> None:
        lst = self.holding[robot_id]
        lst.append(item)
        if len(lst) > MAX_CONTROL_BACKLOG:
            self.disconnect(1013, "client too slow: messages held during the snapshot exceeded the backlog")

    def offer_telemetry(self, robot_id: str, n: int, text: str, now: float, nbytes: int | None = None) -> None:
        if self.closed:
            return
        if robot_id in self.holding:
            self._hold(robot_id, ("t", n, text))
            return
        if n <= self.snapshot_n.get(robot_id, -1):
            return
        nb = text_bytes(text) if nbytes is None else nbytes
        if self.rate_hz > 0:
            tok = min(1.0, self.tokens.get(robot_id, 1.0) + (now - self.token_t.get(robot_id, now)) * self.rate_hz)
            self.token_t[robot_id] = now
            if tok < 1.0:
                self.tokens[robot_id] = tok
                if robot_id in self.pending:
                    self.coalesced += 1
                self.pending[robot_id] = (n, text, nb)
                self.hub.loop.call_later(1.0 / self.rate_hz, self._flush_pending, robot_id, n)
                return
            self.tokens[robot_id] = tok - 1.0
        self.pending.pop(robot_id, None)
        self._push_telemetry(text, now, nb)

    def _flush_pending(self, robot_id: str, n: int) -> None:
        p = self.pending.get(robot_id)
        if p is None or p[0] != n or self.closed:
            return  # superseded by a newer sample, or already sent
        del self.pending[robot_id]
        now = time.monotonic()
        tok = min(1.0, self.tokens.get(robot_id, 0.0) + (now - self.token_t.get(robot_id, now)) * self.rate_hz)
        self.tokens[robot_id] = max(0.0, tok - 1.0)
        self.token_t[robot_id] = now
        self._push_telemetry(p[1], now, p[2])

    def _push_telemetry(self, text: str, now: float, nbytes: int | None = None) -> None:
        nb = text_bytes(text) if nbytes is None else nbytes
        full = len(self.telemetry) >= self.queue_len or self.queued_bytes + nb > self.max_bytes
        if full:
            if len(self.telemetry) >= self.queue_len:
                self.telemetry.popleft()
                self.queued_bytes -= self._telemetry_nb.popleft()
                self.dropped += 1
            if not self._make_room(nb):  # the budget is held by snapshots/status: this sample is dropped
                self.dropped += 1
                nb = -1
            if self.overflow_since is None:
                self.overflow_since = now
            elif now - self.overflow_since > self.overflow_s:
                self.disconnect(1013, f"client too slow: telemetry queue overflowed for more than {self.overflow_s:g} s")
                return
            if nb < 0:
                self.wake.set()
                return
        elif self.overflow_since is not None and len(self.telemetry) < self.queue_len // 2:
            self.overflow_since = None
        self.telemetry.append(text)
        self._telemetry_nb.append(nb)
        self.queued_bytes += nb
        self.wake.set()

    def disconnect(self, code: int, reason: str) -> None:
        """Stop sending and ask the connection handler to close with ``code`` (1013 = try again later)."""
        if self.closed:
            return
        self.closed = True
        self.close_code = code
        self.close_reason = reason
        log.warning("disconnecting websocket client %d: %s", self.id, reason)
        self.control.clear()
        self.latest.clear()
        self.telemetry.clear()
        self._telemetry_nb.clear()
        self.pending_snapshots.clear()
        self.queued_bytes = 0
        self.wake.set()
        self.done.set()

    # ---------------------------------------------------------------- sender task
    def _next(self) -> str | None:
        if self.control:
            text, nb, robot_id = self.control.popleft()
            self.queued_bytes -= nb
            if robot_id is not None:
                self.pending_snapshots.pop(robot_id, None)
                self.sent_snapshots += 1
            return text
        if self.latest:
            key = next(iter(self.latest))
            text, nb = self.latest.pop(key)
            self.queued_bytes -= nb
            return text
        if self.dropped != self._notice_dropped:
            self._notice_dropped = self.dropped
            return dumps(Dropped(telemetry_dropped=self.dropped))
        if self.telemetry:
            self.queued_bytes -= self._telemetry_nb.popleft()
            return self.telemetry.popleft()
        return None

    async def run_sender(self) -> None:
        try:
            while not self.closed:
                await self.wake.wait()
                self.wake.clear()
                while not self.closed:
                    text = self._next()
                    if text is None:
                        break
                    await self._send_text(text)
                    self.sent += 1
                if self.overflow_since is not None and len(self.telemetry) < self.queue_len // 2:
                    self.overflow_since = None
        except Exception as exc:  # the connection went away
            log.debug("sender of websocket client %d stopped: %s", self.id, exc)
            self.closed = True
            self.done.set()
