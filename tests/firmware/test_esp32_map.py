"""The ESP32 sketch's map at start-up (``firmware/esp32/abhsmc_esp32``: ``map_upload.cpp``, the map of
``example_map.h``), host build, against a live ``abhsmc serve``: the map the service then serves has the
cells drawn in the sketch's header (read here independently from its text), its resolution and origin; it is
stored (served again after a restart of the service on the same data directory); a robot that boots before
the service retries until the service takes it; a wrong token stores nothing and is reported."""

from __future__ import annotations

import re
import subprocess
import time

import httpx
import numpy as np
import pytest
from support import free_port
from test_esp32_link import ESP32, Link, Service, f32

from protocol.messages import OccupancyGrid

HEADER = ESP32 / "abhsmc_esp32" / "example_map.h"
PLAIN_SKETCH = ESP32.parents[1] / "examples" / "esp32" / "http_telemetry" / "http_telemetry.ino"


@pytest.fixture(scope="module")
def exe(tmp_path_factory):
    """The host build made by the Makefile (as ``abhsmc robot --firmware mega2560`` makes it)."""
    out = tmp_path_factory.mktemp("esp32map")
    subprocess.run(["make", "-C", str(ESP32), f"OUT={out}"], check=True, capture_output=True, timeout=300)
    return out / "abhsmc_esp32_host"


def sketch_map() -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """The cells (row 0 = lowest y, as on the wire), resolution [m/cell] and origin of example_map.h, read
    from its text: the quoted rows, top row first, '#' 100, '.' 0, '?' -1."""
    text = HEADER.read_text()
    rows_block = re.search(r"kExampleMapRows\[\] = \{(.*?)\};", text, re.S).group(1)
    rows = re.findall(r'"([^"]*)"', rows_block)
    grid_block = re.search(r"GridMap kExampleMap = \{(.*?)\};", text, re.S).group(1)
    numbers = [float(v.rstrip("f")) for v in re.findall(r"(-?\d+(?:\.\d+)?f?)\s*,", re.sub(r"//[^\n]*", "", grid_block))]
    width, height, res, ox, oy, oth = numbers[:6]
    assert (len(rows), {len(r) for r in rows}) == (height, {width}), "the header's rows match its size"
    value = {"#": 100, ".": 0, "?": -1}
    cells = np.array([[value[ch] for ch in row] for row in rows], dtype=np.int8)[::-1]
    return cells, res, (ox, oy, oth)


def test_the_plain_http_sketch_draws_the_same_map():
    """examples/esp32/http_telemetry sends the map of example_map.h too (its own code, Arduino's String):
    the same rows, resolution and origin, so what the host build is tested with is what it sends."""
    text = PLAIN_SKETCH.read_text()
    rows = re.findall(r'"([#.?]+)"', re.search(r"MAP_ROWS\[\] = \{(.*?)\};", text, re.S).group(1))
    value = {"#": 100, ".": 0, "?": -1}
    cells, res, origin = sketch_map()
    np.testing.assert_array_equal(np.array([[value[ch] for ch in row] for row in rows], dtype=np.int8)[::-1], cells)
    consts = dict(re.findall(r"(MAP_\w+_(?:M|RAD)) = (-?[\d.]+)f", text))
    assert float(consts["MAP_RESOLUTION_M"]) == res
    assert tuple(float(consts[k]) for k in ("MAP_ORIGIN_X_M", "MAP_ORIGIN_Y_M", "MAP_ORIGIN_THETA_RAD")) == origin


def _map(svc: Service, robot: str) -> httpx.Response:
    return httpx.get(f"{svc.url}/api/robots/{robot}/map", timeout=10)


def _check_served(svc: Service, robot: str) -> None:
    cells, res, (ox, oy, oth) = sketch_map()
    r = _map(svc, robot)
    assert r.status_code == 200, r.text
    grid = OccupancyGrid.model_validate_json(r.text)
    np.testing.assert_array_equal(grid.cells(), cells)
    assert (grid.info.width, grid.info.height) == (cells.shape[1], cells.shape[0])
    # printed with 9 significant digits: each reads back as the sketch's float32
    o = grid.info.origin
    assert [f32(v) for v in (grid.info.resolution, o.x, o.y, o.theta)] == [f32(v) for v in (res, ox, oy, oth)]
    assert grid.info.resolution == pytest.approx(res, rel=1e-7)
    caps = httpx.get(f"{svc.url}/api/robots/{robot}/capabilities", timeout=10).json()
    assert "map" in caps["can"] and caps["commands_via"] == "mailbox"


def test_the_sketch_map_is_stored_and_served_with_its_cells(exe, tmp_path):
    cells, _, _ = sketch_map()
    assert {100, 0, -1} <= set(np.unique(cells).tolist()), "the example holds walls, free and unknown cells"
    assert cells[0, 18] == 100 and cells[-1, 18] == 100 and cells[2, 18] == 100, "the partition rises from y = 0"
    svc = Service(tmp_path / "data", free_port()).start()
    try:
        link = Link(exe, svc.port, "espmap", "--map", "example")
        status = link.finish(30)  # no frames: it ends once the map is sent
        assert status["esp32"]["samples"] == 0
        _check_served(svc, "espmap")
        svc.stop()
        svc.start()  # the same data directory: the map was stored, not only held
        _check_served(svc, "espmap")
    finally:
        svc.stop()


def test_a_robot_that_boots_before_the_service_sends_its_map_once_it_is_up(exe, tmp_path):
    svc = Service(tmp_path / "data", free_port())
    link = Link(exe, svc.port, "espearly", "--map", "example", "--backoff-max-ms", "500", "--drain-timeout-s", "60")
    try:
        time.sleep(1.0)  # the robot tries and gets no answer meanwhile
        svc.start()
        link.proc.stdin.close()
        assert link.proc.wait(60) == 0, link.proc.stderr.read().decode(errors="replace")
        log = link.proc.stderr.read().decode(errors="replace")
        assert "map: no answer from the service" in log and "map stored: 30x20 cells" in log, log
        _check_served(svc, "espearly")
    finally:
        link.kill()
        svc.stop()


def test_a_wrong_token_stores_no_map_and_exits_4(exe, tmp_path):
    svc = Service(tmp_path / "data", free_port()).start()
    try:
        proc = subprocess.run([str(exe), "--port", str(svc.port), "--robot", "espbad", "--map", "example",
                               "--drain-timeout-s", "1"], env={"ABHSMC_INGEST_TOKEN": "not-the-token"},
                              input=b"", capture_output=True, timeout=60)
        assert proc.returncode == 4, proc.stderr.decode(errors="replace")
        assert "map: HTTP 401" in proc.stderr.decode(errors="replace")
        assert _map(svc, "espbad").status_code == 404
    finally:
        svc.stop()
