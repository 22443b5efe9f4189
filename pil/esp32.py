"""The ESP32 of the paper's robot, on the host: the Mega's I2C writes to its link logic, and on to REST.

:class:`Esp32Link` builds the host build of the ESP32 sketch's logic (``firmware/esp32``, ``make``),
starts it against a running service (``--host``, ``--port``, ``--robot``; the ingest token from
``ABHSMC_INGEST_TOKEN``) and writes each I2C write transaction of the simulated Mega to its input in
the host record format (:func:`firmware.common.i2c_frame.host_records`), as the ESP32's Wire slave
receives them. The link posts the samples to ``POST /api/robots/<id>/telemetry`` (or the Firebase
path) and its status to ``/robots/<id>/firmware.json`` (``docs/esp32.md``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

from firmware.common.i2c_frame import host_records
from pil.build import DEFAULT_BUILD_DIR, FIRMWARE_DIR, BuildError


def build_host(build_dir: Path = DEFAULT_BUILD_DIR) -> Path:
    """Build the ESP32 link's host executable (g++) into ``build_dir/esp32``; its path."""
    if shutil.which("make") is None or shutil.which("g++") is None:
        raise BuildError("the ESP32 host build needs make and g++: sudo apt-get install make g++")
    out = Path(build_dir).resolve() / "esp32"
    res = subprocess.run(["make", "-C", str(FIRMWARE_DIR / "esp32"), f"OUT={out}"], capture_output=True,
                         text=True, timeout=600)
    if res.returncode != 0:
        tail = "\n".join((res.stdout + res.stderr).strip().splitlines()[-15:])
        raise BuildError(f"the ESP32 host build failed:\n{tail}")
    return out / "abhsmc_esp32_host"


class Esp32Link:
    """The ESP32 host build as a child process fed with I2C transactions.

    Parameters
    ----------
    exe : path
        The host executable (:func:`build_host`).
    robot_id : str
        The id it posts under (the service refuses HTTP samples under the id of a robot online over zenoh,
        so the ESP32 of robot ``R`` posts as ``R-esp32``).
    port : int
        The service's HTTP port; ``host`` its address.
    token : str
        The service's ingest token.
    api : str
        ``rest`` or ``firebase``.
    """

    def __init__(self, exe: Path, robot_id: str, port: int, token: str, host: str = "127.0.0.1",
                 api: str = "rest"):
        self.robot_id = robot_id
        self.transactions = 0
        env = {**os.environ, "ABHSMC_INGEST_TOKEN": token}
        self._p = subprocess.Popen([str(exe), "--host", host, "--port", str(int(port)), "--robot", robot_id,
                                    "--api", api, "--drain-timeout-s", "5"], stdin=subprocess.PIPE,
                                   stdout=subprocess.PIPE, stderr=None, env=env,
                                   start_new_session=True)
        self.final_status: dict | None = None

    def feed(self, transactions: list) -> None:
        """Hand I2C write transactions to the ESP32 (as its Wire slave receives them)."""
        if not transactions or self._p.poll() is not None:
            return
        try:
            self._p.stdin.write(host_records(transactions))
            self._p.stdin.flush()
            self.transactions += len(transactions)
        except (BrokenPipeError, OSError):
            pass

    @property
    def running(self) -> bool:
        return self._p.poll() is None

    def close(self, timeout_s: float = 15.0) -> dict | None:
        """End its input (it posts what it holds, up to 5 s) and return its last status line, if any."""
        try:
            self._p.stdin.close()
        except OSError:
            pass
        self._p.stdin = None  # closed: nothing more to send
        try:
            out, _err = self._p.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self._p.kill()
            out, _err = self._p.communicate()
        for line in reversed(out.decode(errors="replace").splitlines()):
            try:
                self.final_status = json.loads(line)
                break
            except ValueError:
                continue
        return self.final_status
