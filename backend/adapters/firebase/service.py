"""The Firebase-compatible database service: validation, atomic commit, telemetry, streaming.

One :class:`FirebaseService` per application (made in its lifespan, kept on ``app.state.firebase``); it owns
the in-memory tree, the push-id generator and the streaming listeners.  Every
write goes through :meth:`FirebaseService.write`:

1. the request's *updates* are computed and validated (nothing is changed if
   this fails);
2. writes touching ``robots/<id>/telemetry/<key>`` or ``robots/<id>/state``
   are turned into telemetry samples and validated like the ESP32 ingest
   route (422 naming the field, nothing stored when any sample is invalid);
3. the tree rows and the samples are committed in **one** transaction;
4. only then the in-memory tree changes, streaming listeners get their
   ``put``/``patch`` events and the samples go to the live hub.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from backend.adapters.firebase import tree as T
from backend.adapters.firebase.pushid import PushIdGenerator
from backend.adapters.firebase.readgate import CommitFailed, ReadGate
from backend.adapters.firebase.store import FirebaseTree
from backend.core.samples import SampleValidationError, parse_samples

log = logging.getLogger("abhsmc.firebase")


class CommitBackend(Protocol):
    """What the service needs from storage: one atomic commit of tree rows + telemetry samples."""

    def load_tree(self) -> T.Node | None: ...

    def commit(self, updates: list[T.Update], samples: list[tuple[str, Any]]) -> None: ...


class TelemetryRejected(Exception):
    """A write implied telemetry samples and at least one was invalid (HTTP 422)."""

    def __init__(self, robot_id: str, where: T.Path, error: SampleValidationError) -> None:
        self.robot_id = robot_id
        self.where = where
        self.error = error
        super().__init__(f"telemetry at {T.path_str(where)} rejected, nothing stored: {error.summary()}")


#: default bound of the events queued for one stream beyond its first snapshot [bytes]
STREAM_QUEUE_BYTES = 128 * 1024


@dataclass(eq=False)
class Listener:
    """One ``text/event-stream`` client watching ``path``.

    Its queue is bounded in bytes: the first event (the snapshot of ``path``) is always queued, and
    every later event counts its size in :attr:`queued_bytes`; an event that would take that over
    ``max_bytes`` (or more than 1024 events) cancels the stream instead (Firebase's ``cancel`` event
    with the reason: the client reconnects and gets a fresh snapshot), so a client that never reads
    holds at most ``max_bytes`` plus its snapshot.
    """

    path: T.Path
    max_bytes: int = STREAM_QUEUE_BYTES
    queue: asyncio.Queue = field(default_factory=lambda: asyncio.Queue(maxsize=1024))
    overflowed: bool = False
    queued_bytes: int = 0
    #: the snapshot event queued by :meth:`FirebaseService.subscribe` (not counted in ``queued_bytes``)
    first: bytes | None = None

    def offer(self, payload: bytes) -> None:
        """Queue one event without ever waiting: a client that cannot keep up is cancelled instead."""
        if self.overflowed:
            return
        if self.queued_bytes + len(payload) > self.max_bytes:
            self.close(f"client too slow: more than {self.max_bytes} bytes of events pending "
                       "(ABHSMC_STREAM_QUEUE_BYTES); reconnect for a fresh snapshot")
            return
        try:
            self.queue.put_nowait(payload)
        except asyncio.QueueFull:
            # a client that cannot keep up is cancelled (it reconnects and gets a fresh snapshot)
            self.close("client too slow: more than 1024 events pending")
            return
        self.queued_bytes += len(payload)

    def taken(self, payload: bytes) -> None:
        """Account for ``payload`` having left the queue (the stream is sending it)."""
        if payload is self.first:
            self.first = None
            return
        self.queued_bytes = max(0, self.queued_bytes - len(payload))

    def close(self, reason: str) -> None:
        """Drop what is pending and end the stream with a ``cancel`` event."""
        self.overflowed = True
        while not self.queue.empty():
            self.queue.get_nowait()
        self.queued_bytes = 0
        self.queue.put_nowait(sse_event("cancel", reason))


class PreconditionFailed(Exception):
    """``if-match`` did not match the current value's ETag (HTTP 412); ``current`` is that value."""

    def __init__(self, current: Any) -> None:
        super().__init__("ETag mismatch")
        self.current = current


