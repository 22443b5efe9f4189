"""The page against the demo: gain refusals on the gain the robot names and ranges that follow the edit,
one event entry per happening, the token box, the history header, the phone's history form, zoom / pan /
hover time and downloads of the live plots, dark mode, notices and the distance to the goal."""

from __future__ import annotations

import re
import time

import pytest

from .conftest import ARTIFACTS, HOOKS, SPEED
from .test_dashboard import ROBOT, js, open_gains, robot_state, select_robot, wait_until


def open_page(demo, browser, width: int, height: int, token: str | None = None, mobile: bool = False,
              scheme: str = "light"):
    """A fresh context and page (nothing outside the machine), connected, robot1 selected; patient with
    the load of a busy machine (the page's scripts are a few MB)."""
    context = browser.new_context(viewport={"width": width, "height": height}, has_touch=mobile, is_mobile=mobile,
                                  color_scheme=scheme)
    context.route(re.compile(r"^(?!https?://(127\.0\.0\.1|localhost)[:/]).*"), lambda route: route.abort())
    page = context.new_page()
    page.goto(demo.url + HOOKS + (f"#token={token}" if token else ""), wait_until="domcontentloaded", timeout=90_000)
    page.wait_for_function("document.getElementById('conn-status').dataset.state === 'open'", timeout=90_000)
    wait_until(page, lambda: js(page, "() => Boolean(window.__abhsmc) && window.__abhsmc.app.robots.has('robot1')"),
               60, "robot1")
    select_robot(page, ROBOT)
    return context, page

@pytest.fixture(scope="module")
def dashboard(demo, browser):
    """One page for this module's tests on the shared demo (control token stored)."""
    context, page = open_page(demo, browser, 1440, 1000, token=demo.control_token)
    yield page, None
    context.close()


POST_GAINS = """async ([rid, values]) => {
    const token = localStorage.getItem('abhsmc.controlToken');
    const r = await fetch(`/api/robots/${rid}/gains`, {method: 'POST', body: JSON.stringify({values}),
        headers: {'Content-Type': 'application/json', Authorization: `Bearer ${token}`}});
    return {status: r.status, body: await r.json()};
}"""

SHOW_REFUSAL = """async (body) => {
    const api = await import(new URL('js/api.js', location.href).href);
    window.__abhsmc.gains.showErrors(api.fieldErrors(body));
}"""


def _near_max(page, names: list[str]) -> dict:
    """Each gain 95 % of the way from the robot's value to the maximum it announces (each safe alone)."""
    spec = js(page, f"async () => (await (await fetch('/api/robots/{ROBOT}/gains')).json())")
    out = {}
    for n in names:
        v, hi = spec["values"][n], spec["specs"][n]["maximum"]
        assert hi is not None and hi > v, (n, spec["specs"][n])
        out[n] = v + 0.95 * (hi - v)
    return out


def _refused(page, values: dict) -> dict:
    res = js(page, POST_GAINS, [ROBOT, values])
    if res["status"] == 200:  # must not happen; put the robot's gains back for the other tests
        js(page, POST_GAINS, [ROBOT, robot_state(page)["gains"]["values"]])
    assert res["status"] == 409, res
    return res["body"]


def test_a_refused_set_is_marked_on_the_gain_the_robot_names(dashboard):
    page, _ = dashboard
    select_robot(page, ROBOT)
    wait_until(page, lambda: (robot_state(page) or {}).get("gains"), 15, "robot1's gains")
    open_gains(page)
    wait_until(page, lambda: page.query_selector("#gains-advanced") is not None, 10, "the editor built")
    js(page, "() => { document.getElementById('gains-advanced').open = false; }")
    # c1 and k2 each inside its announced range, together outside: the robot names c1, and its reason
    # also quotes boundary_layer (the longest name in it)
    body = _refused(page, _near_max(page, ["c1", "k2"]))
    reason = body.get("reason") or str(body)
    assert "gain c1" in reason and "boundary_layer" in reason, reason
    js(page, SHOW_REFUSAL, body)
    assert "gain c1" in page.inner_text("#gain-c1-err")
    assert page.inner_text("#gain-boundary_layer-err") == ""
    # a gain folded under "advanced": the refusal opens it
    body = _refused(page, _near_max(page, ["a1", "a2"]))
    js(page, SHOW_REFUSAL, body)
    assert "gain a1" in page.inner_text("#gain-a1-err")
    assert js(page, "() => document.getElementById('gains-advanced').open") is True
    page.click("#gains-reset")


