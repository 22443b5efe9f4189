"""The dashboard in headless Chromium against a real ``abhsmc demo`` (service + 2 simulated robots).

The tests run in file order on one page (fixtures in conftest.py); the last ones read the page's own
receipt-to-draw measurements, which by then cover the whole suite at 50 Hz telemetry.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import time

import pytest
from support import wait_for

from .conftest import ARTIFACTS, HOOKS, WS_HZ

ROBOT = "robot1"
#: when the page's latency measurement started (set by the first test)
MEASURE: dict = {}


def js(page, expr: str, *args):
    return page.evaluate(expr, *args)


def robot_state(page, rid: str = ROBOT) -> dict:
    return js(page, """(rid) => {
        const r = window.__abhsmc.app.robots.get(rid);
        if (!r) return null;
        return {status: r.status, gains: r.gains, last: r.lastSample, n: r.ring.length,
                stateLog: r.stateLog, events: r.events, obstacles: r.obstacles,
                global: r.globalPath ? r.globalPath.poses : null};
    }""", rid)


def wait_until(page, fn, timeout_s: float, what: str, poll_s: float = 0.1):
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        last = fn()
        if last:
            return last
        page.wait_for_timeout(int(poll_s * 1000))
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what} (last: {last!r}; map feedback: "
                         f"{page.inner_text('#map-feedback')!r}; state: {page.inner_text('#nav-state')!r})")


def trace_points(page) -> list[int]:
    """Points drawn per live panel in the latest frame."""
    return js(page, "() => window.__abhsmc.charts.points()")


def frames(page) -> int:
    return js(page, "() => window.__abhsmc.charts.frames")


def map_point(page, x_m: float, y_m: float) -> tuple[float, float]:
    """Page coordinates of a world point on the map canvas."""
    return tuple(js(page, """([x, y]) => {
        const [cx, cy] = window.__abhsmc.map.worldToCanvas(x, y);
        const r = document.getElementById('map-overlay').getBoundingClientRect();
        return [r.left + cx, r.top + cy];
    }""", [x_m, y_m]))


def select_robot(page, rid: str) -> None:
    page.select_option("#robot-select", rid)
    wait_until(page, lambda: js(page, "() => window.__abhsmc.app.selected") == rid, 5, f"{rid} selected")


def set_mode(page, mode: str) -> None:
    page.check(f'input[name="map-mode"][value="{mode}"]')


def test_page_loads_offline_without_console_errors(dashboard):
    page, watch = dashboard
    wait_until(page, lambda: js(page, "() => window.__abhsmc.app.robots.size") >= 2, 30, "two robots")
    wait_until(page, lambda: js(page, "() => window.__abhsmc.map.gridDraws") >= 1, 30, "the map grid drawn")
    page.wait_for_timeout(1500)
    assert watch.page_errors == []
    # the token check answers 200 (GET /api/auth/token): not even a refused request is logged
    assert watch.console_errors == [], watch.console_errors
    assert page.get_attribute("#token-state", "data-state") == "ok"
    assert watch.requests, "the page made requests"
    assert watch.foreign_requests() == [], "nothing may be fetched from outside the machine"
    # plotly.js (4.8 MB) draws the history only: the first screen does not load it (see the history test)
    assert not any(u.endswith("/static/plotly.min.js") for u in watch.requests)
    assert any(u.endswith("/js/hooks.js") for u in watch.requests), "asked for (?hooks): the hooks are loaded"
    # the page holds the control token, yet no URL it opened (websocket included) carries it
    assert any(u.startswith("ws://") for u in watch.requests)
    assert [u for u in watch.requests if re.search(r"[?&](access_)?token=", u)] == []
    # five panels, each with a title, a legend of at least two series and an accessible label
    panels = js(page, """() => [...document.querySelectorAll('#charts figure')].map(f => [
        f.querySelector('.chart-title').textContent, f.querySelectorAll('.chart-legend li').length,
        f.querySelector('canvas').getAttribute('aria-label')])""")
    assert [p[0] for p in panels] == ["Linear velocity", "Angular velocity", "Velocity errors", "Tracking errors",
                                      "Distance"]
    assert all(n >= 2 and "robot time" in label for _, n, label in panels)
    js(page, "() => window.__abhsmc.stats.reset()")  # latency is measured from here on (after start-up)
    MEASURE["t0"] = time.monotonic()
    MEASURE["heap0"] = js(page, "() => performance.memory.usedJSHeapSize")


def test_two_robots_in_the_selector(dashboard):
    page, _ = dashboard
    options = js(page, "() => [...document.querySelectorAll('#robot-select option')].map(o => o.value)")
    assert sorted(options) == ["robot1", "robot2"]
    select_robot(page, "robot2")
    wait_until(page, lambda: (robot_state(page, "robot2") or {}).get("n", 0) > 10, 20, "robot2 telemetry")
    wait_until(page, lambda: sum(trace_points(page)) > 0, 10, "robot2 drawn")
    assert js(page, "() => window.__abhsmc.charts.ring === window.__abhsmc.app.robots.get('robot2').ring")
    select_robot(page, ROBOT)


def test_plot_traces_grow(dashboard):
    page, _ = dashboard
    # a 2-minute window is not full yet: every panel draws more points as samples arrive
    page.click('button.win[data-window="120"]')
    wait_until(page, lambda: min(trace_points(page)) > 5, 20, "first points")
    before = trace_points(page)
    f0 = frames(page)
    page.wait_for_timeout(2000)
    after = trace_points(page)
    assert all(a > b for a, b in zip(after, before, strict=True)), (before, after)
    assert frames(page) > f0 + 10, "redrawn many times per second"
    # the 10 s window draws only the last 10 s of robot time: fewer points than 2 min once the buffer
    # holds more than 10 s
    span = "() => { const r = window.__abhsmc.charts.ring; return r.last('t_robot_s') - r.at('t_robot_s', 0); }"
    wait_until(page, lambda: js(page, span) > 14, 30, "more than 10 s of robot time in the buffer")
    page.wait_for_timeout(300)
    wide = trace_points(page)
    page.click('button.win[data-window="10"]')
    assert page.get_attribute('button.win[data-window="10"]', "aria-pressed") == "true"
    page.wait_for_timeout(300)
    narrow = trace_points(page)
    assert all(0 < n < w for n, w in zip(narrow, wide, strict=True)), (narrow, wide)
    # pause freezes the panels while samples keep arriving; resume draws again
    page.click("#pause-btn")
    assert page.get_attribute("#pause-btn", "aria-pressed") == "true"
    t_end = "() => window.__abhsmc.charts.tEnd"  # robot time at the right edge of the panels
    page.wait_for_timeout(300)  # a redraw already scheduled may still run
    end_paused, last_paused = js(page, t_end), robot_state(page)["last"]["t_robot_s"]
    page.wait_for_timeout(1000)
    assert js(page, t_end) == end_paused, "the panels stay where they were while paused"
    assert robot_state(page)["last"]["t_robot_s"] > last_paused + 0.5, "samples keep arriving while paused"
    page.click("#pause-btn")
    assert page.get_attribute("#pause-btn", "aria-pressed") == "false"
    wait_until(page, lambda: js(page, t_end) > end_paused + 0.5, 5, "the panels following the robot again")
    page.click('button.win[data-window="30"]')


def test_click_on_map_sets_goal_and_robot_reaches_it(dashboard):
    page, _ = dashboard
    set_mode(page, "goal")
    st = wait_until(page, lambda: robot_state(page)["last"], 10, "a pose")
    # drive to the world's goal or its start, whichever is farther: both are free cells of the map
    world_goal = (1.115, 4.975)
    world_start = (-3.275, 4.975)
    target = max((world_goal, world_start), key=lambda p: math.hypot(p[0] - st["x_m"], p[1] - st["y_m"]))
    n_log = len(robot_state(page)["stateLog"])
    x, y = map_point(page, *target)
    # drag along the direction of travel: that is the goal heading (no big turn on the spot at the end)
    heading = math.atan2(target[1] - st["y_m"], target[0] - st["x_m"])
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 20 * math.cos(heading), y - 20 * math.sin(heading), steps=3)
    page.mouse.move(x + 45 * math.cos(heading), y - 45 * math.sin(heading), steps=3)
    page.mouse.up()
    wait_until(page, lambda: "accepted" in page.inner_text("#map-feedback"), 15, "goal accepted")
    status = wait_until(page, lambda: (robot_state(page)["status"] or {}).get("goal"), 10, "goal in status")
    scale = js(page, "() => window.__abhsmc.map.view.s")
    assert status["x_m"] == pytest.approx(target[0], abs=2.0 / scale)
    assert status["y_m"] == pytest.approx(target[1], abs=2.0 / scale)
    assert status["theta_rad"] == pytest.approx(heading, abs=0.05)
    page.screenshot(path=str(ARTIFACTS / "goal-following.png"))
    # the states seen since the click (the page logs every navigator state it hears of)
    since = lambda: robot_state(page)["stateLog"][n_log:]  # noqa: E731
    # (a late sample of the previous goal's state may still arrive right after the click: what counts
    # is following, then goal_reached)
    def reached():
        log = since()
        return "following" in log and "goal_reached" in log[log.index("following"):]

    wait_until(page, reached, 120, "following, then goal_reached", poll_s=0.5)
    last = robot_state(page)["last"]
    assert math.hypot(last["x_m"] - target[0], last["y_m"] - target[1]) < 0.2
    assert page.inner_text("#nav-state") == "goal_reached"


def open_gains(page, advanced: bool = False) -> None:
    """Unfold the gains editor (folded by default) and, if asked, its advanced part."""
    js(page, "() => { document.getElementById('gains-box').open = true; }")
    if advanced:
        wait_until(page, lambda: page.query_selector("#gains-advanced") is not None, 10, "the advanced gains")
        js(page, "() => { document.getElementById('gains-advanced').open = true; }")


def test_invalid_gain_shows_field_error_and_changes_nothing(dashboard):
    page, _ = dashboard
    wait_until(page, lambda: page.query_selector("#gain-a1") is not None, 10, "gains editor")
    assert not page.is_visible("#gain-c1"), "the gains editor is folded by default"
    open_gains(page, advanced=True)
    before = robot_state(page)["gains"]["values"]
    # outside the safe range the page knows: refused next to the field before anything is sent
    page.fill("#gain-a1", "-1")
    page.click("#gains-form button[type=submit]")
    err = wait_until(page, lambda: page.inner_text("#gain-a1-err"), 10, "the a1 field error")
    assert "a1" in err and "0" in err
    assert page.get_attribute("#gain-a1", "aria-invalid") == "true"
    page.click("#gains-reset")
    assert float(page.input_value("#gain-a1")) == before["a1"]
    # a condition only the service checks (width0 within [b_min, b_max]): its 422 lands on the field
    page.fill("#gain-width0", "50")
    page.click("#gains-form button[type=submit]")
    err = wait_until(page, lambda: page.inner_text("#gain-width0-err"), 10, "the width0 field error")
    assert "width0" in err and "b_max" in err, err
    assert page.get_attribute("#gain-width0", "aria-invalid") == "true"
    page.wait_for_timeout(1500)
    assert robot_state(page)["gains"]["values"] == before, "nothing changed on the robot"
    page.click("#gains-reset")
    assert float(page.input_value("#gain-width0")) == before["width0"]
    assert js(page, "() => window.__abhsmc.gains.dirtyNames()") == []


def test_valid_gain_change_is_reported_back_by_the_robot(dashboard):
    page, _ = dashboard
    old = robot_state(page)["gains"]["values"]["k2"]
    new = 27.5 if old != 27.5 else 26.0
    open_gains(page)
    page.fill("#gain-k2", str(new))
    bodies: list[dict] = []

    def on_request(req):
        if req.method == "POST" and req.url.endswith("/gains"):
            bodies.append({"url": req.url, "body": json.loads(req.post_data)})

    page.on("request", on_request)
    page.click("#gains-form button[type=submit]")
    wait_until(page, lambda: "accepted" in page.inner_text("#gains-feedback"), 15, "Apply accepted")
    page.remove_listener("request", on_request)
    # only the field the user changed, for this robot and the controller shown
    assert bodies == [{"url": f"{page.url.split('#')[0].split('?')[0]}api/robots/{ROBOT}/gains",
                       "body": {"values": {"k2": new}, "controller_id": robot_state(page)["gains"]["controller_id"]}}]
    wait_until(page, lambda: robot_state(page)["gains"]["values"]["k2"] == new, 15,
               "the robot's gains message with the new k2")
    assert page.inner_text("#gain-k2-err") == ""
    assert js(page, "() => window.__abhsmc.gains.dirtyNames()") == [], "clean after an accepted Apply"


def _point_ahead_on_path(poses, x, y, ahead_m):
    d = [math.hypot(p["x"] - x, p["y"] - y) for p in poses]
    i = d.index(min(d))
    run = 0.0
    for j in range(i + 1, len(poses)):
        run += math.hypot(poses[j]["x"] - poses[j - 1]["x"], poses[j]["y"] - poses[j - 1]["y"])
        if run >= ahead_m:
            return poses[j]["x"], poses[j]["y"]
    return None


def test_obstacle_dropped_on_the_path_causes_a_replan(dashboard):
    page, _ = dashboard
    st = wait_until(page, lambda: robot_state(page)["last"], 30, "a pose")
    world_goal, world_start = (1.115, 4.975), (-3.275, 4.975)
    target = max((world_goal, world_start), key=lambda p: math.hypot(p[0] - st["x_m"], p[1] - st["y_m"]))
    page.fill("#goal-x", str(target[0]))
    page.fill("#goal-y", str(target[1]))
    page.click("#goal-form button[type=submit]")
    wait_until(page, lambda: "following" == (robot_state(page)["status"] or {}).get("nav_state"), 20, "following")

    def plan_to_target():
        s = robot_state(page)
        g = s["global"]
        return s if g and math.hypot(g[-1]["x"] - target[0], g[-1]["y"] - target[1]) < 0.3 else None

    state = wait_until(page, plan_to_target, 20, "the global plan to the new goal")
    poses = state["global"]
    assert poses and len(poses) > 5
    ahead = _point_ahead_on_path(poses, state["last"]["x_m"], state["last"]["y_m"], 1.4)
    assert ahead, "the path is long enough"
    n_events = len(state["events"])
    radius = 0.25
    page.fill("#obstacle-radius", str(radius))
    set_mode(page, "add")
    ids_before = {o["id"] for o in state["obstacles"]}
    page.mouse.click(*map_point(page, *ahead))
    wait_until(page, lambda: "drop obstacle: accepted" in page.inner_text("#map-feedback"), 15, "obstacle accepted")

    def dropped():
        return [o for o in robot_state(page)["obstacles"] if o["id"] not in ids_before
                and math.hypot(o["x_m"] - ahead[0], o["y_m"] - ahead[1]) < 0.05]

    (ob,) = wait_until(page, dropped, 10, "the obstacle in the page's list")
    oid = ob["id"]
    assert ob["shape"] == "circle" and ob["radius_m"] == radius

    def replanned():
        s = robot_state(page)
        new = s["events"][n_events:]
        kinds = {(e.get("kind"), (e.get("detail") or {}).get("state")) for e in new}
        replan = any(k in ("path_blocked", "global_plan") or st_ == "replanning" for k, st_ in kinds)
        path = s["global"] or []
        clear = path and min(math.hypot(p["x"] - ahead[0], p["y"] - ahead[1]) for p in path) > radius
        return replan and clear

    # the path the robot was following went through the obstacle's centre (by construction) ...
    assert min(math.hypot(p["x"] - ahead[0], p["y"] - ahead[1]) for p in poses) < 0.05
    # ... the new one keeps clear of it
    wait_until(page, replanned, 30, "a replan around the obstacle", poll_s=0.25)
    page.screenshot(path=str(ARTIFACTS / "obstacle-replan.png"), full_page=True)
    assert any(e["kind"] == "obstacles" for e in robot_state(page)["events"])
    listed = page.inner_text("#events")
    assert "new global path" in listed or "blocks the path" in listed, "the events list shows the replan"
    # drag the obstacle (drop mode) half a metre aside: the robot moves it, the page lists the new place
    set_mode(page, "add")
    aside = (ahead[0], ahead[1] + 0.5)
    ids_before_move = {o["id"] for o in robot_state(page)["obstacles"]}
    page.mouse.move(*map_point(page, *ahead))
    page.mouse.down()
    page.mouse.move(*map_point(page, ahead[0], ahead[1] + 0.25), steps=4)
    page.mouse.move(*map_point(page, *aside), steps=4)
    page.mouse.up()
    wait_until(page, lambda: f"move obstacle {oid}: accepted" in page.inner_text("#map-feedback"), 15, "obstacle moved")
    scale = js(page, "() => window.__abhsmc.map.view.s")  # canvas px per metre

    def moved():
        return [o for o in robot_state(page)["obstacles"] if o["id"] == oid
                and math.hypot(o["x_m"] - aside[0], o["y_m"] - aside[1]) < 2.0 / scale]

    wait_until(page, moved, 10, "the obstacle at its new place in the page's list")
    # moved, not added (the world's own sudden obstacle may appear meanwhile; dropped ones are "obs<N>")
    added = {o["id"] for o in robot_state(page)["obstacles"]} - ids_before_move
    assert not any(i.startswith("obs") for i in added), added
    set_mode(page, "remove")
    page.mouse.click(*map_point(page, *aside))
    wait_until(page, lambda: oid not in {o["id"] for o in robot_state(page)["obstacles"]}, 10, "the obstacle removed")
    # zoom in around the map centre and back: the grid is blitted again, never re-rendered
    draws = js(page, "() => window.__abhsmc.map.gridDraws")
    width0 = js(page, "() => window.__abhsmc.map.view.wM")
    page.click("#zoom-in")
    assert js(page, "() => window.__abhsmc.map.view.wM") < width0
    page.click("#zoom-fit")
    assert js(page, "() => window.__abhsmc.map.view.wM") == pytest.approx(width0)
    assert js(page, "() => window.__abhsmc.map.gridDraws") == draws
    set_mode(page, "goal")


def test_controller_switch_and_cancel_from_the_page(dashboard):
    """The controller selector switches the robot's tracking controller (its telemetry and gains say so)
    and "Cancel goal" stops a goal being followed: the navigator goes back to idle and the robot halts."""
    page, _ = dashboard
    page.select_option("#controller-select", "bhsmc")
    # the pick survives status heartbeats (1 Hz) while the focus is elsewhere, until Switch is pressed
    js(page, "() => document.activeElement && document.activeElement.blur()")
    page.wait_for_timeout(1500)
    assert page.input_value("#controller-select") == "bhsmc", "a status message undid the user's pick"
    page.click("#controller-form button[type=submit]")
    wait_until(page, lambda: (robot_state(page)["last"] or {}).get("controller_id") == "bhsmc", 15,
               "telemetry from the BHSMC controller")
    wait_until(page, lambda: robot_state(page)["gains"]["controller_id"] == "bhsmc", 10, "BHSMC's gains")
    assert "bhsmc" in page.inner_text("#gains-controller")
    assert page.query_selector("#gain-gamma1") is None, "BHSMC has no RBF adaptation gains"
    st = robot_state(page)["last"]
    world_goal, world_start = (1.115, 4.975), (-3.275, 4.975)
    target = max((world_goal, world_start), key=lambda p: math.hypot(p[0] - st["x_m"], p[1] - st["y_m"]))
    page.fill("#goal-x", str(target[0]))
    page.fill("#goal-y", str(target[1]))
    page.click("#goal-form button[type=submit]")
    wait_until(page, lambda: (robot_state(page)["last"] or {}).get("v_mps", 0.0) > 0.1, 30, "driving to the goal")
    page.click("#cancel-btn")
    wait_until(page, lambda: (robot_state(page)["status"] or {}).get("nav_state") == "idle", 15, "idle after cancel")
    wait_until(page, lambda: abs(robot_state(page)["last"]["v_mps"]) < 0.01, 15, "the robot at rest")
    last = robot_state(page)["last"]
    assert math.hypot(last["x_m"] - target[0], last["y_m"] - target[1]) > 0.5, "stopped short of the goal"
    page.select_option("#controller-select", "abhsmc")
    page.click("#controller-form button[type=submit]")
    wait_until(page, lambda: (robot_state(page)["last"] or {}).get("controller_id") == "abhsmc", 15,
               "back on ABHSMC")


def test_history_view_and_csv_export(dashboard):
    page, watch = dashboard
    page.click("#history-form button[type=submit]")
    wait_until(page, lambda: page.inner_text("#hist-info").startswith("history:"), 20, "the history answer")
    # plotly.js was loaded for it, from the service (/static, from the installed plotly package)
    assert [u for u in watch.requests if u.endswith("/static/plotly.min.js")] == [f"{page.url.split('/?')[0]}/static/plotly.min.js"]
    info = page.inner_text("#hist-info")
    assert "samples" in info, info
    assert js(page, "() => document.getElementById('charts').hidden") is True
    series = js(page, "() => document.getElementById('plots').data.filter(t => t.meta !== 'mark')"
                      ".map(t => [t.name, t.x.length])")
    assert len(series) == 11 and all(0 < n <= 1000 for _, n in series), series  # downsampled to <= 1000
    href = js(page, "() => document.getElementById('csv-link').href")  # absolute URL
    resp = page.request.get(href)
    assert resp.status == 200 and resp.headers["content-type"].startswith("text/csv")
    header = resp.text().splitlines()[0].split(",")
    assert {"t_wall_s", "t_robot_s", "v_mps", "e_x_m", "run_id"} <= set(header)
    page.click("#live-btn")
    wait_until(page, lambda: not js(page, "() => document.getElementById('charts').hidden"), 5, "back to live")
    assert not page.is_visible("#live-btn"), "'Back to live' only shows in the history view"
    f0 = frames(page)
    page.wait_for_timeout(1000)
    assert frames(page) > f0, "live drawing resumed"


def test_history_by_run(dashboard):
    """The history form lists the selected robot's runs (each start of its process); picking one shows
    that run's samples whatever the wall-clock range says, and the CSV export has its run_id column."""
    page, _ = dashboard
    page.focus("#hist-run")  # the list is refreshed on focus
    wait_until(page, lambda: js(page, "() => document.getElementById('hist-run').options.length") >= 2, 15,
               "the robot's runs in the picker")
    runs = js(page, "() => [...document.getElementById('hist-run').options].map(o => [o.value, o.textContent])")
    assert runs[0] == ["", "by time range"]
    run_id = runs[1][0]
    assert re.fullmatch(r"\d{8}T\d{6}Z-[0-9a-f]{6}", run_id), runs
    assert "samples" in runs[1][1]
    page.select_option("#hist-run", run_id)
    assert js(page, "() => document.getElementById('hist-from').disabled") is True
    page.click("#history-form button[type=submit]")
    wait_until(page, lambda: f"of the run {run_id}" in page.inner_text("#hist-info"), 20, "the run's history")
    assert js(page, "() => document.getElementById('charts').hidden") is True
    href = js(page, "() => document.getElementById('csv-link').href")
    assert f"run_id={run_id}" in href and "token" not in href, href
    # the export is fetched with the token in a header and saved from a Blob: one run's rows
    with page.expect_download() as dl:
        page.click("#csv-link")
    download = dl.value
    assert download.suggested_filename == f"robot1-{run_id}.csv"
    with open(download.path()) as f:
        lines = f.read().splitlines()
    header = lines[0].split(",")
    col = header.index("run_id")
    assert len(lines) > 10 and {ln.split(",")[col] for ln in lines[1:]} == {run_id}
    wait_until(page, lambda: "CSV export:" in page.inner_text("#hist-info"), 5, "the export's line")
    page.select_option("#hist-run", "")
    assert js(page, "() => document.getElementById('hist-from').disabled") is False
    page.click("#live-btn")
    wait_until(page, lambda: not js(page, "() => document.getElementById('charts').hidden"), 5, "back to live")


