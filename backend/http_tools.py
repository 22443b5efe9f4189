"""The service's HTTP/1.1 protocol on httptools (llhttp, in C), with every guard of :mod:`backend.http11`.

Why
---
uvicorn's h11 protocol parses each request and serialises each answer in pure Python (h11's state
machine, its header validation, an event object per part); at a few thousand single-sample requests
per second that is a good share of a request's CPU. uvicorn's httptools protocol hands the parsing to
llhttp, the parser of Node.js, and writes the answer itself. It has none of the guards the service's
h11 protocol adds, so :class:`TitleCaseHttpToolsProtocol` carries them all:

* Title-Case response header names (``Content-Length``, ``WWW-Authenticate``: the Firebase-ESP-Client
  library finds them with a case-sensitive search; see :mod:`backend.http11`), and an answer with a
  ``Content-Length`` written as one piece (head and body in one ``send``);
* the request-header time-out (408 if anything was sent, a silent close if nothing was) and the
  request-body time-out (408 unless an answer was already started), both as in
  :class:`backend.http11.TitleCaseH11Protocol`;
* a request answered before its body was all in is closed :data:`~backend.http11.EARLY_ANSWER_CLOSE_S`
  after the answer unless the body has come by then;
* at most ``max_connections_per_client`` connections from one client address (503 with the reason);
* a cap on the size of a request line and its headers (``h11_max_incomplete_event_size`` of the
  uvicorn config, the limit h11 enforces: 16 KiB by default), answered ``431`` with the reason; llhttp
  has no limit of its own;
* after a websocket upgrade, no time-out of this protocol fires on the connection (the websocket
  protocol owns it);
* the request rules h11 enforces and llhttp does not: exactly one ``Host`` in an HTTP/1.1 request,
  no transfer coding but ``chunked`` (400 with the reason, as h11's 400), and a request target that is
  a path (an absolute URL is refused, where llhttp would serve its path under the ``Host`` header).

Request parsing, keep-alive, pipelining, ``Expect: 100-continue`` and flow control are uvicorn's.
Token before body, the body limit, the Host check and the token-in-URL refusal are ASGI middleware and
see every request whichever protocol parsed it.
"""

from __future__ import annotations

import contextvars
import time
import urllib.parse
from typing import Any

import httptools
from uvicorn.protocols.http import httptools_impl
from uvicorn.protocols.http.flow_control import service_unavailable
from uvicorn.protocols.http.httptools_impl import (
    HEADER_RE,
    HEADER_VALUE_RE,
    STATUS_LINE,
    HttpToolsProtocol,
)
from uvicorn.protocols.utils import get_client_addr, get_path_with_query_string

from backend.http11 import (
    BODY_TIMEOUT_S,
    EARLY_ANSWER_CLOSE_S,
    HEADER_TIMEOUT_S,
    MAX_CONNECTIONS_PER_CLIENT,
    ConnectionCap,
    _title_cached,
)

#: request size before the end of the headers when the uvicorn config gives none [bytes] (h11's default)
MAX_HEADER_BYTES = 16 * 1024

# where a connection's parser is: between requests, in a request's head, in its body, or past its end
_IDLE, _HEAD, _BODY, _DONE, _UPGRADE = range(5)


