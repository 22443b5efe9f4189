"""The paper's robot on the page: ``abhsmc demo --firmware mega2560`` (the law on a simulated Mega 2560,
its telemetry through the ESP32 link) in headless Chromium at 1366 x 768. With robot1 selected, the
controller panel shows its board: the law, the neurons and the load the ESP32 reports, the same
figures as its status node."""

from __future__ import annotations

import os
import re

import httpx
import pytest

from pil.build import missing_tools

from .conftest import CHROMIUM, Demo
from .test_dashboard import open_page, wait_until

_missing = missing_tools()


@pytest.fixture(scope="module")
def firmware_demo(repo_root, tmp_path_factory):
    if _missing:
        pytest.skip("; ".join(_missing))
    if not os.path.exists(CHROMIUM):
        pytest.fail(f"{CHROMIUM} not found: install Debian's chromium (scripts/dev.sh test does it)")
    d = Demo(repo_root, tmp_path_factory.mktemp("firmware-demo-data"), robots=1, speed=1.0, ws_hz=None,
             extra=("--firmware", "mega2560"))
    yield d
    code = d.stop()
    assert code == 0, d.output()


def test_the_page_shows_the_board_of_the_selected_robot(firmware_demo, browser):
    context, page = open_page(firmware_demo, browser, 1366, 768, token=firmware_demo.control_token)
    try:
        text = wait_until(page, lambda: page.is_visible("#firmware-info") and page.inner_text("#firmware-info"),
                          90, "the board line")
        assert text.startswith("Board: Arduino Mega 2560 — ABHSMC, 30 neurons"), text
        assert "ESP32 (robot1-esp32)" in text and "0 bad frames" in text, text
        node = httpx.get(f"{firmware_demo.url}robots/robot1-esp32/firmware.json", timeout=10).json()
        load = float(re.search(r"load ([0-9.]+)", text).group(1))
        assert abs(load - node["mega"]["load"]) < 0.1 and 0.3 < load < 1.0, (text, node)
    finally:
        context.close()
