"""The map being built, on the page: ``abhsmc demo --world examples/worlds/paper_experiment_mapping.yaml``
(one simulated robot driving its mapping route with Hector-style SLAM, sped up) in headless Chromium at
1366 x 768. The map panel's occupied-cell count grows while the robot drives, and both the estimated and
the true pose are drawn."""

from __future__ import annotations

import os

import pytest

from .conftest import ARTIFACTS, CHROMIUM, Demo
from .test_dashboard import box, js, open_page, trace_points, wait_until

MAPPING_WORLD = "examples/worlds/paper_experiment_mapping.yaml"
#: robot time runs this many times faster than real time in this demo
MAPPING_SPEED = 3.0


@pytest.fixture(scope="module")
def mapping_demo(repo_root, tmp_path_factory):
    if not os.path.exists(CHROMIUM):
        pytest.fail(f"{CHROMIUM} not found: install Debian's chromium (scripts/dev.sh test does it)")
    # the mapping world and one robot (the suite's demo runs the paper world), the service's own websocket rate
    d = Demo(repo_root, tmp_path_factory.mktemp("mapping-demo-data"), robots=1, speed=MAPPING_SPEED, ws_hz=None,
             extra=("--world", str(repo_root / MAPPING_WORLD)))
    yield d
    code = d.stop()
    assert code == 0, d.output()


@pytest.fixture(scope="module")
def mapping_page(mapping_demo, browser):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    context, page = open_page(mapping_demo, browser, 1366, 768, token=mapping_demo.control_token)
    yield page
    context.close()


def map_panel(page) -> dict:
    """What the map panel says of the map it shows (its data attributes) and of the poses it drew."""
    return js(page, """() => {
        const w = document.getElementById('map-wrap');
        const m = window.__abhsmc.map;
        return {occupied: Number(w.dataset.occupiedCells || 0), revision: w.dataset.mapRevision,
                drawn: m.drawnPoses, stats: document.getElementById('map-stats').textContent,
                statsShown: !document.getElementById('map-stats').hidden,
                truthLegend: !document.getElementById('legend-truth').hidden};
    }""")


def panel_when(page, pred, timeout_s: float, what: str) -> dict:
    """:func:`map_panel` once ``pred`` holds for it."""
    def ready():
        p = map_panel(page)
        return p if pred(p) else None

    return wait_until(page, ready, timeout_s, what)


def test_the_occupied_cell_count_grows_while_the_robot_maps(mapping_page):
    page = mapping_page
    first = panel_when(page, lambda p: p["revision"] not in (None, ""), 60, "a built map with a revision on the page")
    counts = [(int(first["revision"]), first["occupied"])]
    # the map is refetched and redrawn at most once a second; follow it over several revisions
    for _ in range(3):
        last_rev = counts[-1][0]
        p = panel_when(page, lambda p, last_rev=last_rev: int(p["revision"]) > last_rev, 30,
                       f"a map revision after {last_rev}")
        counts.append((int(p["revision"]), p["occupied"]))
    revs = [r for r, _ in counts]
    occ = [n for _, n in counts]
    assert revs == sorted(revs) and len(set(revs)) == len(revs), counts
    assert occ[-1] > occ[0], counts  # more walls seen
    # the count on the page is the count of the map the robot built: the service serves the same cells
    served = js(page, """async () => {
        const r = await fetch('/api/robots/robot1/map?encoding=list');
        const m = await r.json();
        return {revision: m.revision, occupied: m.data.filter(v => v >= 65).length};
    }""")
    shown = map_panel(page)
    if served["revision"] == int(shown["revision"]):
        assert served["occupied"] == shown["occupied"], (served, shown)
    assert served["revision"] >= int(shown["revision"]) - 1
    assert f"revision {shown['revision']}" in shown["stats"] and shown["statsShown"]
    assert js(page, "() => window.__abhsmc.map.gridDraws") >= len(counts)  # redrawn once per new map


def _yellow(rgba) -> bool:
    """The estimate's opaque yellow fill (#F0E442), not its outline nor the heading line's edge."""
    r, g, b, a = rgba
    return r > 200 and g > 190 and b < 120 and a > 200


