"""Websocket ``/ws``: snapshot then live messages (see docs/service.md for every message type)."""

from __future__ import annotations

import asyncio
import contextlib
import functools
import time

from fastapi import APIRouter, WebSocket
from starlette.concurrency import run_in_threadpool

from backend.core import strictjson
from backend.core.auth import token_in_url, websocket_needs_token, websocket_token_ok
from backend.core.deps import HubDep, LatestDep, RegistryDep, SettingsDep
from backend.core.errors import NotFound
from backend.core.hosts import close_if_foreign_origin
from backend.core.latest import LatestState
from backend.core.outbox import Client
from backend.core.registry import RobotRegistry
from backend.core.samples import json_constant
from backend.core.settings import Settings
from protocol.live import (
    MAX_SUBSCRIBE_ROBOTS,
    AuthRequest,
    ClientMessageError,
    Error,
    Hello,
    PingRequest,
    Pong,
    RobotInfo,
    Subscribed,
    SubscribeRequest,
    UnsubscribeRequest,
    dumps,
    parse_client_message,
)

router = APIRouter(tags=["websocket"])

#: the longest text frame a client may send [characters]; longer ones are refused with an error
MAX_CLIENT_MESSAGE = 64 * 1024
#: deepest nesting of arrays/objects accepted in a client message (a subscribe needs 2)
MAX_MESSAGE_DEPTH = 32
#: close code for a refused or missing token (the websocket counterpart of HTTP 401)
CLOSE_UNAUTHORIZED = 4401
#: close code of a socket that did not authenticate and subscribe in time (policy violation)
CLOSE_TOO_LATE = 1008


class Pending:
    """A websocket that has not yet authenticated and subscribed.

    These have their own quota (``ws_unauthenticated``) and a short time-out
    (``ws_unauthenticated_timeout_s``), so sockets that never authenticate cannot hold the connection
    cap: when the quota is full, the oldest pending socket that has sent nothing gives way to the new
    one (else the oldest), and a viewer who connects always gets in."""

    def __init__(self, deadline_s: float):
        self.deadline_s = deadline_s  # loop time
        self.spoke = False  # it has sent a message
        self.gone = asyncio.Event()  # set: close it (it gave way, or its time is up)
        self.reason = ""

    def give_way(self, reason: str) -> None:
        self.reason = reason
        self.gone.set()


def _admit_pending(settings: Settings, hub, entry: Pending) -> None:
    """Register ``entry``; when the quota is full the oldest silent pending socket gives way (else the
    oldest)."""
    pending = hub.pending_sockets
    while len(pending) >= settings.ws_unauthenticated:
        victim_id = next((k for k, p in pending.items() if not p.spoke and not p.gone.is_set()), None)
        if victim_id is None:
            victim_id = next(iter(pending))
        victim = pending.pop(victim_id)
        victim.give_way(f"try again later: gave way to a newer connection; at most {settings.ws_unauthenticated} "
                        "connections may wait to authenticate and subscribe (ABHSMC_WS_UNAUTHENTICATED)")
    pending[id(entry)] = entry


async def _receive(ws: WebSocket, entry: Pending | None) -> dict:
    """``ws.receive()``, unless ``entry`` (a pending socket) gives way or runs out of time first:
    then ``{"type": "abhsmc.gone", "reason": ...}``."""
    if entry is None:
        return await ws.receive()
    loop = asyncio.get_running_loop()
    recv = asyncio.ensure_future(ws.receive())
    gone = asyncio.ensure_future(entry.gone.wait())
    try:
        await asyncio.wait({recv, gone}, timeout=max(0.0, entry.deadline_s - loop.time()),
                           return_when=asyncio.FIRST_COMPLETED)
        if not recv.done() and not entry.gone.is_set():
            # a busy loop may reach this socket after its deadline although its message is waiting: let
            # the receive take what is already there before calling the socket silent
            for _ in range(3):
                await asyncio.sleep(0)
    finally:
        gone.cancel()
    if recv.done():
        entry.spoke = True
        return recv.result()
    recv.cancel()
    with contextlib.suppress(BaseException):
        await recv
    return {"type": "abhsmc.gone", "reason": entry.reason or "time out"}


