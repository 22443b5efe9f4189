"""frontend/js/mission.js under Node (no browser): the rows a user typed become the service's mission
command or the first problem, the status's mission reads as a line, and the waypoints are drawn numbered
in order with the one the robot is on filled."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

NODE = shutil.which("node")

SCRIPT = r"""
const dir = process.argv[1];
const { missionBody, missionText, drawWaypoints } = await import(`${dir}/mission.js`);
const row = (x, y, theta = "", wait = "") => ({ x, y, theta, wait });
const out = {};
out.ok = missionBody([row("1", "2"), row("3.5", "-1", "1.57", "2")], true);
out.empty = missionBody([], false);
out.loopOne = missionBody([row("1", "2")], true);
out.badX = missionBody([row("1", "2"), row("", "2")], false);
out.badTheta = missionBody([row("1", "2", "7")], false);
out.badWait = missionBody([row("1", "2", "", "-1")], false);
out.many = missionBody(Array.from({ length: 101 }, () => row("0", "0")), false);
const m = { mission_id: "m1", index: 1, count: 3, loop: true, lap: 0, phase: "waiting",
  waypoints: [{ x_m: 0, y_m: 0 }, { x_m: 1, y_m: 0, wait_s: 2 }, { x_m: 1, y_m: 1 }] };
out.texts = [missionText(m), missionText({ ...m, phase: "driving", lap: 2 }),
  missionText({ ...m, phase: "completed", loop: false }),
  missionText({ ...m, phase: "failed", reason: "goal_tolerance_not_met" }), missionText(null)];
// a canvas context that records what is drawn
const calls = [];
let fill = null;
const ctx = new Proxy({}, {
  get: (_, k) => k === "fillText" ? (t, x, y) => calls.push(["text", t, x, y, fill]) :
    k === "arc" ? (x, y, r) => calls.push(["arc", x, y, r]) : () => {},
  set: (_, k, v) => { if (k === "fillStyle") fill = v; return true; },
});
drawWaypoints(ctx, (x, y) => [100 + 10 * x, 100 - 10 * y], [{ x: 0, y: 0 }, { x: 1, y: 0, theta: 0 }, { x: 1, y: 1 }], 1);
out.drawn = calls;
console.log(JSON.stringify(out));
"""


@pytest.fixture(scope="module")
def out(repo_root, tmp_path_factory):
    if NODE is None:
        pytest.skip("needs node to run the page's ES modules")
    d = tmp_path_factory.mktemp("js")
    for p in (repo_root / "frontend" / "js").glob("*.js"):
        shutil.copy(p, d / p.name)
    (d / "package.json").write_text('{"type": "module"}')
    run = subprocess.run([NODE, "--input-type=module", "-e", SCRIPT, str(d)], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def test_rows_become_the_mission_command(out):
    assert out["ok"] == {"body": {"waypoints": [{"x_m": 1, "y_m": 2}, {"x_m": 3.5, "y_m": -1, "theta_rad": 1.57,
                                                                         "wait_s": 2}], "loop": True}}


@pytest.mark.parametrize("case, words", [
    ("empty", "no waypoints yet"), ("loopOne", "at least 2 waypoints"), ("badX", "waypoint 2: x and y"),
    ("badTheta", "waypoint 1: heading"), ("badWait", "waypoint 1: wait must be 0 to 3600 s"),
    ("many", "at most 100 waypoints, got 101"),
])
def test_a_bad_row_is_named_before_anything_is_sent(out, case, words):
    assert set(out[case]) == {"error"} and words in out[case]["error"]


def test_the_mission_reads_as_a_line(out):
    assert out["texts"] == [
        "mission m1: waiting at waypoint 2 of 3, lap 1 (2 s)",
        "mission m1: driving to waypoint 2 of 3, lap 3",
        "mission m1 completed (3 waypoints)",
        "mission m1 failed at waypoint 2 of 3, lap 1: goal_tolerance_not_met",
        "",
    ]


def test_waypoints_are_drawn_numbered_in_order_with_the_current_one_filled(out):
    texts = [c for c in out["drawn"] if c[0] == "text"]
    assert [(t, x, y) for _, t, x, y, _ in texts] == [("1", 100, 100.5), ("2", 110, 100.5), ("3", 110, 90.5)]
    # the number of the current waypoint is white on a filled disc, the others coloured on white
    assert [f for *_, f in texts] == ["#6A3D9A", "#fff", "#6A3D9A"]
    arcs = [c for c in out["drawn"] if c[0] == "arc"]
    assert [r for *_, r in arcs] == [8, 10, 8]
