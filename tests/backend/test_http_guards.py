"""The guards of the service's HTTP protocols, each on both parsers (h11 and httptools), over a real
uvicorn server on loopback: the request-header and request-body time-outs, the close of a request
answered before its body came, the cap of connections per client address, the cap on the size of a
request's head, Title-Case names on the protocol's own answers, and a websocket that outlives the body
time-out. (The same guards on the whole service: test_limits.py, test_floods.py, test_service_ws.py.)"""

from __future__ import annotations

import asyncio
import json
import socket
import time
from types import SimpleNamespace

import pytest
from fastapi import FastAPI, Request, WebSocket
from fastapi.responses import JSONResponse
from support import AppServer, wait_for
from websockets.sync.client import connect

from backend.http11 import EARLY_ANSWER_CLOSE_S, PARSERS

pytestmark = pytest.mark.parametrize("parser", PARSERS)


def _app(**settings) -> FastAPI:
    app = FastAPI()
    app.state.settings = SimpleNamespace(**{"header_timeout_s": 0.5, "body_timeout_s": 0.5,
                                            "max_connections_per_client": 512, **settings})

    @app.post("/echo")
    async def echo(request: Request):
        return JSONResponse({"n": len(await request.body())})

    @app.post("/early")
    async def early():  # answers without reading its body (as a refused token does)
        return JSONResponse({"early": True}, status_code=401)

    @app.get("/slow")
    async def slow():
        await asyncio.sleep(1.0)  # longer than the time-outs of the tests (0.5 s)
        return JSONResponse({"slow": True})

    @app.get("/hello")
    async def hello():
        return JSONResponse({"hello": "world"})

    @app.websocket("/ws")
    async def ws(websocket: WebSocket):
        await websocket.accept()
        while True:
            msg = await websocket.receive_text()
            await websocket.send_text(json.dumps({"echo": msg}))

    return app


def _raw(port: int) -> socket.socket:
    return socket.create_connection(("127.0.0.1", port), timeout=10)


def _read_all(s: socket.socket, timeout_s: float = 10.0) -> tuple[bytes, float]:
    """Everything until the server closes, and how long that took [s]."""
    t0 = time.monotonic()
    s.settimeout(timeout_s)
    data = b""
    while True:
        try:
            chunk = s.recv(65536)
        except ConnectionResetError:
            return data, time.monotonic() - t0
        if not chunk:
            return data, time.monotonic() - t0
        data += chunk


def _read_response(s: socket.socket) -> bytes:
    """One answer (head and its Content-Length body); the bytes after it stay for the next call."""
    s.settimeout(10)
    reader = _readers.setdefault(s, s.makefile("rb"))
    head = b""
    while not head.endswith(b"\r\n\r\n"):
        line = reader.readline()
        if not line:
            return head
        head += line
    length = int(head.split(b"\r\nContent-Length: ")[1].split(b"\r\n")[0])
    return head + reader.read(length)


_readers: dict = {}


def test_headers_not_complete_in_time_get_408_and_a_silent_connection_is_closed(parser):
    with AppServer(_app(), lifespan="off", parser=parser, header_timeout_s=0.5) as srv:
        dribbler, silent = _raw(srv.port), _raw(srv.port)
        dribbler.sendall(b"GET /hello HTTP/1.1\r\nHost: x\r\nX-Slow: ")
        data, took = _read_all(dribbler)
        assert data.startswith(b"HTTP/1.1 408 Request Timeout\r\n"), data
        assert b"request line and headers not complete within 0.5 s" in data and b"\r\nContent-Length: " in data
        assert 0.3 < took < 5
        assert _read_all(silent)[0] == b""  # nothing sent: closed without an answer
        # on a kept-alive connection the next request's headers are timed from its first byte
        ka = _raw(srv.port)
        ka.sendall(b"GET /hello HTTP/1.1\r\nHost: x\r\n\r\n")
        assert _read_response(ka).startswith(b"HTTP/1.1 200")
        time.sleep(0.7)  # idle past the header time-out: idle is the keep-alive time-out's business
        ka.sendall(b"GET /hello HTTP/1.1\r\n")
        data, took = _read_all(ka)
        assert data.startswith(b"HTTP/1.1 408"), data
        for s in (dribbler, silent, ka):
            s.close()


