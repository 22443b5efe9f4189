"""The demo's ``foxglove:`` line is what the service's Foxglove server really does: the bound address
(also with port 0), or why it does not run (port in use, disabled). A real service under uvicorn is asked
over HTTP, as the demo asks it."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from support import AppServer, free_port

from abhsmc.commands.demo import foxglove_line, foxglove_status

CONTROL = "control-demo"


class Service(AppServer):
    def __init__(self, tmp: Path, **overrides):
        from backend.app import create_app
        from backend.core.settings import Settings

        values = dict(data_dir=tmp, ingest_token="ingest-demo", control_token=CONTROL, zenoh_enabled=False,
                      retention_days=0)
        values.update(overrides)
        super().__init__(create_app(Settings(**values)))
        self.start()


@pytest.fixture
def service_factory(tmp_path):
    started = []

    def make(name: str, **overrides) -> Service:
        s = Service(tmp_path / name, **overrides)
        started.append(s)
        return s

    yield make
    for s in started:
        s.stop()


def _listening(port: int) -> bool:
    with socket.socket() as sock:
        sock.settimeout(2.0)
        return sock.connect_ex(("127.0.0.1", port)) == 0


def test_the_line_gives_the_port_the_server_listens_on(service_factory):
    port = free_port()
    line = foxglove_status(service_factory("fixed", foxglove_port=port).url, CONTROL)
    assert line.startswith(f"ws://127.0.0.1:{port}  (Foxglove app:")


def test_port_zero_gives_the_port_the_system_chose(service_factory):
    svc = service_factory("any", foxglove_port=0)
    line = foxglove_status(svc.url, CONTROL)
    url = line.split()[0]
    port = int(url.rsplit(":", 1)[1])
    assert url == f"ws://127.0.0.1:{port}" and port != 0
    assert port == svc.app.state.foxglove.server.port and _listening(port)


def test_a_port_in_use_says_it_is_not_running_and_why(service_factory):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        line = foxglove_status(service_factory("busy", foxglove_port=port).url, CONTROL)
    assert line.startswith(f"not running: not started: cannot listen on 127.0.0.1:{port}")
    assert "ABHSMC_FOXGLOVE_PORT" in line and "ws://" not in line


def test_disabled_says_disabled(service_factory):
    line = foxglove_status(service_factory("off", foxglove_enabled=False).url, CONTROL)
    assert line.startswith("disabled (ABHSMC_FOXGLOVE_ENABLED=false") and "ws://" not in line


def test_a_service_that_cannot_be_asked_gives_no_address():
    port = free_port()  # nothing listens there
    line = foxglove_status(f"http://127.0.0.1:{port}/", CONTROL, timeout_s=2.0)
    assert line.startswith("unknown (GET /api/foxglove failed:") and "ws://" not in line
    assert foxglove_line({"running": False, "url": None, "error": "not started: x"}) == "not running: not started: x"


@pytest.mark.slow
def test_the_demo_banner_shows_the_bound_foxglove_address(repo_root, tmp_path):
    """``abhsmc demo`` under the tests runs its Foxglove server on port 0 (tests/conftest.py): the banner gives
    the port the system chose, the one the service reports, never ``:0``."""
    import re

    from test_demo import get_json, start_demo, stop_demo

    proc, info = start_demo(repo_root, tmp_path / "data", robots=1)
    try:
        line = re.search(r"foxglove:\s+(.*)", info["text"]).group(1)
        served = get_json(info["url"] + "api/foxglove", info["control_token"])
        assert served["running"] is True
        assert line.split()[0] == served["url"] and not served["url"].endswith(":0")
        assert _listening(int(served["url"].rsplit(":", 1)[1]))
    finally:
        stop_demo(proc, info)