def _runs(demo, rid: str) -> list[dict]:
    import urllib.request

    with urllib.request.urlopen(f"{demo.url}api/robots/{rid}/runs", timeout=10) as resp:
        return json.loads(resp.read())["runs"]


def _shown_x(page) -> dict:
    """The history figure's x axis type and the x values of its first series."""
    return js(page, """() => { const g = document.getElementById('plots'); const x = g.data[0].x;
        return {type: g._fullLayout.xaxis.type, title: g._fullLayout.xaxis.title.text, x: Array.from(x)}; }""")


def test_a_robot_restart_is_a_second_run_shown_apart(dashboard, demo):
    """robot2's process SIGKILLed on the same data directory: the demo starts it again and the page
    lists two runs, newest first. Each run's history is that run alone on its own robot time (the new one
    from 0), a wall-clock range over both draws them one after the other on a wall-clock axis, the CSV
    tells the runs apart (seq starts again, run_id differs) and the events list says why it started again."""
    import csv
    import io
    import urllib.request

    page, _ = dashboard
    rid = "robot2"
    before = _runs(demo, rid)
    assert before, "robot2 has stored samples"
    pid = int(re.findall(rf"{rid} (?:restarted \()?pid (\d+)", demo.output())[-1])
    os.kill(pid, signal.SIGKILL)
    wait_until(page, lambda: f"demo: {rid} restarted" in demo.output(), 30, "the demo restarting robot2")
    runs = wait_until(page, lambda: (r := _runs(demo, rid)) and len(r) == len(before) + 1 and r[-1]["samples"] > 150
                      and r, 90, "the new run's samples", poll_s=0.5)
    old, new = runs[-2], runs[-1]
    assert old["run_id"] != new["run_id"] and old["last_s"] < new["first_s"], runs
    select_robot(page, rid)
    # the events list says the process was started again, and why
    wait_until(page, lambda: re.search(r"robot process started again after it was killed by SIGKILL \(restart \d+\)",
                                       page.inner_text("#events")), 20, "the restart in the events list")
    page.focus("#hist-run")
    wait_until(page, lambda: js(page, "() => document.getElementById('hist-run').options.length") >= len(runs) + 1,
               15, "both runs in the picker")
    ids = js(page, "() => [...document.getElementById('hist-run').options].map(o => o.value)")
    assert ids[1:3] == [new["run_id"], old["run_id"]], ids
    shown = {}
    for run in (old, new):
        page.select_option("#hist-run", run["run_id"])
        page.click("#history-form button[type=submit]")
        wait_until(page, lambda r=run: f"of the run {r['run_id']}" in page.inner_text("#hist-info"), 20,
                   f"the history of {run['run_id']}")
        shown[run["run_id"]] = _shown_x(page)
    for sx in shown.values():
        assert sx["type"] == "linear" and sx["title"] == "robot time t [s]", sx["title"]
        assert all(b >= a for a, b in zip(sx["x"], sx["x"][1:], strict=False)), "one run: robot time only grows"
    new_x = shown[new["run_id"]]["x"]
    assert new_x[0] < 5.0, f"the new run starts at robot time 0, not after the old one: {new_x[:3]}"
    # a wall-clock range over both runs: one after the other on the wall clock
    page.select_option("#hist-run", "")
    page.fill("#hist-from", js(page, "(t) => { const d = new Date(t * 1000); const p = n => String(n).padStart(2, '0');"
                                     " return `${d.getFullYear()}-${p(d.getMonth()+1)}-${p(d.getDate())}T${p(d.getHours())}:"
                                     "${p(d.getMinutes())}:${p(d.getSeconds())}`; }", old["last_s"] - 30))
    page.click("#history-form button[type=submit]")
    wait_until(page, lambda: (t := page.inner_text("#hist-info")).startswith("history:") and "of the run" not in t, 20,
               "the range's history")
    wall = _shown_x(page)
    assert wall["type"] == "date" and wall["title"] == "wall-clock time (local)", wall["title"]
    local_ms = "(t) => t * 1000 - new Date(t * 1000).getTimezoneOffset() * 60000"
    restart_ms = js(page, local_ms, new["first_s"])
    xs = wall["x"]
    assert all(b >= a for a, b in zip(xs, xs[1:], strict=False)), "the runs follow each other"
    assert xs[0] < restart_ms < xs[-1], (xs[0], restart_ms, xs[-1])
    # the CSV: seq starts again in the new run; run_id keeps the rows apart
    with urllib.request.urlopen(f"{demo.url}api/robots/{rid}/telemetry.csv?fields=seq,run_id&start_s={old['first_s']}",
                                timeout=30) as resp:
        rows = list(csv.DictReader(io.StringIO(resp.read().decode())))
    by_run: dict[str, list[int]] = {}
    for row in rows:
        by_run.setdefault(row["run_id"], []).append(int(row["seq"]))
    assert {old["run_id"], new["run_id"]} <= set(by_run)
    assert by_run[new["run_id"]][0] < by_run[old["run_id"]][-1], "seq starts again: the run id tells the rows apart"
    for seqs in by_run.values():
        assert all(b > a for a, b in zip(seqs, seqs[1:], strict=False)), "within a run, seq never repeats"
    page.click("#live-btn")
    wait_until(page, lambda: not js(page, "() => document.getElementById('charts').hidden"), 5, "back to live")
    select_robot(page, ROBOT)


