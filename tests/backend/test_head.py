"""HEAD on a real service on loopback, as an uptime monitor or ``curl -I`` sends it: every route with a GET
answers HEAD with the status and headers of that GET and no body (RFC 9110), on both HTTP parsers (it
answered 404 on every API route)."""

from __future__ import annotations

import socket
import time

import httpx
import pytest
from service_support import CONTROL, INGEST
from support import AppServer

from backend.http11 import PARSERS

ING = {"Authorization": f"Bearer {INGEST}"}


@pytest.fixture(params=PARSERS, scope="module")
def served(tmp_path_factory, request):
    from backend.app import create_app
    from backend.core.settings import Settings

    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("head"), ingest_token=INGEST, control_token=CONTROL, zenoh_enabled=False,
                              foxglove_enabled=False, retention_days=0))
    with AppServer(app, parser=request.param) as srv, httpx.Client(base_url=srv.url, timeout=10.0) as http:
        now = time.time()
        r = http.post("/api/robots/r1/telemetry", headers=ING,
                      json=[{"t_robot_s": 0.1 * k, "t_wall_s": now + 0.1 * k, "x_m": 0.01 * k, "y_m": 0.0,
                             "theta_rad": 0.0, "v_mps": 0.1, "omega_radps": 0.0} for k in range(50)])
        assert r.status_code == 200, r.text
        yield srv, http


COMPARED = ("content-type", "content-length", "content-disposition", "cache-control")


@pytest.mark.parametrize("path", ["/api/health", "/api/robots", "/api/robots/r1", "/docs", "/",
                                  "/api/robots/r1/telemetry.csv", "/api/robots/nobody/telemetry",
                                  "/api/robots/r1/goal"])
def test_head_answers_as_the_get_without_its_body(served, path):
    _, http = served
    get = http.get(path)
    head = http.head(path)
    assert head.status_code == get.status_code, (path, head.status_code, get.status_code)
    assert head.content == b""
    for name in COMPARED:
        if name == "content-length" and path == "/api/health":
            continue  # the uptime it reports can gain a digit between the two requests
        assert head.headers.get(name) == get.headers.get(name), (path, name)


def test_no_body_byte_follows_the_head_answer_on_a_kept_connection(served):
    srv, _ = served
    with socket.create_connection(("127.0.0.1", srv.port), timeout=10) as s:
        s.sendall(b"HEAD /api/robots/r1/telemetry.csv HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
                  b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        data = b""
        while data.count(b"\r\n\r\n") < 2 or not data.rstrip().endswith(b"}"):
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    first, rest = data.split(b"\r\n\r\n", 1)
    assert first.startswith(b"HTTP/1.1 200") and b"text/csv" in first, first
    assert rest.startswith(b"HTTP/1.1 200"), rest[:200]  # the next answer at once: no CSV in between


def test_head_on_the_mailbox_read_is_refused_it_would_deliver_the_commands(served):
    _, http = served
    r = http.head("/api/robots/r1/commands", headers=ING)
    assert r.status_code == 405 and r.headers["allow"] == "GET" and r.content == b""