def test_a_body_not_complete_in_time_gets_408_and_is_closed(parser):
    with AppServer(_app(), lifespan="off", parser=parser) as srv:
        s = _raw(srv.port)
        s.sendall(b"POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 1000\r\n\r\n{\"x")
        data, took = _read_all(s)
        assert data.startswith(b"HTTP/1.1 408 Request Timeout\r\n"), data
        assert b"request body not complete within 0.5 s of its headers" in data
        assert 0.3 < took < 5
        s.close()
        # a body sent in parts inside the time-out is read whole
        s = _raw(srv.port)
        s.sendall(b"POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 7\r\n\r\n{\"a\"")
        time.sleep(0.2)  # the client's pause between the parts (what is tested)
        s.sendall(b":1}")
        assert _read_response(s).endswith(b'{"n":7}')
        s.close()


def test_an_answer_before_the_body_closes_the_connection_unless_the_body_comes(parser):
    with AppServer(_app(), lifespan="off", parser=parser) as srv:
        s = _raw(srv.port)
        s.sendall(b"POST /early HTTP/1.1\r\nHost: x\r\nContent-Length: 100000\r\n\r\n{")
        first = _read_response(s)
        assert first.startswith(b"HTTP/1.1 401"), first
        rest, took = _read_all(s)
        assert rest == b"" and took < EARLY_ANSWER_CLOSE_S + 3  # closed, not kept for the body time-out
        s.close()


