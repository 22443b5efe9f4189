"""Serve the ASGI app over HTTP/1.1 with Title-Case response header names (on httptools by default, or h11).

Why
---
ASGI applications (Starlette/FastAPI) emit header names in lower case, and
uvicorn's h11 protocol hands them to h11 unchanged; h11 writes header names
with exactly the casing it was given.  HTTP header names are case-insensitive
(RFC 9110 section 5.1), but the widely deployed Firebase-ESP-Client Arduino
library looks for ``"Content-Length: "`` and ``"Content-Type: "`` in the raw
response with a case-sensitive ``find``; against lower-case headers it never
finds the body length and the request fails on the ESP32.

Mechanism
---------
:class:`TitleCaseH11Protocol` is uvicorn's own :class:`~uvicorn.protocols.http.h11_impl.H11Protocol`
with its ``h11.Connection`` replaced by :class:`TitleCaseConnection`, whose
``send`` rewrites the header names of every outgoing ``Response`` and
``InformationalResponse`` event to their conventional casing
(``content-length`` -> ``Content-Length``, ``www-authenticate`` ->
``WWW-Authenticate``) before h11 serialises them.  Headers h11 adds itself
(``Transfer-Encoding``, ``Connection``) are already Title-Case.  The protocol
also closes a connection that does not complete its request line and headers
within ``header_timeout_s`` (408; see :class:`TitleCaseH11Protocol`).  Request
parsing, keep-alive, pipelining and flow control are uvicorn's and h11's,
untouched.  Nothing else in the process is patched.

The same guards on uvicorn's httptools protocol (llhttp, a C parser: a request costs less CPU) are
:class:`backend.http_tools.TitleCaseHttpToolsProtocol`, which :func:`build_config` serves by default
(``parser="h11"`` selects this module's protocol).

Use :func:`run` to serve, or :func:`build_config` for a
:class:`uvicorn.Config` (tests start a :class:`uvicorn.Server` from it in a thread).
"""

from __future__ import annotations

import functools
import weakref
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

#: header names whose conventional spelling is not plain ``str.title()``
_SPECIAL_CASE: dict[bytes, bytes] = {
    b"www-authenticate": b"WWW-Authenticate",
    b"etag": b"ETag",
    b"content-md5": b"Content-MD5",
    b"te": b"TE",
    b"x-xss-protection": b"X-XSS-Protection",
    b"content-security-policy": b"Content-Security-Policy",
    b"x-http-method-override": b"X-HTTP-Method-Override",
}


def title_case(name: bytes) -> bytes:
    """Conventional casing of an HTTP header name (``b"content-type"`` -> ``b"Content-Type"``)."""
    lower = name.lower()
    special = _SPECIAL_CASE.get(lower)
    if special is not None:
        return special
    return b"-".join(part[:1].upper() + part[1:] for part in lower.split(b"-"))


@functools.lru_cache(maxsize=512)
def _title_cached(name: bytes) -> bytes:
    return title_case(name)


def _retitle(headers: Any) -> Any:
    """The same headers with Title-Case raw names; reuses h11's already validated items."""
    try:
        from h11._headers import Headers

        return Headers([(_title_cached(raw), name, value) for raw, name, value in headers._full_items])
    except (ImportError, AttributeError):  # another h11 layout: rebuild (validated again)
        return [(_title_cached(name), value) for name, value in headers.raw_items()]


def _has_content_length(headers: Any) -> bool:
    return any(name == b"content-length" for name, _ in headers)


