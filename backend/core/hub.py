"""Websocket hub: fan-out of live messages to browser clients, with per-client flow control.

Design: one slow browser never delays the others or the ingest
---------------------------------------------------------------
* Producers (the zenoh bridge thread, the HTTP/Firebase ingest) call :meth:`Hub.publish_telemetry`
  or :meth:`Hub.publish` from any thread with a message model of :mod:`protocol.live`. The message is
  serialised to JSON text **once** (one pydantic-core call) and handed to the event loop; fan-out only
  appends that same string to each subscribed client's outbox.
* Each client has its own outbox and sender task:

  - ``control`` FIFO for ``status``, ``event``, ``snapshot``, ``robot`` and ``error`` messages: never
    dropped (a client whose control backlog exceeds
    :data:`backend.core.outbox.MAX_CONTROL_BACKLOG` is disconnected);
  - ``latest`` slots for ``plan``, ``scan``, ``gains`` and ``map``: a newer message of the same robot
    and kind replaces an unsent older one (coalescing: only the newest state matters);
  - a bounded ``telemetry`` deque (``ws_queue``): when full, the oldest sample is dropped and counted;
    a client that keeps overflowing for ``ws_overflow_s`` is disconnected (close code 1013).
  - all three together are bounded in bytes (``ws_queue_bytes``): a message that does not fit first
    drops the oldest queued telemetry samples (counted, and announced to the client by a ``dropped``
    message before the next sample); a control or coalesced message that still does not fit
    disconnects the client (1013, the reason names the limit). A snapshot is queued as one control
    message; a new subscribe's snapshot of the same robot *replaces* one not sent yet (so repeated
    subscribes cannot pile up snapshots), and a snapshot larger than the whole budget is refused with
    an ``error`` message asking for a shorter ``snapshot_s``.
* Telemetry per client and robot is rate limited by a token bucket (``ws_telemetry_hz``, burst 1): a
  sample arriving without a token is held as the robot's *pending* sample and replaced by newer ones;
  it is sent if no newer sample arrives within one period (so the last sample of a burst is never lost).
  Samples that are sent are sent immediately, so the limit adds no latency to them.
* Other live sinks (the Foxglove server, :mod:`backend.adapters.foxglove.live`) subscribe with :meth:`Hub.add_listener`:
  a :class:`LiveListener` is called on the producer's thread with every telemetry batch, every newest
  message of a robot (map, plans, scan, status, gains) and every published message, whether or not a
  browser is connected. A listener must return quickly (hand work to its own thread); its exceptions
  are logged and never reach the producer.
* The hub keeps the last ``ws_ring_s`` seconds of telemetry and the newest map/plans/status/gains/scan
  of each robot in memory, so a new subscriber's snapshot includes samples not yet committed to disk;
  live messages already contained in a snapshot are not sent again (per-robot sequence numbers).
"""

from __future__ import annotations

import asyncio
import logging
import operator
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from backend.core.outbox import Client, text_bytes
from protocol.live import LiveMessage, dumps, telemetry_text
from protocol.messages import TELEMETRY_FIELDS

log = logging.getLogger("abhsmc.hub")

#: live kinds that coalesce (newest replaces unsent older ones of the same robot and key)
COALESCED_TYPES = ("plan", "scan", "gains", "map")
#: a websocket snapshot is shared by the subscribes of the same robot, length and map encoding that come
#: within this long of its building [s] (while the robot's status, gains, global plan and map are
#: unchanged); the telemetry that arrived since is sent after it as live messages
SNAPSHOT_SHARE_S = 1.0
#: most shared snapshots kept (one per robot, ``snapshot_s`` and map encoding)
SNAPSHOT_CACHE_MAX = 256
#: latest-state topics replaced continuously; they do not invalidate a shared snapshot
STREAMED_TOPICS = ("scan", "plan/local")