def test_service_killed_and_restarted_page_reconnects(dashboard, demo):
    page, watch = dashboard
    if page.is_visible("#live-btn"):
        page.click("#live-btn")  # live view, whatever an earlier test left
    n_errors = len(watch.console_errors)
    old_pid = demo.service_pid
    os.kill(old_pid, signal.SIGKILL)
    wait_until(page, lambda: js(page, "() => document.getElementById('conn-status').dataset.state") != "open",
               10, "the page noticing the service is gone")
    wait_until(page, lambda: demo.service_pid != old_pid, 30, "the demo restarting the service")
    wait_until(page, lambda: js(page, "() => document.getElementById('conn-status').dataset.state") == "open",
               60, "the page reconnecting", poll_s=0.25)
    n0 = robot_state(page)["n"]
    t0 = robot_state(page)["last"]["t_robot_s"]
    wait_until(page, lambda: robot_state(page)["last"]["t_robot_s"] > t0 + 1.0, 30, "telemetry resuming")
    assert robot_state(page)["n"] > n0
    f0 = frames(page)
    page.wait_for_timeout(1500)
    assert frames(page) > f0 + 5, "the panels are being redrawn again"
    assert js(page, "() => window.__abhsmc.app.conn.reconnects") >= 1
    # the service came back (it could be a new one with new tokens): the token is no longer vouched for
    assert page.get_attribute("#token-state", "data-state") == "recheck"
    # while the service is down, the browser logs the refused websocket and REST connections (and a
    # request in flight when it was killed is reset, closed empty, or finds its socket no longer
    # connected): Chromium's network errors of a service that went away; nothing else may appear
    gone = ("ERR_CONNECTION_REFUSED", "ERR_CONNECTION_RESET", "ERR_CONNECTION_CLOSED", "ERR_EMPTY_RESPONSE",
            "ERR_SOCKET_NOT_CONNECTED")
    other = [e for e in watch.console_errors[n_errors:]
             if "WebSocket" not in e and not any(g in e for g in gone)]
    assert other == []