class TitleCaseCycle(httptools_impl.RequestResponseCycle):
    """uvicorn's httptools request/response cycle writing Title-Case header names, head with body."""

    _held: bytes | None = None

    async def send(self, message: Any) -> None:  # noqa: C901 - uvicorn's own send, two changes marked
        if self.flow.write_paused and not self.disconnected:
            await self.flow.drain()
        if self.disconnected:
            return
        if not self.response_started:
            if message["type"] != "http.response.start":
                raise RuntimeError(f"Expected ASGI message 'http.response.start', but got '{message['type']}'.")
            self.response_started = True
            self.waiting_for_100_continue = False
            status_code = message["status"]
            headers = self.default_headers + list(message.get("headers", []))
            if self.access_log:
                self.access_logger.info('%s - "%s %s HTTP/%s" %d', get_client_addr(self.scope),
                                        self.scope["method"], get_path_with_query_string(self.scope),
                                        self.scope["http_version"], status_code)
            content = [STATUS_LINE[status_code]]
            has_connection_close = False
            for name, value in headers:
                if HEADER_RE.search(name):
                    raise RuntimeError("Invalid HTTP header name.")
                if HEADER_VALUE_RE.search(value):
                    raise RuntimeError("Invalid HTTP header value.")
                name = name.lower()
                if name == b"content-length" and self.chunked_encoding is None:
                    self.expected_content_length = int(value.decode())
                    self.chunked_encoding = False
                elif name == b"transfer-encoding" and value.lower() == b"chunked":
                    self.expected_content_length = 0
                    self.chunked_encoding = True
                elif name == b"connection":
                    if b"close" in [token.lower().strip() for token in value.split(b",")]:
                        self.keep_alive = False
                        has_connection_close = True
                content.extend([_title_cached(name), b": ", value, b"\r\n"])  # changed: Title-Case
            if not self.keep_alive and not has_connection_close:
                content.append(b"Connection: close\r\n")
            if self.chunked_encoding is None and self.scope["method"] != "HEAD" and status_code not in (204, 304):
                self.chunked_encoding = True
                content.append(b"Transfer-Encoding: chunked\r\n")
            content.append(b"\r\n")
            if self.chunked_encoding is False and self.scope["method"] != "HEAD":
                self._held = b"".join(content)  # changed: sent with the first part of the body
            else:
                self.transport.write(b"".join(content))
        elif not self.response_complete:
            if message["type"] != "http.response.body":
                raise RuntimeError(f"Expected ASGI message 'http.response.body', but got '{message['type']}'.")
            body = message.get("body", b"")
            more_body = message.get("more_body", False)
            if self.scope["method"] == "HEAD":
                self.expected_content_length = 0
            elif self.chunked_encoding:
                content = [b"%x\r\n" % len(body), body, b"\r\n"] if body else []
                if not more_body:
                    content.append(b"0\r\n\r\n")
                self.transport.write(b"".join(content))
            else:
                num_bytes = len(body)
                if num_bytes > self.expected_content_length:
                    raise RuntimeError("Response content longer than Content-Length")
                self.expected_content_length -= num_bytes
                held = self._held
                if held is not None:
                    self._held = None
                    self.transport.write(held + body if body else held)
                elif body:
                    self.transport.write(body)
            if not more_body:
                if self.expected_content_length != 0:
                    raise RuntimeError("Response content shorter than Content-Length")
                self.response_complete = True
                self.message_event.set()
                if not self.keep_alive:
                    self.transport.close()
                self.on_response()
        else:
            raise RuntimeError(f"Unexpected ASGI message '{message['type']}' sent, after response already completed.")


def _refusal(headers: list[tuple[bytes, bytes]], http_version: str) -> str | None:
    """Why h11 would refuse a request with these (lower-case) headers that llhttp lets through, else None.

    An HTTP/1.1 request names exactly one ``Host`` (RFC 9112 section 3.2: with two, the Host check and a
    proxy in front could each read a different one), and the only transfer coding is ``chunked``
    (anything else, ``gzip, chunked`` included, would reach the route still encoded)."""
    hosts = 0
    for name, value in headers:
        if name == b"host":
            hosts += 1
        elif name == b"transfer-encoding" and value.strip().lower() != b"chunked":
            return "the only Transfer-Encoding supported is chunked"
    if hosts > 1:
        return "more than one Host header; send one"
    if hosts == 0 and http_version == "1.1":
        return "an HTTP/1.1 request needs a Host header"
    return None


def _answer(status: bytes, detail: bytes) -> bytes:
    body = b'{"detail":"%s"}' % detail
    return (b"HTTP/1.1 %s\r\nContent-Type: application/json\r\nContent-Length: %d\r\nConnection: close\r\n\r\n%s"
            % (status, len(body), body))


