"""The command mailbox: commands for robots that post over HTTP or the Firebase API, which zenoh cannot reach.

The page's goal, cancel, gains and controller commands for such a robot are queued here (by
:class:`MailboxTarget`, the command gateway's target for those robots); a ``mission`` (a JSON object
checked here for size and shape only) is queued the same way. The robot reads its commands with its
ingest token, by REST long-poll (``GET /api/robots/{id}/commands?wait_s=&after=``) or through the Firebase
API (each command is mirrored under ``robots/<id>/commands/<command_id>``, so a stream on that path
receives it), and acknowledges each one, accepted or refused with its reason.

Each command moves through these states, each change an event (``command_queued``,
``command_delivered``, ``command_acknowledged``, ``command_expired``) on the robot's event stream::

    pending --(robot reads it)--> delivered --(robot acks)--> acknowledged (accepted | refused, reason)
       \\________________________________\\____(ttl passes)--> expired

A mailbox is bounded per robot in count (``mailbox_max_commands``) and in JSON bytes
(``mailbox_max_bytes``): finished commands (acknowledged or expired) make room first, oldest first; when
the unfinished ones fill it a new command is refused (429 with ``Retry-After``: the time until the oldest
one expires). Commands expire ``command_ttl_s`` after they were queued unless acknowledged.

Sequence numbers start at the service's start time in milliseconds and grow by one per command, so they
keep growing across restarts of the service: a robot passes the largest one it has handled as ``after``
and never sees a command twice, and passes ``after=0`` after its own restart to get every unfinished one.
"""

from __future__ import annotations

import asyncio
import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

from backend.core.capabilities import MAILBOX_SOURCES, Capabilities
from backend.core.errors import NotFound, RateLimited, ServiceError
from backend.core.events import EventLog
from protocol.messages import CommandReply, Message

log = logging.getLogger("abhsmc.mailbox")

#: the kinds of command a mailbox carries (a ``mission``'s payload is any JSON object, checked for size only)
KINDS: tuple[str, ...] = ("goal", "cancel", "gains", "controller", "mission")
#: the command gateway's topics and the mailbox kind each becomes
TOPIC_KIND: dict[str, str] = {"cmd/goal": "goal", "cmd/cancel": "cancel", "cmd/gains": "gains",
                              "cmd/controller": "controller", "cmd/mission": "mission"}
#: the capability each kind needs
KIND_CAPABILITY: dict[str, str] = {"goal": "goal", "cancel": "cancel", "gains": "gains", "controller": "controller",
                                   "mission": "mission"}
#: largest JSON payload of one command [bytes]
MAX_PAYLOAD_BYTES = 16 * 1024
#: deepest nesting of a payload (objects and arrays)
MAX_PAYLOAD_DEPTH = 8
#: long-polls waiting at once on one robot's mailbox (more get 429)
MAX_WAITERS = 4
#: a command id as the API spells it
COMMAND_ID_PATTERN = r"^c[0-9]{1,20}$"

State = Literal["pending", "delivered", "acknowledged", "expired"]
UNFINISHED = ("pending", "delivered")


class CommandConflict(ServiceError):
    """An acknowledgement that cannot apply: the command expired, or was acknowledged otherwise (HTTP 409)."""

    status = 409


class PayloadInvalid(ServiceError):
    """A payload that is not a JSON object of bounded size and depth (HTTP 422)."""

    status = 422


def _depth(value: Any, limit: int) -> int:
    """Nesting depth of a JSON value (1 for a flat object), counting no deeper than ``limit + 1``."""
    if isinstance(value, dict):
        children = list(value.values())
    elif isinstance(value, list):
        children = value
    else:
        return 0
    if limit < 0:
        return 1
    return 1 + max((_depth(c, limit - 1) for c in children), default=0)