def test_the_shown_ranges_follow_the_values_being_edited(dashboard):
    page, _ = dashboard
    select_robot(page, ROBOT)
    wait_until(page, lambda: (robot_state(page) or {}).get("gains"), 15, "robot1's gains")
    open_gains(page)
    page.click("#gains-reset")
    near = _near_max(page, ["c1", "k2"])
    hi_alone = js(page, "() => window.__abhsmc.gains.effectiveInfo('c1').max")
    assert hi_alone > near["c1"]
    page.fill("#gain-k2", f"{near['k2']:.6g}")
    # with k2 as typed, c1's safe range shrinks below the value that was safe alone
    hi_now = js(page, "() => window.__abhsmc.gains.effectiveInfo('c1').max")
    assert hi_now < near["c1"] < hi_alone, (hi_now, near["c1"], hi_alone)
    assert f"{hi_now:g}" in page.inner_text("#gain-c1-help").replace(",", "")
    page.fill("#gain-c1", f"{near['c1']:.6g}")
    before = robot_state(page)["gains"]["values"]
    page.click("#gains-form button[type=submit]")
    wait_until(page, lambda: "not sent" in page.inner_text("#gains-feedback"), 5, "refused on the page")
    assert "outside the safe range" in page.inner_text("#gain-c1-err")
    page.wait_for_timeout(300)
    assert robot_state(page)["gains"]["values"] == before, "nothing was sent"
    page.click("#gains-reset")


def test_one_entry_per_happening_on_robot_time(dashboard):
    page, _ = dashboard
    select_robot(page, ROBOT)
    t = time.time()
    goal = {"x_m": 3.0, "y_m": 2.0}
    # as the service stores them: the robot's transition and the service's inferred copy, the robot's
    # goal and the service's record of the accepted command (wall clock only), a refusal both report
    evs = [
        {"t_wall_s": t, "t_robot_s": 7000.0, "kind": "goal", "detail": {**goal, "source": "command"}, "source": "robot"},
        {"t_wall_s": t, "t_robot_s": 7000.0, "kind": "nav_state",
         "detail": {"previous": "goal_reached", "state": "planning"}, "source": "robot"},
        {"t_wall_s": t + 0.01, "t_robot_s": 7000.0, "kind": "nav_state",
         "detail": {"from": "goal_reached", "to": "planning"}, "source": "service"},
        {"t_wall_s": t + 0.01, "t_robot_s": None, "kind": "command",
         "detail": {"command": "cmd/goal", "request": goal, "accepted": True}, "source": "service"},
        {"t_wall_s": t + 2.0, "t_robot_s": 7004.0, "kind": "command_refused",
         "detail": {"command": "cmd/goal", "reason": "too close to a wall"}, "source": "robot"},
        {"t_wall_s": t + 2.01, "t_robot_s": None, "kind": "command_refused",
         "detail": {"command": "cmd/goal", "request": goal, "accepted": False, "reason": "too close to a wall"},
         "source": "service"},
        {"t_wall_s": t + 3.0, "t_robot_s": None, "kind": "command_failed",
         "detail": {"command": "cmd/cancel", "error": "no answer"}, "source": "service"},
    ]
    js(page, """(evs) => { for (const ev of evs) window.__abhsmc.receive({type: "event", robot_id: "robot1", event: ev}); }""",
       evs)
    lines = js(page, "() => [...document.querySelectorAll('#events li summary')].map(s => s.textContent)")
    mine = [line for line in lines if line.startswith(("7000", "7004", "≈7005"))]
    assert sum("goal_reached → planning" in line for line in mine) == 1, mine
    assert sum("new goal at (3.00, 2.00) m" in line for line in mine) == 1, mine
    assert not any("cmd/goal accepted" in line for line in lines), lines
    assert sum("refused: too close to a wall" in line for line in mine) == 1, mine
    # a service event without robot time is placed on robot time from the wall clock, marked as such
    assert any(line.startswith("≈7005 s") and "cmd/cancel failed" in line for line in mine), mine
    assert not any(":" in line.split(" ")[0] for line in mine), "no wall-clock time in the list"