#: the fields of a sample row after its ``(source, t_recv_s)``: the telemetry fields but the wire version
#: (the storage's column order, :data:`backend.core.storage.TELEMETRY_COLUMNS`)
ROW_FIELDS: tuple[str, ...] = tuple(f for f in TELEMETRY_FIELDS if f != "schema_version")
_ROW_T_WALL = 2 + ROW_FIELDS.index("t_wall_s")
_ROW_ROBOT = 2 + ROW_FIELDS.index("robot_id")
_ROBOT_OF_ROW = operator.itemgetter(_ROW_ROBOT)


def sample_row(source: str, t_recv_s: float, robot_id: str, sample: dict[str, Any]) -> tuple:
    """A sample as the rings keep it (and the storage inserts it): ``(source, t_recv_s, *values of
    ROW_FIELDS)``, with the robot id given and a missing ``t_wall_s`` taken as ``t_recv_s``."""
    row = [source, t_recv_s, *map(sample.get, ROW_FIELDS)]
    row[_ROW_ROBOT] = robot_id
    if row[_ROW_T_WALL] is None:
        row[_ROW_T_WALL] = t_recv_s
    return tuple(row)


def row_sample(row: tuple) -> dict[str, Any]:
    """The sample dict of a ring row (every field of :data:`ROW_FIELDS`, ``None`` where not given)."""
    return dict(zip(ROW_FIELDS, row[2:], strict=True))


def compact_sample(sample: dict[str, Any]) -> dict[str, Any]:
    """A telemetry sample as sent live: ``None`` fields and ``schema_version`` left out."""
    return {k: v for k, v in sample.items() if v is not None and k != "schema_version"}


class LiveListener(Protocol):
    """A live sink besides the websocket clients (see :meth:`Hub.add_listener`)."""

    def on_telemetry(self, items: list[tuple[str, dict[str, Any]]]) -> None:
        """Accepted telemetry samples ``(robot_id, sample)`` (contract field names); do not mutate them."""

    def on_latest(self, robot_id: str, topic: str, message: Any) -> None:
        """The newest ``topic`` message of a robot (``map``, ``plan/global``, ``plan/local``, ``scan``,
        ``status``, ``gains``), also when it was read back from the database."""

    def on_publish(self, message: LiveMessage) -> None:
        """A message published to the robot's subscribers (events, plans, status, ...)."""


@dataclass
class _Ring:
    """Recent telemetry of one robot: ``(t_wall_s, n, row)`` with the sample's :func:`sample_row`; ``n``
    increases by one per sample.

    Rows hold only numbers, strings and None, so the garbage collector stops tracking them (and the
    tuples holding them) after one pass: a ring of 100,000 samples costs it nothing, where one of dicts
    in tuples was traversed on every full collection. The dicts are made again when read (snapshots).
    """

    items: deque
    n: int = 0