def test_esp32_http_telemetry_shows_up_like_a_zenoh_robot(dashboard, demo):
    """A real robot posting the ESP32 short aliases over HTTP appears in the selector and is plotted."""
    import urllib.request

    page, _ = dashboard
    t0 = time.time()
    samples = [{"t": 0.02 * i, "v": 0.2 + 0.001 * i, "vr": 0.2, "w": 0.0, "wr": 0.0, "ex": 0.01, "ey": -0.01,
                "etheta": 0.001, "dist": 2.0 - 0.004 * i, "x": 0.004 * i, "y": 0.0, "theta": 0.0,
                "t_wall_s": t0 + 0.02 * i} for i in range(100)]
    req = urllib.request.Request(f"{demo.url}api/robots/esp32/telemetry", data=json.dumps(samples).encode(),
                                 headers={"Authorization": f"Bearer {demo.ingest_token}"}, method="POST")
    with urllib.request.urlopen(req, timeout=10) as resp:
        assert resp.status in (200, 201, 202)
    wait_until(page, lambda: "esp32" in js(page, "() => [...document.querySelectorAll('#robot-select option')]"
                                                ".map(o => o.value)"), 15, "esp32 in the selector")
    select_robot(page, "esp32")
    # a burst is coalesced by the service's per-client rate limit: the newest sample always arrives
    wait_until(page, lambda: ((robot_state(page, "esp32") or {}).get("last") or {}).get("t_robot_s") == 1.98,
               15, "the newest sample")
    last = robot_state(page, "esp32")["last"]
    assert last["v_mps"] == pytest.approx(0.299) and last["distance_to_goal_m"] == pytest.approx(1.604)
    wait_until(page, lambda: min(trace_points(page)) > 0, 10, "esp32 plotted")
    assert "waiting for the robot's map" not in page.inner_text("#robot-info")  # no crash without a map
    select_robot(page, ROBOT)


@pytest.mark.parametrize("screen", ["laptop", "tablet"])
def test_laptop_and_tablet_layouts_have_no_horizontal_scroll(demo, browser, screen):
    """A 1366 x 768 laptop and a 768 x 1024 touch tablet: nothing wider than the screen; on the tablet the
    panels stack in one column under a full-width map."""
    tablet = screen == "tablet"
    # robot1 selected: the esp32 robot of the previous test has no map
    context, page = open_page(demo, browser, 768 if tablet else 1366, 1024 if tablet else 768, mobile=tablet)
    try:
        wait_until(page, lambda: js(page, "() => window.__abhsmc.map.gridDraws") >= 1, 30, "the map")
        wait_until(page, lambda: sum(trace_points(page)) > 0, 30, "the panels drawn")
        widths = js(page, "() => [document.documentElement.scrollWidth, window.innerWidth]")
        assert widths[0] <= widths[1], f"page wider than the {screen} screen: {widths}"
        map_box = js(page, "() => { const r = document.querySelector('.map-panel').getBoundingClientRect();"
                           " return [r.left, r.right, r.width]; }")
        assert 0 <= map_box[0] and map_box[1] <= widths[1], f"map panel cut off on the {screen}: {map_box}"
        if screen == "tablet":  # one column: the map panel spans the width and the panels stack under it
            assert map_box[2] > 0.9 * widths[1] - 40
        page.screenshot(path=str(ARTIFACTS / f"{screen}.png"), full_page=True)
    finally:
        context.close()


def test_api_docs_render_with_no_request_leaving_the_machine(demo, browser):
    """``/docs`` (Swagger UI) and ``/redoc`` with every non-local request refused: the operations render
    and no request for another host got past the pages' Content-Security-Policy to the network."""
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    sent_out: list[str] = []  # requests that reached the network layer bound for another host

    def refuse(route):
        sent_out.append(route.request.url)
        route.abort()

    context.route(re.compile(r"^(?!https?://(127\.0\.0\.1|localhost)[:/]).*"), refuse)
    page = context.new_page()
    base = demo.url.rstrip("/")
    try:
        page.goto(f"{base}/docs")
        page.wait_for_selector(".opblock-summary-path", timeout=30_000)
        paths = js(page, "() => [...document.querySelectorAll('.opblock-summary-path')].map(e => e.textContent)")
        assert any("/api/robots/{robot_id}/telemetry" in p for p in paths), paths
        page.goto(f"{base}/redoc")
        # polled from here: wait_for_function would eval() its predicate inside the page, which the
        # docs pages' Content-Security-Policy (no 'unsafe-eval') refuses
        wait_for(lambda: js(page, "() => document.body.innerText.includes('/api/robots/{robot_id}/telemetry')"),
                 timeout_s=30.0, what="ReDoc listing the telemetry route", interval_s=0.2)
        assert not sent_out, sent_out
    finally:
        context.close()


def test_the_page_loads_its_hooks_only_when_asked(demo, browser):
    """Without ``?hooks`` the page neither fetches its measurement module nor exposes ``window.__abhsmc``,
    and still shows the robots."""
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    context.route(re.compile(r"^(?!https?://(127\.0\.0\.1|localhost)[:/]).*"), lambda route: route.abort())
    page = context.new_page()
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    try:
        page.goto(demo.url)
        page.wait_for_function("document.getElementById('conn-status').dataset.state === 'open'", timeout=30_000)
        wait_until(page, lambda: page.input_value("#robot-select") == ROBOT, 30, "robot1 shown")
        wait_until(page, lambda: page.inner_text("#nav-state") not in ("", "–"), 30, "robot1's state")
        assert js(page, "() => typeof window.__abhsmc") == "undefined"
        assert any(u.endswith("/js/state.js") for u in requests), requests
        assert not any(u.endswith("/js/hooks.js") for u in requests), requests
    finally:
        context.close()


def open_page(demo, browser, width: int, height: int, token: str | None = None, mobile: bool = False,
              select: bool = True):
    """A fresh context and page at this viewport (nothing outside the machine), connected; robot1 selected
    unless ``select`` is false (then the page's own choice stands)."""
    context = browser.new_context(viewport={"width": width, "height": height}, has_touch=mobile, is_mobile=mobile)
    context.route(re.compile(r"^(?!https?://(127\.0\.0\.1|localhost)[:/]).*"), lambda route: route.abort())
    page = context.new_page()
    page.goto(demo.url + HOOKS + (f"#token={token}" if token else ""))
    page.wait_for_function("document.getElementById('conn-status').dataset.state === 'open'", timeout=30_000)
    wait_until(page, lambda: js(page, "() => window.__abhsmc.app.robots.has('robot1')"), 30, "robot1")
    if select:
        select_robot(page, ROBOT)
    return context, page


def box(page, selector: str) -> dict:
    return js(page, """(sel) => { const r = document.querySelector(sel).getBoundingClientRect();
        return {left: r.left, top: r.top, right: r.right, bottom: r.bottom, width: r.width, height: r.height}; }""",
              selector)


FIRST_SCREENS = {"laptop": (1366, 768), "large-laptop": (1440, 900), "phone": (390, 844)}