def check_payload(kind: str, payload: Any) -> int:
    """The JSON size [bytes] of a valid payload.

    Raises
    ------
    PayloadInvalid
        An unknown kind; a payload that is not a JSON object, nests deeper than :data:`MAX_PAYLOAD_DEPTH`,
        holds a non-finite number, or is larger than :data:`MAX_PAYLOAD_BYTES`.
    """
    if kind not in KINDS:
        raise PayloadInvalid(f"unknown command kind {kind!r}; the mailbox carries {', '.join(KINDS)}")
    if not isinstance(payload, dict):
        raise PayloadInvalid(f"the payload of a {kind} command must be a JSON object")
    if _depth(payload, MAX_PAYLOAD_DEPTH) > MAX_PAYLOAD_DEPTH:
        raise PayloadInvalid(f"the payload of a {kind} command nests deeper than {MAX_PAYLOAD_DEPTH} levels")
    try:
        text = json.dumps(payload, allow_nan=False, separators=(",", ":"))
    except (ValueError, TypeError) as exc:
        raise PayloadInvalid(f"the payload of a {kind} command is not plain JSON ({exc})") from None
    size = len(text.encode())
    if size > MAX_PAYLOAD_BYTES:
        raise PayloadInvalid(f"the payload of a {kind} command is {size} bytes; at most {MAX_PAYLOAD_BYTES}")
    return size


@dataclass
class Command:
    """One command in a robot's mailbox (times are unix s)."""

    command_id: str
    seq: int
    robot_id: str
    kind: str
    payload: dict[str, Any]
    created_s: float
    expires_s: float
    size: int
    state: State = "pending"
    accepted: bool | None = None
    reason: str | None = None
    delivered_s: float | None = None
    acked_s: float | None = None

    @property
    def finished(self) -> bool:
        return self.state not in UNFINISHED

    def for_robot(self) -> dict[str, Any]:
        """What the robot reads: id, sequence number, kind, payload, state and expiry."""
        return {"command_id": self.command_id, "seq": self.seq, "kind": self.kind, "payload": self.payload,
                "state": self.state, "created_s": self.created_s, "expires_s": self.expires_s}

    def view(self) -> dict[str, Any]:
        """Everything, for the page and the events."""
        out = self.for_robot()
        out.update(accepted=self.accepted, reason=self.reason, delivered_s=self.delivered_s, acked_s=self.acked_s)
        return out


@dataclass
class _Box:
    commands: list[Command] = field(default_factory=list)
    waiters: set[asyncio.Event] = field(default_factory=set)

    @property
    def bytes(self) -> int:
        return sum(c.size for c in self.commands)


