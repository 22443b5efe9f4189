"""Ingest: every message from a robot (zenoh batches, HTTP and Firebase telemetry) validated, stored,
and handed to live clients.

* :meth:`Ingest.handle_batch` — zenoh samples ``(key, payload)`` from the bridge's receive thread.
* :meth:`Ingest.ingest_telemetry` (``async``) — HTTP ingest: rate limit, commit, then publish to live
  clients; returns only after the rows are committed.
* :meth:`Ingest.committed_elsewhere` — telemetry another part committed in its own transaction (the
  Firebase tree): note the robot and publish.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import operator
import time
from typing import Any

import msgspec
from pydantic import ValidationError
from pydantic_core import SchemaValidator, core_schema

from backend.core.changes import ChangeGate, path_identity
from backend.core.errors import BatchTooLarge, RateLimited, SourceConflict, TooManyRobots
from backend.core.events import EventLog
from backend.core.hub import ROW_FIELDS, Hub
from backend.core.maps import MapCache
from backend.core.ratelimit import TokenBucket
from backend.core.registry import RobotRegistry
from backend.core.settings import Settings
from backend.core.storage import TELEMETRY_COLUMNS, WriteBatch
from backend.core.telemetry_decoder import strict_decoder
from backend.core.writer import BatchWriter
from protocol import keys
from protocol.live import GainsUpdate, PlanUpdate, ScanUpdate, StatusUpdate
from protocol.messages import TOPIC_MODELS, Gains, LaserScan, Message, OccupancyGrid, Path, Status, Telemetry

log = logging.getLogger("abhsmc.ingest")

#: topics whose newest message is kept (memory and, except ``scan``, the database) -> model
LATEST_MODELS: dict[str, type[Message]] = {
    t: TOPIC_MODELS[t] for t in ("plan/global", "plan/local", "scan", "status", "gains", "map")
}



def telemetry_dict_validator(model: type[Message] = Telemetry) -> SchemaValidator:
    """A validator of a JSON array of ``model`` objects that returns each as a plain dict of every field.

    It is made of the model's own core schema (each field's validator, default and constraints, and the
    model's config: unknown fields forbidden, no NaN or infinity), so it accepts and refuses exactly what
    ``model.model_validate_json`` does and yields the same values (``model_dump()`` of the model); it only
    skips building a model instance per element (an object the garbage collector tracks, and a set of
    the fields given).
    """
    schema = model.__pydantic_core_schema__
    if schema["type"] == "definitions":  # pragma: no cover - a model with recursive parts
        raise TypeError(f"{model.__name__} refers to other schemas; validate it as a model")
    fields = schema["schema"]
    if schema["type"] != "model" or fields["type"] != "model-fields" or fields.get("computed_fields"):
        raise TypeError(f"{model.__name__} is not a plain model of fields")
    td = core_schema.typed_dict_schema(
        {name: core_schema.typed_dict_field(f["schema"], required=f["schema"]["type"] != "default")
         for name, f in fields["fields"].items()},
        extra_behavior=fields.get("extra_behavior") or schema["config"].get("extra_fields_behavior"),
        config=schema["config"],  # the model's own: what its fields' validators read (allow_inf_nan, ...)
    )
    return SchemaValidator(core_schema.list_schema(td), schema["config"])


#: a JSON array of telemetry samples -> a list of dicts of every field (as :class:`Telemetry` validates)
_TELEMETRY_DICTS = telemetry_dict_validator(Telemetry)
#: a sample's stored values in column order (a validated sample's dict holds every column)
_STORED_VALUES = operator.itemgetter(*TELEMETRY_COLUMNS)
#: the strict first reader of a batch: a struct per sample whose fields after the wire version are the row
_STRICT_STRUCT, _STRICT_TELEMETRY = strict_decoder(Telemetry)
_astuple = msgspec.structs.astuple
if ROW_FIELDS != TELEMETRY_COLUMNS or _STRICT_STRUCT.__struct_fields__[1:] != TELEMETRY_COLUMNS:  # pragma: no cover
    raise ImportError("the hub's ring rows, the strict reader's fields and the storage's columns differ in order")
_FIRST_BYTE = operator.itemgetter(0)
_LAST_BYTE = operator.itemgetter(-1)
#: most telemetry payloads read in one call: a call holds the interpreter lock throughout, so the storage
#: writer never waits longer than one such call (well under a millisecond) to go on
VALIDATE_CHUNK = 250
#: an invalid message of a robot and topic is logged and noted as an event at most this often [s]
INVALID_NOTE_S = 10.0


def single_flat_object(payload: bytes) -> bool:
    """True if ``payload`` is one flat JSON object boundary-wise (exactly one '{' and one '}', at the ends).

    A valid Telemetry sample always is (no nested objects; its strings cannot contain braces), so such
    payloads can be joined into one JSON array and validated in one call without one payload ever
    spilling into its neighbour.
    """
    p = payload.strip()
    return p[:1] == b"{" and p[-1:] == b"}" and p.count(b"{") == 1 and p.count(b"}") == 1


def joined_flat_objects(payloads: list[bytes]) -> bytes | None:
    """The JSON array ``[p0,p1,...]`` of ``payloads`` if every one is :func:`single_flat_object`, else None.

    The common case costs two passes in C over the list and two over the joined bytes: every payload
    begins with '{' and ends with '}', and the whole holds as many of each as there are payloads, so
    each payload holds exactly one of each. Payloads with surrounding white space take the slow check.
    """
    blob = b"[" + b",".join(payloads) + b"]"
    n = len(payloads)
    try:
        fast = (set(map(_FIRST_BYTE, payloads)) == {0x7B} and set(map(_LAST_BYTE, payloads)) == {0x7D}
                and blob.count(b"{") == n and blob.count(b"}") == n)
    except IndexError:  # an empty payload
        return None
    if fast or all(single_flat_object(p) for p in payloads):
        return blob
    return None


class Ingest:
    """Validate, store and fan out what robots send."""

    def __init__(self, settings: Settings, writer: BatchWriter, hub: Hub, registry: RobotRegistry,
                 maps: MapCache, events: EventLog, limiter: TokenBucket):
        self.settings = settings
        self.writer = writer
        self.hub = hub
        self.registry = registry
        self.maps = maps
        self.events = events
        self.limiter = limiter
        #: all robots sending with one ingest token share this limit (one token cannot flood the writer
        #: by spreading samples over many robot ids)
        self.token_limiter = TokenBucket(settings.ingest_token_rate_hz, settings.ingest_token_burst)
        self.invalid_messages = 0
        self._invalid_noted: dict[tuple[str, str], float] = {}
        self._key_cache: dict[str, tuple[str, str]] = {}
        self._scan_stored: dict[str, float] = {}  # robot id -> receive time of its last stored scan
        # robots that report their navigator's transitions themselves: the service adds none of its own for
        # them (their status may show a new state a message before the transition's event arrives)
        self._own_transitions: set[str] = set()
        #: plans (and frames) stored each time they change, at most plan_store_hz per robot and topic
        self.changes = ChangeGate(settings.plan_store_hz)
        #: the batches of this turn of the event loop, their callers' futures, the loop (see commit_soon)
        self._pending: tuple[WriteBatch, list[asyncio.Future], asyncio.AbstractEventLoop] | None = None

    # ------------------------------------------------------------------ zenoh messages
    def _parse_key(self, key_expr: str) -> tuple[str, str] | None:
        hit = self._key_cache.get(key_expr)
        if hit is None:
            try:
                hit = keys.parse(key_expr)
            except ValueError:
                return None  # not ours (or a malformed robot id): ignore
            if len(self._key_cache) < 100_000:
                self._key_cache[key_expr] = hit
        return hit

    def handle_batch(self, items: list[tuple[str, bytes]], source: str = "zenoh") -> None:
        """Validate and route published messages ``(key_expr, payload)`` (called on the bridge thread).

        Telemetry payloads of a batch are read in chunks joined into one JSON array each (see
        :meth:`_telemetry_rows`); everything else one by one. Invalid messages are counted, logged
        (rate-limited) and noted as ``invalid_message`` events; nothing of them is stored.
        """
        now = time.time()
        tel_rids: list[str] = []
        tel_payloads: list[bytes] = []
        known = self._key_cache.get  # the key of a sample seen before: one lookup, no call
        telemetry = keys.TELEMETRY
        for key_expr, payload in items:
            parsed = known(key_expr) or self._parse_key(key_expr)
            if parsed is None:
                continue
            robot_id, topic = parsed
            if topic == telemetry:
                tel_rids.append(robot_id)
                tel_payloads.append(payload)
                continue
            model = LATEST_MODELS.get(topic)
            if model is None:
                continue  # command keys carry queries, never puts
            try:
                m = model.model_validate_json(payload)
            except ValidationError as exc:
                self._invalid(robot_id, topic, exc, now)
                continue
            self.record_latest(robot_id, topic, m, source, now)
        if tel_payloads:
            self._handle_telemetry(tel_rids, tel_payloads, source, now)

    def _telemetry_rows(self, rids: list[str], payloads: list[bytes], source: str, now: float) -> list[tuple]:
        """The stored rows of the valid ones of ``payloads`` (each invalid one is noted), in chunks of
        :data:`VALIDATE_CHUNK` payloads joined into one JSON array each.

        A chunk is read by the strict decoder (:mod:`backend.core.telemetry_decoder`) in one call; one it
        refuses, by the Telemetry model's own validators into dicts in one call; one with an invalid
        sample, payload by payload by the model, which names the field.
        """
        rows: list[tuple] = []
        head = (source, now)
        for i in range(0, len(payloads), VALIDATE_CHUNK):
            part = payloads[i:i + VALIDATE_CHUNK]
            part_rids = rids[i:i + VALIDATE_CHUNK]
            blob = joined_flat_objects(part)
            if blob is not None:
                try:
                    got = _STRICT_TELEMETRY.decode(blob)
                except msgspec.MsgspecError:
                    got = None  # something the strict reader refuses: the model decides
                if got is not None and len(got) == len(part):
                    for rid, o in zip(part_rids, got, strict=True):
                        o.robot_id = rid
                        if o.t_wall_s is None:
                            o.t_wall_s = now
                        rows.append(head + _astuple(o)[1:])  # the fields but the wire version
                    continue
            dicts = None
            if blob is not None:
                try:
                    dicts = _TELEMETRY_DICTS.validate_json(blob)
                except ValidationError:
                    dicts = None  # at least one is invalid: validate one by one to name it
                if dicts is not None and len(dicts) != len(part):
                    dicts = None
            if dicts is None:
                dicts = []
                for rid, p in zip(part_rids, part, strict=True):
                    try:
                        dicts.append(Telemetry.model_validate_json(p).__dict__)
                    except ValidationError as exc:
                        self._invalid(rid, keys.TELEMETRY, exc, now)
                        dicts.append(None)
            for rid, d in zip(part_rids, dicts, strict=True):
                if d is not None:
                    d["robot_id"] = rid
                    if d["t_wall_s"] is None:
                        d["t_wall_s"] = now
                    rows.append(head + _STORED_VALUES(d))
        return rows

    def _handle_telemetry(self, rids: list[str], payloads: list[bytes], source: str, now: float) -> None:
        rows = self._telemetry_rows(rids, payloads, source, now)  # decoded once, here: the writer only inserts
        if not rows:
            return
        robots = set(rids)
        for rid in robots:
            self.registry.seen(rid, source, None, now)
        self.writer.put_telemetry_rows(rows, robots, source, now)
        self.hub.publish_telemetry_many(None, source, rows)  # dicts made only for a listener or a client

    def record_latest(self, robot_id: str, topic: str, m: Message, source: str, now: float) -> None:
        """Store and publish a plan/scan/status/gains/map message of a robot."""
        if isinstance(m, OccupancyGrid):
            self.maps.offer(robot_id, m, source, now)
            return
        if getattr(m, "robot_id", None) != robot_id:
            m = m.model_copy(update={"robot_id": robot_id})
        kind = m.kind if isinstance(m, Status) else None
        self.registry.seen(robot_id, source, kind, now)
        prev = self.hub.get_latest(robot_id, topic)
        self.hub.set_latest(robot_id, topic, m)
        if topic != "scan":
            text = m.to_json()
            self.writer.put_latest(robot_id, topic, now, text, source, kind)
            if isinstance(m, Path) and self.changes.offer(robot_id, topic, path_identity(m), now):
                self.writer.put_change(robot_id, topic, now, text)
        elif self._scan_due(robot_id, now):  # scans come 5-10 times a second: a few of them are stored
            self.writer.put_scan(robot_id, now, m.to_json())
        if isinstance(m, Path):
            self.hub.publish(PlanUpdate(robot_id=robot_id, kind=topic.split("/")[1], path=m), key=topic)
        elif isinstance(m, LaserScan):
            self.hub.publish(ScanUpdate(robot_id=robot_id, scan=m))
        elif isinstance(m, Gains):
            self.hub.publish(GainsUpdate(robot_id=robot_id, gains=m))
            if prev is None or prev.values != m.values or prev.controller_id != m.controller_id:
                self.events.add(robot_id, "gains", {"controller_id": m.controller_id, "values": m.values},
                                m.t_robot_s, "robot")
        elif isinstance(m, Status):
            self.hub.publish(StatusUpdate(robot_id=robot_id, status=m))
            for ev in m.events:
                self.events.add(robot_id, ev.kind, ev.detail, ev.t_s, "robot", t_wall_s=m.t_wall_s or now)
            if any(ev.kind == "nav_state" for ev in m.events):
                if robot_id not in self._own_transitions:
                    if len(self._own_transitions) >= 100_000:
                        self._own_transitions.clear()
                    self._own_transitions.add(robot_id)
            elif prev is not None and prev.nav_state != m.nav_state and robot_id not in self._own_transitions:
                self.events.add(robot_id, "nav_state", {"from": prev.nav_state, "to": m.nav_state},
                                m.t_robot_s, "service")
            self.maps.notice(robot_id, m.map_revision, source)

    def record_change(self, robot_id: str, topic: str, identity: object, text: str, now: float) -> bool:
        """Store ``text`` (JSON) as a change of ``topic`` of the robot received at ``now`` [s] if it is one
        (:class:`~backend.core.changes.ChangeGate`: differs from the last stored, not too soon after it);
        True if queued. The ROS 2 adapter keeps a robot's frames this way."""
        if not self.changes.offer(robot_id, topic, identity, now):
            return False
        return self.writer.put_change(robot_id, topic, now, text)

    def _scan_due(self, robot_id: str, now: float) -> bool:
        """True if a scan of ``robot_id`` received at ``now`` is to be stored (``scan_store_hz``)."""
        hz = self.settings.scan_store_hz
        if hz <= 0:
            return False
        last = self._scan_stored.get(robot_id)
        if last is not None and now - last < 1.0 / hz:
            return False
        if len(self._scan_stored) >= 100_000:
            self._scan_stored.clear()
        self._scan_stored[robot_id] = now
        return True

    def _invalid(self, robot_id: str, topic: str, exc: ValidationError, now: float) -> None:
        self.invalid_messages += 1
        key = (robot_id, topic)
        if now - self._invalid_noted.get(key, 0.0) < INVALID_NOTE_S:
            return
        self._invalid_noted[key] = now
        errs = [{"loc": list(e["loc"]), "msg": e["msg"]} for e in exc.errors(include_url=False)[:5]]
        log.warning("invalid %s message from robot %s: %s", topic, robot_id, errs)
        if self.registry.known(robot_id):
            self.events.add(robot_id, "invalid_message", {"topic": topic, "errors": errs}, None, "service")

    # ------------------------------------------------------------------ HTTP / Firebase ingest
    def admit(self, robot_id: str, n: int, token_key: str = "ingest") -> None:
        """Take ``n`` samples of the robot's ingest rate limit and of the ingest token's.

        ``token_key`` names the token the samples came with (there is one ingest token: HTTP and Firebase
        ingest share its limit).

        Raises
        ------
        BatchTooLarge
            ``n`` is above a burst: no wait would ever admit it (take nothing, store nothing).
        RateLimited
            The robot exceeded ``ingest_rate_hz`` or the token ``ingest_token_rate_hz`` (take nothing,
            store nothing); ``limit`` says which.
        """
        st = self.settings
        self.check_new_robot(robot_id)
        for limit, rate, burst, env in (("robot", st.ingest_rate_hz, st.ingest_burst, "ABHSMC_INGEST_BURST"),
                                        ("token", st.ingest_token_rate_hz, st.ingest_token_burst,
                                         "ABHSMC_INGEST_TOKEN_BURST")):
            if rate > 0 and n > burst:
                what = "ingest burst" if limit == "robot" else "per-token ingest burst"
                raise BatchTooLarge(
                    f"a batch of {n} samples exceeds the {what} of {burst} samples ({env}), so it can never "
                    f"be admitted; split it into batches of at most {burst} samples "
                    f"(at most {rate:g} samples/s {'per robot' if limit == 'robot' else 'per ingest token'})",
                    burst=burst, limit=limit,
                )
        wait = self.limiter.take(robot_id, n)
        if wait > 0:
            raise RateLimited(
                f"per-robot limit: robot {robot_id} is sending faster than {st.ingest_rate_hz:g} samples/s "
                f"(burst {st.ingest_burst}); retry after {wait:.2f} s",
                retry_after_s=wait, limit="robot",
            )
        wait = self.token_limiter.take(token_key, n)
        if wait > 0:
            self.limiter.refund(robot_id, n)
            raise RateLimited(
                f"per-token limit: the robots sending with this ingest token together exceed "
                f"{st.ingest_token_rate_hz:g} samples/s (burst {st.ingest_token_burst}); retry after {wait:.2f} s",
                retry_after_s=wait, limit="token",
            )

    #: sources whose robots an ingest token creates
    TOKEN_SOURCES = ("http", "firebase")
    #: a robot counts against ``max_robots_per_token`` while heard from within this [s]
    ROBOT_ACTIVE_S = 3600.0

    def check_new_robot(self, robot_id: str) -> None:
        """Refuse a robot id never seen before once the ingest token has created ``max_robots_per_token``
        robots that were heard from within :data:`ROBOT_ACTIVE_S` (:class:`TooManyRobots`, 409): one token
        cannot fill the service with robots (each one a registry row, a telemetry ring, rate-limit
        buckets). Robots already known are always admitted."""
        if self.registry.known(robot_id):
            return
        cap = self.settings.max_robots_per_token
        have = self.registry.count(self.TOKEN_SOURCES, time.time() - self.ROBOT_ACTIVE_S)
        if have >= cap:
            raise TooManyRobots(
                f"robot {robot_id!r} is new, and {have} robots created with the ingest token sent within the "
                f"last {self.ROBOT_ACTIVE_S:g} s, the limit is {cap} (ABHSMC_MAX_ROBOTS_PER_TOKEN); send under "
                "a robot id already in use, or raise the limit; nothing of this request was stored",
                max_robots=cap)

    #: transports whose robots own their stream while online: no other client may write into it
    LIVE_SOURCES = ("zenoh", "ros2")

    def check_source(self, robot_id: str, source: str) -> None:
        """Refuse samples for ``robot_id`` from ``source`` while the robot is online over zenoh or ROS 2
        (:class:`SourceConflict`): its stream comes from there, and a second writer would mix into it
        (the page would take the foreign samples for a restart of the robot)."""
        live = self.registry.online_source(robot_id)
        if live in self.LIVE_SOURCES and source != live:
            raise SourceConflict(f"robot {robot_id!r} is online over {live} and its telemetry comes from "
                                 f"there; nothing of this request was stored; send this device's samples under "
                                 f"another robot id")

    async def ingest_telemetry(self, robot_id: str, samples: list[Telemetry | dict[str, Any]],
                               source: str = "http", kind: str = "real") -> int:
        """Store validated samples of one robot, wait for the commit, then publish them live.

        Raises
        ------
        BatchTooLarge
            More samples than the burst (nothing stored).
        RateLimited
            The robot exceeded ``ingest_rate_hz`` or the token ``ingest_token_rate_hz`` (nothing stored).
        """
        keys.validate_robot_id(robot_id)
        self.check_source(robot_id, source)
        self.admit(robot_id, len(samples))
        now = time.time()
        batch = WriteBatch()
        dicts = []
        for s in samples:
            d = s.__dict__.copy() if isinstance(s, Telemetry) else dict(s)
            d["robot_id"] = robot_id
            if d.get("t_wall_s") is None:
                d["t_wall_s"] = now
            dicts.append(d)
            batch.telemetry.append((source, now, d))
        batch.touch(robot_id, kind, source, now)
        await self.commit_soon(batch)
        self.registry.seen(robot_id, source, kind, now)
        # the batch at once: one lock and one hand-off to the clients' loop, not one per sample
        self.hub.publish_telemetry_many([(robot_id, d) for d in dicts], source)
        return len(dicts)

    def commit_soon(self, batch: WriteBatch) -> asyncio.Future:
        """A future (of the running loop) that resolves once ``batch`` is committed.

        The batches handed in during one turn of the event loop go to the writer as one (the writer joins
        queued batches into one transaction anyway): one queue item, one thread wake-up and one
        cross-thread callback per turn instead of one per request. A failed commit fails every request of
        that turn, as it would have failed all the batches of the transaction. Each caller gets its own
        future, so one request given up (a client gone) cancels nothing of the others.
        """
        loop = asyncio.get_running_loop()
        pending = self._pending
        if pending is None or pending[2] is not loop:
            pending = self._pending = (WriteBatch(), [], loop)
            loop.call_soon(self._submit_pending, pending)
        merged, waiters, _ = pending
        merged.absorb(batch)
        fut = loop.create_future()
        waiters.append(fut)
        return fut

    def _submit_pending(self, pending: tuple[WriteBatch, list[asyncio.Future], asyncio.AbstractEventLoop]) -> None:
        if self._pending is pending:
            self._pending = None
        merged, waiters, loop = pending

        def settle(done: concurrent.futures.Future) -> None:
            exc = done.exception()
            for w in waiters:
                if not w.done():
                    if exc is None:
                        w.set_result(None)
                    else:
                        w.set_exception(exc)

        def on_commit(done: concurrent.futures.Future) -> None:
            try:
                loop.call_soon_threadsafe(settle, done)
            except RuntimeError:  # the loop is closed (shutdown): nobody waits any more
                pass

        self.writer.submit(merged).add_done_callback(on_commit)

    def committed_elsewhere(self, samples: list[tuple[str, Telemetry]], source: str, kind: str = "real") -> None:
        """Telemetry committed by another part (the Firebase tree): note the robots, publish the samples."""
        now = time.time()
        for rid in {rid for rid, _ in samples}:
            self.registry.seen(rid, source, kind, now)
        for rid, sample in samples:
            self.hub.publish_telemetry(rid, sample.model_dump(exclude_none=True), source)