@pytest.mark.parametrize("screen", list(FIRST_SCREENS))
def test_first_screen_shows_the_map_and_the_live_plots(demo, browser, screen):
    """1366 x 768 and 1440 x 900: the map and the v, ω and both error panels are inside the first screen
    (no scrolling), the gains editor is folded. 390 x 844 (phone): one column, no horizontal scroll, the
    map's height follows its aspect ratio (no blank bands) and its axis labels sit next to the axes."""
    w, h = FIRST_SCREENS[screen]
    context, page = open_page(demo, browser, w, h, mobile=screen == "phone")
    try:
        wait_until(page, lambda: js(page, "() => window.__abhsmc.map.gridDraws") >= 1, 30, "the map")
        wait_until(page, lambda: sum(trace_points(page)) > 0, 30, "the panels drawn")
        page.wait_for_timeout(500)
        vw, vh, sw = js(page, "() => [window.innerWidth, window.innerHeight, document.documentElement.scrollWidth]")
        assert sw <= vw, f"page wider than the screen: {sw} > {vw}"
        assert js(page, "() => document.getElementById('gains-box').open") is False, "the gains editor is folded"
        map_box = box(page, "#map-wrap")
        assert map_box["left"] >= 0 and map_box["right"] <= vw and map_box["height"] >= 200, map_box
        panels = {p: box(page, f'#charts figure[data-panel="{p}"] canvas') for p in ("v", "w", "ev", "exy")}
        if screen != "phone":
            assert map_box["top"] >= 0 and map_box["bottom"] <= vh, f"map below the fold: {map_box}"
            for name, b in panels.items():
                assert b["top"] >= 0 and b["bottom"] <= vh and b["right"] <= vw, f"panel {name} not in view: {b}"
                assert b["height"] >= 150 and b["width"] >= 300, f"panel {name} too small: {b}"
            # the two plots of a row line up, however many lines each legend wraps to
            for a, b in (("v", "w"), ("ev", "exy")):
                assert abs(panels[a]["top"] - panels[b]["top"]) <= 1, (a, panels[a], b, panels[b])
        else:
            assert map_box["width"] > 0.85 * vw
            for name, b in panels.items():
                assert b["left"] >= 0 and b["right"] <= vw, f"panel {name} cut off: {b}"
            # the map's known part fills the plot area: no blank band above or below it
            v = js(page, "() => window.__abhsmc.map.view")
            assert v["bh"] / v["hM"] > 0.9 and v["bw"] / v["wM"] > 0.9, v
            labels = js(page, "() => window.__abhsmc.map.axisLabels")
            assert 0 < v["ox"] - labels["y"][0] < 50, (labels, v)  # "y [m]" just left of the y axis
            assert 0 < labels["x"][1] - (v["oy"] + v["hM"] * v["s"]) < 30, (labels, v)  # "x [m]" just below
        # tick labels never run into the axis titles (margins follow the widest label)
        for c in js(page, "() => window.__abhsmc.charts.charts.map(c => c.geom)"):
            assert c["ml"] >= c["labelW"][0] + 20 and c["mr"] >= c["labelW"][1] + 10, c
        page.screenshot(path=str(ARTIFACTS / f"first-screen-{screen}.png"))
    finally:
        context.close()


def test_two_axis_panels_share_zero_and_readouts_are_rounded(dashboard):
    page, _ = dashboard
    page.click('button.win[data-window="30"]')
    wait_until(page, lambda: min(trace_points(page)) > 20, 20, "points in every panel")
    page.wait_for_timeout(600)
    for pid in ("ev", "exy"):
        yr = js(page, f"() => window.__abhsmc.charts.charts.find(c => c.panel.id === '{pid}').clip.yr")
        zero = [-lo / (hi - lo) for lo, hi in yr]
        assert zero[0] == pytest.approx(zero[1], abs=1e-9), f"{pid}: zeros at {zero}"
        assert all(lo <= 0 <= hi for lo, hi in yr), yr
    values = js(page, "() => [...document.querySelectorAll('#charts .chart-value')].map(o => o.textContent)")
    # a number with its unit, or "–" for a sample without that field
    assert values and all(re.fullmatch(r"(-?\d+(\.\d+)?(e-?\d+)? (m/s|rad/s|m|rad))|–", v) for v in values), values
    assert sum(v != "–" for v in values) >= 9, values
    assert not any(re.match(r"-0(\.0*)? ", v) for v in values), values
    mantissas = [v.split()[0].split("e")[0] for v in values if v != "–"]
    assert all(len(t.replace("-", "").replace(".", "").lstrip("0")) <= 3 for t in mantissas), values


def test_one_absurd_value_is_clipped_and_marked_live_and_in_history(dashboard, demo):
    """A robot posting one position error e_x = 1e6 m (the largest the service accepts, 10^8 times the
    normal data) among normal samples: the panels keep the scale of the normal data, say how many values
    are outside the view and mark them; the history does the same. What a diverging law once sent
    (v = 1e108) is no measurement and is refused at ingest, naming the field and its range."""
    import urllib.error
    import urllib.request

    from protocol.messages import MAX_POSITION_M

    page, _ = dashboard
    t0 = time.time() - 6.0
    samples = [{"t": 0.02 * i, "v": 0.2 + 0.0005 * i, "vr": 0.25, "w": 0.1, "wr": 0.1,
                "ex": MAX_POSITION_M if i == 120 else 0.01 + 0.0001 * i, "ey": -0.01, "etheta": 0.001, "dist": 2.0 - 0.004 * i, "x": 0.004 * i, "y": 0.0,
                "theta": 0.0, "t_wall_s": t0 + 0.02 * i} for i in range(250)]

    def post(batch):
        req = urllib.request.Request(f"{demo.url}api/robots/spiky/telemetry", data=json.dumps(batch).encode(),
                                     headers={"Authorization": f"Bearer {demo.ingest_token}"}, method="POST")
        with urllib.request.urlopen(req, timeout=10) as resp:
            assert resp.status in (200, 201, 202)

    def newest():
        return ((robot_state(page, "spiky") or {}).get("last") or {}).get("t_robot_s")

    with pytest.raises(urllib.error.HTTPError) as refused:
        post([{**samples[0], "v": 1e108}])
    assert refused.value.code == 422 and "v" in refused.value.read().decode()
    # a burst is coalesced to its newest sample on the websocket: the absurd one is posted on its own
    post(samples[:120])
    wait_until(page, lambda: js(page, "() => window.__abhsmc.app.robots.has('spiky')"), 15, "spiky in the selector")
    select_robot(page, "spiky")
    wait_until(page, lambda: newest() == pytest.approx(2.38), 15, "the first batch")
    post(samples[120:121])
    wait_until(page, lambda: newest() == pytest.approx(2.40), 15, "the absurd sample")
    page.wait_for_timeout(100)
    post(samples[121:])
    wait_until(page, lambda: newest() == pytest.approx(4.98), 15, "the newest sample")
    page.click('button.win[data-window="10"]')

    def clipped():
        c = js(page, "() => window.__abhsmc.charts.charts.map(c => [c.panel.id, c.clip.count, c.clip.yr])")
        return c if dict((i, n) for i, n, _ in c).get("exy", 0) >= 1 else None

    panels = wait_until(page, clipped, 10, "the 1e6 m sample clipped in the tracking-error panel")
    yr = {pid: r for pid, _, r in panels}
    assert yr["exy"][0][1] < 1.0, f"the tracking-error panel kept the normal scale: {yr['exy']}"
    # the caption is redrawn with the legend, at most 4 times a second: it follows within that
    mark = wait_until(page, lambda: (t := page.inner_text('#charts figure[data-panel="exy"] .chart-clip'))
                      and "outside the view" in t and t, 5, "the clip caption of the tracking-error panel")
    assert "1 value outside the view" in mark and "1.00e6" in mark, mark
    # history of the same data: marked, not scaled into the panel
    page.fill("#hist-from", js(page, "(t) => { const d = new Date(t * 1000); const p = n => String(n).padStart(2, '0');"
                                     " return `${d.getFullYear()}-${p(d.getMonth()+1)}-${p(d.getDate())}T${p(d.getHours())}:"
                                     "${p(d.getMinutes())}:${p(d.getSeconds())}`; }", t0 - 60))
    page.click("#history-form button[type=submit]")
    wait_until(page, lambda: page.inner_text("#hist-info").startswith("history:"), 20, "the history answer")
    marks = js(page, "() => window.__abhsmc.history.marks")
    assert marks["clipped"] >= 1 and "Tracking errors" in marks["panels"], marks
    assert "outlier" in page.inner_text("#hist-marks")
    y_range = js(page, "() => Object.entries(document.getElementById('plots').layout).find(([k, a]) =>"
                       " k.startsWith('yaxis') && a.title && a.title.text === 'e_x, e_y [m]')[1].range")
    assert y_range[1] < 1.0, y_range
    height = js(page, "() => document.getElementById('plots').getBoundingClientRect().height")
    assert height / 3 >= 240, f"history panels too low: {height} px for 3 rows"
    page.screenshot(path=str(ARTIFACTS / "history-marked.png"), full_page=True)
    page.click("#live-btn")
    page.click('button.win[data-window="30"]')
    select_robot(page, ROBOT)


