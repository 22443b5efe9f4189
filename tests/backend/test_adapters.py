"""The core and its adapters: the core runs alone, an adapter joins through the one interface, and the
core never loads an adapter."""

from __future__ import annotations

import subprocess
import sys

import pytest
from fastapi import APIRouter, FastAPI
from fastapi.testclient import TestClient

from backend.adapters import default_adapters
from backend.app import create_app
from backend.core.adapter import Adapter, check_adapters
from backend.core.components import Components
from backend.core.settings import Settings


def _settings(tmp_path, **kw) -> Settings:
    return Settings(data_dir=tmp_path, zenoh_enabled=False, retention_days=0, **kw)


class Recorder:
    """An adapter that notes every call in a shared log."""

    def __init__(self, name: str, log: list[str], on: bool = True):
        self.name = name
        self.log = log
        self.on = on
        self.core: Components | None = None
        router = APIRouter(prefix=f"/api/{name}")

        @router.get("/ping")
        def ping() -> dict[str, str]:
            return {"adapter": name}

        self.router = router

    def enabled(self, settings: Settings) -> bool:
        return self.on

    def routers(self):
        return [self.router]

    async def start(self, app: FastAPI, core: Components) -> None:
        self.core = core
        self.log.append(f"start {self.name}")

    async def stop(self) -> None:
        self.log.append(f"stop {self.name}")

    def stats(self):
        return {"started": self.core is not None}


def test_the_default_adapters_are_fresh_adapters_in_route_order():
    first, second = default_adapters(), default_adapters()
    assert [a.name for a in first] == ["firebase", "ros2", "foxglove"]
    assert all(isinstance(a, Adapter) for a in first)
    assert all(a is not b for a, b in zip(first, second, strict=True))


def test_the_core_runs_alone(tmp_path):
    app = create_app(_settings(tmp_path), adapters=[])
    with TestClient(app, base_url="http://localhost") as client:
        assert client.get("/api/health").json()["status"] == "ok"
        assert client.get("/api/foxglove").status_code == 404
        assert "firebase" not in client.get("/api/stats").json()
        assert not hasattr(app.state, "firebase") and not hasattr(app.state, "foxglove")
    paths = set(app.openapi()["paths"])
    assert "/api/robots/{robot_id}/telemetry" in paths and "/api/foxglove" not in paths


def test_adapters_start_in_order_stop_in_reverse_and_report_their_counters(tmp_path):
    log: list[str] = []
    a, b, off = Recorder("alpha", log), Recorder("beta", log), Recorder("gamma", log, on=False)
    app = create_app(_settings(tmp_path), adapters=[a, b, off])
    with TestClient(app, base_url="http://localhost") as client:
        assert log == ["start alpha", "start beta"]
        assert a.core is app.state.components
        assert client.get("/api/beta/ping").json() == {"adapter": "beta"}
        assert client.get("/api/gamma/ping").json() == {"adapter": "gamma"}  # routes are there either way
        stats = client.get("/api/stats").json()
        assert stats["alpha"] == {"started": True} and stats["gamma"] == {"started": False}
    assert log == ["start alpha", "start beta", "stop beta", "stop alpha"]


def test_an_adapter_that_fails_to_stop_does_not_keep_the_others_running(tmp_path):
    log: list[str] = []

    class Stuck(Recorder):
        async def stop(self) -> None:
            raise RuntimeError("stuck")

    app = create_app(_settings(tmp_path), adapters=[Recorder("alpha", log), Stuck("beta", log)])
    with TestClient(app, base_url="http://localhost"):
        pass
    assert log == ["start alpha", "start beta", "stop alpha"]


def test_adapters_are_checked():
    log: list[str] = []
    with pytest.raises(TypeError, match="lacks name, enabled, routers, start, stop, stats"):
        check_adapters([object()])
    with pytest.raises(ValueError, match="two adapters are named 'alpha'"):
        check_adapters([Recorder("alpha", log), Recorder("alpha", log)])


def test_the_core_loads_no_adapter(repo_root):
    code = ("import sys, backend.core.factory, backend.core.routers.robots, backend.core.components; "
            "bad = sorted(m for m in sys.modules if m.startswith(('backend.adapters', 'backend.app'))); "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=repo_root, timeout=60)
