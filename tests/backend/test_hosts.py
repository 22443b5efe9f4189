"""The service's names and page origins (backend/core/hosts.py): a request under a foreign ``Host`` (DNS
rebinding) gets 400 naming the setting, on every route and the websocket, and stores nothing; a web page
of another site cannot open ``/ws`` (close 4403) or a Firebase event stream (403); programs without an
``Origin`` (firmware, curl) and the service's own pages can. Against a real uvicorn server."""

from __future__ import annotations

import json
import socket

import httpx
import pytest
from pydantic import ValidationError
from service_support import INGEST, AppServer
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from backend.core.hosts import CLOSE_FORBIDDEN_ORIGIN, SETTING, HostPolicy, host_of, normalise_host_entry

# ----------------------------------------------------------------------------- parsing and rules


@pytest.mark.parametrize(("header", "host"), [
    ("localhost:8000", "localhost"),
    ("LocalHost", "localhost"),
    ("localhost.:8000", "localhost"),
    ("127.0.0.1:1", "127.0.0.1"),
    ("[::1]:8000", "::1"),
    ("[0:0:0:0:0:0:0:1]", "::1"),
    ("robots.lab", "robots.lab"),
    ("robots.lab:", "robots.lab"),
    ("", None),
    ("::1", None),  # an IPv6 Host must be bracketed
    ("[::1", None),
    ("[127.0.0.1]:80", None),
    ("localhost:80:80", None),
    ("localhost:http", None),
    ("a b", None),
    ("evil.example/x", None),
    ("x" * 400, None),
    ("user@localhost", None),
])
def test_host_header_parsing(header, host):
    assert host_of(header) == host


def test_allowed_host_entries_are_normalised_or_refused_with_the_fix():
    assert normalise_host_entry(" Robots.Lab. ") == "robots.lab"
    assert normalise_host_entry("[::1]") == "::1"
    assert normalise_host_entry("*") == "*"
    with pytest.raises(ValueError, match="without a port"):
        normalise_host_entry("robots.lab:8000")
    with pytest.raises(ValueError, match="without scheme"):
        normalise_host_entry("http://robots.lab")
    with pytest.raises(ValueError, match="not a host name"):
        normalise_host_entry("bad name")


def test_policy_rules():
    loop = HostPolicy.build(["localhost", "127.0.0.1", "::1"], "127.0.0.1")
    assert loop.refused_host("localhost:8000") is None
    assert loop.refused_host("[::1]:8000") is None
    why = loop.refused_host("evil.example:8000")
    assert "'evil.example'" in why and SETTING in why
    assert "no Host header" in loop.refused_host(None)
    assert loop.refused_host("192.168.1.10:8000") is not None  # loopback-bound: no LAN address

    lan = HostPolicy.build(["localhost"], "192.168.1.10")  # bound elsewhere: the bind address is added
    assert lan.refused_host("192.168.1.10:8000") is None and lan.refused_host("10.0.0.1") is not None

    every = HostPolicy.build(["localhost", "robots.lab"], "0.0.0.0")  # every interface: any address
    assert every.refused_host("10.1.2.3:8000") is None and every.refused_host("[fe80::1]:8000") is None
    assert every.refused_host("robots.lab") is None and every.refused_host("rebind.evil.example") is not None
    # ...but a page is only the service's own when it comes from the request's host or a listed name
    assert every.refused_origin("http://10.1.2.3:8000", "10.1.2.3:8000") is None
    assert every.refused_origin("http://203.0.113.5", "10.1.2.3:8000") is not None
    assert every.refused_origin("https://robots.lab", "10.1.2.3:8000") is None

    anyhost = HostPolicy.build(["*"], "127.0.0.1")
    assert anyhost.refused_host("whatever.example") is None
    assert anyhost.refused_origin("http://other.example", "whatever.example") is not None

    assert loop.refused_origin(None, "localhost:8000") is None  # a program, not a page
    assert loop.refused_origin("http://localhost:3000", "127.0.0.1:8000") is None  # listed host, any port
    for bad in ("null", "file://", "http://evil.example", "chrome-extension://abc", "http://local host",
                "http://localhost/path", "ftp://localhost"):
        assert SETTING in loop.refused_origin(bad, "localhost:8000"), bad
    cors = HostPolicy.build(["localhost"], "127.0.0.1", ["http://lab.example:8080"])
    assert cors.refused_origin("http://lab.example:8080", "localhost") is None
    assert cors.refused_origin("http://lab.example:9090", "localhost") is not None