def test_gains_editor_follows_robot_and_controller_switches(dashboard):
    """Typed values never travel to another robot or controller: after a robot switch or a controller
    switch the fields show that robot's current gains and nothing is marked as changed."""
    page, _ = dashboard
    select_robot(page, "robot2")
    wait_until(page, lambda: (robot_state(page, "robot2") or {}).get("gains"), 15, "robot2's gains")
    open_gains(page)
    k2_robot2 = robot_state(page, "robot2")["gains"]["values"]["k2"]
    k2_robot1 = robot_state(page, "robot1")["gains"]["values"]["k2"]
    page.fill("#gain-k2", str(k2_robot2 + 3))
    assert js(page, "() => window.__abhsmc.gains.dirtyNames()") == ["k2"]
    assert page.inner_text("#gains-dirty") == "1 changed"
    assert "dirty" in page.get_attribute('.gain[data-gain="k2"]', "class")
    select_robot(page, ROBOT)
    assert float(page.input_value("#gain-k2")) == pytest.approx(k2_robot1, rel=1e-5), "robot1's own k2"
    assert js(page, "() => window.__abhsmc.gains.dirtyNames()") == []
    page.click("#gains-form button[type=submit]")
    wait_until(page, lambda: "nothing changed" in page.inner_text("#gains-feedback"), 5, "nothing to send")
    assert robot_state(page, "robot1")["gains"]["values"]["k2"] == k2_robot1
    select_robot(page, "robot2")
    assert float(page.input_value("#gain-k2")) == pytest.approx(k2_robot2, rel=1e-5), "the typed value is gone"
    select_robot(page, ROBOT)
    # what each field says: description, unit, safe range, the paper's value; values rounded
    # (the range is the one the robot announces for its current gains: bounded above by the sampled law)
    help_c1 = wait_until(page, lambda: re.search(r"safe \(0, [0-9.]+\]", page.inner_text("#gain-c1-help")) and
                         page.inner_text("#gain-c1-help"), 10, "c1's announced range")
    # every word of it is the robot's: the description, unit, symbol and paper value it announces for c1
    spec = js(page, "async () => (await (await fetch('/api/robots/robot1/gains')).json()).specs.c1")
    assert spec["description"] and " ".join(help_c1.split()).startswith(" ".join(spec["description"].split())), \
        (help_c1, spec)
    if spec.get("paper") is not None:
        assert "paper 50" in help_c1, help_c1
    else:
        assert "default 50" in help_c1, help_c1
    label_c1 = page.inner_text('label[for="gain-c1"]')
    assert f"[{spec['unit']}]" in label_c1 and "[1/s]" in label_c1, label_c1
    assert label_c1.startswith(f"{spec['symbol']} (c1)" if spec.get("symbol") else "c1"), label_c1
    order = js(page, "() => [...document.querySelectorAll('.gains-group[data-group=\"paper\"] input')].map(i => i.name)")
    assert order == ["c1", "c2", "k2", "eta2", "lam1", "beta1", "gamma1", "gamma2"], order
    assert not page.is_visible("#gain-k_lat_per_m"), "the corrected law's gains are under 'advanced'"
    shown = [page.input_value(f"#gain-{n}") for n in order]
    assert all(len(t.replace("-", "").replace(".", "")) <= 7 for t in shown), shown
    # a controller switch with a typed value: the editor shows the new controller's gains, clean
    page.fill("#gain-c1", "45")
    page.select_option("#controller-select", "bhsmc")
    page.click("#controller-form button[type=submit]")
    wait_until(page, lambda: "accepted" in page.inner_text("#controller-feedback"), 15, "switch accepted")
    wait_until(page, lambda: "bhsmc" in page.inner_text("#gains-controller") and
               "abhsmc" not in page.inner_text("#gains-controller"), 15, "BHSMC's gains in the editor")
    assert js(page, "() => window.__abhsmc.gains.dirtyNames()") == []
    assert float(page.input_value("#gain-c1")) == robot_state(page)["gains"]["values"]["c1"]
    page.select_option("#controller-select", "abhsmc")
    page.click("#controller-form button[type=submit]")
    wait_until(page, lambda: robot_state(page)["gains"]["controller_id"] == "abhsmc", 15, "back on ABHSMC")


def test_gain_spec_from_the_robot_is_shown_and_enforced(dashboard):
    """A gains message that carries a GainSpec per gain: the field shows its symbol, unit, description,
    paper value and range, a choice is a list; a value outside an exclusive bound is refused next to the
    field before sending."""
    page, _ = dashboard
    js(page, """() => window.__abhsmc.receive({type: "gains", robot_id: "specbot", gains: {
        robot_id: "specbot", controller_id: "bhsmc",
        values: {c1: 50.0, k2: 25.000000000000004, eta2: 3.15, mode: "b"},
        specs: {k2: {name: "k2", type: "number", unit: "1/s", description: "reaching gain (from the robot)",
                     default: 25, minimum: 0, maximum: 300, exclusive_minimum: true, exclusive_maximum: false,
                     paper: 25, symbol: "k₂"},
                eta2: {name: "eta2", type: "number", unit: "m/s", description: "switching gain", default: 3,
                       minimum: 0, maximum: 10, exclusive_minimum: true, exclusive_maximum: true},
                mode: {name: "mode", type: "string", description: "a choice", default: "a",
                       choices: ["a", "b", "c"]}}}})""")
    select_robot(page, "specbot")
    open_gains(page)
    wait_until(page, lambda: page.query_selector("#gain-k2") is not None, 5, "specbot's gains")
    assert page.input_value("#gain-k2") == "25", "shown rounded"
    assert "25.000000000000004" in page.get_attribute("#gain-k2", "title"), "full value kept"
    help_k2 = page.inner_text("#gain-k2-help")
    assert help_k2 == "reaching gain (from the robot) · safe (0, 300] · paper 25", help_k2
    assert page.inner_text('label[for="gain-k2"]').split() == ["k₂", "(k2)", "[1/s]"]
    assert page.inner_text("#gain-eta2-help") == "switching gain · safe (0, 10) · default 3"
    assert page.inner_text("#gain-c1-help") == "", "no spec announced for c1: nothing is made up"
    options = js(page, "() => [...document.querySelectorAll('#gain-mode option')].map(o => o.value)")
    assert options == ["a", "b", "c"] and page.input_value("#gain-mode") == "b", options
    page.fill("#gain-eta2", "10")
    page.click("#gains-form button[type=submit]")
    err = wait_until(page, lambda: page.inner_text("#gain-eta2-err"), 5, "the range error")
    assert "safe range (0, 10)" in err, err
    page.click("#gains-reset")
    select_robot(page, ROBOT)


def test_robot_announced_ranges_are_shown_and_moved_by_the_other_gains(dashboard):
    """The robot announces its sampled-law ranges with its gains (served by ``GET …/gains``, JSON-schema
    names): the page shows k2's upper bound (146.8 at Table 2, 100 Hz) and refuses 1000 before sending;
    after k2 = 120 is accepted, c1's bound shrinks to what the robot now announces."""
    page, _ = dashboard
    select_robot(page, ROBOT)
    page.select_option("#controller-select", "bhsmc")
    page.click("#controller-form button[type=submit]")
    wait_until(page, lambda: robot_state(page)["gains"]["controller_id"] == "bhsmc", 15, "on BHSMC")
    open_gains(page)
    help_k2 = wait_until(page, lambda: re.search(r"safe \(0, 146\.8\]", page.inner_text("#gain-k2-help")) and
                         page.inner_text("#gain-k2-help"), 10, "k2's announced range")
    assert "safe > 0" not in help_k2, help_k2
    posts: list[str] = []

    def on_request(req):
        if req.method == "POST" and req.url.endswith("/gains"):
            posts.append(req.url)

    page.on("request", on_request)
    page.fill("#gain-k2", "1000")
    page.click("#gains-form button[type=submit]")
    err = wait_until(page, lambda: page.inner_text("#gain-k2-err"), 5, "the range error")
    assert "safe range (0, 146.8]" in err, err
    page.wait_for_timeout(500)
    assert posts == [], f"a value outside the announced range was sent: {posts}"
    page.remove_listener("request", on_request)
    page.fill("#gain-k2", "120")
    page.click("#gains-form button[type=submit]")
    wait_until(page, lambda: "accepted" in page.inner_text("#gains-feedback"), 15, "k2 = 120 accepted")
    c1_help = wait_until(page, lambda: re.search(r"safe \(0, 76\.84\]", page.inner_text("#gain-c1-help")) and
                         page.inner_text("#gain-c1-help"), 15, "c1's bound after k2 = 120")
    assert "76.84" in c1_help
    page.fill("#gain-k2", "25")
    page.click("#gains-form button[type=submit]")
    wait_until(page, lambda: robot_state(page)["gains"]["values"]["k2"] == 25, 15, "k2 back to 25")
    page.select_option("#controller-select", "abhsmc")
    page.click("#controller-form button[type=submit]")
    wait_until(page, lambda: robot_state(page)["gains"]["controller_id"] == "abhsmc", 15, "back on ABHSMC")


def test_a_robot_already_gone_is_marked_stale_and_shows_its_own_values(dashboard):
    """A robot whose process died before the page subscribed: its snapshot (last seen 60 s ago, v = 0.5
    m/s) is marked stale within seconds, and the legend reads its last values, not those of the robot
    selected before it (whose read-out was written just before the switch)."""
    page, _ = dashboard
    select_robot(page, ROBOT)
    wait_until(page, lambda: page.inner_text(".chart-value") != "", 5, "robot1's read-outs")
    js(page, """() => {
        const now = Date.now() / 1000 + window.__abhsmc.app.serverOffsetS;
        const telemetry = [];
        for (let i = 0; i < 50; i++) {
            telemetry.push({t_robot_s: 10 + 0.02 * i, t_wall_s: now - 61 + 0.02 * i, x_m: 1, y_m: 5, theta_rad: 0,
                            v_mps: 0.5, v_r_mps: 0.5, omega_radps: 0, omega_r_radps: 0});
        }
        window.__abhsmc.receive({type: "snapshot", robot_id: "ghostbot", telemetry, telemetry_s: 30,
            robot: {robot_id: "ghostbot", kind: "sim", source: "zenoh", online: false, last_seen_s: now - 60},
            status: null, gains: null, plans: {global: null, local: null}, scan: null, map: null});
    }""")
    select_robot(page, "ghostbot")
    first = page.locator(".chart-value").first
    wait_until(page, lambda: first.inner_text() == "0.500 m/s", 3, "ghostbot's v in the legend")
    stale = wait_until(page, lambda: page.inner_text("#stale-info"), 4, "the stale mark")
    assert re.search(r"no telemetry from ghostbot for (59|6\d) s", stale), stale
    select_robot(page, ROBOT)
    wait_until(page, lambda: page.inner_text("#stale-info") == "", 4, "robot1 live again")


