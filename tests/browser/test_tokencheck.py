"""The page checks a typed token with ``GET /api/auth/token``, which answers 200 whether the token is right or
wrong: typing a wrong and then the right token shows "wrong" then "ok", and the page sees no 4xx answer and
logs no error on the way."""

from __future__ import annotations

import re

from .test_dashboard import js, wait_until


def _type_token(page, token: str) -> None:
    js(page, "() => { document.getElementById('token-box').open = true; }")
    page.fill("#token-input", token)
    page.press("#token-input", "Enter")


def test_a_wrong_then_a_right_token_are_checked_without_a_refused_request(demo, browser):
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    context.route(re.compile(r"^(?!https?://(127\.0\.0\.1|localhost)[:/]).*"), lambda route: route.abort())
    page = context.new_page()
    answers: list[tuple[int, str]] = []
    errors: list[str] = []
    page.on("response", lambda r: answers.append((r.status, r.url)))
    page.on("console", lambda m: m.type == "error" and errors.append(m.text))
    try:
        page.goto(demo.url, wait_until="domcontentloaded", timeout=90_000)
        page.wait_for_function("document.getElementById('conn-status').dataset.state === 'open'", timeout=90_000)
        assert page.get_attribute("#token-state", "data-state") == "none"
        _type_token(page, demo.control_token + "x")
        wait_until(page, lambda: page.get_attribute("#token-state", "data-state") == "refused", 10, "the wrong token")
        assert page.inner_text("#token-chip") == "wrong"
        _type_token(page, demo.control_token)
        wait_until(page, lambda: page.get_attribute("#token-state", "data-state") == "ok", 10, "the right token")
        assert page.inner_text("#token-chip") == "ok"
        page.wait_for_function("document.getElementById('conn-status').dataset.state === 'open'", timeout=30_000)
        checks = [status for status, url in answers if url.endswith("/api/auth/token")]
        assert checks == [200, 200], answers
        assert [(s, u) for s, u in answers if 400 <= s < 500] == []
        assert errors == [], errors
    finally:
        context.close()