def test_connections_from_one_address_are_capped(parser):
    with AppServer(_app(max_connections_per_client=2), lifespan="off", parser=parser) as srv:
        held = [_raw(srv.port) for _ in range(2)]
        for s in held:
            s.sendall(b"GET /hello HTTP/1.1\r\nHost: x\r\n\r\n")
            assert _read_response(s).startswith(b"HTTP/1.1 200")
        extra = _raw(srv.port)
        data, _ = _read_all(extra)
        assert data.startswith(b"HTTP/1.1 503 Service Unavailable\r\n"), data
        assert b"2 connections are open from 127.0.0.1, the limit is 2" in data and b"\r\nRetry-After: 1\r\n" in data
        extra.close()
        held.pop().close()

        def admitted() -> bool:
            c = _raw(srv.port)
            c.sendall(b"GET /hello HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
            ok = _read_all(c)[0].startswith(b"HTTP/1.1 200")
            c.close()
            return ok

        wait_for(admitted, 10, "a connection to be admitted once one closed")
        held[0].close()


def test_a_head_over_the_limit_is_refused_and_one_under_it_is_served(parser):
    """The limit is on a head still incomplete (h11's rule): one over it that is not yet ended is refused,
    before any more of it is read."""
    with AppServer(_app(), lifespan="off", parser=parser, h11_max_incomplete_event_size=4096) as srv:
        s = _raw(srv.port)
        s.sendall(b"GET /hello HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 3000 + b"\r\n\r\n")
        assert _read_response(s).startswith(b"HTTP/1.1 200")
        s.close()
        s = _raw(srv.port)
        s.sendall(b"GET /hello HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 6000)  # not ended
        data, _ = _read_all(s)
        status = int(data[9:12])
        assert status in (400, 431), data  # h11 says 400 (its own), httptools 431 with the limit
        assert b"\r\nContent-Type: " in data and b"content-type" not in data  # Title-Case on the refusal too
        if status == 431:
            assert b"request line and headers longer than 4096 bytes" in data
        s.close()


def test_a_malformed_request_gets_400_with_title_case_headers(parser):
    with AppServer(_app(), lifespan="off", parser=parser) as srv:
        s = _raw(srv.port)
        s.sendall(b"GET /hello HTTP/1.1\r\nHost: x\r\nContent-Length: abc\r\n\r\n")
        data, _ = _read_all(s)
        assert data.startswith(b"HTTP/1.1 400"), data
        assert b"\r\nContent-Type: " in data and b"content-type" not in data
        s.close()


def test_pipelined_requests_are_answered_in_order(parser):
    with AppServer(_app(), lifespan="off", parser=parser) as srv:
        s = _raw(srv.port)
        s.sendall(b"POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\n\r\nabc"
                  b"POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\n\r\nz"
                  b"GET /hello HTTP/1.1\r\nHost: x\r\n\r\n")
        answers = [_read_response(s) for _ in range(3)]
        assert [a.rsplit(b"\r\n\r\n", 1)[1] for a in answers] == [b'{"n":3}', b'{"n":1}', b'{"hello":"world"}']
        s.close()


def test_bad_bytes_after_whole_requests_come_after_their_answers(parser):
    """A request received whole is answered before the 400 of the bad bytes after it (httptools once
    answered the 400 alone and closed: a sample stored, its 200 lost, the client left to send it again)."""
    with AppServer(_app(), lifespan="off", parser=parser) as srv:
        s = _raw(srv.port)
        s.sendall(b"POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\n\r\nabc"
                  b"GET /hello HTTP/1.1\r\nHost: x\r\n\r\n"
                  b"GARBAGE \x01\x02 nonsense\r\n\r\nGET /hello HTTP/1.1\r\nHost: x\r\n\r\n")
        data, _ = _read_all(s)
        s.close()
    answers = data.split(b"HTTP/1.1 ")[1:]
    assert [a.split(b"\r\n", 1)[0] for a in answers] == [b"200 OK", b"200 OK", b"400 Bad Request"], data
    assert answers[0].endswith(b'{"n":3}') and answers[1].endswith(b'{"hello":"world"}')


def test_a_request_pipelined_behind_a_slow_answer_is_not_timed_while_it_waits(parser):
    """Its head and body are timed from when the answers before it are out, as if it came then."""
    with AppServer(_app(), lifespan="off", parser=parser, header_timeout_s=0.5) as srv:
        s = _raw(srv.port)
        s.sendall(b"GET /slow HTTP/1.1\r\nHost: x\r\n\r\n"
                  b"POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 7\r\n\r\n{\"a\"")
        time.sleep(0.8)  # past the body time-out, while /slow is still being answered
        s.sendall(b":1}")
        assert _read_response(s).endswith(b'{"slow":true}')
        assert _read_response(s).endswith(b'{"n":7}')
        s.sendall(b"GET /slow HTTP/1.1\r\nHost: x\r\n\r\nGET /hello HTTP/1.1\r\nHo")
        time.sleep(0.8)  # past the header time-out, while /slow is still being answered
        s.sendall(b"st: x\r\n\r\n")
        assert _read_response(s).endswith(b'{"slow":true}')
        assert _read_response(s).endswith(b'{"hello":"world"}')
        s.close()


def test_a_websocket_outlives_the_header_and_body_time_outs(parser):
    with AppServer(_app(), lifespan="off", parser=parser, header_timeout_s=0.5) as srv:
        with connect(f"ws://127.0.0.1:{srv.port}/ws", open_timeout=5) as ws:
            ws.send("one")
            assert json.loads(ws.recv(5)) == {"echo": "one"}
            time.sleep(1.5)  # three time-outs of each kind
            ws.send("two")
            assert json.loads(ws.recv(5)) == {"echo": "two"}


@pytest.mark.parametrize("head", [
    b"GET /hello HTTP/1.1\r\nHost: 127.0.0.1\r\nHost: evil.example\r\n\r\n",
    b"GET /hello HTTP/1.1\r\nX-A: 1\r\n\r\n",
    b"POST /echo HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: gzip, chunked\r\n\r\n0\r\n\r\n",
    b"POST /echo HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: identity\r\n\r\n",
])
def test_requests_h11_refuses_are_refused(parser, head):
    """Two Host headers (the Host check and a proxy could each read another), none in HTTP/1.1, a transfer
    coding other than chunked: 400 on either parser, nothing of it reaches a route."""
    with AppServer(_app(), lifespan="off", parser=parser) as srv:
        s = _raw(srv.port)
        s.sendall(head)
        data, _ = _read_all(s)
        assert data.startswith(b"HTTP/1.1 400 "), data
        assert b"Invalid HTTP request received" in data
        s.close()
        s = _raw(srv.port)  # HTTP/1.0 needs no Host
        s.sendall(b"GET /hello HTTP/1.0\r\n\r\n")
        assert _read_all(s)[0].endswith(b'{"hello":"world"}')
        s.close()


def test_an_absolute_url_is_not_served_under_the_host_header(parser):
    """h11 hands ``http://evil.example/hello`` on as the path (no route has it); llhttp would split off the
    path and serve ``/hello`` for the name in Host: refused there (400), not answered on either."""
    with AppServer(_app(), lifespan="off", parser=parser) as srv:
        s = _raw(srv.port)
        s.sendall(b"GET http://evil.example/hello HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        data, _ = _read_all(s)
        assert data[9:12] in (b"400", b"404"), data
        assert b"world" not in data
        s.close()