async def _authenticate(ws: WebSocket, entry: Pending | None = None, timeout_s: float = 5.0) -> str | None:
    """None if the socket may read, else the reason to close it with 4401.

    A token in the URL is always refused; when reading needs a token and the upgrade request carried no
    good ``Authorization`` header, the first message must be ``{"type": "auth", "token": "..."}``
    (:class:`protocol.live.AuthRequest`)."""
    if token_in_url(ws.scope.get("query_string", b"")):
        return "tokens in URLs are refused: send {\"type\": \"auth\", \"token\": ...} as the first message"
    if not websocket_needs_token(ws):
        return None
    event = await _receive(ws, entry)
    if event["type"] == "abhsmc.gone":
        if entry is not None and entry.reason:
            return entry.reason
        return f"no auth message within {timeout_s:g} s: send {{\"type\": \"auth\", \"token\": ...}} first"
    if event["type"] == "websocket.disconnect":
        return ""
    text = event.get("text")
    msg = None
    if isinstance(text, str) and len(text) <= MAX_CLIENT_MESSAGE:
        with contextlib.suppress(strictjson.JsonRefused):
            msg = strictjson.loads(text, MAX_MESSAGE_DEPTH, parse_constant=json_constant)
    try:
        request = parse_client_message(msg)
    except ClientMessageError as exc:
        if exc.message_type == "auth":  # an auth message with a malformed token: say what is wrong with it
            return str(exc)
        request = None
    if not isinstance(request, AuthRequest):
        return "the first message must be {\"type\": \"auth\", \"token\": ...} (reading needs the viewer token)"
    return websocket_token_ok(ws, request.token)


def _error(client: Client, message: str) -> None:
    # scrubbed: a message may quote the client's text, and a lone surrogate cannot be sent as UTF-8
    client.offer_control(dumps(Error(message=strictjson.scrub(message))))


async def _subscribe(settings: Settings, registry: RobotRegistry, latest: LatestState, client: Client,
                     request: SubscribeRequest) -> None:
    """Add ``request.robots`` to the client's subscription, answer ``subscribed``, queue the snapshots."""
    hub = client.hub
    robots = request.robots
    seconds = settings.ws_snapshot_s if request.snapshot_s is None else request.snapshot_s
    enc = client.map_encoding if request.map_encoding is None else request.map_encoding
    client.map_encoding = enc
    if "*" in robots:
        client.all_robots = True
        targets = [r["robot_id"] for r in registry.list()]
    else:
        targets = list(dict.fromkeys(r for r in robots if r not in client.robots))
        if not client.all_robots and len(client.robots) + len(targets) > MAX_SUBSCRIBE_ROBOTS:
            # the ids of one subscribe are capped by the message model; their sum across messages is here
            _error(client, f"a subscription holds at most {MAX_SUBSCRIBE_ROBOTS} robot ids: it has "
                           f"{len(client.robots)}, this subscribe adds {len(targets)}; unsubscribe some first, "
                           "or subscribe to \"*\" for every robot; nothing was added")
            return
        client.robots.update(robots)
    known = [r for r in targets if registry.known(r)]
    unknown = [r for r in targets if not registry.known(r)]
    client.offer_control(dumps(Subscribed(robots=sorted(client.robots) if not client.all_robots else ["*"],
                                          snapshots=known, unknown=unknown)))
    for rid in known:
        client.hold(rid)
    for rid in known:
        try:
            text, n = await run_in_threadpool(hub.shared_snapshot, rid, (float(seconds), enc),
                                              functools.partial(latest.snapshot, rid, float(seconds), enc))
        except NotFound:
            client.holding.pop(rid, None)
            continue
        client.release(rid, text, n, hub.telemetry_after(rid, n))


#: close code for a connection over ``max_websockets`` (RFC 6455 "try again later")
CLOSE_TRY_AGAIN = 1013


def _over_capacity(settings: Settings, hub) -> str | None:
    """The close reason when ``max_websockets`` authenticated and subscribed sockets are already open,
    else None (sockets still waiting to do so have their own quota, :class:`Pending`)."""
    admitted = hub.sockets - len(hub.pending_sockets)
    if admitted >= settings.max_websockets:
        return (f"try again later: {admitted} connections open, limit {settings.max_websockets} "
                "(ABHSMC_MAX_WEBSOCKETS)")
    return None


@router.websocket("/ws")
async def websocket_endpoint(ws: WebSocket, settings: SettingsDep, hub: HubDep, registry: RegistryDep,
                             latest: LatestDep) -> None:
    """Admission (connection cap), then :func:`_serve`."""
    full = _over_capacity(settings, hub)
    if full is not None:
        await ws.accept()
        with contextlib.suppress(Exception):
            await ws.close(code=CLOSE_TRY_AGAIN, reason=full)
        return
    hub.sockets += 1
    try:
        await _serve(ws, settings, hub, registry, latest)
    finally:
        hub.sockets -= 1