def test_setting_from_the_environment(monkeypatch, tmp_path):
    from backend.core.settings import Settings

    monkeypatch.setenv("ABHSMC_ALLOWED_HOSTS", "robots.lab, 192.168.1.10,[fe80::2]")
    s = Settings(data_dir=tmp_path)
    assert s.allowed_hosts == ["robots.lab", "192.168.1.10", "fe80::2"]
    with pytest.raises(ValidationError, match="at least one host name"):
        Settings(data_dir=tmp_path, allowed_hosts="")
    monkeypatch.setenv("ABHSMC_ALLOWED_HOSTS", "robots.lab:8000")
    with pytest.raises(ValidationError, match="without a port"):
        Settings(data_dir=tmp_path)
    monkeypatch.delenv("ABHSMC_ALLOWED_HOSTS")
    assert Settings(data_dir=tmp_path).allowed_hosts == ["localhost", "127.0.0.1", "::1"]


# ----------------------------------------------------------------------------- a real server


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from backend.app import create_app
    from backend.core.settings import Settings

    settings = Settings(data_dir=tmp_path_factory.mktemp("hosts"), zenoh_enabled=False, ingest_token=INGEST,
                        control_token="ctl", retention_days=0, allowed_hosts="localhost,127.0.0.1,::1,robots.lab")
    with AppServer(create_app(settings)) as srv:
        yield srv