class TitleCaseHttpToolsProtocol(ConnectionCap, HttpToolsProtocol):
    """uvicorn's httptools protocol with the guards of :class:`backend.http11.TitleCaseH11Protocol`.

    See the module documentation for the list; the time-outs and the cap are class attributes set by
    :func:`backend.http11.protocol_class`.
    """

    header_timeout_s: float = HEADER_TIMEOUT_S
    body_timeout_s: float = BODY_TIMEOUT_S
    max_connections_per_client: int = MAX_CONNECTIONS_PER_CLIENT
    _open_by_address: dict = {}

    def __init__(self, config, server_state, app_state, _loop=None) -> None:  # noqa: ANN001
        super().__init__(config, server_state, app_state, _loop)
        self.max_header_bytes = int(getattr(config, "h11_max_incomplete_event_size", None) or MAX_HEADER_BYTES)
        self._phase = _IDLE
        self._header_timer = None
        self._body_timer = None
        self._header_bytes = 0
        self.header_timeouts = 0
        self.body_timeouts = 0

    # ------------------------------------------------------------------ connection
    def connection_made(self, transport) -> None:  # noqa: ANN001
        super().connection_made(transport)
        if self.refuse_if_over_cap(transport):
            return
        self._header_timer = self.loop.call_later(self.header_timeout_s, self._on_header_timeout)

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_timers()
        super().connection_lost(exc)

    def _cancel_timers(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None
        if self._body_timer is not None:
            self._body_timer.cancel()
            self._body_timer = None

    def _between_requests(self) -> bool:
        """True if no request is being parsed and every answer is out (bytes now start a new request)."""
        return self._phase in (_IDLE, _DONE) and (self.cycle is None or self.cycle.response_complete)

    def data_received(self, data: bytes) -> None:
        if self._held_400 is not None:  # the parser stopped at bad bytes: the rest is not read
            return
        # bytes that are not a body's (or a websocket's) belong to a request's head: this one's, or the next one's
        if self._phase not in (_BODY, _UPGRADE):
            self._header_bytes += len(data)
        between = self._between_requests()
        super().data_received(data)
        if self.transport.get_protocol() is not self:  # upgraded to a websocket: no time-out of ours any more
            self._cancel_timers()
            return
        if self.transport.is_closing():
            return
        phase = self._phase
        if phase == _HEAD or (between and self._between_requests()):
            if self._header_bytes > self.max_header_bytes:
                self.transport.write(_answer(b"431 Request Header Fields Too Large",
                                             b"request line and headers longer than %d bytes" % self.max_header_bytes))
                self.transport.close()
                return
            # first bytes of a further request on a kept-alive connection, timed once every earlier answer
            # is out (a pipelined head waits for those like h11's, untimed; see on_response_complete)
            if self._header_timer is None and (self.cycle is None or self.cycle.response_complete):
                self._header_timer = self.loop.call_later(self.header_timeout_s, self._on_header_timeout)
        elif phase == _BODY and self._body_timer is None and not self._queued():
            self._body_timer = self.loop.call_later(self.body_timeout_s, self._on_body_timeout)

    def _queued(self) -> bool:
        """True if the request being read waits behind earlier ones (pipelined; reading is paused then)."""
        return any(c is self.cycle for c, _ in self.pipeline) if self.pipeline else False

    _refused: str | None = None
    #: a 400 held back until the requests received whole before the bad bytes are answered
    _held_400: str | None = None

    def send_400_response(self, msg: str) -> None:
        if self._refused is not None:  # a request h11 refuses too, with the reason
            msg, self._refused = f"Invalid HTTP request received: {self._refused}.", None
        if self._phase in (_HEAD, _IDLE, _DONE) and not self._all_answered():
            # bad bytes after a whole request still being answered (pipelined): that request's answer
            # goes first, as h11 does, then the 400 and the close; nothing more is read meanwhile
            self._held_400 = msg
            self.flow.pause_reading()
            return
        self._write_400(msg)

    def _all_answered(self) -> bool:
        return (self.cycle is None or self.cycle.response_complete) and not self.pipeline

    def _write_400(self, msg: str) -> None:
        content = [STATUS_LINE[400]]
        for name, value in self.server_state.default_headers:
            content.extend([_title_cached(name), b": ", value, b"\r\n"])
        body = msg.encode("ascii")
        content.append(b"Content-Type: text/plain; charset=utf-8\r\nContent-Length: %d\r\nConnection: close\r\n\r\n%s"
                       % (len(body), body))
        self.transport.write(b"".join(content))
        self.transport.close()

    # ------------------------------------------------------------------ parser callbacks
    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._phase = _HEAD

    def on_headers_complete(self) -> None:
        # uvicorn's own, with this module's cycle and the end of the header time-out
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None
        self._header_bytes = 0
        http_version = self.parser.get_http_version()
        refused = _refusal(self.headers, http_version)
        if refused is None and self.url[:1] != b"/" and self.url != b"*":
            # an absolute URL (or a CONNECT authority): llhttp would serve its path under the Host header's
            # name, where h11 hands the whole URL on and no route matches it
            refused = "the request target must be a path starting with /, not a full URL"
        if refused is not None:
            self._refused = refused
            raise ValueError(refused)  # stops the parser: uvicorn answers 400 (send_400_response below)
        method = self.parser.get_method()
        self.scope["method"] = method.decode("ascii")
        if http_version != "1.1":
            self.scope["http_version"] = http_version
        if self.parser.should_upgrade() and self._should_upgrade():
            self._phase = _UPGRADE
            return
        self._phase = _BODY
        parsed_url = httptools.parse_url(self.url)
        raw_path = parsed_url.path
        path = raw_path.decode("ascii")
        if "%" in path:
            path = urllib.parse.unquote(path)
        self.scope["path"] = self.root_path + path
        self.scope["raw_path"] = self.root_path.encode("ascii") + raw_path
        self.scope["query_string"] = parsed_url.query or b""
        if self.limit_concurrency is not None and (
            len(self.connections) >= self.limit_concurrency or len(self.tasks) >= self.limit_concurrency
        ):
            app = service_unavailable
            self.logger.warning("Exceeded concurrency limit.")
        else:
            app = self.app
        existing_cycle = self.cycle
        self.cycle = TitleCaseCycle(
            scope=self.scope, transport=self.transport, flow=self.flow, logger=self.logger,
            access_logger=self.access_logger, access_log=self.access_log,
            default_headers=self.server_state.default_headers, message_event=httptools_impl.asyncio.Event(),
            expect_100_continue=self.expect_100_continue,
            keep_alive=http_version != "1.0" and self.parser.should_keep_alive() and time.monotonic() < self.deadline,
            on_response=self.on_response_complete,
        )
        if existing_cycle is None or existing_cycle.response_complete:
            self._start_asgi_task(self.cycle, app)
        else:
            self.flow.pause_reading()
            self.pipeline.appendleft((self.cycle, app))

    def _start_asgi_task(self, cycle, app) -> None:  # noqa: ANN001
        if self.config.reset_contextvars:
            task = self.loop.create_task(cycle.run_asgi(app), context=contextvars.Context())
        else:
            task = self.loop.create_task(cycle.run_asgi(app))
        task.add_done_callback(self.tasks.discard)
        self.tasks.add(task)

    def on_message_complete(self) -> None:
        if self._phase != _UPGRADE:
            self._phase = _DONE
        if self._body_timer is not None:
            self._body_timer.cancel()
            self._body_timer = None
        super().on_message_complete()

    def on_response_complete(self) -> None:
        super().on_response_complete()  # starts the next pipelined request, if one waits
        if self.transport.is_closing():
            return
        if self._held_400 is not None:
            if self._all_answered():
                self._write_400(self._held_400)
            return
        cycle = self.cycle  # the request the parser is in (or was last in)
        if self._phase == _BODY:
            if cycle.response_complete:
                # answered before its body was all in: see TitleCaseH11Protocol.on_response_complete
                if self._body_timer is not None:
                    self._body_timer.cancel()
                    self._body_timer = None
                self.loop.call_later(EARLY_ANSWER_CLOSE_S, self._close_unless_done, cycle)
            elif self._body_timer is None and not self._queued():  # a pipelined request has started
                self._body_timer = self.loop.call_later(self.body_timeout_s, self._on_body_timeout)
        elif self._phase == _HEAD and self._header_timer is None and (cycle is None or cycle.response_complete):
            # a pipelined head still coming, now that every earlier answer is out
            self._header_timer = self.loop.call_later(self.header_timeout_s, self._on_header_timeout)

    def _close_unless_done(self, cycle) -> None:  # noqa: ANN001
        if not self.transport.is_closing() and self.cycle is cycle and self._phase == _BODY:
            self.transport.close()

    # ------------------------------------------------------------------ time-outs
    def _on_header_timeout(self) -> None:
        self._header_timer = None
        if self.transport.is_closing() or not (self._phase in (_HEAD, _IDLE, _DONE) and
                                               (self.cycle is None or self.cycle.response_complete)):
            return
        self.header_timeouts += 1
        if self._header_bytes:
            self.transport.write(_answer(b"408 Request Timeout", b"request line and headers not complete within "
                                         b"%g s; send the whole request header at once" % self.header_timeout_s))
        self.transport.close()

    def _on_body_timeout(self) -> None:
        self._body_timer = None
        if self.transport.is_closing() or self._phase != _BODY:
            return
        self.body_timeouts += 1
        cycle = self.cycle
        if cycle is None or not cycle.response_started:
            self.transport.write(_answer(b"408 Request Timeout", b"request body not complete within %g s of its "
                                         b"headers; send the whole body at once" % self.body_timeout_s))
        if cycle is not None:  # the route waiting for the body sees the client gone
            cycle.disconnected = True
            cycle.message_event.set()
        self.transport.close()
