"""A mission set on the page: three waypoints clicked on the map in mission mode, sent as one command, driven
by the demo robot in order; the page shows the waypoint it is on, and the events (live and stored) come in
order."""

from __future__ import annotations

import json
import math
import urllib.error
import urllib.request

from .conftest import ARTIFACTS
from .test_dashboard import js, map_point, robot_state, select_robot, set_mode, wait_until

ROBOT = "robot2"
KINDS = ("mission_started", "waypoint_reached", "mission_lap", "mission_completed", "mission_cancelled",
         "mission_failed")

#: a gentle arc of three free waypoints ahead of the robot: legs of ``leg`` m, each turning 45 degrees, every
#: waypoint with ``clear`` m of known free map around it, 0.5 m from every obstacle and 1 m from every other
#: robot (each is an obstacle in this one's lidar: a waypoint where one stands cannot be planned)
FORWARD_ARC = """([rid, leg, clear, others]) => {
    const app = window.__abhsmc.app, g = window.__abhsmc.map.grid;
    const r = app.robots.get(rid), s = r.lastSample;
    const free = (x, y) => {
        const n = Math.ceil(clear / g.resolution);
        const cx = Math.floor((x - g.x0) / g.resolution), cy = Math.floor((y - g.y0) / g.resolution);
        for (let j = -n; j <= n; j++) for (let i = -n; i <= n; i++) {
            const u = cx + i, v = cy + j;
            if (u < 0 || v < 0 || u >= g.width || v >= g.height) return false;
            const c = g.data[v * g.width + u];
            if (c < 0 || c >= 50) return false;
        }
        return (r.obstacles || []).every(o => Math.hypot(o.x_m - x, o.y_m - y) >
            (o.radius_m || Math.hypot(o.width_m || 0, o.height_m || 0) / 2) + 0.5)
            && others.every(([ox, oy]) => Math.hypot(ox - x, oy - y) > 1.0);
    };
    for (let k = 0; k < 16; k++) {
        const a0 = (s.theta_rad || 0) + (k % 2 ? 1 : -1) * Math.ceil(k / 2) * Math.PI / 8;
        for (const turn of [1, -1]) {
            const pts = [];
            let x = s.x_m, y = s.y_m;
            for (let i = 0; i < 3; i++) {
                const a = a0 + turn * i * Math.PI / 4;
                x += leg * Math.cos(a); y += leg * Math.sin(a);
                if (!free(x, y)) break;
                pts.push([x, y]);
            }
            if (pts.length === 3) return pts;
        }
    }
    return null;
}"""


def _cancel(demo, rid: str) -> None:
    """Cancel ``rid``'s goal (its automatic one too); a robot with nothing to cancel may refuse (409)."""
    req = urllib.request.Request(f"{demo.url}api/robots/{rid}/cancel", data=b"", method="POST",
                                 headers={"Authorization": f"Bearer {demo.control_token}"})
    try:
        with urllib.request.urlopen(req, timeout=15):
            pass
    except urllib.error.HTTPError as exc:
        if exc.code != 409:
            raise


def _at_rest(demo, rid: str) -> list[float] | None:
    """``[x_m, y_m]`` of ``rid`` once its newest telemetry shows it idle and standing, else None."""
    with urllib.request.urlopen(f"{demo.url}api/robots/{rid}", timeout=10) as resp:
        tel = json.loads(resp.read()).get("telemetry") or {}
    if tel.get("nav_state") == "idle" and tel.get("v_mps") is not None and abs(tel["v_mps"]) < 0.01:
        return [tel["x_m"], tel["y_m"]]
    return None


def _stored_events(demo) -> list[dict]:
    with urllib.request.urlopen(f"{demo.url}api/robots/{ROBOT}/events?last_s=600&limit=2000", timeout=10) as resp:
        return json.loads(resp.read())["events"]