def _raw(port: int, request: bytes) -> tuple[int, dict[str, str], bytes]:
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(request)
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
        head, _, body = data.partition(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        headers = {k.lower(): v.strip() for k, _, v in (ln.partition(":") for ln in lines[1:])}
        want = int(headers.get("content-length", "0"))
        while len(body) < want:
            chunk = s.recv(65536)
            if not chunk:
                break
            body += chunk
        return int(lines[0].split()[1]), headers, body


def test_own_names_are_served(server):
    for host in ("127.0.0.1", "localhost", "LOCALHOST.", "[::1]", "robots.lab"):
        r = httpx.get(server.url + "/api/health", headers={"Host": f"{host}:{server.port}"}, timeout=5)
        assert r.status_code == 200, host
    r = httpx.get(server.url + "/", headers={"Host": "localhost"}, timeout=5)  # the dashboard, no port
    assert r.status_code == 200 and "<html" in r.text.lower()


@pytest.mark.parametrize("path", ["/api/health", "/api/robots", "/", "/docs", "/openapi.json", "/robots.json",
                                  "/static/plotly.min.js", "/no/such/page"])
def test_a_foreign_host_gets_400_naming_the_setting(server, path):
    r = httpx.get(server.url + path, headers={"Host": f"rebind.evil.example:{server.port}"}, timeout=5)
    assert r.status_code == 400
    body = r.json()
    assert body["setting"] == SETTING and SETTING in body["detail"] and "rebind.evil.example" in body["detail"]


def test_a_foreign_host_stores_nothing(server):
    auth = {"Authorization": f"Bearer {INGEST}"}
    evil = {**auth, "Host": "evil.example"}
    r = httpx.post(server.url + "/api/robots/hx/telemetry", json={"t_robot_s": 1.0}, headers=evil, timeout=5)
    assert r.status_code == 400
    r = httpx.put(server.url + "/hostcheck.json", json={"a": 1}, headers=evil, timeout=5)
    assert r.status_code == 400
    storage = server.app.state.storage
    assert storage.get_robot("hx") is None
    assert httpx.get(server.url + "/hostcheck.json", headers=auth, timeout=5).json() is None
    # the same requests under the service's own name are stored
    r = httpx.post(server.url + "/api/robots/hx/telemetry", json={"t_robot_s": 1.0}, headers=auth, timeout=5)
    assert r.status_code == 200 and storage.count_telemetry("hx") == 1


def test_requests_without_or_with_a_malformed_host_are_refused(server):
    status, _, body = _raw(server.port, b"GET /api/health HTTP/1.0\r\n\r\n")
    assert status == 400 and "no Host header" in json.loads(body)["detail"]
    status, _, body = _raw(server.port, b"GET /api/health HTTP/1.1\r\nHost: a:b:c\r\n\r\n")
    assert status == 400 and "not a host name" in json.loads(body)["detail"]


def test_websocket_under_a_foreign_host_is_refused_at_the_handshake(server):
    key = "dGhlIHNhbXBsZSBub25jZQ=="
    req = (f"GET /ws HTTP/1.1\r\nHost: evil.example:{server.port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode()
    status, _, body = _raw(server.port, req)
    assert status == 400 and SETTING in json.loads(body)["detail"]
    with pytest.raises(InvalidStatus) as exc:
        connect(f"ws://127.0.0.1:{server.port}/ws", open_timeout=5,
                additional_headers={"Host": "evil.example"}).close()
    assert exc.value.response.status_code == 400


def _hello(url: str, origin: str | None):
    with connect(url, open_timeout=5, origin=origin) as ws:
        return json.loads(ws.recv(timeout=5))


def test_websocket_origin(server):
    url = f"ws://127.0.0.1:{server.port}/ws"
    assert _hello(url, None)["type"] == "hello"  # a program: no Origin
    assert _hello(url, f"http://127.0.0.1:{server.port}")["type"] == "hello"  # the dashboard's own page
    assert _hello(url, "https://robots.lab")["type"] == "hello"  # a listed name
    for origin in ("http://evil.example", "null", f"http://127.0.0.1.evil.example:{server.port}"):
        with connect(url, open_timeout=5, origin=origin) as ws, pytest.raises(ConnectionClosed) as exc:
            ws.recv(timeout=5)
        assert exc.value.rcvd.code == CLOSE_FORBIDDEN_ORIGIN, origin
        assert SETTING in exc.value.rcvd.reason, origin


def test_event_stream_origin(server):
    auth = {"Authorization": f"Bearer {INGEST}"}
    httpx.put(server.url + "/sse.json", json={"a": 1}, headers=auth, timeout=5)
    stream = {**auth, "Accept": "text/event-stream"}
    r = httpx.get(server.url + "/sse.json", headers={**stream, "Origin": "http://evil.example"}, timeout=5)
    assert r.status_code == 403 and SETTING in r.json()["error"]
    for origin in (None, f"http://localhost:{server.port}"):
        headers = stream if origin is None else {**stream, "Origin": origin}
        with httpx.stream("GET", server.url + "/sse.json", headers=headers, timeout=5) as resp:
            assert resp.status_code == 200
            lines = resp.iter_lines()
            assert next(lines) == "event: put"
            assert json.loads(next(lines)[6:]) == {"path": "/", "data": {"a": 1}}
    # a plain read (no stream) from a page is CORS's business, not refused here
    r = httpx.get(server.url + "/sse.json", headers={**auth, "Origin": "http://evil.example"}, timeout=5)
    assert r.status_code == 200 and r.json() == {"a": 1}


def test_bound_to_every_interface_any_address_is_served(tmp_path):
    """With ABHSMC_HOST=0.0.0.0 (the container) robots on the LAN reach the service by address."""
    from backend.app import create_app
    from backend.core.settings import Settings

    app = create_app(Settings(data_dir=tmp_path, zenoh_enabled=False, host="0.0.0.0", retention_days=0))
    with AppServer(app) as srv:
        for host in ("192.168.1.10:8000", "[fd00::5]:8000", "localhost"):
            assert httpx.get(srv.url + "/api/health", headers={"Host": host}, timeout=5).status_code == 200
        r = httpx.get(srv.url + "/api/health", headers={"Host": "robots.evil.example"}, timeout=5)
        assert r.status_code == 400
