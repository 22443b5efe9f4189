"""frontend/js/state.js and the gain editor's reading of a GainSpec (gains.js) under Node (no browser):
the store applies the service's messages as docs/service.md defines them and tells the views what
changed."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

NODE = shutil.which("node")

SCRIPT = r"""
const dir = process.argv[1];
const { Store, eventKey } = await import(`${dir}/state.js`);
const { specInfo, rangeText } = await import(`${dir}/gains.js`);
const out = {};
const changes = [];
const born = [];
const store = new Store({ onNewRobot: (id) => born.push(id) });
store.subscribe((c) => changes.push(c.robot ? `${c.kind}:${c.robot.id}` : c.kind));

// telemetry: in order, a duplicate dropped, the errors derived, a clock that goes back is a new run
const tel = (t, extra = {}) => ({ type: "telemetry", robot_id: "r1", sample: { t_robot_s: t, v_mps: 0.5, v_r_mps: 0.25, ...extra } });
store.apply({ type: "hello", robots: [{ robot_id: "r0", online: true }], server_time_s: Date.now() / 1000 + 5 }, 0);
for (const t of [1, 2, 3, 2.5]) store.apply(tel(t), 10 * t);
const r1 = store.robots.get("r1");
out.ring = [r1.ring.length, r1.ring.last("t_robot_s"), r1.ring.last("e_v_mps")];
let restarted = null;
store.subscribe((c) => { if (c.kind === "telemetry") restarted = c.restarted; });
store.apply(tel(0.5), 100);
out.restart = [r1.ring.length, restarted, r1.lastReceipt];
out.born = born;
out.offset = Math.round(store.serverOffsetS);

// events: the same event in a status and as an event message is one; the next run repeats it
const ev = { kind: "goal", t_s: 4, detail: { x_m: 1, y_m: 2 } };
store.apply({ type: "status", robot_id: "r1", status: { nav_state: "tracking", events: [ev] } }, 0);
store.apply({ type: "event", robot_id: "r1", event: ev }, 0);
out.events_once = r1.events.length;
store.apply({ type: "event", robot_id: "r1", event: { kind: "goal", t_s: 9, detail: {} } }, 0);
store.apply({ type: "event", robot_id: "r1", event: ev }, 0); // known in this run: skipped
store.apply({ type: "event", robot_id: "r1", event: { kind: "run_started", t_s: 0.5, detail: {} } }, 0); // t went back: a new run
store.apply({ type: "event", robot_id: "r1", event: ev }, 0); // the new run's own
out.events_new_run = r1.events.map((e) => e.t_s);
out.state_log = r1.stateLog;

// stored events: an earlier run's are all kept, the newest run's already live ones are not repeated
const r2 = store.robot("r2");
store.applyEvents(r2, [{ kind: "fault", t_s: 2, detail: { reason: "x" } }]);
store.applyStoredEvents(r2, [
  { kind: "fault", t_s: 2, detail: { reason: "x" } }, { kind: "cancel", t_s: 3 },  // earlier run
  { kind: "fault", t_s: 1, detail: { reason: "x" } }, { kind: "fault", t_s: 2, detail: { reason: "x" } }, // newest run
]);
out.stored = r2.events.map((e) => `${e.kind}@${e.t_s}`);
out.stored_keys = r2.eventKeys.has(eventKey({ kind: "fault", t_s: 1, detail: { reason: "x" } }));

// a snapshot of a robot last seen 60 s ago is 60 s old on arrival
store.apply({ type: "snapshot", robot_id: "gone", robot: { robot_id: "gone", last_seen_s: Date.now() / 1000 + store.serverOffsetS - 60 },
              telemetry: [{ t_robot_s: 1 }, { t_robot_s: 2 }], gains: { controller_id: "bhsmc", values: { k2: 25 } } }, 100000);
const gone = store.robots.get("gone");
out.snapshot = [gone.ring.length, Math.round((100000 - gone.lastReceipt) / 1000)];

// the gains carry the spec fetched for the same controller only
store.applySpecs(gone, "abhsmc", { k2: { name: "k2", type: "number", default: 25 } });
out.specs_other = store.gainsWithSpecs(gone, gone.gains).specs === undefined;
store.applySpecs(gone, "bhsmc", { k2: { name: "k2", type: "number", default: 25 } });
out.specs_same = Object.keys(store.gainsWithSpecs(gone, gone.gains).specs);

// selection and the robots on the selected one's map
store.select("r1");
out.others_without_map = store.otherRobots().length;
out.changes = changes;

// a GainSpec as the editor reads it
const spec = (s) => { const i = specInfo(s); return { ...i, range: rangeText(i) }; };
out.gain = [
  spec({ name: "c1", type: "number", unit: "1/s", description: "slope", default: 50, minimum: 0, maximum: 76.84,
         exclusive_minimum: true, exclusive_maximum: false, paper: 50, symbol: "c₁" }),
  spec({ name: "n", type: "integer", default: 30, minimum: 1, maximum: 64 }),
  spec({ name: "s", type: "number", default: 1, minimum: null, maximum: 1.466, exclusive_maximum: true }),
  spec({ name: "m", type: "string", default: "auto", choices: ["auto", "paper"], paper: null, symbol: null, unit: null }),
  spec(undefined),
];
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


def test_telemetry_in_order_without_duplicates_and_a_restart_is_a_new_run(out):
    assert out["ring"] == [3, 3, 0.25]  # t = 2.5 after 3 is dropped; e_v = v - v_r
    assert out["restart"] == [1, True, 100]
    assert out["born"] == ["r1"], "a robot first heard of live is subscribed; one from the hello is not"
    assert out["offset"] == 5


def test_an_event_is_applied_once_per_run(out):
    assert out["events_once"] == 1
    assert out["events_new_run"] == [4, 9, 0.5, 4]
    assert out["state_log"] == ["tracking"]


def test_stored_events_go_before_the_live_ones_without_repeats(out):
    assert out["stored"] == ["fault@2", "cancel@3", "fault@1", "fault@2"]
    assert out["stored_keys"], "a later live copy of a stored event of the newest run is skipped"


def test_a_snapshot_is_as_old_as_the_robots_last_message(out):
    assert out["snapshot"] == [2, 60]


def test_gains_take_the_spec_of_their_own_controller_only(out):
    assert out["specs_other"] is True
    assert out["specs_same"] == ["k2"]


def test_views_hear_each_change(out):
    ch = out["changes"]
    assert ch[:3] == ["robots", "info:r0", "infos"]
    assert ch.count("telemetry:r1") == 4  # 1, 2, 3 and the restart at 0.5 (not the duplicate)
    assert ch[-1] == "selected:r1"
    assert out["others_without_map"] == 0
    assert "specs:gone" in ch and "snapshot:gone" in ch and "events:r2" in ch


def test_a_gain_spec_reads_as_the_editor_shows_it(out):
    c1, n, s, m, none = out["gain"]
    assert c1 == {"fromRobot": True, "symbol": "c₁", "unit": "1/s", "description": "slope", "default": 50,
                  "paper": 50, "min": 0, "min_inclusive": False, "max": 76.84, "max_inclusive": True,
                  "range": "(0, 76.84]"}
    assert n["integer"] is True and n["range"] == "[1, 64]"
    assert s["range"] == "< 1.466" and "min" not in s
    assert m["options"] == ["auto", "paper"] and "paper" not in m and "symbol" not in m and "unit" not in m
    assert none == {"fromRobot": False, "range": ""}
