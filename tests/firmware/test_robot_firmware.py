"""``abhsmc robot --firmware mega2560`` against a live service: the law on the simulated Mega, its
telemetry over I2C to the ESP32 link's host build and on to the REST ingest.

The ESP32's samples (robot ``robot1-esp32``) must be the robot's own zenoh samples (robot ``robot1``)
as the Mega saw them in its STATE frames: the same speeds and goal distance, to float32, at one
constant time offset (the Mega's clock starts when the board is configured); its status node says
which law ran, with how many neurons, at what load, and that nothing was lost on the way.
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest
from support import free_port, terminate, wait_for

from pil.build import missing_tools

REPO = Path(__file__).resolve().parents[2]
TOKEN = "robot-firmware-token"
FIELDS = ("t_robot_s", "seq", "v_mps", "omega_radps", "distance_to_goal_m", "controller_id")

_missing = missing_tools() + ([] if shutil.which("g++") else ["g++ is missing: sudo apt-get install g++"])
pytestmark = pytest.mark.skipif(bool(_missing), reason="; ".join(_missing) or "toolchain present")


def _rows(url: str, robot: str) -> list[dict[str, str]]:
    r = httpx.get(f"{url}/api/robots/{robot}/telemetry.csv", timeout=10,
                  params={"last_s": 86400, "fields": ",".join(FIELDS)})
    if r.status_code == 404:
        return []
    r.raise_for_status()
    return list(csv.DictReader(io.StringIO(r.text)))


@pytest.fixture
def service(tmp_path):
    port, zport = free_port(), free_port()
    env = {**os.environ, "ABHSMC_INGEST_TOKEN": TOKEN, "ABHSMC_CONTROL_TOKEN": "control",
           "ABHSMC_ZENOH_MODE": "peer", "ABHSMC_ZENOH_LISTEN": f"tcp/127.0.0.1:{zport}"}
    proc = subprocess.Popen([sys.executable, "-m", "abhsmc.cli", "serve", "--host", "127.0.0.1", "--port", str(port),
                             "--data-dir", str(tmp_path / "data")], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"

    def up() -> bool:
        assert proc.poll() is None, "the service exited"
        try:
            return httpx.get(f"{url}/api/robots", timeout=0.5).status_code == 200
        except httpx.HTTPError:
            return False

    wait_for(up, 60, "the service to answer", interval_s=0.1)
    yield url, port, zport
    terminate(proc)


def test_robot_on_the_simulated_mega_posts_through_the_esp32(service, tmp_path):
    url, port, zport = service
    env = {**os.environ, "ABHSMC_INGEST_TOKEN": TOKEN, "PYTHONPATH": str(REPO)}
    log = tmp_path / "robot.log"
    with log.open("w") as err:
        robot = subprocess.Popen([sys.executable, "-m", "abhsmc.cli", "robot", "--world",
                                  str(REPO / "examples/worlds/paper_experiment_mega2560.yaml"), "--firmware", "mega2560",
                                  "--esp32-port", str(port), "--zenoh-connect", f"tcp/127.0.0.1:{zport}"],
                                 cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=err)
        try:
            # 6 s of robot time through the ESP32: 60 samples at 10 Hz
            wait_for(lambda: len(_rows(url, "robot1-esp32")) >= 60, 240, "60 samples from the ESP32", interval_s=1.0)
        finally:
            terminate(robot, timeout_s=60)
    text = log.read_text()
    assert robot.returncode == 0, text
    assert "0 over their period" in text, text

    esp = _rows(url, "robot1-esp32")
    own = _rows(url, "robot1")
    assert len(esp) >= 60 and len(own) >= 300
    # the Mega's samples: every fifth 20 ms period, counted without a gap, from the firmware's law
    t = np.array([float(r["t_robot_s"]) for r in esp])
    seq = np.array([int(r["seq"]) for r in esp])
    assert np.all(np.diff(seq) == 1)
    np.testing.assert_allclose(np.diff(t), 0.1, atol=1.5e-3)
    assert {r["controller_id"] for r in esp} == {"abhsmc"}
    # each is the robot's own sample of some period, as float32, at one constant offset of periods
    t_own = np.array([float(r["t_robot_s"]) for r in own])
    cols = ("v_mps", "omega_radps", "distance_to_goal_m")
    a = np.array([[float(r[c]) for c in cols] for r in own])
    b = np.array([[float(r[c]) for c in cols] for r in esp])
    offsets = set()
    for i in range(len(esp)):
        d = np.max(np.abs(a - b[i]) / np.maximum(1.0, np.abs(b[i])), axis=1)
        j = int(np.argmin(d))
        assert d[j] < 1e-6, (i, esp[i], own[j])
        offsets.add(round((t_own[j] - t[i]) / 0.02))
    assert len(offsets) == 1, offsets
    # the ESP32's status node: the board's law, its load and counters, and the link's
    node = httpx.get(f"{url}/robots/robot1-esp32/firmware.json", timeout=10).json()
    mega, link = node["mega"], node["esp32"]
    assert mega["controller"] == "abhsmc" and mega["neurons"] == 30
    assert 0.3 < mega["load"] < 1.0 and 5000 < mega["step_us_max"] < 20000
    assert mega["overruns"] == 0 and mega["serial_bad"] == 0 and mega["i2c_failed"] == 0
    assert link["frames_bad"] == 0 and link["samples_dropped"] == 0 and link["samples_rejected"] == 0