def etag(value: Any) -> str:
    """Firebase-style ETag of an exported JSON value (``null_etag`` for an absent node).

    Firebase documents the ETag as an opaque identifier of the value; here it is the URL-safe base64
    SHA-1 of the value's canonical JSON, so equal values have equal ETags.
    """
    import base64
    import hashlib

    if value is None:
        return "null_etag"
    canon = json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode("utf-8", "replace")
    return base64.urlsafe_b64encode(hashlib.sha1(canon).digest()).decode()


def counted_values(node: T.Node | None, path: T.Path) -> int:
    """The values (leaves) of ``node``, the node at ``path``, that count against the tree's bound: those
    outside ``robots/<id>/telemetry``, whose pushes are trimmed to ``max_pushes`` instead."""
    if node is None:
        return 0
    if len(path) >= 3 and path[0] == "robots" and path[2] == "telemetry":
        return 0
    if len(path) < 3 and isinstance(node, dict) and path[:1] in ((), ("robots",)):
        # an ancestor of the telemetry nodes: count it child by child, leaving them out
        return sum(counted_values(child, (*path, key)) for key, child in node.items())
    return sum(1 for _ in T.leaves(node, path))


def sse_event(name: str, data: Any) -> bytes:
    """One server-sent event in Firebase's framing: ``event: <name>\\ndata: <json>\\n\\n``."""
    return b"event: " + name.encode() + b"\ndata: " + T.dumps_compact(data) + b"\n\n"


def _robot_ids_touched(updates: list[T.Update], before: T.Node | None) -> set[str]:
    ids: set[str] = set()
    for path, value in updates:
        if path[:1] == ("robots",) and len(path) >= 2:
            ids.add(path[1])
        elif T.is_prefix(path, ("robots",)):
            for node in (T.get_node(before, ("robots",)), T.get_node(value, ("robots",)[len(path):])):
                if isinstance(node, dict):
                    ids.update(node)
    return ids


@dataclass(eq=False)
class _Item:
    seq: int
    method: str
    path: T.Path
    body: Any
    updates: list[T.Update]
    samples: list[tuple[str, Any]]
    done: asyncio.Future
    #: values (leaves) the write adds to the tree outside the telemetry nodes (negative: it removes some)
    values: int = 0


class _Committer:
    """One daemon thread committing queued writes in groups (one transaction per group)."""

    def __init__(self, backend: CommitBackend, service: FirebaseService, max_group: int = 512) -> None:
        self.backend = backend
        self.service = service
        self.max_group = max_group
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.fail_before = -1
        self.resume = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.groups = 0

    def submit(self, item: _Item, loop: asyncio.AbstractEventLoop) -> None:
        self.submit_many([item], loop)

    def submit_many(self, items: list[_Item], loop: asyncio.AbstractEventLoop) -> None:
        """Queue writes (in order) for one group; one queue item and one wake-up of the thread for all."""
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="abhsmc-firebase-commit", daemon=True)
                self._thread.start()
        self.queue.put((items, loop))

    def _run(self) -> None:
        while True:
            group = [self.queue.get()]
            count = len(group[0][0])
            while count < self.max_group:
                try:
                    entry = self.queue.get_nowait()
                except queue.Empty:
                    break
                group.append(entry)
                count += len(entry[0])
            loop = group[0][1]
            items = [it for its, _ in group for it in its]
            stale = [it for it in items if it.seq < self.fail_before]
            live = [it for it in items if it.seq >= self.fail_before]
            if stale:
                err = CommitFailed("an earlier write failed to commit; this write was planned on top of it "
                                   "and is refused too — retry it")
                self._deliver(loop, stale, err)
            if not live:
                continue
            try:
                self.backend.commit([u for it in live for u in it.updates], [s for it in live for s in it.samples])
                error = None
            except Exception as exc:
                error = CommitFailed(f"the database could not commit the write ({exc}); nothing was stored")
            self.groups += 1
            if error is not None:
                self.resume.clear()
            delivered = self._deliver(loop, live, error)
            if error is not None and delivered:
                self.resume.wait(30.0)

    def _deliver(self, loop: asyncio.AbstractEventLoop, items: list[_Item], error: BaseException | None) -> bool:
        try:
            loop.call_soon_threadsafe(self.service._committed, items, error)
            return True
        except RuntimeError:  # the loop is closed (shutdown): nobody is waiting for these answers
            return False