def test_the_token_box_lies_over_the_page_and_asks_for_a_missing_token(demo, browser):
    context, page = open_page(demo, browser, 1366, 768)
    try:
        top = js(page, "() => document.getElementById('layout').getBoundingClientRect().top")
        page.click("#cancel-btn")  # a control call without any token
        msg = wait_until(page, lambda: page.inner_text("#goal-feedback"), 10, "the refusal next to the button")
        assert "token is needed" in msg and "wrong" not in msg, msg
        assert js(page, "() => document.getElementById('token-box').open") is True
        assert page.get_attribute("#token-state", "data-state") == "needed"
        assert "wrong" not in page.inner_text("#token-state") and page.inner_text("#token-chip") == "needed"
        # (the top bar's live text may change its height by a few pixels meanwhile; the box itself pushed
        # the page down by about 80 px)
        assert js(page, "() => document.getElementById('layout').getBoundingClientRect().top") <= top + 4, \
            "the open box does not push the page down"
        page.screenshot(path=str(ARTIFACTS / "page-fixes-token-box.png"))
    finally:
        context.close()


def test_a_stored_token_is_not_probed_at_every_load(demo, browser):
    context, page = open_page(demo, browser, 1366, 768, token=demo.control_token)
    try:
        wait_until(page, lambda: page.get_attribute("#token-state", "data-state") == "ok", 10, "the link's token")
        errors: list[str] = []
        page.on("console", lambda m: m.type == "error" and errors.append(m.text))
        page.reload(wait_until="domcontentloaded", timeout=90_000)
        page.wait_for_function("document.getElementById('conn-status').dataset.state === 'open'", timeout=90_000)
        page.wait_for_timeout(1500)
        assert page.get_attribute("#token-state", "data-state") == "saved"
        assert errors == [], errors
    finally:
        context.close()


def test_history_hides_the_live_controls_and_reads_up_to_now(dashboard):
    page, _ = dashboard
    select_robot(page, ROBOT)
    page.select_option("#hist-run", "")
    page.click("#history-form button[type=submit]")
    wait_until(page, lambda: page.inner_text("#hist-info").startswith("history:"), 20, "the history answer")
    try:
        hidden = js(page, "() => [...document.querySelectorAll('button.win, #pause-btn')].map(b => b.offsetParent === null)")
        assert hidden and all(hidden), hidden
        assert page.is_visible("#live-btn") and page.is_visible("#hist-dl")
        to_s = js(page, "() => new Date(document.getElementById('hist-to').value).getTime() / 1000")
        assert abs(to_s - time.time()) < 30, "'to' is now, not an hour ahead"
    finally:
        page.click("#live-btn")
    assert all(js(page, "() => [...document.querySelectorAll('button.win, #pause-btn')].map(b => b.offsetParent !== null)"))


