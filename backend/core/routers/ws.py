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
from backend.core.hub import Client
from backend.core.latest import LatestState
from backend.core.registry import RobotRegistry
from backend.core.samples import json_constant
from backend.core.settings import Settings
from protocol.live import (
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
#: how long a socket that must authenticate may take to send its auth message
AUTH_TIMEOUT_S = 10.0
#: close code for a refused or missing token (the websocket counterpart of HTTP 401)
CLOSE_UNAUTHORIZED = 4401


async def _authenticate(ws: WebSocket) -> str | None:
    """None if the socket may read, else the reason to close it with 4401.

    A token in the URL is always refused; when reading needs a token and the upgrade request carried no
    good ``Authorization`` header, the first message must be ``{"type": "auth", "token": "..."}``
    (:class:`protocol.live.AuthRequest`)."""
    if token_in_url(ws.scope.get("query_string", b"")):
        return "tokens in URLs are refused: send {\"type\": \"auth\", \"token\": ...} as the first message"
    if not websocket_needs_token(ws):
        return None
    try:
        event = await asyncio.wait_for(ws.receive(), AUTH_TIMEOUT_S)
    except TimeoutError:
        return f"no auth message within {AUTH_TIMEOUT_S:g} s: send {{\"type\": \"auth\", \"token\": ...}} first"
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
        targets = [r for r in robots if r not in client.robots]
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
    """The close reason when ``max_websockets`` sockets are already open, else None."""
    if hub.sockets >= settings.max_websockets:
        return (f"try again later: {hub.sockets} connections open, limit {settings.max_websockets} "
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
    reason = await _authenticate(ws)
    if reason is not None:
        if reason:  # "" = the client left before authenticating
            with contextlib.suppress(Exception):
                await ws.close(code=CLOSE_UNAUTHORIZED, reason=reason.encode()[:123].decode("utf-8", "ignore"))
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
                await _subscribe(settings, registry, latest, client, first)
        while True:
            event = await ws.receive()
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