class Mailbox:
    """Every robot's mailbox (thread-safe: commands are queued from the routes' worker threads, read on the
    event loop).

    Parameters
    ----------
    events : EventLog
        Where each state change is recorded and streamed.
    ttl_s : float
        A command expires this long after it was queued unless acknowledged [s].
    max_commands, max_bytes : int
        Bounds of one robot's mailbox (count, JSON bytes of the payloads).
    clock : callable
        Unix time [s] (tests pass their own).
    """

    def __init__(self, events: EventLog | None, ttl_s: float = 60.0, max_commands: int = 32,
                 max_bytes: int = 64 * 1024, clock: Callable[[], float] = time.time) -> None:
        self.events = events
        self.ttl_s = float(ttl_s)
        self.max_commands = int(max_commands)
        self.max_bytes = int(max_bytes)
        self.clock = clock
        self._boxes: dict[str, _Box] = {}
        self._lock = threading.Lock()
        self._seq = int(clock() * 1000)
        #: the event loop the long-polls wait on (set at start-up)
        self.loop: asyncio.AbstractEventLoop | None = None
        #: called with ``(command, change)`` after each change (``queued``, ``delivered``, ``acknowledged``,
        #: ``expired``, ``dropped``), from whichever thread made it
        self.on_change: list[Callable[[Command, str], None]] = []
        self.queued = 0
        self.refused_full = 0

    # ------------------------------------------------------------------ changes
    def _record(self, changes: list[tuple[Command, str]]) -> None:
        """Events and listeners for changes made under the lock (called after releasing it)."""
        for cmd, change in changes:
            if self.events is not None and change != "dropped":
                detail = cmd.view()
                detail.pop("payload")
                detail["request"] = cmd.payload
                self.events.add(cmd.robot_id, f"command_{change}", detail, None, "service")
            for fn in list(self.on_change):
                try:
                    fn(cmd, change)
                except Exception:  # a mirror failing must not lose the command
                    log.exception("mailbox listener failed")

    def _expire_locked(self, box: _Box, now: float, changes: list[tuple[Command, str]]) -> None:
        for c in box.commands:
            if not c.finished and now >= c.expires_s:
                c.state = "expired"
                changes.append((c, "expired"))

    def _wake(self, robot_id: str) -> None:
        box = self._boxes.get(robot_id)
        if box is not None:
            for ev in list(box.waiters):
                ev.set()

    def _wake_soon(self, robot_id: str) -> None:
        loop = self.loop
        if loop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(self._wake, robot_id)

    def post(self, robot_id: str, kind: str, payload: dict[str, Any]) -> Command:
        """Queue a command; returns it (state ``pending``).

        Raises
        ------
        PayloadInvalid
            See :func:`check_payload`.
        RateLimited
            The robot's mailbox is full of unfinished commands (429, ``limit: "mailbox"``).
        """
        size = check_payload(kind, payload)
        changes: list[tuple[Command, str]] = []
        with self._lock:
            now = self.clock()
            box = self._boxes.setdefault(robot_id, _Box())
            self._expire_locked(box, now, changes)
            # finished commands make room, oldest first
            while box.commands and (len(box.commands) >= self.max_commands or box.bytes + size > self.max_bytes):
                old = next((c for c in box.commands if c.finished), None)
                if old is None:
                    break
                box.commands.remove(old)
                changes.append((old, "dropped"))
            if len(box.commands) >= self.max_commands or box.bytes + size > self.max_bytes:
                self.refused_full += 1
                first_end = min(c.expires_s for c in box.commands)
                wait = max(1.0, first_end - now)
                unfinished = len(box.commands)
                err = RateLimited(f"the mailbox of robot {robot_id!r} is full: {unfinished} commands it has not "
                                  f"acknowledged ({box.bytes} bytes; at most {self.max_commands} commands and "
                                  f"{self.max_bytes} bytes: ABHSMC_MAILBOX_MAX_COMMANDS, ABHSMC_MAILBOX_MAX_BYTES); "
                                  "the robot must read and acknowledge them, or they expire", wait, "mailbox")
            else:
                err = None
                self._seq += 1
                cmd = Command(f"c{self._seq}", self._seq, robot_id, kind, payload, now, now + self.ttl_s, size)
                box.commands.append(cmd)
                self.queued += 1
                changes.append((cmd, "queued"))
        self._record(changes)
        if err is not None:
            raise err
        self._wake_soon(robot_id)
        return cmd

    def sweep(self) -> int:
        """Expire every overdue command of every robot; returns how many expired."""
        changes: list[tuple[Command, str]] = []
        with self._lock:
            now = self.clock()
            for box in self._boxes.values():
                self._expire_locked(box, now, changes)
        self._record(changes)
        return len(changes)

    def take(self, robot_id: str, after: int = 0) -> list[Command]:
        """The unfinished commands with ``seq > after``, oldest first; the pending ones become delivered."""
        changes: list[tuple[Command, str]] = []
        with self._lock:
            now = self.clock()
            box = self._boxes.get(robot_id)
            out: list[Command] = []
            if box is not None:
                self._expire_locked(box, now, changes)
                for c in box.commands:
                    if c.finished or c.seq <= after:
                        continue
                    if c.state == "pending":
                        c.state = "delivered"
                        c.delivered_s = now
                        changes.append((c, "delivered"))
                    out.append(c)
        self._record(changes)
        return out

    def _unread(self, robot_id: str, after: int) -> bool:
        with self._lock:
            box = self._boxes.get(robot_id)
            now = self.clock()
            return box is not None and any(not c.finished and c.seq > after and now < c.expires_s
                                           for c in box.commands)

    async def wait(self, robot_id: str, after: int, wait_s: float) -> list[Command]:
        """:meth:`take`, waiting up to ``wait_s`` [s] for a command when there is none (on the event loop).

        Raises
        ------
        RateLimited
            :data:`MAX_WAITERS` long-polls already wait on this robot's mailbox (429, ``limit: "long-poll"``).
        """
        deadline = time.monotonic() + max(0.0, wait_s)
        box = self._boxes.setdefault(robot_id, _Box()) if wait_s > 0 else None
        while box is not None and not self._unread(robot_id, after):
            left = deadline - time.monotonic()
            if left <= 0:
                break
            if len(box.waiters) >= MAX_WAITERS:
                raise RateLimited(f"{MAX_WAITERS} long-polls already wait on the commands of robot {robot_id!r}; "
                                  "one robot needs one", 1.0, "long-poll")
            ev = asyncio.Event()
            box.waiters.add(ev)
            try:
                await asyncio.wait_for(ev.wait(), left)
            except TimeoutError:
                pass
            finally:
                box.waiters.discard(ev)
        return self.take(robot_id, after)

    def ack(self, robot_id: str, command_id: str, accepted: bool = True, reason: str | None = None) -> Command:
        """The robot's acknowledgement: ``accepted``, or refused with ``reason``. Repeating the same one is
        harmless (the command is returned unchanged).

        Raises
        ------
        NotFound
            No such command in the robot's mailbox (never queued, or long dropped).
        CommandConflict
            The command expired, or was acknowledged with the other answer.
        """
        changes: list[tuple[Command, str]] = []
        try:
            with self._lock:
                now = self.clock()
                box = self._boxes.get(robot_id)
                cmd = next((c for c in box.commands if c.command_id == command_id), None) if box else None
                if cmd is None:
                    raise NotFound(f"robot {robot_id!r} has no command {command_id!r} in its mailbox (unknown, or "
                                   f"finished and dropped to make room); GET /api/robots/{robot_id}/commands lists "
                                   "the unfinished ones")
                self._expire_locked(box, now, changes)
                if cmd.state == "expired":
                    raise CommandConflict(f"command {command_id} expired at {cmd.expires_s:.3f} (unix s) before it "
                                          f"was acknowledged ({self.ttl_s:g} s after it was queued: "
                                          "ABHSMC_COMMAND_TTL_S); do not carry it out", state="expired")
                if cmd.state == "acknowledged":
                    if cmd.accepted != accepted:
                        raise CommandConflict(f"command {command_id} was already acknowledged with accepted="
                                              f"{str(cmd.accepted).lower()}", state="acknowledged")
                    return cmd
                if cmd.delivered_s is None:
                    cmd.delivered_s = now
                cmd.state = "acknowledged"
                cmd.accepted = bool(accepted)
                cmd.reason = reason if not accepted else (reason or None)
                cmd.acked_s = now
                changes.append((cmd, "acknowledged"))
                return cmd
        finally:
            self._record(changes)

    # ------------------------------------------------------------------ reads
    def commands(self, robot_id: str) -> list[Command]:
        """Every command kept for ``robot_id`` (finished ones too), oldest first."""
        self.sweep()
        with self._lock:
            box = self._boxes.get(robot_id)
            return list(box.commands) if box is not None else []

    def get(self, robot_id: str, command_id: str) -> Command | None:
        with self._lock:
            box = self._boxes.get(robot_id)
            return next((c for c in box.commands if c.command_id == command_id), None) if box else None

    def stats(self) -> dict[str, Any]:
        with self._lock:
            kept = sum(len(b.commands) for b in self._boxes.values())
            waiting = sum(len(b.waiters) for b in self._boxes.values())
        return {"queued": self.queued, "refused_full": self.refused_full, "kept": kept, "long_polls": waiting}