def test_the_phone_history_form_stays_inside_its_panel(demo, browser):
    context, page = open_page(demo, browser, 390, 844, mobile=True)
    try:
        wait_until(page, lambda: js(page, "() => document.getElementById('hist-run').options.length") > 1, 15,
                   "the robot's runs listed")
        panel = js(page, "() => document.querySelector('.control-panel').getBoundingClientRect().right")
        for sel in ("#hist-run", "#hist-from", "#hist-to"):
            right = js(page, f"() => document.querySelector('{sel}').getBoundingClientRect().right")
            assert right <= panel + 0.5, (sel, right, panel)
        assert js(page, "() => document.documentElement.scrollWidth") <= 390
        page.locator("#history-form").scroll_into_view_if_needed()
        page.screenshot(path=str(ARTIFACTS / "page-fixes-phone-history.png"))
    finally:
        context.close()


def test_live_plots_zoom_pan_reset_and_say_the_time_under_the_cursor(dashboard):
    page, _ = dashboard
    select_robot(page, ROBOT)
    page.click('button.win[data-window="30"]')
    canvas = page.locator('#charts figure[data-panel="v"] canvas')
    canvas.scroll_into_view_if_needed()
    b = canvas.bounding_box()
    g = js(page, "() => window.__abhsmc.charts.charts[0].geom")
    x = b["x"] + g["ml"] + g["pw"] / 2
    y = b["y"] + b["height"] / 2
    moved_at = time.monotonic()
    page.mouse.move(x, y)
    label = wait_until(page, lambda: js(page, "() => window.__abhsmc.charts.charts[0].hoverLabel"), 5, "the hover time")
    t_mid = js(page, "() => { const g = window.__abhsmc.charts.charts[0].geom; return (g.t0 + g.t1) / 2; }")
    # the live window scrolls on (robot time, SPEED times the wall clock) between the hover and this read
    slack = 0.5 + SPEED * (time.monotonic() - moved_at)
    assert label.startswith("t = ") and float(label[4:-2]) == pytest.approx(t_mid, abs=slack), (label, t_mid, slack)
    page.mouse.wheel(0, -300)  # zoom in about the cursor
    v = wait_until(page, lambda: js(page, "() => window.__abhsmc.charts.view"), 5, "a zoomed view")
    assert v["t1"] - v["t0"] == pytest.approx(30 / 2.718281828, rel=0.02), v
    assert "zoomed" in page.inner_text("#chart-zoom")
    page.wait_for_timeout(120)
    # every panel shows the same range
    ranges = js(page, "() => window.__abhsmc.charts.charts.map(c => [c.geom.t0, c.geom.t1])")
    assert all(r == pytest.approx([v["t0"], v["t1"]]) for r in ranges), ranges
    page.mouse.down()
    page.mouse.move(x + g["pw"] / 4, y, steps=4)  # drag right: earlier times come into view
    page.mouse.up()
    v2 = js(page, "() => window.__abhsmc.charts.view")
    assert v2["t0"] == pytest.approx(v["t0"] - (v["t1"] - v["t0"]) / 4, abs=0.05), (v, v2)
    page.mouse.dblclick(x, y)
    wait_until(page, lambda: js(page, "() => window.__abhsmc.charts.view") is None, 5, "back to the live window")
    assert page.inner_text("#chart-zoom") == ""


