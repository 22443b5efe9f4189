"""Zenoh on loopback is closed by default: a real ``abhsmc serve`` and ``abhsmc robot`` with no zenoh settings
use the credentials generated for this installation (zenohsec.local) and the service's access control; a
local process without them can neither publish telemetry that is stored nor command the robot. An open
loopback is a setting, printed at start-up."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

zenoh = pytest.importorskip("zenoh")

from support import free_port, wait_for  # noqa: E402

from protocol import keys  # noqa: E402
from protocol.messages import ControllerCommand, Telemetry  # noqa: E402
from zenohsec import config as zc  # noqa: E402
from zenohsec.local import LocalCredentials  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
WORLD = str(REPO / "examples" / "worlds" / "paper_experiment.yaml")
CONTROL = "closed-control"
FORGED_X = 4242.0


def _env(local_dir: Path, **extra) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ABHSMC_")}
    env.update(PYTHONUNBUFFERED="1", PYTHONPATH=str(REPO), ABHSMC_CONTROL_TOKEN=CONTROL, ABHSMC_INGEST_TOKEN="i",
               ABHSMC_FOXGLOVE_ENABLED="false", ABHSMC_ZENOH_LOCAL_DIR=str(local_dir), ABHSMC_COMMAND_TIMEOUT_S="2",
               **extra)
    return env


class Procs:
    def __init__(self) -> None:
        self.procs: list[tuple[str, subprocess.Popen, list[str]]] = []

    def start(self, name: str, argv: list[str], env: dict[str, str]) -> subprocess.Popen:
        proc = subprocess.Popen([sys.executable, "-m", "abhsmc.cli", *argv], cwd=REPO, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        lines: list[str] = []

        def read() -> None:
            for raw in proc.stdout:
                lines.append(raw.decode(errors="replace").rstrip("\n"))

        threading.Thread(target=read, daemon=True).start()
        self.procs.append((name, proc, lines))
        return proc

    def output(self, name: str) -> str:
        return "\n".join(line for n, _, lines in self.procs if n == name for line in lines)

    def close(self) -> None:
        for _, proc, _ in reversed(self.procs):
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_serve_and_robot_on_loopback_are_closed_to_other_local_processes(tmp_path):
    local = tmp_path / "local"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    http_port = free_port()
    procs = Procs()
    try:
        procs.start("service", ["serve", "--port", str(http_port), "--data-dir", str(tmp_path / "data")],
                    _env(local, ABHSMC_ZENOH_LISTEN=endpoint))
        wait_for(lambda: "closed with this installation's credentials" in procs.output("service"), 60,
                 "the service to say how zenoh is protected")
        assert "users file, access control" in procs.output("service")
        creds = LocalCredentials(local)
        assert {"abhsmc-service", "robot1"} <= set(creds.users())
        assert (local.stat().st_mode & 0o777) == 0o700
        assert (creds.users_file.stat().st_mode & 0o777) == 0o600
        procs.start("robot", ["robot", "--world", WORLD, "--id", "robot1", "--speed", "1", "--zenoh-connect", endpoint],
                    _env(local))
        http = httpx.Client(base_url=f"http://127.0.0.1:{http_port}", timeout=10.0)
        db = tmp_path / "data" / "abhsmc.sqlite3"

        def rows(where: str) -> int:
            with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as c:
                return c.execute(f"SELECT count(*) FROM telemetry WHERE {where}").fetchone()[0]

        try:
            wait_for(lambda: db.exists() and rows("robot_id = 'robot1' AND source = 'zenoh'") > 0, 240,
                     "robot1's telemetry, sent with the local credentials", interval_s=0.5)
        except AssertionError:
            raise AssertionError(procs.output("service") + "\n" + procs.output("robot")) from None
        assert "user robot1" in procs.output("robot")

        # a local process without the credentials: no connection, nothing stored, no command reaches robot1
        stranger = zenoh.open(zc.make_config("peer", connect=[endpoint]))
        try:
            replies = []
            for _ in range(5):
                stranger.put(keys.key("robot1", "telemetry"), Telemetry(t_robot_s=1.0, x_m=FORGED_X).to_bytes())
                stranger.put(keys.key("intruder", "telemetry"), Telemetry(t_robot_s=1.0, x_m=FORGED_X).to_bytes())
                replies += list(stranger.get(keys.key("robot1", "cmd/controller"),
                                             payload=ControllerCommand(controller_id="bhsmc").to_bytes(), timeout=1.0))
                time.sleep(0.2)
            assert replies == []
        finally:
            stranger.close()
        time.sleep(1.0)
        assert rows(f"x_m = {FORGED_X}") == 0
        assert http.get("/api/robots/intruder").status_code == 404
        # the service's own command still reaches robot1
        r = http.post("/api/robots/robot1/controller", json={"controller_id": "bhsmc"},
                      headers={"Authorization": f"Bearer {CONTROL}"})
        assert r.status_code == 200, r.text
    finally:
        procs.close()


def test_an_open_loopback_is_a_setting_printed_at_start_up(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    procs = Procs()
    try:
        procs.start("service", ["serve", "--port", str(free_port()), "--data-dir", str(tmp_path / "data")],
                    _env(tmp_path / "local", ABHSMC_ZENOH_LISTEN=endpoint, ABHSMC_ZENOH_OPEN_LOOPBACK="true"))
        wait_for(lambda: "is OPEN" in procs.output("service"), 60, "the service to say zenoh is open")
        assert "ABHSMC_ZENOH_OPEN_LOOPBACK=true" in procs.output("service")
        assert not (tmp_path / "local").exists()  # no credentials were made
    finally:
        procs.close()
