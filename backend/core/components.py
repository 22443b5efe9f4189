"""The service's parts, each with one job, built from :class:`~backend.core.settings.Settings` and a storage.

==================  ==========================================================================
part                job
==================  ==========================================================================
``writer``          :class:`~backend.core.writer.BatchWriter`: the one writer thread (group commit)
``hub``             :class:`~backend.core.hub.Hub`: live fan-out to websocket clients, newest messages
``registry``        :class:`~backend.core.registry.RobotRegistry`: robots heard from, online or not
``events``          :class:`~backend.core.events.EventLog`: store + stream events
``gateway``         :class:`~backend.core.gateway.CommandGateway`: the zenoh link (commands, map queries)
``maps``            :class:`~backend.core.maps.MapCache`: maps in both encodings, fetched when missing
``ingest``          :class:`~backend.core.ingest.Ingest`: validate, store and fan out robot messages
``latest``          :class:`~backend.core.latest.LatestState`: newest state for REST and snapshots
``capabilities``    :class:`~backend.core.capabilities.Capabilities`: what each robot can do
``mailbox``         :class:`~backend.core.mailbox.Mailbox`: commands for HTTP and Firebase robots
==================  ==========================================================================

The app keeps each part on ``app.state`` under that name; routes get them through the ``Annotated``
dependencies of :mod:`backend.core.deps`. Adapters (:mod:`backend.core.adapter`) get all of them at
start-up and add their counters to :meth:`Components.stats` through :attr:`Components.adapter_stats`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from backend.core.budget import ReadBudget
from backend.core.capabilities import (
    MAILBOX_SOURCES,
    STORED_TOPIC,
    Capabilities,
    CapabilityError,
    parse_stored,
    stored_declaration,
)
from backend.core.events import EventLog
from backend.core.gateway import CommandGateway
from backend.core.hub import Hub
from backend.core.ingest import Ingest
from backend.core.latest import LatestState
from backend.core.mailbox import Mailbox, MailboxTarget
from backend.core.maps import MapCache
from backend.core.ratelimit import TokenBucket
from backend.core.registry import RobotRegistry
from backend.core.retention import retention_loop
from backend.core.settings import Settings
from backend.core.storage import Storage
from backend.core.writer import BatchWriter

#: the interpreter's GIL switch interval while the service runs [s] (Python's default is 5 ms). The event
#: loop takes the GIL back after every system call; with reader or writer threads busy in Python it waits
#: up to one interval each time, and one answer needs several: at 5 ms a health check behind a few
#: exports waited 90-190 ms (``bench/bench_security.py --only heavy``); at 1 ms each wait is a fifth as
#: long, for more frequent switches between busy threads (a few microseconds each).
GIL_SWITCH_INTERVAL_S = 0.001

log = logging.getLogger("abhsmc.components")


@dataclass
class Components:
    settings: Settings
    storage: Storage
    writer: BatchWriter
    hub: Hub
    registry: RobotRegistry
    events: EventLog
    gateway: CommandGateway
    maps: MapCache
    ingest: Ingest
    latest: LatestState
    #: what each robot can do (declared by HTTP and Firebase robots, else inferred from the source)
    capabilities: Capabilities = field(default_factory=Capabilities)
    #: the commands queued for robots that post over HTTP or the Firebase API
    mailbox: Mailbox = field(default_factory=lambda: Mailbox(None))
    #: the budget of heavy reads (history, CSV, MCAP) shared by every reader
    reads: ReadBudget = field(default_factory=lambda: ReadBudget(4, 256 * 2**20))
    #: adapter name -> its counters for :meth:`stats` (None: nothing to report)
    adapter_stats: dict[str, Callable[[], dict[str, Any] | None]] = field(default_factory=dict)
    _retention: asyncio.Task | None = None
    _pruner: asyncio.Task | None = None
    _sweeper: asyncio.Task | None = None

    @classmethod
    def build(cls, settings: Settings, storage: Storage) -> Components:
        writer = BatchWriter(storage, settings.writer_max_batch, settings.writer_queue_bytes,
                             settings.writer_queue_delay_s, settings.writer_gather_s)
        hub = Hub(settings)
        capabilities = Capabilities()
        registry = RobotRegistry(hub, settings.online_timeout_s, capabilities)

        def persist(robot_id: str, names: tuple[str, ...]) -> None:
            writer.put_latest(robot_id, STORED_TOPIC, time.time(), stored_declaration(names),
                              registry.source_of(robot_id) or "http", None)

        capabilities.persist = persist
        events = EventLog(writer, hub)
        gateway = CommandGateway(settings, events)
        mailbox = Mailbox(events, settings.command_ttl_s, settings.mailbox_max_commands, settings.mailbox_max_bytes)
        gateway.add_target(MailboxTarget(mailbox, registry, capabilities))
        maps = MapCache(storage, writer, hub, registry, gateway)
        registry.on_new.append(maps.request)
        ingest = Ingest(settings, writer, hub, registry, maps, events,
                        TokenBucket(settings.ingest_rate_hz, settings.ingest_burst))
        latest = LatestState(storage, hub, registry, maps)
        reads = ReadBudget(settings.max_heavy_reads, settings.heavy_read_bytes)
        return cls(settings, storage, writer, hub, registry, events, gateway, maps, ingest, latest, capabilities,
                   mailbox, reads)

    async def start(self) -> None:
        """Writer thread, zenoh bridge (its batches go to :meth:`Ingest.handle_batch`), retention."""
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL_S))
        self.hub.loop = asyncio.get_running_loop()
        self.registry.load(await asyncio.to_thread(self.storage.list_robots))
        await asyncio.to_thread(self._load_capabilities)
        self.writer.start()
        await self.gateway.start(self.ingest.handle_batch)
        if self.settings.retention_days > 0:
            self._retention = asyncio.create_task(retention_loop(self.storage, self.settings.retention_days))
        self._pruner = asyncio.create_task(self._prune_rings())
        self.mailbox.loop = self.hub.loop
        self._sweeper = asyncio.create_task(self._sweep_mailboxes())

    def _load_capabilities(self) -> None:
        """The declarations and maps of HTTP and Firebase robots stored by an earlier run (blocking)."""
        mailbox_robots = {r for r in self.storage.robots_with_latest("map")
                          if self.registry.source_of(r) in MAILBOX_SOURCES}
        declared = {}
        for robot_id, _, text in self.storage.latest_of(STORED_TOPIC):
            try:
                declared[robot_id] = parse_stored(text)
            except CapabilityError as exc:  # a damaged row: the robot declares again when it posts
                log.warning("stored capabilities of robot %s not read: %s", robot_id, exc)
        self.capabilities.load(declared, mailbox_robots)

    async def _prune_rings(self, period_s: float = 5.0) -> None:
        """The telemetry rings of robots that stopped sending are emptied even when nothing else is sent."""
        while True:
            await asyncio.sleep(period_s)
            self.hub.prune_rings()

    async def _sweep_mailboxes(self, period_s: float = 1.0) -> None:
        """Commands nobody acknowledged expire on time (and the page hears of it) even when no robot reads."""
        while True:
            await asyncio.sleep(period_s)
            try:
                await asyncio.to_thread(self.mailbox.sweep)
            except Exception:  # the sweep must go on
                log.exception("mailbox sweep failed")

    async def stop(self) -> None:
        for loop_job in (self._retention, self._pruner, self._sweeper):
            if loop_job is not None:
                loop_job.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await loop_job
        for c in list(self.hub.clients):
            c.disconnect(1001, "server shutting down")
        await self.gateway.stop()
        await asyncio.to_thread(self.writer.stop)
        self.reads.close()

    def stats(self) -> dict[str, Any]:
        out: dict[str, Any] = {"writer": self.writer.stats(), "hub": self.hub.stats(), "zenoh": self.gateway.stats(),
                               "invalid_messages": self.ingest.invalid_messages, "heavy_reads": self.reads.stats(),
                               "mailbox": self.mailbox.stats(),
                               "storage": self.storage.condition()}
        for name, stats in self.adapter_stats.items():
            got = stats()
            if got is not None:
                out[name] = got
        return out