def test_a_panel_downloads_as_png_and_svg(dashboard):
    page, _ = dashboard
    fig = page.locator('#charts figure[data-panel="v"]')
    with page.expect_download() as d:
        fig.locator('button[data-download="svg"]').click()
    svg = open(d.value.path(), encoding="utf-8").read()
    assert svg.startswith("<svg") and "<title>Linear velocity</title>" in svg and "robot time t [s]" in svg
    # both series are vector paths of many points, clipped to the plot area (v vermillion, v_r green)
    strokes = {}
    for d, colour in re.findall(r'<path d="([^"]+)" fill="none" stroke="([^"]+)"', svg):
        strokes[colour.upper()] = max(strokes.get(colour.upper(), 0), d.count("L"))
    assert strokes.get("#D55E00", 0) > 20 and strokes.get("#009E73", 0) > 20, strokes
    assert "clipPath" in svg
    with page.expect_download() as d:
        fig.locator('button[data-download="png"]').click()
    assert open(d.value.path(), "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert d.value.suggested_filename.startswith("v-") and d.value.suggested_filename.endswith(".png")


@pytest.mark.parametrize("scheme", ["light", "dark"])
def test_the_page_follows_the_system_colour_scheme(demo, browser, scheme):
    """The page opened in one scheme, then the system switching to the other while it is open."""
    other = {"light": "dark", "dark": "light"}[scheme]
    context, page = open_page(demo, browser, 1366, 768, scheme=scheme)
    try:
        wait_until(page, lambda: js(page, "() => window.__abhsmc.map.gridDraws") >= 1, 30, "the map drawn")
        for now, (w, h) in ((scheme, (1366, 768)), (other, (390, 844))):
            page.emulate_media(color_scheme=now)
            page.set_viewport_size({"width": w, "height": h})
            page.wait_for_timeout(800)
            bg = js(page, "() => getComputedStyle(document.querySelector('.panel')).backgroundColor")
            text = js(page, "() => window.__abhsmc.charts.charts[0].colours.text")
            mapf = js(page, "() => getComputedStyle(document.getElementById('map-base')).filter")
            if now == "dark":
                assert bg == "rgb(28, 32, 38)" and text == "#d9dde3" and "invert" in mapf, (bg, text, mapf)
            else:
                assert bg == "rgb(255, 255, 255)" and text == "#222" and mapf == "none", (bg, text, mapf)
            page.screenshot(path=str(ARTIFACTS / f"page-fixes-{now}-{w}x{h}.png"))
    finally:
        context.close()


def test_notices_and_the_distance_to_the_goal_on_the_first_screen(demo, browser):
    # earlier tests may have left the robots idle (no goal, nothing to show): give both one
    demo.drive("robot2", away_from=[demo.drive("robot1")])
    context, page = open_page(demo, browser, 1366, 768)
    try:
        # the distance to the goal (or the arrival) is in the top bar, inside the first screen
        text = wait_until(page, lambda: page.inner_text("#goal-info"), 20, "the distance to the goal")
        assert text.endswith("m to goal") or text.startswith("arrived at"), text
        r = js(page, "() => document.getElementById('goal-info').getBoundingClientRect().toJSON()")
        assert r["bottom"] <= 768 and r["right"] <= 1366 and r["width"] > 0, r
        # a robot's state changes as its status messages carry them: arrival and fault are announced
        status = """([rid, state, reason]) => window.__abhsmc.receive({type: "status", robot_id: rid, status: {
            robot_id: rid, nav_state: state, goal: {x_m: 1.5, y_m: 2.5}, failure_reason: reason}})"""
        js(page, status, ["noticebot", "following", None])
        js(page, status, ["noticebot", "goal_reached", None])
        js(page, status, ["noticebot", "fault", "non-finite torque"])
        shown = js(page, "() => window.__abhsmc.notices.shown.filter(n => n.text.startsWith('noticebot'))")
        assert [n["kind"] for n in shown] == ["arrived", "fault"], shown
        assert shown[0]["text"] == "noticebot arrived at the goal (1.50, 2.50) m"
        assert "non-finite torque" in shown[1]["text"]
        toasts = js(page, "() => [...document.querySelectorAll('#toasts .toast')].map(t => t.textContent)")
        assert any("noticebot arrived" in t for t in toasts), toasts
        # a robot that stops sending while the page listens is said to be offline, once
        js(page, """() => { const r = window.__abhsmc.app.robots.get('noticebot');
                             r.lastReceipt = performance.now() - 4000; }""")
        wait_until(page, lambda: js(page, "() => window.__abhsmc.notices.shown.some(n => n.kind === 'offline' && "
                                          "n.text.startsWith('noticebot is offline'))"), 5, "the offline notice")
        page.screenshot(path=str(ARTIFACTS / "page-fixes-notices.png"))
    finally:
        context.close()