async def _serve(ws: WebSocket, settings: Settings, hub, registry: RobotRegistry, latest: LatestState) -> None:
    """One admitted connection: authenticate, hello, then subscriptions and live messages."""
    await ws.accept()
    if await close_if_foreign_origin(ws):  # a page of another site (4403); see backend/core/hosts.py
        return
    timeout_s = settings.ws_unauthenticated_timeout_s
    entry = Pending(asyncio.get_running_loop().time() + timeout_s)
    _admit_pending(settings, hub, entry)
    try:
        await _serve_pending(ws, settings, hub, registry, latest, entry)
    finally:
        hub.pending_sockets.pop(id(entry), None)


def _promote(hub, entry: Pending | None) -> None:
    """The socket has authenticated and subscribed: it leaves the pending quota."""
    if entry is not None:
        hub.pending_sockets.pop(id(entry), None)


async def _serve_pending(ws: WebSocket, settings: Settings, hub, registry: RobotRegistry, latest: LatestState,
                         entry: Pending) -> None:
    timeout_s = settings.ws_unauthenticated_timeout_s
    reason = await _authenticate(ws, entry, timeout_s)
    if reason is not None:
        if reason:  # "" = the client left before authenticating
            code = CLOSE_TRY_AGAIN if reason.startswith("try again later") else CLOSE_UNAUTHORIZED
            with contextlib.suppress(Exception):
                await ws.close(code=code, reason=reason.encode()[:123].decode("utf-8", "ignore"))
        return
    client = hub.add_client(ws.send_text)
    client.offer_control(dumps(Hello(server_time_s=time.time(), robots=[RobotInfo(**r) for r in registry.list()],
                                     telemetry_hz=settings.ws_telemetry_hz, snapshot_s=settings.ws_snapshot_s)))
    sender = asyncio.create_task(client.run_sender())

    async def receive_loop() -> None:
        q = ws.query_params.get("robots")
        if q:
            try:
                first = parse_client_message({"type": "subscribe", "robots": q.split(",")})
            except ClientMessageError as exc:
                _error(client, f"?robots=: {exc}")
            else:
                _promote(hub, entry)  # subscribed: out of the waiting quota before its snapshots are built
                await _subscribe(settings, registry, latest, client, first)
        while True:
            waiting = entry if id(entry) in hub.pending_sockets else None
            event = await _receive(ws, waiting)
            if event["type"] == "abhsmc.gone":
                if entry.reason:
                    client.disconnect(CLOSE_TRY_AGAIN, entry.reason)
                else:
                    client.disconnect(CLOSE_TOO_LATE, f"no subscribe within {timeout_s:g} s of connecting: send "
                                                      "{\"type\": \"subscribe\", \"robots\": [...]} "
                                                      "(ABHSMC_WS_UNAUTHENTICATED_TIMEOUT_S)")
                return
            if event["type"] == "websocket.disconnect":
                return
            text = event.get("text")
            if text is None:
                _error(client, "binary frames are not read: send each message as a JSON text frame")
                continue
            if len(text) > MAX_CLIENT_MESSAGE:
                _error(client, f"message too large: {len(text)} characters, the limit is {MAX_CLIENT_MESSAGE}; "
                               "send shorter messages (e.g. fewer robot ids per subscribe)")
                continue
            try:
                msg = strictjson.loads(text, MAX_MESSAGE_DEPTH, parse_constant=json_constant)
            except strictjson.JsonRefused as exc:  # also nesting, long integers, duplicate keys, lone surrogates
                what = (f"invalid JSON at line {exc.position[0]} column {exc.position[1]}" if exc.position
                        else exc.message)
                _error(client, f"{what}: send one JSON object per text frame, e.g. {{\"type\": \"ping\"}}")
                continue
            try:
                request = parse_client_message(msg)
            except ClientMessageError as exc:
                _error(client, str(exc))
                continue
            if isinstance(request, SubscribeRequest):
                _promote(hub, entry)
                await _subscribe(settings, registry, latest, client, request)
            elif isinstance(request, UnsubscribeRequest):
                if request.robots == ["*"]:
                    client.all_robots = False
                    client.robots.clear()
                else:
                    for r in request.robots:
                        client.robots.discard(r)
                client.offer_control(dumps(Subscribed(robots=sorted(client.robots)), exclude_none=True))
            elif isinstance(request, PingRequest):
                client.offer_control(dumps(Pong(server_time_s=time.time(), id=request.id)))
            # AuthRequest: already allowed to read (a page sends the token it holds whether or not it is needed)

    receiver = asyncio.create_task(receive_loop())
    closer = asyncio.create_task(client.done.wait())
    try:
        await asyncio.wait({receiver, closer, sender}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        hub.remove_client(client)
        for t in (receiver, closer, sender):
            t.cancel()
        for t in (receiver, closer, sender):
            with contextlib.suppress(BaseException):
                await t
        if client.close_reason is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(ws.close(code=client.close_code, reason=client.close_reason[:120]), 2.0)