def test_a_mission_of_three_waypoints_set_on_the_map_is_completed_in_order(dashboard, demo):
    page, watch = dashboard
    select_robot(page, ROBOT)
    wait_until(page, lambda: js(page, "() => !!window.__abhsmc.map.grid") and robot_state(page, ROBOT)["last"],
               30, "robot2's map and pose")
    # the other robot stays where it is (it must not drive into the arc), and this one starts from rest
    _cancel(demo, "robot1")
    other = wait_until(page, lambda: _at_rest(demo, "robot1"), 30, "robot1 at rest")
    page.click("#cancel-btn")
    wait_until(page, lambda: (s := robot_state(page, ROBOT))["status"]["nav_state"] == "idle"
               and abs(s["last"]["v_mps"]) < 0.01, 30, "robot2 at rest")
    wps = js(page, FORWARD_ARC, [ROBOT, 0.8, 0.45, [other]])
    assert wps, "three free waypoints ahead of the robot"
    set_mode(page, "mission")
    assert js(page, "() => document.getElementById('mission-box').open")
    for x, y in wps:
        page.mouse.click(*map_point(page, x, y))
    rows = js(page, """() => [...document.querySelectorAll('#mission-rows tr')].map(tr =>
        [...tr.querySelectorAll('input')].map(i => i.value))""")
    assert len(rows) == 3
    scale = js(page, "() => window.__abhsmc.map.view.s")  # px per metre: a click lands within a pixel
    for (x, y), (tx, ty, th, wait) in zip(wps, rows, strict=True):
        assert abs(float(tx) - x) <= 1.5 / scale + 0.005 and abs(float(ty) - y) <= 1.5 / scale + 0.005
        assert th == "" and wait == ""  # a click without a drag: any heading, no wait
    drawn = js(page, "() => window.__abhsmc.map.layers.waypoints")
    assert len(drawn) == 3 and js(page, "() => window.__abhsmc.map.layers.waypointIndex") is None  # the draft
    page.fill("#mission-rows tr:nth-child(1) input.wp-wait", "0.5")
    set_mode(page, "goal")
    page.click("#mission-send")
    wait_until(page, lambda: "mission of 3 waypoints: accepted" in page.inner_text("#mission-feedback"), 15,
               "the mission accepted")

    seen_index: set[int] = set()

    def completed():
        m = (robot_state(page, ROBOT)["status"] or {}).get("mission") or {}
        if m.get("phase") in ("driving", "waiting"):
            if m["index"] == 1 and 1 not in seen_index:
                page.locator(".map-panel").screenshot(path=str(ARTIFACTS / "mission.png"))
            seen_index.add(m["index"])
            # the map draws the robot's mission, the current waypoint highlighted
            assert js(page, "() => window.__abhsmc.map.layers.waypoints.length") == 3
        if m.get("phase") in ("failed", "cancelled"):
            raise AssertionError(f"the mission ended {m.get('phase')}: {m.get('reason')}")
        return m if m.get("phase") == "completed" else None

    mission = wait_until(page, completed, 120, "the mission completed", poll_s=0.2)
    assert mission["count"] == 3 and mission["index"] == 2 and not mission["loop"]
    assert seen_index >= {1, 2} or len(seen_index) >= 2, seen_index
    assert "completed" in page.inner_text("#mission-state")
    pose = robot_state(page, ROBOT)["last"]
    assert math.hypot(pose["x_m"] - wps[2][0], pose["y_m"] - wps[2][1]) < 0.15

    def in_order(events):
        ours = [e for e in events if e["kind"] in KINDS and (e.get("detail") or {}).get("mission_id")
                == mission["mission_id"]]
        return [(e["kind"], (e.get("detail") or {}).get("index")) for e in ours]

    want = [("mission_started", None), ("waypoint_reached", 0), ("waypoint_reached", 1), ("waypoint_reached", 2),
            ("mission_completed", 2)]
    # live, on the page (newest last in the store) and in its events list
    assert wait_until(page, lambda: in_order(robot_state(page, ROBOT)["events"]) == want or None, 10,
                      "the mission's events on the page")
    listed = page.inner_text("#events")
    assert f"mission {mission['mission_id']} completed" in listed and "waypoint 3 reached" in listed
    # stored in the history, in the same order
    assert wait_until(page, lambda: in_order(_stored_events(demo)) == want or None, 15, "the stored events")
    assert watch.page_errors == []