def _pose_pixels(page) -> dict:
    """Pixels of the overlay around the two pose markers of the last frame: the true pose's dashed ring
    (blue) and the estimate's filled disc (yellow)."""
    return js(page, """() => {
        const m = window.__abhsmc.map;
        const L = m.layers;
        if (!L.robot || !L.truePose) return null;
        const c = document.getElementById('map-overlay');
        const dpr = c.width / c.getBoundingClientRect().width;
        const ctx = c.getContext('2d');
        const px = (x, y) => { const [a, b] = m.worldToCanvas(x, y);
            return ctx.getImageData(Math.round(a * dpr), Math.round(b * dpr), 1, 1).data; };
        const rTrue = Math.max(8, m.robotRadius * m.view.s + 3);
        let blue = 0;
        for (let k = 0; k < 72; k++) {
            const a = 2 * Math.PI * k / 72;
            const d = px(L.truePose.x + Math.cos(a) * rTrue / m.view.s, L.truePose.y + Math.sin(a) * rTrue / m.view.s);
            if (d[2] > 120 && d[0] < 60 && d[3] > 200) blue += 1;   // #0072B2
        }
        const rEst = Math.max(5, m.robotRadius * m.view.s) / m.view.s;
        // half a radius from the centre, on either side of the heading line and behind it: at a small zoom
        // the disc is 5 px wide, and one pixel can take the anti-aliased edge of the heading line
        const estimates = [Math.PI / 2, -Math.PI / 2, Math.PI].map((da) => {
            const th = L.robot.theta + da;
            const d = px(L.robot.x + 0.5 * rEst * Math.cos(th), L.robot.y + 0.5 * rEst * Math.sin(th));
            return [d[0], d[1], d[2], d[3]];
        });
        const gap = Math.hypot(L.robot.x - L.truePose.x, L.robot.y - L.truePose.y);
        return {blue, estimates, gap};
    }""")


def test_the_estimated_and_the_true_pose_are_both_drawn(mapping_page):
    page = mapping_page
    last = wait_until(page, lambda: js(page, "() => window.__abhsmc.app.robots.get('robot1').lastSample"), 30,
                      "telemetry")
    # the simulated robot localises by scan matching: it sends its estimate and the truth
    assert last["x_true_m"] is not None and last["y_true_m"] is not None and last["theta_true_rad"] is not None
    p = panel_when(page, lambda p: p["drawn"]["estimate"] and p["drawn"]["truth"], 10, "both pose markers drawn")
    assert p["truthLegend"], "the legend explains the true-pose marker"
    # the markers' layers move with every sample while the canvas is redrawn on the next frame, so a read can
    # fall between the two and find the ring where the robot was: read until one frame matches its layers
    seen = []

    def ring_found():
        pix = _pose_pixels(page)
        if pix is not None:
            seen.append(pix)
        # one frame with both: the true pose's ring and the estimate's yellow disc (#F0E442)
        return pix if pix is not None and pix["blue"] >= 6 and any(map(_yellow, pix["estimates"])) else None

    try:
        pix = wait_until(page, ring_found, 10, "the dashed ring of the true pose and the estimate's yellow disc")
    except AssertionError as exc:
        raise AssertionError(f"{exc}; last reads: {seen[-5:]}") from None
    assert pix["gap"] < 0.3, pix  # scan matching keeps the estimate near the truth


def test_the_mapping_page_at_1366x768_keeps_map_and_plots_in_the_first_screen(mapping_page):
    page = mapping_page
    wait_until(page, lambda: sum(trace_points(page)) > 0, 30, "the panels drawn")
    page.wait_for_timeout(500)
    vw, vh = js(page, "() => [window.innerWidth, window.innerHeight]")
    m = box(page, "#map-wrap")
    assert m["top"] >= 0 and m["bottom"] <= vh and m["right"] <= vw and m["height"] >= 200, m
    for panel in ("v", "w", "ev", "exy"):
        b = box(page, f'#charts figure[data-panel="{panel}"] canvas')
        assert b["top"] >= 0 and b["bottom"] <= vh and b["right"] <= vw, (panel, b)
    page.screenshot(path=str(ARTIFACTS / "mapping-1366x768.png"))
    page.locator(".map-panel").screenshot(path=str(ARTIFACTS / "mapping-panel.png"))  # with its legend
    # the poses up close: the map zoomed around the robot
    js(page, """() => { const m = window.__abhsmc.map; const r = m.layers.robot;
        m.zoomBounds = {x0: r.x - 1.2, x1: r.x + 1.2, y0: r.y - 0.9, y1: r.y + 0.9}; m._layout(); }""")
    page.wait_for_timeout(300)
    page.locator("#map-wrap").screenshot(path=str(ARTIFACTS / "mapping-poses-zoomed.png"))
    js(page, "() => window.__abhsmc.map.zoom(null)")
