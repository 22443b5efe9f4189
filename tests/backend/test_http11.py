"""Title-Case response headers on the wire, read the way the Firebase-ESP-Client library reads them, with
each of the service's two HTTP protocols (h11 and httptools)."""

from __future__ import annotations

import socket
import threading

import pytest
import uvicorn
from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, Response
from service_support import AppServer, EspClient
from support import wait_for

from backend.http11 import DEFAULT_PARSER, PARSERS, TitleCaseH11Protocol, build_config, title_case
from backend.http_tools import TitleCaseHttpToolsProtocol


def _mini_app() -> FastAPI:
    app = FastAPI()

    @app.put("/echo.json")
    async def echo(request: Request):
        body = await request.body()
        return Response(content=body, media_type="application/json", headers={"etag": "abc", "x-custom-thing": "1"})

    @app.get("/hello")
    async def hello():
        return JSONResponse({"hello": "world"})

    return app


@pytest.mark.parametrize(
    "name,expected",
    [(b"content-length", b"Content-Length"), (b"content-type", b"Content-Type"), (b"date", b"Date"),
     (b"server", b"Server"), (b"www-authenticate", b"WWW-Authenticate"), (b"etag", b"ETag"),
     (b"x-custom-thing", b"X-Custom-Thing"), (b"CONTENT-LENGTH", b"Content-Length")],
)
def test_title_case(name, expected):
    assert title_case(name) == expected


def test_plain_uvicorn_h11_writes_lower_case_headers():
    """The problem being solved: stock uvicorn+h11 puts lower-case names on the wire."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(_mini_app(), http="h11", log_level="warning", lifespan="off"))
    t = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    t.start()
    try:
        wait_for(lambda: server.started, 10, "uvicorn to start")
        client = EspClient(port)
        with pytest.raises(AssertionError, match="no case-sensitive 'Content-Length: '"):
            client.request("GET", "/hello")
        client.close()
    finally:
        server.should_exit = True
        t.join(10)
        sock.close()


@pytest.mark.parametrize("parser", PARSERS)
def test_title_case_headers_on_the_wire_with_keep_alive(parser):
    with AppServer(_mini_app(), lifespan="off", parser=parser) as srv:
        client = EspClient(srv.port)
        for i in range(3):  # several requests on one keep-alive connection
            body = f'{{"n":{i}}}'.encode()
            r = client.request("PUT", "/echo.json", body)
            assert r["status"] == 200
            assert r["body"] == body
            assert r["content_type"] == "application/json"
            assert "\r\nContent-Length: " in r["header_text"]
            assert "\r\nDate: " in r["header_text"] and "\r\nServer: " in r["header_text"]
            assert "\r\nETag: abc\r\n" in r["header_text"]
            assert "\r\nX-Custom-Thing: 1\r\n" in r["header_text"]
            assert "content-length" not in r["header_text"]
        client.close()


@pytest.mark.parametrize("parser,base", [("h11", TitleCaseH11Protocol), ("httptools", TitleCaseHttpToolsProtocol)])
def test_protocol_class_is_used(parser, base):
    cfg = build_config(_mini_app(), port=0, parser=parser)
    cfg.load()
    assert issubclass(cfg.http_protocol_class, base)
    assert cfg.http_protocol_class.header_timeout_s == 5.0  # the defaults, one class per server
    assert cfg.http_protocol_class._open_by_address is not base._open_by_address


def test_httptools_is_the_default_parser_and_an_unknown_one_is_refused():
    assert DEFAULT_PARSER == "httptools"
    cfg = build_config(_mini_app(), port=0)
    cfg.load()
    assert issubclass(cfg.http_protocol_class, TitleCaseHttpToolsProtocol)
    with pytest.raises(ValueError, match="parser must be one of httptools, h11, got 'llhttp'"):
        build_config(_mini_app(), port=0, parser="llhttp")


def _read_response(sock: socket.socket, timeout_s: float = 5.0) -> bytes:
    """One HTTP response (headers and a Content-Length body) from ``sock``; b'' if the server closed."""
    sock.settimeout(timeout_s)
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        if not chunk:
            return data
        data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    length = next(int(line.split(b":")[1]) for line in head.split(b"\r\n") if line.lower().startswith(b"content-length:"))
    while len(body) < length:
        chunk = sock.recv(65536)
        if not chunk:
            break
        body += chunk
    return head + b"\r\n\r\n" + body


@pytest.mark.parametrize("parser", PARSERS)
def test_an_answer_given_before_its_body_does_not_close_the_next_request(parser):
    """A request answered before its body was in (GET /hello with a body) schedules a close in case the
    body never comes; once it has come, the same connection serves the next request, whose answer must not
    be lost when that close comes due (here: its body is still on its way after the first one's second)."""
    import time

    from backend.http11 import EARLY_ANSWER_CLOSE_S

    with AppServer(_mini_app(), lifespan="off", parser=parser) as srv:
        sock = socket.create_connection(("127.0.0.1", srv.port), timeout=5)
        try:
            sock.sendall(b"GET /hello HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 5\r\n\r\n")
            first = _read_response(sock)
            assert first.startswith(b"HTTP/1.1 200") and b'"hello"' in first, first
            # the first body, then the next request's headers; its body only after the close would be due
            sock.sendall(b"12345PUT /echo.json HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 4\r\n\r\n")
            time.sleep(EARLY_ANSWER_CLOSE_S + 0.5)
            sock.sendall(b'"ok"')
            second = _read_response(sock)
            assert second.startswith(b"HTTP/1.1 200") and second.endswith(b'"ok"'), second
        finally:
            sock.close()
