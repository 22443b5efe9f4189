"""The study's HTML figures in real headless Chromium: offline load, no script errors, data decoded, drop-down."""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest
from snapshots import SELECT_JS

from study import paper

CHROMIUM = "/usr/bin/chromium"
pytestmark = [pytest.mark.browser, pytest.mark.slow]


@contextlib.contextmanager
def offline_page():
    """A headless Chromium page that records script errors and every URL it requests: ``(page, errors,
    requests)``. On leaving, the page must have had no error and requested only ``file://`` URLs."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} not found: the browser tests need Debian's chromium")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            page = browser.new_page()
            errors: list[str] = []
            requests: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("request", lambda r: requests.append(r.url))
            yield page, errors, requests
            assert not errors, errors
            assert all(u.startswith("file://") for u in requests), [u for u in requests if not u.startswith("file")]
        finally:
            browser.close()


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("study")
    paper.run_study(out, duration_s=2.0)
    return out


def test_figures_render_offline_and_switch(study_dir):
    with offline_page() as (page, errors, requests):
        page.goto((study_dir / "figures" / "fig08_line_nominal.html").as_uri())
        page.wait_for_selector(".plotly-graph-div .main-svg")
        n = page.evaluate("() => document.querySelector('.plotly-graph-div').data.length")
        assert n == 4 + 12 * 7  # reference + 2 modes x 2 variants x 3 controllers x 7 panels
        # base64 float32 arrays decoded by plotly.js: time axis of a run ends at the 2 s duration
        t_end = page.evaluate("() => { const fd = document.querySelector('.plotly-graph-div')._fullData;"
                              " const x = fd[5].x; return x[x.length - 1]; }")
        assert abs(t_end - 2.0) < 1e-6
        assert page.evaluate(SELECT_JS, "realistic mode, corrected law")
        shown = page.evaluate("() => document.querySelector('.plotly-graph-div')._fullData"
                              ".filter(d => d.visible === true).length")
        assert shown == 4 + 3 * 7
        page.goto((study_dir / "index.html").as_uri())
        # per trajectory x case (2 x 7) a response figure and an RBF figure, and the disturbance (Fig. 10 analogue)
        assert page.locator("li a").count() == 2 * 7 * 2 + 1
        assert page.locator("li a[href$='fig10_disturbance.html']").count() == 1


def test_run_and_sweep_figures_render_offline(tmp_path):
    """`abhsmc run --figure` and the sweep figures of one and two keys: offline, no script errors, the data
    the page decoded are the run's and the records'."""
    import json

    from abhsmc.cli import main

    scen = tmp_path / "fig8.yaml"
    scen.write_text('trajectory: {kind: expression, x: "a*sin(0.2*t)", y: "a*sin(0.2*t)*cos(0.2*t)", '
                    'params: {a: 1.5}}\ninitial_state: {relative_to: reference, y_m: 0.1}\n'
                    "controller: {id: bhsmc}\nsimulation: {duration_s: 3.0}\n")
    assert main(["run", str(scen), "--figure", str(tmp_path / "run.html"), "--quiet"]) == 0
    assert main(["sweep", str(scen), "--set", "controller.gains.k2=10,25,50", "--out", str(tmp_path / "one"),
                 "--quiet"]) == 0
    assert main(["sweep", str(scen), "--set", "controller.gains.k2=10,25,50", "--set",
                 "plant.true_params.mass_kg=10,20", "--out", str(tmp_path / "two"), "--quiet"]) == 0
    one = json.loads((tmp_path / "one" / "sweep.json").read_text())["records"]
    two = json.loads((tmp_path / "two" / "sweep.json").read_text())["records"]
    fd = "document.querySelector('.plotly-graph-div')._fullData"
    with offline_page() as (page, errors, requests):
        page.goto((tmp_path / "run.html").as_uri())
        page.wait_for_selector(".plotly-graph-div .main-svg")
        names = page.evaluate(f"() => {fd}.map(d => d.name)")
        assert {"reference", "robot", "e_x", "e_θ", "v", "ω_r", "T right", "T left"} <= set(names)
        t_end = page.evaluate(f"() => {{ const x = {fd}.find(d => d.name === 'e_x').x; return x[x.length - 1]; }}")
        assert abs(t_end - 3.0) < 1e-6
        page.goto((tmp_path / "one" / "sweep.html").as_uri())
        page.wait_for_selector(".plotly-graph-div .main-svg")
        iae = page.evaluate(f"() => Array.from({fd}.find(d => d.name === 'iae_position_m_s').y)")
        assert iae == [r["iae_position_m_s"] for r in one]
        page.goto((tmp_path / "two" / "sweep.html").as_uri())
        page.wait_for_selector(".plotly-graph-div .main-svg")
        z = page.evaluate(f"() => {fd}[0].z.map(row => Array.from(row))")
        # rows: the first swept key (k2, varying slowest), columns: the second (mass)
        assert z == [[two[2 * i + j]["iae_position_m_s"] for j in range(2)] for i in range(3)]
        assert page.locator(".heatmaplayer").count() >= 1