class TitleCaseConnection(h11.Connection):
    """An ``h11.Connection`` that writes response header names in Title-Case.

    The head of a response with a ``Content-Length`` is held back and sent together with the first part of
    its body (uvicorn writes them separately: two ``send`` system calls, and two TCP segments, per answer
    instead of one). A response without one (a stream) is sent at once, so a stream's head never waits.
    """

    _held: bytes | None = None

    def send(self, event: h11.Event) -> bytes | None:  # type: ignore[override]
        if type(event) is h11.Response and _has_content_length(event.headers):
            data = super().send(event)
            self._held = (self._held or b"") + (data or b"")
            return b""
        data = super().send(event)
        held = self._held
        if held is not None:
            self._held = None
            return held + (data or b"")
        return data

    def send_with_data_passthrough(self, event: h11.Event):  # type: ignore[override]
        if type(event) is h11.Response:
            event = h11.Response(status_code=event.status_code, headers=_retitle(event.headers),
                                 reason=event.reason, http_version=event.http_version)
        elif type(event) is h11.InformationalResponse:
            event = h11.InformationalResponse(status_code=event.status_code, headers=_retitle(event.headers),
                                              reason=event.reason, http_version=event.http_version)
        return super().send_with_data_passthrough(event)


#: default time a connection has to send its request line and headers [s] (``ABHSMC_HEADER_TIMEOUT_S``)
HEADER_TIMEOUT_S = 5.0
#: default time a request has to send its body once its headers are in [s] (``ABHSMC_BODY_TIMEOUT_S``)
BODY_TIMEOUT_S = 10.0
#: a request answered before its body was all in is closed this long after the answer [s]
EARLY_ANSWER_CLOSE_S = 1.0
#: default connections open at once from one client address (``ABHSMC_MAX_CONNECTIONS_PER_CLIENT``)
MAX_CONNECTIONS_PER_CLIENT = 512


class ConnectionCap:
    """The cap of connections open at once from one client address, for a uvicorn HTTP protocol.

    The protocol class has ``max_connections_per_client`` and its own ``_open_by_address`` table (client
    address -> its open transports; weak, so a closed connection leaves by itself), shared by the
    connections of one server (see :func:`protocol_class`)."""

    max_connections_per_client: int = MAX_CONNECTIONS_PER_CLIENT
    _open_by_address: dict[str, weakref.WeakSet] = {}

    def _admit_address(self, transport) -> str | None:  # noqa: ANN001
        """None if one more connection from the peer's address is allowed, else the reason."""
        peer = transport.get_extra_info("peername")
        if not isinstance(peer, tuple) or not peer:
            return None
        address = str(peer[0])
        table = self._open_by_address
        open_ = table.get(address)
        if open_ is None:
            open_ = table[address] = weakref.WeakSet()
        # a closed transport leaves the weak set once freed: its size is the count, scanned only near the cap
        if len(open_) >= self.max_connections_per_client:
            live = sum(1 for t in list(open_) if not t.is_closing())
            if live >= self.max_connections_per_client:
                return (f"{live} connections are open from {address}, the limit is "
                        f"{self.max_connections_per_client} (ABHSMC_MAX_CONNECTIONS_PER_CLIENT); close some")
        open_.add(transport)
        if len(table) > 1024:  # forget addresses whose connections are all gone
            for a in [a for a, ts in table.items() if not len(ts)]:
                del table[a]
        return None

    def refuse_if_over_cap(self, transport) -> bool:  # noqa: ANN001
        """Answer 503 with the reason and close if the peer's address has too many connections open."""
        refused = self._admit_address(transport)
        if refused is None:
            return False
        body = b'{"detail":"too many connections: %s"}' % refused.encode()
        transport.write(b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\n"
                        b"Retry-After: 1\r\nContent-Length: %d\r\nConnection: close\r\n\r\n%s" % (len(body), body))
        transport.close()
        return True


