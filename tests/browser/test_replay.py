"""The replay of a stored run on the map, in a real Chromium page: the slider moves the robot marker to
the stored pose of the time it shows (the CSV export's row of that time), draws the trail up to it and a
cursor on every history plot; play runs it forward; the MCAP export is saved under the robot, run and
time range."""

from __future__ import annotations

import csv
import io
from datetime import UTC, datetime

from .conftest import ARTIFACTS
from .test_dashboard import ROBOT, js, select_robot, wait_until


def utc_name(t_s: float) -> str:
    return datetime.fromtimestamp(t_s, UTC).strftime("%Y%m%dT%H%M%SZ")


def slide_to(page, fraction: float) -> dict:
    """Move the slider to ``fraction`` of the run (as a user's drag does: an input event); what is shown."""
    return js(page, """(f) => {
        const el = document.getElementById('replay-slider');
        el.value = String(Math.round(Number(el.max) * f));
        el.dispatchEvent(new Event('input'));
        const box = document.getElementById('replay');
        const map = window.__abhsmc.map;
        return {t: Number(box.dataset.t), robot: map.layers.robot, trail: map.layers.ring.length,
                index: Number(box.dataset.index), sample_t: Number(box.dataset.sampleT),
                thinned: box.dataset.thinned === "true",
                cursors: (document.getElementById('plots').layout.shapes || []).map(s => s.x0)};
    }""", fraction)


def test_replay_slider_moves_the_robot_to_the_stored_poses_and_mcap_is_named(dashboard, demo):
    page, _ = dashboard
    demo.wait_robots_moving([ROBOT], 60)
    select_robot(page, ROBOT)  # the shared page may show another robot after the tests before
    page.focus("#hist-run")
    wait_until(page, lambda: js(page, """(id) => { const s = document.getElementById('hist-run');
                                       return s.dataset.robot === id && s.options.length >= 2; }""", ROBOT),
               15, "the robot's runs in the picker")
    run_id = js(page, "() => document.getElementById('hist-run').options[1].value")
    page.select_option("#hist-run", run_id)
    page.click("#history-form button[type=submit]")
    wait_until(page, lambda: js(page, "() => !document.getElementById('replay').hidden"), 20, "the replay controls")
    n = int(js(page, "() => document.getElementById('replay').dataset.samples"))
    assert n > 20

    # the stored rows of the run, from the CSV export (full rate, every column as stored)
    href = js(page, "() => document.getElementById('csv-link').href")
    rows = list(csv.DictReader(io.StringIO(page.request.get(href).text())))
    stored = [(float(r["t_wall_s"]), float(r["x_m"]), float(r["y_m"]), float(r["t_robot_s"])) for r in rows]
    stored.sort()

    def stored_at(t: float):
        return [s for s in stored if s[0] <= t + 1e-6][-1]

    shown = [slide_to(page, f) for f in (0.25, 0.75)]
    for s in shown:
        # the sample shown is a stored row, at or before the slider's time: the last one before it at full
        # rate; in a run longer than the page asks for, one of evenly spread whole samples (its pose and its
        # robot time from the same row, never a mix of rows)
        assert s["sample_t"] <= s["t"] + 1e-6
        if not s["thinned"]:
            assert abs(s["sample_t"] - stored_at(s["t"])[0]) < 1e-6
        (t, x, y, t_robot), = [r for r in stored if abs(r[0] - s["sample_t"]) < 1e-6]
        assert abs(s["robot"]["x"] - x) < 1e-9 and abs(s["robot"]["y"] - y) < 1e-9, (s, (t, x, y))
        assert s["trail"] == s["index"] + 1  # the trail holds the samples up to the time shown
        assert len(s["cursors"]) == 5 and all(abs(c - t_robot) < 1e-9 for c in s["cursors"])  # run: robot time
    a, b = shown
    page.screenshot(path=str(ARTIFACTS / "replay.png"), full_page=True)
    assert b["t"] > a["t"]
    # the marker is at each time's stored pose (checked above to 1e-9); where the robot stood in two places
    # it moved with the slider (an earlier test may have left it at rest over both times)
    def row(s: dict) -> tuple:
        return next(r for r in stored if abs(r[0] - s["sample_t"]) < 1e-6)

    if row(a)[1:3] != row(b)[1:3]:
        assert (a["robot"]["x"], a["robot"]["y"]) != (b["robot"]["x"], b["robot"]["y"])

    # play at 4x runs the replay forward at about 4 s per second
    page.select_option("#replay-speed", "4")
    slide_to(page, 0.0)
    ran, elapsed = js(page, """async () => {
        const box = document.getElementById('replay');
        const t0 = Number(box.dataset.t);
        const w0 = performance.now();
        document.getElementById('replay-play').click();
        await new Promise((r) => setTimeout(r, 1500));
        document.getElementById('replay-play').click();  // pause
        return [Number(box.dataset.t) - t0, (performance.now() - w0) / 1000];
    }""")
    assert 3.0 * elapsed < ran < 4.0 * elapsed + 0.01, (ran, elapsed)  # 4x, ticks every 0.1 s

    # the MCAP export beside the CSV: robot, run and the run's time range in the name, an MCAP file
    run = js(page, "(id) => window.__abhsmc.app.runs.find(r => r.run_id === id)", run_id)
    with page.expect_download() as dl:
        page.click("#mcap-link")
    download = dl.value
    assert download.suggested_filename == (f"{ROBOT}-{run_id}-{utc_name(run['first_s'])}-"
                                           f"{utc_name(run['last_s'])}.mcap")
    with open(download.path(), "rb") as f:
        assert f.read(8) == b"\x89MCAP0\r\n"
    wait_until(page, lambda: "MCAP export:" in page.inner_text("#hist-info"), 5, "the export's line")
    page.click("#live-btn")
    assert js(page, "() => document.getElementById('replay').hidden") is True
