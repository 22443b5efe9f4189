"""The demo's two robots share one world: on the page, over 10 s of their drive, their footprints never
overlap (each is an obstacle in the other's lidar and costmap, and they start and drive side by side)."""

from __future__ import annotations

import numpy as np

#: the footprint radius of the demo's robots (nav.config.NavigatorConfig.robot_radius_m) [m]
RADIUS_M = 0.22

_TRACK = """(args) => {
    const [rid, since] = args;
    const r = window.__abhsmc.app.robots.get(rid);
    if (!r) return null;
    const ring = r.ring, out = {t: [], x: [], y: []};
    for (let i = 0; i < ring.length; i++) {
        const t = ring.at('t_wall_s', i);
        if (t < since) continue;
        const xt = ring.at('x_true_m', i), yt = ring.at('y_true_m', i);
        out.t.push(t);
        out.x.push(Number.isFinite(xt) ? xt : ring.at('x_m', i));
        out.y.push(Number.isFinite(yt) ? yt : ring.at('y_m', i));
    }
    return out;
}"""


def test_the_two_demo_robots_never_overlap(dashboard, demo):
    page, _ = dashboard
    page.wait_for_function("window.__abhsmc.app.robots.size >= 2", timeout=30_000)
    # earlier tests may have left both robots at rest: send each somewhere, not to the same place
    goal1 = demo.drive("robot1")
    demo.drive("robot2", away_from=[goal1])
    since = page.evaluate("() => window.__abhsmc.app.robots.get('robot1').ring.last('t_wall_s')")
    page.wait_for_timeout(10_000)
    a = page.evaluate(_TRACK, ["robot1", since])
    b = page.evaluate(_TRACK, ["robot2", since])
    assert len(a["t"]) > 100 and len(b["t"]) > 100, "both robots streamed over the 10 s"
    ta, tb = np.asarray(a["t"]), np.asarray(b["t"])
    both = (ta >= tb[0]) & (ta <= tb[-1])
    # robot2's position at robot1's sample times (wall clock of the samples, 50 Hz: linear is exact enough)
    bx = np.interp(ta[both], tb, b["x"])
    by = np.interp(ta[both], tb, b["y"])
    d = np.hypot(np.asarray(a["x"])[both] - bx, np.asarray(a["y"])[both] - by)
    assert both.sum() > 100
    moved = max(np.ptp(a["x"]) + np.ptp(a["y"]), np.ptp(b["x"]) + np.ptp(b["y"]))
    assert moved > 0.5, "a robot drove during the 10 s (else this proves nothing)"
    assert d.min() > 2 * RADIUS_M, f"footprints overlapped: centres {d.min():.3f} m apart"