class TitleCaseH11Protocol(ConnectionCap, H11Protocol):
    """uvicorn's h11 protocol, writing Title-Case response header names, with a request-header time-out.

    h11 has no time-out of its own, and uvicorn's keep-alive time-out only covers a connection that
    sends nothing *between* requests; a client that opens a connection and then sends nothing, or
    dribbles its headers one byte at a time, would hold a connection (and its buffers) for ever. Here a
    timer of :attr:`header_timeout_s` seconds runs from ``connection_made`` until h11 has parsed the
    request line and every header, and again from the first byte of each further request on a
    keep-alive connection. When it fires the connection is answered ``408 Request Timeout`` (JSON body
    saying why) if it sent anything, and closed. A request whose headers are complete is never touched
    by it.

    The body has its own timer: :attr:`body_timeout_s` seconds from the end of the headers until the
    last byte of the body (a request that trickles its body, or announces a ``Content-Length`` and
    sends nothing, is answered 408 if nothing was answered yet, and closed). The response and
    websocket traffic are not timed here.

    At most :attr:`max_connections_per_client` connections (kept-alive, streaming and upgraded to
    websockets included) are open at once from one client address; one more is answered ``503`` with
    the reason and closed before anything of it is read.
    """

    header_timeout_s: float = HEADER_TIMEOUT_S
    body_timeout_s: float = BODY_TIMEOUT_S
    max_connections_per_client: int = MAX_CONNECTIONS_PER_CLIENT
    #: client address -> its open transports (shared by the connections of one server: see
    #: :func:`protocol_class`); weak, so a closed connection leaves by itself
    _open_by_address: dict[str, weakref.WeakSet] = {}

    def __init__(self, config, server_state, app_state, _loop=None) -> None:  # noqa: ANN001
        super().__init__(config, server_state, app_state, _loop)
        old = self.conn
        self.conn = TitleCaseConnection(h11.SERVER, old._max_incomplete_event_size)
        self._header_timer = None
        self._body_timer = None
        self._header_bytes = 0
        self.header_timeouts = 0

    # ------------------------------------------------------------------ request-header time-out
    def connection_made(self, transport) -> None:  # noqa: ANN001
        super().connection_made(transport)
        if self.refuse_if_over_cap(transport):
            return
        self._arm_header_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_header_timer()
        self._cancel_body_timer()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self.conn.their_state is h11.IDLE:
            self._header_bytes += len(data)
            if self._header_timer is None:
                self._arm_header_timer()  # first bytes of a further request on a kept-alive connection
        super().data_received(data)
        if self.transport.get_protocol() is not self:
            # upgraded to a websocket: its protocol owns the connection now, and this request's h11 state
            # stays in SEND_BODY for good, so no time-out of this protocol may fire on it any more
            self._cancel_header_timer()
            self._cancel_body_timer()
            return
        state = self.conn.their_state
        if state is not h11.IDLE:  # request line and headers parsed (or an error)
            self._cancel_header_timer()
            self._header_bytes = 0
        if state is h11.SEND_BODY:
            if self._body_timer is None:
                self._body_timer = self.loop.call_later(self.body_timeout_s, self._on_body_timeout)
        else:
            self._cancel_body_timer()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        # answered before the request's body was all in (a refused token, a body over the limit): the
        # client gets a moment to read the answer (closing at once would reset a client still sending),
        # then the connection is closed rather than kept for the rest of a body nobody will read
        if self.conn.their_state is h11.SEND_BODY and not self.transport.is_closing():
            self._cancel_body_timer()
            self.loop.call_later(EARLY_ANSWER_CLOSE_S, self._close_unless_done, getattr(self, "cycle", None))

    def _close_unless_done(self, cycle) -> None:
        # only if that request's body is still coming: once it is in, the connection has moved on to the
        # client's next request, which must not lose its answer
        if (not self.transport.is_closing() and getattr(self, "cycle", None) is cycle
                and self.conn.their_state is h11.SEND_BODY):
            self.transport.close()

    # ------------------------------------------------------------------ request-body time-out
    def _cancel_body_timer(self) -> None:
        if self._body_timer is not None:
            self._body_timer.cancel()
            self._body_timer = None

    def _on_body_timeout(self) -> None:
        self._body_timer = None
        if self.transport.is_closing() or self.conn.their_state is not h11.SEND_BODY:
            return
        self.body_timeouts = getattr(self, "body_timeouts", 0) + 1
        cycle = getattr(self, "cycle", None)
        if cycle is None or not getattr(cycle, "response_started", False):
            body = (b'{"detail":"request body not complete within %g s of its headers; send the whole body '
                    b'at once"}' % self.body_timeout_s)
            self.transport.write(b"HTTP/1.1 408 Request Timeout\r\nContent-Type: application/json\r\n"
                                 b"Content-Length: %d\r\nConnection: close\r\n\r\n%s" % (len(body), body))
        if cycle is not None:  # the route waiting for the body sees the client gone
            cycle.disconnected = True
            cycle.message_event.set()
        self.transport.close()

    def _arm_header_timer(self) -> None:
        self._cancel_header_timer()
        self._header_timer = self.loop.call_later(self.header_timeout_s, self._on_header_timeout)

    def _cancel_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _on_header_timeout(self) -> None:
        self._header_timer = None
        if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
            return
        self.header_timeouts += 1
        if self._header_bytes:
            body = (b'{"detail":"request line and headers not complete within %g s; send the whole request '
                    b'header at once"}' % self.header_timeout_s)
            self.transport.write(b"HTTP/1.1 408 Request Timeout\r\nContent-Type: application/json\r\n"
                                 b"Content-Length: %d\r\nConnection: close\r\n\r\n%s" % (len(body), body))
        self.transport.close()


