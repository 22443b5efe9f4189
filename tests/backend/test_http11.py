"""Title-Case response headers on the wire, read the way the Firebase-ESP-Client library reads them."""

from __future__ import annotations

import socket
import threading

import pytest
import uvicorn
from conftest import AppServer, EspClient
from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, Response
from support import wait_for

from backend.http11 import TitleCaseH11Protocol, build_config, title_case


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


def test_title_case_headers_on_the_wire_with_keep_alive():
    with AppServer(_mini_app(), lifespan="off") as srv:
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


def test_protocol_class_is_used():
    cfg = build_config(_mini_app(), port=0)
    cfg.load()
    assert issubclass(cfg.http_protocol_class, TitleCaseH11Protocol)
    assert cfg.http_protocol_class.header_timeout_s == 5.0  # the defaults, one class per server
    assert cfg.http_protocol_class._open_by_address is not TitleCaseH11Protocol._open_by_address