def test_obstacles_in_the_robot_state_are_drawn(dashboard):
    """A status that lists the world's current obstacles (e.g. after a reload) puts them on the map."""
    page, _ = dashboard
    js(page, """() => window.__abhsmc.receive({type: "status", robot_id: "statebot", status: {
        robot_id: "statebot", nav_state: "idle", kind: "sim", events: [],
        obstacles: [{id: "sudden_box", shape: "box", x_m: 1.0, y_m: 2.0, width_m: 0.4, height_m: 0.3, yaw_rad: 0},
                    {id: "obs1", shape: "circle", x_m: -1.0, y_m: 3.0, radius_m: 0.25}]}})""")
    obs = robot_state(page, "statebot")["obstacles"]
    assert [o["id"] for o in obs] == ["sudden_box", "obs1"]
    select_robot(page, "statebot")
    assert [o["id"] for o in js(page, "() => window.__abhsmc.map.layers.obstacles")] == ["sudden_box", "obs1"]
    select_robot(page, ROBOT)


def test_a_fresh_page_shows_an_online_robot_first(demo, browser):
    """A robot known only from the database ("esp32", which posted over HTTP minutes ago) sorts before
    robot1: a page opened now shows robot1, which is online, not the robot that went quiet."""
    import urllib.request

    def esp32_online():
        with urllib.request.urlopen(f"{demo.url}api/robots", timeout=10) as resp:
            robots = {r["robot_id"]: r for r in json.loads(resp.read())["robots"]}
        return robots["esp32"]["online"] if "esp32" in robots else None

    if esp32_online() is None:  # run on its own: the robot that posted over HTTP is made here
        sample = {"t": 0.0, "x": 0.0, "y": 0.0, "theta": 0.0, "v": 0.0, "vr": 0.0, "w": 0.0, "wr": 0.0}
        req = urllib.request.Request(f"{demo.url}api/robots/esp32/telemetry", data=json.dumps(sample).encode(),
                                     headers={"Authorization": f"Bearer {demo.ingest_token}"}, method="POST")
        urllib.request.urlopen(req, timeout=10).close()
    wait_for(lambda: esp32_online() is False, 30, "esp32 to go quiet (the service's online time-out)")
    context, page = open_page(demo, browser, 1366, 768, select=False)
    try:
        wait_until(page, lambda: js(page, "() => window.__abhsmc.app.robots.has('esp32')"), 15, "esp32 listed")
        ids = js(page, "() => [...document.querySelectorAll('#robot-select option')].map(o => o.value)")
        assert ids[0] == "esp32" and ROBOT in ids, ids
        assert js(page, "() => window.__abhsmc.app.robots.get('esp32').info.online") is False
        wait_until(page, lambda: js(page, "() => window.__abhsmc.app.selected") == ROBOT, 10, "robot1 shown")
        assert page.input_value("#robot-select") == ROBOT
        wait_until(page, lambda: js(page, "() => window.__abhsmc.map.gridDraws") >= 1, 30, "robot1's map drawn")
    finally:
        context.close()


def test_stored_events_of_two_runs_are_all_listed(demo, browser):
    """The service's stored events of two runs whose events repeat at the same robot times with the same
    details (a simulated run does): a fresh page lists both runs' events, none taken for a duplicate."""
    now = time.time()

    def run(run_id, t0):
        return [{"t_wall_s": t0, "t_robot_s": 0.0, "kind": "run_started", "detail": {"run_id": run_id}, "source": "robot"},
                {"t_wall_s": t0 + 3.5, "t_robot_s": 3.52, "kind": "obstacle_appeared", "detail": {"id": "sudden_box"},
                 "source": "robot"},
                {"t_wall_s": t0 + 3.6, "t_robot_s": 3.6, "kind": "path_blocked", "detail": {}, "source": "robot"}]

    stored = run("20261216T232832Z-2933ff", now - 300) + run("20261216T233050Z-74ee1e", now - 100)
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    context.route(re.compile(r"^(?!https?://(127\.0\.0\.1|localhost)[:/]).*"), lambda route: route.abort())
    # the service's answer for robot1's stored events (every other request goes to the demo)
    context.route(re.compile(r".*/api/robots/robot1/events\?.*"), lambda route: route.fulfill(
        status=200, content_type="application/json", body=json.dumps({"robot_id": ROBOT, "events": stored})))
    page = context.new_page()
    try:
        page.goto(demo.url + HOOKS)
        page.wait_for_function("document.getElementById('conn-status').dataset.state === 'open'", timeout=30_000)
        wait_until(page, lambda: js(page, "() => window.__abhsmc.app.selected") == ROBOT, 15, "robot1 shown")

        def listed():
            evs = robot_state(page)["events"]
            return [e["kind"] for e in evs if e.get("t_robot_s") in (0.0, 3.52, 3.6) and e.get("t_wall_s", 0) < now - 50]

        kinds = wait_until(page, lambda: len(listed()) >= 6 and listed(), 15, "the stored events of both runs")
        assert kinds == [e["kind"] for e in stored], kinds
        text = page.inner_text("#events")
        assert text.count("obstacle sudden_box appeared in the world") == 2, text
        assert "run 20261216T232832Z-2933ff" in text and "run 20261216T233050Z-74ee1e" in text, text
    finally:
        context.close()


def test_a_reload_shows_the_current_obstacles_and_past_events(dashboard, demo, browser):
    """A page opened now (a reload) gets the robot's stored events of the last minutes: the events list
    is not empty and the obstacles are those the long-open page saw appear (its newest list)."""
    page, _ = dashboard
    seen = sorted(o["id"] for o in robot_state(page)["obstacles"])
    context, fresh = open_page(demo, browser, 1366, 768)
    try:
        wait_until(fresh, lambda: len(robot_state(fresh)["events"]) > 5, 15, "past events in a fresh page")
        wait_until(fresh, lambda: sorted(o["id"] for o in robot_state(fresh)["obstacles"]) ==
                   sorted(o["id"] for o in robot_state(page)["obstacles"]), 15,
                   f"the fresh page's obstacles equal to the open page's ({seen})")
        assert fresh.inner_text("#events").strip()
    finally:
        context.close()


def test_event_lines_are_plain_language_collapsed_and_filterable(dashboard):
    page, _ = dashboard
    select_robot(page, ROBOT)
    send = """(evs) => { for (const ev of evs) window.__abhsmc.receive({type: "event", robot_id: "robot1", event: ev}); }"""
    t = time.time()
    js(page, send, [{"t_wall_s": t, "t_robot_s": 9000.0, "kind": "nav_state", "detail": {"from": "following",
                                                                                         "to": "goal_reached"},
                     "source": "service"},
                    {"t_wall_s": t, "t_robot_s": 9000.5, "kind": "approach", "detail": {"distance_m": 0.5815497386311914},
                     "source": "robot"}]
       + [{"t_wall_s": t, "t_robot_s": 9001.0 + k, "kind": "global_plan",
           "detail": {"reason": "periodic", "length_m": 4.0 + 0.01 * k}, "source": "robot"} for k in range(5)])
    lines = js(page, "() => [...document.querySelectorAll('#events li summary')].map(s => s.textContent)")
    text = "\n".join(lines)
    assert "undefined" not in text and "? →" not in text, text
    assert any("following → goal_reached" in line for line in lines), lines
    assert any("approaching the goal, 0.582 m to go" in line for line in lines), lines
    # (a real periodic replan arriving meanwhile joins the same line)
    periodic = [int(m.group(1)) for line in lines if (m := re.search(r"periodic replan ×(\d+)", line))]
    assert periodic and periodic[0] >= 5, lines
    assert not any("new global path (periodic)" in line for line in lines[:3]), "collapsed, not one line each"
    # the full details on demand
    js(page, "() => { const d = [...document.querySelectorAll('#events details')].find(d => "
             "d.textContent.includes('0.582 m to go')); d.open = true; }")
    pre = js(page, "() => [...document.querySelectorAll('#events details[open] pre')].map(p => p.textContent).join('')")
    assert "0.5815497386311914" in pre, pre
    # the navigator's own transitions (previous/state) read the same way
    js(page, send, [{"t_wall_s": t, "t_robot_s": 9010.0, "kind": "nav_state",
                     "detail": {"previous": "planning", "state": "following"}, "source": "robot"}])
    assert "planning → following" in page.inner_text("#events")
    # the process's own events: a new run, a restart by the demo's supervisor, a lost localisation
    js(page, send, [{"t_wall_s": t, "t_robot_s": 0.0, "kind": "run_started",
                     "detail": {"run_id": "20261216T233050Z-74ee1e"}, "source": "robot"},
                    {"t_wall_s": t, "t_robot_s": 0.0, "kind": "restarted", "detail": {"restart": 1, "exit_code": -9},
                     "source": "robot"},
                    {"t_wall_s": t, "t_robot_s": 3.5, "kind": "localization_lost",
                     "detail": {"reason": "too few beams matched", "scans": 3, "pose": [1.0, 2.0, 0.1]},
                     "source": "robot"}])
    text = page.inner_text("#events")
    assert "robot process started, run 20261216T233050Z-74ee1e" in text, text
    assert "robot process started again after it was killed by SIGKILL (restart 1)" in text, text
    assert "localisation lost: too few beams matched (3 scans in a row)" in text, text
    # a new run repeats the last one's events at the same robot times with the same details: both are
    # listed; a copy of the same event within a run (status and event message) is still shown once
    # (a length no path of the demo's worlds has: the real robot's own new-goal plans are listed too)
    plan = {"t_wall_s": t, "t_robot_s": 9020.0, "kind": "global_plan", "detail": {"reason": "new_goal", "length_m": 88.8},
            "source": "robot"}
    js(page, send, [plan, {"t_wall_s": t, "t_robot_s": 0.0, "kind": "run_started", "detail": {"run_id": "r2"},
                           "source": "robot"}, plan, plan])
    assert page.inner_text("#events").count("new global path (new goal), 88.8 m long") == 2
    # filter by kind
    page.select_option("#events-filter", "navigator")
    kinds = js(page, "() => [...document.querySelectorAll('#events li')].map(li => li.dataset.kind)")
    assert kinds and set(kinds) == {"nav_state"}, kinds
    page.select_option("#events-filter", "")
    # the panel lists at most 40 lines, which a long run's navigator events alone can fill: the kinds tell
    everything = js(page, "() => [...document.querySelectorAll('#events li')].map(li => li.dataset.kind)")
    assert {"nav_state", "global_plan", "run_started"} <= set(everything), everything