#: the request parsers :func:`build_config` can serve with (see :data:`DEFAULT_PARSER`)
PARSERS = ("httptools", "h11")


def _default_parser() -> str:
    try:
        import httptools  # noqa: F401
    except ImportError:  # pragma: no cover - httptools is a dependency; h11 is the pure-Python fallback
        return "h11"
    return "httptools"


#: the parser served by default: httptools (llhttp, in C; :mod:`backend.http_tools`) when it is installed
DEFAULT_PARSER = _default_parser()


def protocol_class(header_timeout_s: float = HEADER_TIMEOUT_S, body_timeout_s: float = BODY_TIMEOUT_S,
                   max_connections_per_client: int = MAX_CONNECTIONS_PER_CLIENT, parser: str = "h11") -> type:
    """The service's HTTP protocol with its time-outs [s] and its cap of connections per client address.

    ``parser`` is ``"h11"`` (:class:`TitleCaseH11Protocol`) or ``"httptools"``
    (:class:`backend.http_tools.TitleCaseHttpToolsProtocol`, the same guards). Each call makes a new
    class, with its own table of open connections (one per server)."""
    for name, value in (("header_timeout_s", header_timeout_s), ("body_timeout_s", body_timeout_s),
                        ("max_connections_per_client", max_connections_per_client)):
        if not value > 0:
            raise ValueError(f"{name} must be > 0, got {value!r}")
    if parser == "h11":
        base: type = TitleCaseH11Protocol
    elif parser == "httptools":
        from backend.http_tools import TitleCaseHttpToolsProtocol

        base = TitleCaseHttpToolsProtocol
    else:
        raise ValueError(f"parser must be one of {', '.join(PARSERS)}, got {parser!r}")
    return type(base.__name__, (base,), {
        "header_timeout_s": float(header_timeout_s), "body_timeout_s": float(body_timeout_s),
        "max_connections_per_client": int(max_connections_per_client), "_open_by_address": {}})


#: the longest websocket message a client may send [bytes, after permessage-deflate]: the app's limit of
#: 64 Ki characters at up to 4 bytes each (longer messages are closed with 1009, "message too big")
WS_MAX_MESSAGE_BYTES = 4 * 64 * 1024
#: the pongs a websocket may have waiting in its write buffer [bytes] before its pings are no longer read
WS_PONG_BUFFER_BYTES = 256 * 1024


def websocket_protocol():
    """uvicorn's websocket protocol, whose answers to pings wait for the peer to read.

    The protocol writes a pong for every ping without looking at its write buffer: a client that sends pings
    and never reads grew the service's memory by 15 MB/s. Here, once :data:`WS_PONG_BUFFER_BYTES` are
    waiting, reading from that socket pauses until the buffer drains (TCP's own back-pressure on the peer).
    """
    from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

    class PongsWaitForTheReader(WebSocketsSansIOProtocol):
        paused_for_pongs = False

        def handle_ping(self) -> None:
            super().handle_ping()
            if not self.paused_for_pongs and self.transport.get_write_buffer_size() > WS_PONG_BUFFER_BYTES:
                self.paused_for_pongs = True
                self.transport.pause_reading()

        def resume_writing(self) -> None:
            super().resume_writing()
            if self.paused_for_pongs:
                self.paused_for_pongs = False
                if not self.read_paused:  # (the app's own pause, while its queue is full, stays)
                    self.transport.resume_reading()

    return PongsWaitForTheReader


