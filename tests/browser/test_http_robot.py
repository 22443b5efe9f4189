"""A robot that posts over HTTP, as an ESP32 does (a plain HTTP loop here, with the demo's ingest token): the
page offers goals only once the robot said it takes them, and a goal set on the page reaches the robot by
long-poll, is acknowledged by it, and is shown acknowledged."""

from __future__ import annotations

import re
import threading

import httpx
import pytest

from .conftest import HOOKS

RID = "esp-http1"


@pytest.fixture
def esp_page(demo, browser):
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    context.route(re.compile(r"^(?!https?://(127\.0\.0\.1|localhost)[:/]).*"), lambda route: route.abort())
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{demo.url}{HOOKS}#token={demo.control_token}")
    page.wait_for_function("document.getElementById('conn-status').dataset.state === 'open'", timeout=30_000)
    yield page
    context.close()
    assert errors == []


def test_a_goal_set_on_the_page_reaches_an_http_robot_which_acknowledges_it(demo, esp_page):
    page = esp_page
    ingest = {"Authorization": f"Bearer {demo.ingest_token}"}
    with httpx.Client(base_url=demo.url, timeout=15.0) as esp:
        for i in range(3):
            r = esp.post(f"/api/robots/{RID}/telemetry", content=f'{{"t": {i * 0.1}, "x": 0.5, "y": 0.5}}',
                         headers=ingest)
            assert r.status_code == 200, r.text
        page.wait_for_selector(f"#robot-select option[value='{RID}']", state="attached", timeout=10_000)
        page.select_option("#robot-select", RID)
        # telemetry only: the goal controls are absent, and say why
        page.wait_for_function("!document.getElementById('goal-absent').hidden", timeout=10_000)
        assert "has not said it accepts goals" in page.inner_text("#goal-absent")
        assert page.is_disabled("#goal-form button[type=submit]")
        assert page.is_hidden("#gains-box") and "has not said it accepts gains" in page.inner_text("#gains-absent")

        r = esp.put(f"/api/robots/{RID}/capabilities", json={"accepts": ["goal", "cancel"]}, headers=ingest)
        assert r.status_code == 200, r.text
        page.wait_for_function("document.getElementById('goal-absent').hidden", timeout=10_000)
        assert page.is_enabled("#goal-form button[type=submit]")

        got: dict = {}

        def robot_loop() -> None:  # what the ESP32 sketch does: long-poll, carry out, acknowledge
            after = 0
            for _ in range(3):
                res = esp.get(f"/api/robots/{RID}/commands", params={"wait_s": 10, "after": after}, headers=ingest)
                body = res.json()
                after = body["after"]
                for cmd in body["commands"]:
                    got["cmd"] = cmd
                    got["ack"] = esp.post(f"/api/robots/{RID}/commands/{cmd['command_id']}/ack",
                                          json={"accepted": True}, headers=ingest)
                    return

        robot = threading.Thread(target=robot_loop, daemon=True)
        robot.start()
        page.fill("#goal-x", "1.25")
        page.fill("#goal-y", "-0.5")
        page.click("#goal-form button[type=submit]")
        robot.join(20)
        assert got["cmd"]["kind"] == "goal"
        assert got["cmd"]["payload"] == {"x_m": 1.25, "y_m": -0.5}
        assert got["ack"].status_code == 200, got["ack"].text
        page.wait_for_function("document.getElementById('goal-feedback').dataset.commandState === 'acknowledged'",
                               timeout=10_000)
        assert "acknowledged by the robot" in page.inner_text("#goal-feedback")
        assert page.get_attribute("#goal-feedback", "data-command-id") == got["cmd"]["command_id"]
        page.wait_for_function(
            "[...document.querySelectorAll('#events li')].some("
            "(li) => li.textContent.includes('acknowledged by the robot'))", timeout=10_000)