def test_wrong_token_is_shown_and_a_pasted_link_works_without_reload(demo, browser):
    context, page = open_page(demo, browser, 1366, 768, token="not-the-token")
    try:
        wait_until(page, lambda: page.get_attribute("#token-state", "data-state") == "refused", 10, "token refused")
        assert "saved" not in page.inner_text("#token-state")
        assert page.inner_text("#token-chip") == "wrong"
        js(page, "() => { document.getElementById('token-box').open = false; window.__noReload = 1; }")
        page.click("#cancel-btn")  # a control call with the wrong token
        msg = wait_until(page, lambda: page.inner_text("#goal-feedback"), 10, "the refusal next to the button")
        assert "token is wrong" in msg, msg
        assert js(page, "() => document.getElementById('token-box').open") is True, "the token box opens"
        # the feedback clears itself
        wait_until(page, lambda: page.inner_text("#goal-feedback") == "", 20, "the feedback cleared")
        # the printed link pasted into this open tab: taken at once (no reload), and off the address bar
        js(page, "(t) => { location.hash = 'token=' + t; }", demo.control_token)
        wait_until(page, lambda: page.get_attribute("#token-state", "data-state") == "ok", 10, "token accepted")
        assert js(page, "() => window.__noReload") == 1, "no reload"
        assert "token" not in js(page, "() => location.href")
        assert js(page, "() => localStorage.getItem('abhsmc.controlToken')") == demo.control_token
    finally:
        context.close()


def test_map_pan_follow_clear_trail_and_all_robots(dashboard, demo):
    import urllib.request

    page, _ = dashboard
    select_robot(page, ROBOT)
    set_mode(page, "goal")
    page.click("#zoom-fit")
    # a robot posting over HTTP, with no map: its coordinates are in a frame of its own
    sample = {"t": 0.0, "x": 1.8, "y": 0.0, "theta": 0.0, "v": 0.0, "vr": 0.0, "w": 0.0, "wr": 0.0}
    req = urllib.request.Request(f"{demo.url}api/robots/nomap/telemetry", data=json.dumps(sample).encode(),
                                 headers={"Authorization": f"Bearer {demo.ingest_token}"}, method="POST")
    with urllib.request.urlopen(req, timeout=10) as resp:
        assert resp.status in (200, 201, 202)
    wait_until(page, lambda: (robot_state(page, "nomap") or {}).get("last") is not None, 15, "the page has nomap")
    # every robot of the same map on one map, each in its own colour
    wait_until(page, lambda: "robot2" in [o["id"] for o in js(page, "() => window.__abhsmc.map.layers.others || []")],
               10, "robot2 drawn on robot1's map")
    colours = {o["id"]: o["colour"] for o in js(page, "() => window.__abhsmc.map.layers.others")}
    assert len(set(colours.values())) == len(colours)
    assert "nomap" not in colours, "a robot without this map is not drawn on it"
    assert "nomap" not in page.inner_text("#robot-info") and "robot2" in page.inner_text("#robot-info")
    # the selected robot is not one of the others: it is drawn on top in the paper's colours
    assert ROBOT not in colours and js(page, "() => window.__abhsmc.map.layers.robot") is not None
    # pan: drag in pan mode, with the middle button, and with Shift in goal mode (no goal is sent)
    overlay = box(page, "#map-overlay")
    cx, cy = overlay["left"] + overlay["width"] / 2, overlay["top"] + overlay["height"] / 2
    view = lambda: js(page, "() => window.__abhsmc.map.view")  # noqa: E731
    set_mode(page, "pan")
    v0 = view()
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 50, cy + 20, steps=4)
    page.mouse.move(cx + 100, cy + 40, steps=4)
    page.mouse.up()
    v1 = view()
    assert v1["x0"] == pytest.approx(v0["x0"] - 100 / v0["s"], abs=0.05), (v0, v1)
    assert v1["y1"] == pytest.approx(v0["y1"] + 40 / v0["s"], abs=0.05), (v0, v1)
    set_mode(page, "goal")
    goal0 = (robot_state(page)["status"] or {}).get("goal")
    page.mouse.move(cx, cy)
    page.mouse.down(button="middle")
    page.mouse.move(cx - 60, cy, steps=4)
    page.mouse.up(button="middle")
    assert view()["x0"] == pytest.approx(v1["x0"] + 60 / v0["s"], abs=0.05)
    page.keyboard.down("Shift")
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx - 40, cy, steps=4)
    page.mouse.up()
    page.keyboard.up("Shift")
    assert view()["x0"] == pytest.approx(v1["x0"] + 100 / v0["s"], abs=0.05)
    page.wait_for_timeout(500)
    assert "goal" not in page.inner_text("#map-feedback"), "panning sent no goal"
    assert (robot_state(page)["status"] or {}).get("goal") == goal0
    # follow: the robot stays in the middle of the view as it drives
    page.click("#zoom-in")
    page.click("#follow-btn")
    assert page.get_attribute("#follow-btn", "aria-pressed") == "true"

    def robot_offset():
        return js(page, """() => { const m = window.__abhsmc.map; const r = m.layers.robot; const v = m.view;
            const [px, py] = m.worldToCanvas(r.x, r.y);
            return Math.hypot(px - (v.ox + v.wM * v.s / 2), py - (v.oy + v.hM * v.s / 2)); }""")

    page.wait_for_timeout(1500)
    assert robot_offset() < 12  # (it drives on between two redraws)
    # a pan stops following
    set_mode(page, "pan")
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 30, cy, steps=3)
    page.mouse.up()
    assert page.get_attribute("#follow-btn", "aria-pressed") == "false"
    set_mode(page, "goal")
    # clear trail: the trajectories restart from now; the plots keep their data
    n_ring = robot_state(page)["n"]
    page.click("#clear-trail")
    t_clear = js(page, "() => window.__abhsmc.map.layers.trailFrom")
    assert t_clear == pytest.approx(robot_state(page)["last"]["t_robot_s"], abs=0.5)
    assert robot_state(page)["n"] >= n_ring, "the plots' buffer is kept"
    assert "trail cleared" in page.inner_text("#map-feedback")
    # the keyboard: an arrow pans by a tenth of the view
    v2 = view()
    page.focus("#map-overlay")
    page.keyboard.press("ArrowRight")
    assert view()["x0"] == pytest.approx(v2["x0"] + 0.1 * v2["wM"], abs=1e-6)
    page.click("#zoom-fit")


def test_receipt_to_draw_latency_and_bounded_memory(dashboard):
    """At least 60 s of 50 Hz telemetry per robot, measured by the page itself: receipt (websocket
    onmessage) to the animation frame after the panels were redrawn. Median below 100 ms; the tail is
    recorded (on a loaded shared machine it is set by CPU starvation, see docs/dashboard.md)."""
    page, _ = dashboard
    left = 60.0 - (time.monotonic() - MEASURE.get("t0", time.monotonic() - 60.0))
    if left > 0:
        page.wait_for_timeout(int(left * 1000))
    s0 = js(page, "() => window.__abhsmc.stats.summary()")
    page.wait_for_timeout(5000)
    s1 = js(page, "() => window.__abhsmc.stats.summary()")
    rate = (s1["messages"] - s0["messages"]) / 5.0
    # two robots; each is rate-limited to WS_HZ by the service and may run slower than --speed asks
    assert rate > 0.5 * WS_HZ, f"the page receives telemetry at about {WS_HZ} Hz per robot (got {rate:.1f} Hz)"
    assert s1["p50"] < 100, s1
    caps = js(page, """() => ({
        ring: Math.max(...[...window.__abhsmc.app.robots.values()].map(r => r.ring.length)),
        ringCap: [...window.__abhsmc.app.robots.values()][0].ring.capacity,
        events: Math.max(...[...window.__abhsmc.app.robots.values()].map(r => r.events.length)),
        gridDraws: window.__abhsmc.map.gridDraws,
        mapsSet: window.__abhsmc.map.mapsSet,
        overlayDraws: window.__abhsmc.map.overlayDraws,
        heapBytes: performance.memory.usedJSHeapSize,
    })""")
    assert caps["ring"] <= caps["ringCap"] and caps["events"] <= 200, caps
    # the grid is rendered at most once per map shown (a robot selection or a map message), the overlays
    # every frame
    assert caps["gridDraws"] <= caps["mapsSet"] < caps["overlayDraws"] / 10, caps
    assert caps["heapBytes"] < 150e6, caps
    page.screenshot(path=str(ARTIFACTS / "dashboard.png"))
    elapsed = time.monotonic() - MEASURE.get("t0", time.monotonic())
    (ARTIFACTS / "perf.json").write_text(json.dumps(
        {"measured_s": elapsed, "summary": s1, "caps": caps, "heap0": MEASURE.get("heap0"),
         "loadavg": os.getloadavg()}, indent=1))