def build_config(app: Any, host: str = "127.0.0.1", port: int = 8000,
                 header_timeout_s: float | None = None, parser: str | None = None, **kwargs: Any):
    """A :class:`uvicorn.Config` serving ``app`` with the service's HTTP protocol.

    ``parser`` is ``"httptools"`` or ``"h11"`` (default :data:`DEFAULT_PARSER`); both write Title-Case
    header names and carry the same guards. ``header_timeout_s`` [s] is the request-header time-out
    (default: the app's ``settings.header_timeout_s`` when it has one, else :data:`HEADER_TIMEOUT_S`); the
    body time-out and the connections per client address are the app's ``settings.body_timeout_s`` and
    ``settings.max_connections_per_client`` (else :data:`BODY_TIMEOUT_S`, :data:`MAX_CONNECTIONS_PER_CLIENT`).

    Every request goes through the whole application, middleware included (the Host check, the
    token-in-URL refusal, the body limit). Extra keyword arguments go to :class:`uvicorn.Config`
    (``log_level``, ``timeout_keep_alive``, ``access_log``, ...).  ``http`` and ``workers`` are fixed
    (one process, this protocol).
    """
    import uvicorn

    if "http" in kwargs:
        raise TypeError("build_config fixes http= to the service's protocol; choose it with parser=")
    settings = getattr(getattr(app, "state", None), "settings", None)
    if header_timeout_s is None:
        header_timeout_s = getattr(settings, "header_timeout_s", HEADER_TIMEOUT_S)
    protocol = protocol_class(header_timeout_s, getattr(settings, "body_timeout_s", BODY_TIMEOUT_S),
                              getattr(settings, "max_connections_per_client", MAX_CONNECTIONS_PER_CLIENT),
                              parser or DEFAULT_PARSER)
    kwargs.setdefault("access_log", False)
    kwargs.setdefault("lifespan", "on")
    # a client's websocket message is read whole (and inflated) before the app sees it: 16 MiB by default,
    # where the app refuses anything over 64 Ki characters (backend/core/routers/ws.py)
    kwargs.setdefault("ws_max_size", WS_MAX_MESSAGE_BYTES)
    kwargs.setdefault("ws", websocket_protocol())
    return uvicorn.Config(app, host=host, port=port, http=protocol, workers=1, **kwargs)


def run(app: Any, host: str = "127.0.0.1", port: int = 8000, **kwargs: Any) -> None:
    """Serve ``app`` until interrupted (blocking), with Title-Case response headers."""
    import uvicorn

    uvicorn.Server(build_config(app, host, port, **kwargs)).run()


def main(argv: list[str] | None = None) -> int:
    """``python -m backend.http11 [--host H] [--port P] [--data-dir D] [--parser P]``: the service, settings from ``ABHSMC_*``.

    A minimal launcher (no token generation, no banner) used by the durability test and the HTTP
    ingest benchmark; ``abhsmc serve`` is the user-facing command.
    """
    import argparse

    parser = argparse.ArgumentParser(prog="python -m backend.http11", description=main.__doc__)
    parser.add_argument("--host", default=None)
    parser.add_argument("--port", type=int, default=None)
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--parser", choices=PARSERS, default=None,
                        help=f"HTTP request parser (default {DEFAULT_PARSER})")
    args = parser.parse_args(argv)
    from backend.app import create_app
    from backend.core.settings import Settings

    overrides = {k: v for k, v in (("host", args.host), ("port", args.port), ("data_dir", args.data_dir))
                 if v is not None}
    settings = Settings(**overrides)
    run(create_app(settings), settings.host, settings.port, log_level="warning",
        header_timeout_s=settings.header_timeout_s, parser=args.parser)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