class FirebaseService:
    """Firebase RTDB semantics over a :class:`CommitBackend`.

    Parameters
    ----------
    backend : CommitBackend
        Loads the tree at start and commits writes atomically.
    publish : callable, optional
        ``publish([(robot_id, Telemetry), ...])`` called after commit with the telemetry samples a
        write produced (the websocket hub's push).
    clock_ms : callable, optional
        Server time in ms since the epoch (server values, push ids).
    keepalive_s : float
        Interval of ``keep-alive`` events on idle streams (Firebase uses about 30 s).
    admit : callable, optional
        ``admit(samples)`` called before committing a write that implies telemetry; raises to refuse
        it (the per-robot ingest rate limit).
    max_pushes, trim_slack : int
        The tree keeps the newest ``max_pushes`` children of each ``robots/<id>/telemetry`` (the
        samples themselves are in the telemetry table); a push that makes the count exceed
        ``max_pushes + trim_slack`` also deletes the oldest ones, in the same commit.
    """

    def __init__(
        self,
        backend: CommitBackend,
        publish: Callable[[list[tuple[str, Any]]], None] | None = None,
        clock_ms: Callable[[], int] | None = None,
        keepalive_s: float = 30.0,
        admit: Callable[[list[tuple[str, Any]]], None] | None = None,
        max_pushes: int = 10_000,
        trim_slack: int = 100,
        stream_queue_bytes: int = STREAM_QUEUE_BYTES,
        max_streams: int | None = None,
        max_values: int | None = None,
    ) -> None:
        self.backend = backend
        self.publish = publish
        self.clock_ms = clock_ms or (lambda: time.time_ns() // 1_000_000)
        self.push_id = PushIdGenerator(clock_ms=self.clock_ms)
        self.keepalive_s = keepalive_s
        self.admit = admit
        self.max_pushes = int(max_pushes)
        self.trim_slack = int(trim_slack)
        self.tree = FirebaseTree(backend.load_tree())
        #: values the tree may hold outside robots/<id>/telemetry (None: any); those it holds, committed,
        #: and what the writes in flight add
        self.max_values = max_values
        self.values = counted_values(self.tree.get(()), ())
        self._pending_values = 0
        self.listeners: set[Listener] = set()
        self.stream_queue_bytes = int(stream_queue_bytes)
        self.max_streams = max_streams
        #: bumped whenever the in-memory tree changes; keys the shared snapshot events of new streams
        self._tree_version = 0
        self._snapshots: dict[T.Path, tuple[int, bytes]] = {}
        self._pending_updates: list[T.Update] = []
        self._next_seq = 0
        self._committer = _Committer(backend, self)
        #: writes planned in this turn of the event loop, not yet handed to the committer
        self._turn: tuple[asyncio.AbstractEventLoop, list[_Item]] | None = None
        #: called on the loop with ``(path, updates)`` of every committed write, after the streams and the
        #: live hub saw it (the command mailbox reads the robots' acknowledgements here)
        self.committed_hooks: list[Callable[[T.Path, list[T.Update]], None]] = []
        #: big reads being encoded hold the commits back (the tree holds still meanwhile)
        self._gate = ReadGate(self._apply_committed)
        #: streams being opened (their snapshot being encoded), counted against ``max_streams``
        self._opening = 0
        #: paths whose stream snapshot a stream is encoding now (the others opened meanwhile wait for it)
        self._snapshot_renders: dict[T.Path, asyncio.Future] = {}

    # ------------------------------------------------------------------ reads
    def get(self, path: T.Path) -> T.Node | None:
        """The committed value at ``path``."""
        return self.tree.get(path)

    async def render(self, path: T.Path, pretty: bool = False) -> bytes:
        """The committed value at ``path`` encoded as a GET answers it (:func:`tree.dumps_compact`, or
        :func:`tree.dumps_pretty`); a big one a piece at a time, one state of the tree
        (:class:`readgate.ReadGate`)."""
        return await self._gate.render(lambda: self.get(path), pretty)

    def _view(self, target: T.Path, extra: list[T.Update] = ()) -> T.Node | None:
        """The value at ``target`` once every accepted write (committed or in flight) and ``extra`` apply."""
        if not self._pending_updates and not extra:
            return T.get_node(self.tree.root, target)
        return T.value_after(self.tree.root, [*self._pending_updates, *extra], target)

    # ------------------------------------------------------------------ writes
    def plan(self, method: str, path: T.Path, body: Any) -> tuple[list[T.Update], Any]:
        """Validated updates for a write, and the JSON value the response returns."""
        now = self.clock_ms()
        if method == "POST":
            path = (*path, self.push_id())
        if method in ("PUT", "POST"):
            ups = [(path, T.normalize(body, path, now, self._view(path)))]
            if method == "POST" and len(path) == 4 and path[0] == "robots" and path[2] == "telemetry":
                ups.extend(self._trim_pushes(path[:3]))
            return ups, ({"name": path[-1]} if method == "POST" else T.export(ups[0][1]))
        if method == "PATCH":
            targets = T.patch_updates(path, body, now, None)  # validates keys and overlaps
            ups = [(p, T.normalize(body[k], p, now, self._view(p))) for k, (p, _) in zip(body, targets, strict=True)]
            return ups, {k: T.export(v) for k, (_, v) in zip(body, ups, strict=True)}
        if method == "DELETE":
            return [(path, None)], None
        raise ValueError(f"not a write method: {method}")

    def _trim_pushes(self, tel_path: T.Path) -> list[T.Update]:
        """Deletes of the oldest pushes under ``robots/<id>/telemetry`` beyond :attr:`max_pushes`.

        The samples stay in the telemetry table (and its retention); the tree keeps the newest
        ``max_pushes`` per robot so memory and the ``firebase_nodes`` table stay bounded.  Trimming
        runs once ``max_pushes + trim_slack`` is exceeded, so its sort is paid every ``trim_slack``
        pushes only.
        """
        node = T.get_node(self.tree.root, tel_path)
        if not isinstance(node, dict) or len(node) <= self.max_pushes + self.trim_slack:
            return []
        excess = len(node) - self.max_pushes
        return [((*tel_path, key), None) for key in T.ordered_keys(node)[:excess]]

    def telemetry_for(self, updates: list[T.Update]) -> list[tuple[str, Any]]:
        """Telemetry samples implied by ``updates`` (validated; raises :class:`TelemetryRejected`)."""
        out: list[tuple[str, Any]] = []
        now_s = self.clock_ms() / 1000.0
        robots_before = self._view(("robots",)) if any(T.is_prefix(p, ("robots",)) for p, _ in updates) else None
        for rid in sorted(_robot_ids_touched(updates, {"robots": robots_before} if robots_before else None)):
            # robots/<id>/state: the merged state after the write is one sample, when it changed
            state_path = ("robots", rid, "state")
            if any(T.is_prefix(p, state_path) or T.is_prefix(state_path, p) for p, _ in updates):
                before = self._view(state_path)
                after = self._view(state_path, updates)
                if after is not None and after != before:
                    out.extend(self._samples(rid, state_path, T.export(after), now_s))
            # robots/<id>/telemetry/<key>: every child written (new or changed) is one sample
            tel_path = ("robots", rid, "telemetry")
            if any(T.is_prefix(p, tel_path) for p, _ in updates):
                # the whole telemetry node (or an ancestor) is written: compare every child
                before = self._view(tel_path)
                after = self._view(tel_path, updates)
                before = before if isinstance(before, dict) else {}
                if isinstance(after, dict):
                    for key in T.ordered_keys(after):
                        if before.get(key) != after[key]:
                            out.extend(self._samples(rid, (*tel_path, key), T.export(after[key]), now_s))
                elif after is not None and after != before:
                    raise TelemetryRejected(rid, tel_path, SampleValidationError([{
                        "loc": ["body"], "msg": "robots/<id>/telemetry holds samples under push ids; "
                        "POST a sample object to it instead of writing a primitive", "type": "model_type"}]))
            else:
                # writes below single children (a push): look at those children only, never copy the node
                keys = {p[3] for p, _ in updates if len(p) > 3 and p[:3] == tel_path}
                for key in T.ordered_keys(dict.fromkeys(keys)):
                    child = (*tel_path, key)
                    after = self._view(child, updates)
                    if after is not None and after != self._view(child):
                        out.extend(self._samples(rid, child, T.export(after), now_s))
        return out

    @staticmethod
    def _samples(rid: str, where: T.Path, value: Any, now_s: float) -> list[tuple[str, Any]]:
        if isinstance(value, dict) and "t" not in value and "t_robot_s" not in value:
            # firmware often sends no robot time (a state write or a push alike): the sample is stamped
            # with the receive time (the tree keeps the JSON as sent, as Firebase would)
            value = {**value, "t_robot_s": now_s}
        try:
            return [(rid, s) for s in parse_samples(rid, value, now_s=now_s)]
        except SampleValidationError as exc:
            raise TelemetryRejected(rid, where, exc) from None

    async def write(self, method: str, path: T.Path, body: Any, if_match: str | None = None) -> Any:
        """Validate, commit and apply one write; returns the response value once committed.

        Planning (validation, server values, the telemetry diff) happens synchronously on the event
        loop against the tree *including* the writes still in flight, so concurrent writes behave as if
        executed one after the other in arrival order.  The commit is handed to the committer thread,
        which groups whatever is queued into one transaction (group commit); the in-memory tree, the
        streaming listeners and the live hub see a write only after its commit.

        Raises
        ------
        FirebaseError
            Invalid data (400) — nothing stored.
        TelemetryRejected
            An implied telemetry sample is invalid (422) — nothing stored.
        PreconditionFailed
            ``if_match`` was given and is not the ETag of the current value at ``path`` (412).
        """
        if if_match is not None:
            current = T.export(self._view(path))
            if etag(current) != if_match:
                raise PreconditionFailed(current)
        updates, response = self.plan(method, path, body)
        added = sum(counted_values(v, p) - counted_values(self._view(p), p) for p, v in updates)
        if (self.max_values is not None and added > 0
                and self.values + self._pending_values + added > self.max_values):
            raise T.FirebaseError(
                f"The database is full: it holds {self.values + self._pending_values} values outside "
                f"robots/<id>/telemetry and this write adds {added}, past the limit of {self.max_values} "
                "(ABHSMC_FIREBASE_MAX_VALUES); delete what is no longer needed, nothing of this write was stored",
                status=507)
        samples = self.telemetry_for(updates)
        if samples and self.admit is not None:
            self.admit(samples)
        loop = asyncio.get_running_loop()
        item = _Item(self._next_seq, method, path, body, updates, samples, loop.create_future(), added)
        self._next_seq += 1
        self._pending_updates.extend(updates)
        self._pending_values += added
        # the writes of one turn of the event loop go to the committer together (one wake-up of its thread)
        turn = self._turn
        if turn is None or turn[0] is not loop:
            turn = self._turn = (loop, [])
            loop.call_soon(self._submit_turn, turn)
        turn[1].append(item)
        # shielded: a client going away must not stop the memory copy from following the database
        await asyncio.shield(item.done)
        return response

    def _submit_turn(self, turn: tuple[asyncio.AbstractEventLoop, list[_Item]]) -> None:
        if self._turn is turn:
            self._turn = None
        self._committer.submit_many(turn[1], turn[0])

    def _committed(self, items: list[_Item], error: BaseException | None) -> None:
        """On the loop, in commit order: apply to memory, notify streams, publish, answer (once no big
        read is being encoded: :meth:`render`)."""
        if not self._gate.hold(items, error):
            self._apply_committed(items, error)

    def _apply_committed(self, items: list[_Item], error: BaseException | None) -> None:
        for item in items:
            del self._pending_updates[: len(item.updates)]
            if error is None:
                try:
                    watched = self._snapshot_watched(item.updates)
                except Exception:  # streams are best effort: the commit stands and the writer is answered
                    log.exception("firebase: snapshot for streams failed")
                    watched = {}
                self.tree.apply(item.updates)
                self.values += item.values
                self._pending_values -= item.values
                self._tree_version += 1
                self._snapshots.clear()
                try:
                    self._notify(item.method, item.path, item.body, item.updates, watched)
                except Exception:
                    log.exception("firebase: notifying streams failed")
                try:
                    if item.samples and self.publish is not None:
                        self.publish(item.samples)
                except Exception:
                    log.exception("firebase: publishing committed samples failed")
                for hook in list(self.committed_hooks):
                    try:
                        hook(item.path, item.updates)
                    except Exception:
                        log.exception("firebase: a commit hook failed")
                if not item.done.done():
                    item.done.set_result(None)
            elif not item.done.done():
                item.done.set_exception(error)
        if error is not None:
            # every write planned on top of the failed ones is refused too (the committer skips them)
            self._committer.fail_before = self._next_seq
            self._pending_updates.clear()
            self._pending_values = 0
            self._committer.resume.set()

    # ------------------------------------------------------------------ streaming
    def streams_full(self) -> str | None:
        """Why one more stream is refused (``max_streams`` open already), else None."""
        open_now = len(self.listeners) + self._opening
        if self.max_streams is not None and open_now >= self.max_streams:
            return (f"too many event streams: {open_now} open, limit {self.max_streams} "
                    "(ABHSMC_MAX_STREAMS); try again later")
        return None

    async def subscribe(self, path: T.Path) -> Listener:
        """A new stream on ``path``; its first event is the ``put`` snapshot of the node (a big one encoded
        a piece at a time, as :meth:`render` does; the stream hears every write committed after it).

        Streams opened on the same path while the tree is unchanged share one snapshot ``bytes`` object
        (a hundred clients of the root hold one copy, not a hundred).
        """
        listener = Listener(path, max_bytes=self.stream_queue_bytes)
        self._opening += 1
        try:
            first = await self._snapshot(path)
        finally:
            self._opening -= 1
        # no await from here on: the commits a big snapshot held back apply after the listener is in
        listener.first = first
        listener.queue.put_nowait(first)  # not counted in queued_bytes: the snapshot is always sent
        self.listeners.add(listener)
        return listener

    async def _snapshot(self, path: T.Path) -> bytes:
        """The ``put`` event of the node at ``path`` now; one encoding shared by the streams that open on the
        path while the tree is unchanged, including those that open while it is being encoded."""
        while True:
            cached = self._snapshots.get(path)
            if cached is not None and cached[0] == self._tree_version:
                return cached[1]
            pending = self._snapshot_renders.get(path)
            if pending is None:
                break
            await asyncio.shield(pending)  # another stream encodes it: look again when it is done
        done = asyncio.get_running_loop().create_future()
        self._snapshot_renders[path] = done
        try:
            data = await self.render(path)
        finally:
            del self._snapshot_renders[path]
            done.set_result(None)
        first = b'event: put\ndata: {"path":"/","data":' + data + b"}\n\n"
        if len(self._snapshots) >= 64:
            self._snapshots.clear()
        self._snapshots[path] = (self._tree_version, first)
        return first

    def unsubscribe(self, listener: Listener) -> None:
        self.listeners.discard(listener)

    def _snapshot_watched(self, updates: list[T.Update]) -> dict[Listener, bytes]:
        """For listeners strictly below a written path, their value before the write (to detect change)."""
        snap = {}
        for lst in self.listeners:
            if any(len(p) < len(lst.path) and T.is_prefix(p, lst.path) for p, _ in updates):
                snap[lst] = json.dumps(T.export(self.tree.get(lst.path)), sort_keys=True).encode()
        return snap

    def _notify(self, method, path, body, updates, watched) -> None:
        if not self.listeners:
            return
        for lst in list(self.listeners):
            try:
                self._notify_one(lst, method, path, body, updates, watched)
            except Exception:
                # a watcher that fails is dropped (its client reconnects for a fresh snapshot); the write
                # and every other watcher go on
                log.exception("firebase: stream on %s failed; it is closed", T.path_str(lst.path))
                self.listeners.discard(lst)
                with contextlib.suppress(Exception):
                    lst.close("stream failed; reconnect for a fresh snapshot")

    def _notify_one(self, lst: Listener, method, path, body, updates, watched) -> None:
        L = lst.path
        if T.is_prefix(L, path):  # the request's location is at or below the listened one
            if method == "PATCH":
                lst.offer(sse_event("patch", {"path": T.path_str(path[len(L):]), "data": {
                    k: T.export(v) for k, (_, v) in zip(body, updates, strict=True)}}))
            else:  # PUT/POST/DELETE: one update (a push may add deletes of trimmed old pushes)
                for wpath, wvalue in updates:
                    if T.is_prefix(L, wpath):
                        lst.offer(sse_event("put", {"path": T.path_str(wpath[len(L):]),
                                                    "data": T.export(wvalue)}))
        elif lst in watched:  # an ancestor of the listened location was written
            now = T.export(self.tree.get(L))
            if json.dumps(now, sort_keys=True).encode() != watched[lst]:
                lst.offer(sse_event("put", {"path": "/", "data": now}))
        else:  # multi-path PATCH keys reaching below the listened location
            for upath, uvalue in updates:
                if T.is_prefix(L, upath):
                    lst.offer(sse_event("put", {"path": T.path_str(upath[len(L):]), "data": T.export(uvalue)}))