class Hub:
    """Live fan-out to websocket clients plus the in-memory "latest state" of every robot.

    Thread-safe entry points: :meth:`publish_telemetry`, :meth:`publish`, :meth:`set_latest`.
    """

    def __init__(self, settings, loop: asyncio.AbstractEventLoop | None = None):
        self.settings = settings
        self.loop = loop
        self._lock = threading.Lock()
        self._rings: dict[str, _Ring] = {}
        self._latest: dict[tuple[str, str], Any] = {}
        self._versions: dict[str, int] = {}
        self._snapshots: dict[tuple, tuple[int, float, str, int]] = {}
        self._snapshot_lock = threading.Lock()
        self.snapshots_built = 0
        self.snapshots_shared = 0
        self.clients: set[Client] = set()
        self._n_clients = 0  # read without the loop, to skip dispatch when nobody listens
        self._next_id = 0
        self.published = 0
        self._listeners: tuple[LiveListener, ...] = ()
        #: websocket connections open (authenticating ones included)
        self.sockets = 0
        #: websockets not yet authenticated and subscribed, oldest first (their own small quota,
        #: ``settings.ws_unauthenticated``; see backend/core/routers/ws.py)
        self.pending_sockets: dict[int, Any] = {}
        self._pruned_at = 0.0
        self.rings_pruned = 0

    # ---------------------------------------------------------------- other live sinks
    def add_listener(self, listener: LiveListener) -> None:
        """Call ``listener`` with every live message from now on (thread-safe)."""
        with self._lock:
            self._listeners = (*self._listeners, listener)

    def remove_listener(self, listener: LiveListener) -> None:
        with self._lock:
            self._listeners = tuple(x for x in self._listeners if x is not listener)

    def _notify(self, method: str, *args) -> None:
        for listener in self._listeners:
            try:
                getattr(listener, method)(*args)
            except Exception:  # a sink's failure never reaches the producer
                log.exception("live listener %r failed in %s", listener, method)

    #: rings of all robots are swept at most this often [s]
    PRUNE_EVERY_S = 1.0
    #: samples all rings together keep at most (about 1 kB each): past it every ring is trimmed to an
    #: equal share, so many robots flooding at once cannot grow the memory with their number
    MAX_RING_SAMPLES = 100_000

    def prune_rings(self, now: float | None = None) -> int:
        """Drop the samples older than ``ws_ring_s`` from every robot's ring, also of robots that stopped
        sending (their rings are otherwise only trimmed when they send), and trim every ring to an equal
        share of :data:`MAX_RING_SAMPLES` when they hold more together; returns the samples dropped.

        The ring of an idle robot ends empty; its sequence number stays, so a client's catch-up stays
        right if the robot comes back."""
        now = time.time() if now is None else now
        cutoff = now - self.settings.ws_ring_s
        dropped = 0
        with self._lock:
            self._pruned_at = now
            for ring in self._rings.values():
                items = ring.items
                while items and items[0][0] < cutoff:
                    items.popleft()
                    dropped += 1
            busy = [r for r in self._rings.values() if r.items]
            total = sum(len(r.items) for r in busy)
            if total > self.MAX_RING_SAMPLES:
                share = max(1, self.MAX_RING_SAMPLES // len(busy))
                for ring in busy:
                    while len(ring.items) > share:
                        ring.items.popleft()
                        dropped += 1
        self.rings_pruned += dropped
        return dropped

    def _maybe_prune(self, now: float) -> None:
        if now - self._pruned_at >= self.PRUNE_EVERY_S:
            self.prune_rings(now)

    def ring_samples(self) -> int:
        """Samples held by all rings together."""
        with self._lock:
            return sum(len(r.items) for r in self._rings.values())

    # ---------------------------------------------------------------- producer side (any thread)
    def publish_telemetry(self, robot_id: str, sample: dict[str, Any], source: str = "zenoh") -> None:
        """Hand one telemetry sample (contract field names) to live clients and the recent-ring.

        Call after the sample is accepted (HTTP: after commit). ``source`` is ``zenoh``, ``http`` or
        ``firebase``. Never blocks on clients.
        """
        self.publish_telemetry_many([(robot_id, sample)], source)

    def publish_telemetry_many(self, items: list[tuple[str, dict[str, Any]]] | None, source: str = "zenoh",
                               rows: list[tuple] | None = None) -> None:
        """:meth:`publish_telemetry` for many ``(robot_id, sample)`` pairs (one lock, one loop wake-up).

        ``rows`` are the samples' :func:`sample_row` (the zenoh ingest has made them for the storage
        already), else they are made here from ``items``. Given rows, ``items`` may be None: the sample
        dicts are then made from the rows only if a listener or a websocket client takes them.
        """
        now = time.time()
        cutoff = now - self.settings.ws_ring_s
        if rows is None:
            rows = [sample_row(source, now, rid, d) for rid, d in items]
        live = bool(self._n_clients and self.loop is not None)
        numbered: list[tuple[str, int, int]] = []
        touched: set[str] = set()
        with self._lock:
            rings = self._rings
            for k, row in enumerate(rows):
                robot_id = row[_ROW_ROBOT]
                ring = rings.get(robot_id)
                if ring is None:
                    ring = rings[robot_id] = _Ring(deque(maxlen=20_000))
                n = ring.n = ring.n + 1
                ring.items.append((row[_ROW_T_WALL] or now, n, row))
                if live:
                    numbered.append((robot_id, n, k))
            touched.update(map(_ROBOT_OF_ROW, rows))
            for robot_id in touched:
                ring_items = rings[robot_id].items
                while ring_items and ring_items[0][0] < cutoff:
                    ring_items.popleft()
        self._maybe_prune(now)
        self.published += len(rows)
        if not (self._listeners or live):
            return
        if items is None:
            items = [(row[_ROW_ROBOT], row_sample(row)) for row in rows]
        else:
            items = [(rid, d if d.get("robot_id") == rid else {**d, "robot_id": rid}) for rid, d in items]
        if self._listeners:
            self._notify("on_telemetry", items)
        if live:
            msgs = [(rid, n, telemetry_text(rid, source, compact_sample(items[k][1]))) for rid, n, k in numbered]
            self._call(self._fan_telemetry_many, msgs)

    def _fan_telemetry_many(self, msgs: list[tuple[str, int, str]]) -> None:
        now = time.monotonic()
        clients = list(self.clients)
        for robot_id, n, text in msgs:
            nb = text_bytes(text)
            for c in clients:
                if c.wants(robot_id):
                    c.offer_telemetry(robot_id, n, text, now, nb)

    def publish(self, message: LiveMessage, key: str | None = None, map_encoding: str | None = None) -> None:
        """Send a robot's non-telemetry message (a :mod:`protocol.live` model with ``robot_id``) to its
        subscribers.

        Types in :data:`COALESCED_TYPES` coalesce per ``(robot_id, key or type)``; ``map_encoding`` sends
        only to clients that asked for that map encoding.
        """
        if self._listeners:
            self._notify("on_publish", message)
        if not (self._n_clients and self.loop is not None):
            return
        type_ = message.type
        text = dumps(message)
        self._call(self._fan, type_, message.robot_id, key or type_, text, map_encoding)

    def wanted(self, robot_id: str, map_encoding: str | None = None) -> bool:
        """Whether any client is subscribed to ``robot_id`` (with that map encoding, if given)."""
        if not self._n_clients:
            return False
        return any(c.wants(robot_id) and (map_encoding is None or c.map_encoding == map_encoding)
                   for c in list(self.clients))

    def set_latest(self, robot_id: str, topic: str, value: Any) -> None:
        """Remember the newest ``topic`` message of a robot (``map``, ``plan/global``, ...) for snapshots."""
        with self._lock:
            self._latest[(robot_id, topic)] = value
            if topic not in STREAMED_TOPICS:
                self._versions[robot_id] = self._versions.get(robot_id, 0) + 1
        if self._listeners:
            self._notify("on_latest", robot_id, topic, value)

    def latest_version(self, robot_id: str) -> int:
        """Bumped whenever a robot's status, gains, global plan or map changes (not its scans or local
        plans, which are replaced within a period anyway): a shared snapshot is valid while it holds."""
        with self._lock:
            return self._versions.get(robot_id, 0)

    def shared_snapshot(self, robot_id: str, key: tuple, build: Callable[[], tuple[str, int]]) -> tuple[str, int]:
        """The snapshot ``(text, ring sequence)`` of ``robot_id`` for ``key`` (its length and map
        encoding): ``build()``'s result, shared by every call with the same key within
        :data:`SNAPSHOT_SHARE_S` while :meth:`latest_version` is unchanged (blocking; call it from a
        worker thread).

        A burst of subscribes costs one build, and their clients hold one copy of the text. The
        caller sends the samples newer than the returned sequence number (:meth:`telemetry_after`)
        after it, so snapshot + live is still every sample once.
        """
        full_key = (robot_id, *key)
        with self._snapshot_lock:  # one build at a time; the others wait and share it
            version = self.latest_version(robot_id)
            hit = self._snapshots.get(full_key)
            if hit is not None and hit[0] == version and time.monotonic() - hit[1] <= SNAPSHOT_SHARE_S:
                self.snapshots_shared += 1
                return hit[2], hit[3]
            built_at = time.monotonic()
            text, n = build()
            if len(self._snapshots) >= SNAPSHOT_CACHE_MAX:
                self._snapshots.clear()
            self._snapshots[full_key] = (version, built_at, text, n)
            self.snapshots_built += 1
            return text, n

    def telemetry_after(self, robot_id: str, n: int) -> list[tuple[int, str]]:
        """``(n, live message text)`` of the ring's samples newer than sequence number ``n``, oldest first
        (what a shared, slightly older snapshot lacks)."""
        with self._lock:
            ring = self._rings.get(robot_id)
            if ring is None or ring.n <= n:
                return []
            newer = []
            for item in reversed(ring.items):
                if item[1] <= n:
                    break
                newer.append(item)
        return [(k, telemetry_text(robot_id, row[0], compact_sample(row_sample(row)))) for _t, k, row in reversed(newer)]

    def get_latest(self, robot_id: str, topic: str) -> Any:
        with self._lock:
            return self._latest.get((robot_id, topic))

    def recent_telemetry(self, robot_id: str, since_s: float) -> tuple[list[dict], int]:
        """Samples of the ring with ``t_wall_s >= since_s`` and the ring's current sequence number."""
        with self._lock:
            ring = self._rings.get(robot_id)
            if ring is None:
                return [], 0
            rows = [it[2] for it in ring.items if it[0] >= since_s]
            n = ring.n
        return [row_sample(row) for row in rows], n

    def _call(self, fn, *args) -> None:
        loop = self.loop
        try:
            if _running_loop() is loop:
                fn(*args)
            else:
                loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:  # loop closed during shutdown
            pass

    # ---------------------------------------------------------------- fan-out (loop thread)
    def _fan(self, type_: str, robot_id: str, key: str, text: str, map_encoding: str | None = None) -> None:
        for c in list(self.clients):
            if c.wants(robot_id) and (map_encoding is None or c.map_encoding == map_encoding):
                if type_ in COALESCED_TYPES:
                    c.offer_latest((robot_id, key), text)
                else:
                    c.offer_control(text, robot_id)

    def broadcast(self, message: LiveMessage) -> None:
        """A control message to every client (e.g. a new robot appeared); thread-safe."""
        if not (self._n_clients and self.loop is not None):
            return
        text = dumps(message)

        def fan() -> None:
            for c in list(self.clients):
                c.offer_control(text)

        self._call(fan)

    # ---------------------------------------------------------------- clients (loop thread)
    def add_client(self, send_text: Callable) -> Client:
        if self.loop is None:
            self.loop = asyncio.get_running_loop()
        self._next_id += 1
        c = Client(self, send_text, self._next_id)
        self.clients.add(c)
        self._n_clients = len(self.clients)
        return c

    def remove_client(self, c: Client) -> None:
        c.closed = True
        c.wake.set()
        self.clients.discard(c)
        self._n_clients = len(self.clients)

    def stats(self) -> dict[str, Any]:
        return {
            "clients": len(self.clients),
            "sockets": self.sockets,
            "sockets_unauthenticated": len(self.pending_sockets),
            "snapshots_built": self.snapshots_built,
            "snapshots_shared": self.snapshots_shared,
            "published_telemetry": self.published,
            "ring_samples": self.ring_samples(),
            "ring_samples_pruned": self.rings_pruned,
            "per_client": [
                {"id": c.id, "sent": c.sent, "dropped": c.dropped, "coalesced": c.coalesced,
                 "snapshots": {"sent": c.sent_snapshots, "replaced": c.replaced_snapshots,
                               "pending": len(c.pending_snapshots)},
                 "queued": len(c.telemetry) + len(c.control) + len(c.latest), "queued_bytes": c.queued_bytes}
                for c in self.clients
            ],
        }


def _running_loop():
    try:
        return asyncio.get_running_loop()
    except RuntimeError:
        return None