class MailboxTarget:
    """The command gateway's target for robots posting over HTTP or the Firebase API: a command the robot
    declared it accepts is queued in its mailbox (the reply says ``queued`` with the command's id and
    state); any other is refused with the reason (409)."""

    #: the mailbox records the commands' events itself (the gateway adds none for an accepted one)
    records_events = True

    def __init__(self, mailbox: Mailbox, registry: Any, capabilities: Capabilities) -> None:
        self.mailbox = mailbox
        self.registry = registry
        self.capabilities = capabilities

    def owns(self, robot_id: str) -> bool:
        return self.registry.source_of(robot_id) in MAILBOX_SOURCES

    def command(self, robot_id: str, topic: str, cmd: Message) -> CommandReply:
        source = self.registry.source_of(robot_id) or "http"
        kind = TOPIC_KIND.get(topic)
        if kind is None:
            return CommandReply(accepted=False, reason=f"{topic} cannot be sent to a robot that posts over "
                                                       f"{'HTTP' if source == 'http' else 'the Firebase API'}")
        why = self.capabilities.allows(robot_id, source, KIND_CAPABILITY[kind], "real")
        if why is not None:
            return CommandReply(accepted=False, reason=why)
        payload = cmd.model_dump(mode="json", exclude_none=True)
        payload.pop("schema_version", None)
        queued = self.mailbox.post(robot_id, kind, payload)
        return CommandReply(accepted=True, detail={"queued": True, "command_id": queued.command_id,
                                                   "seq": queued.seq, "kind": kind, "state": queued.state,
                                                   "expires_s": queued.expires_s})
