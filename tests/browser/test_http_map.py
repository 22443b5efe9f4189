"""A robot that posts over HTTP and serves no map: the page frames its whole trail (here 12..20 m, outside the
frame a map-less view used to show), says it has no map and offers to attach one; once the robot PUTs its map
the page draws it, and a ROS map (.yaml + .pgm) attached from the page replaces it."""

from __future__ import annotations

import httpx

from protocol.messages import OccupancyGrid, Pose2D

from .test_http_robot import esp_page  # noqa: F401  (the page with the demo's control token)

RID = "esp-map1"


def test_an_http_robots_trail_is_framed_and_its_posted_map_is_drawn(demo, esp_page):  # noqa: F811
    page = esp_page
    ingest = {"Authorization": f"Bearer {demo.ingest_token}"}
    with httpx.Client(base_url=demo.url, timeout=15.0) as esp:
        r = esp.post(f"/api/robots/{RID}/telemetry", content='{"t": 0.0, "x": 12.0, "y": 3.0}', headers=ingest)
        assert r.status_code == 200, r.text
        page.wait_for_selector(f"#robot-select option[value='{RID}']", state="attached", timeout=10_000)
        page.select_option("#robot-select", RID)
        samples = [{"t": 0.1 * i, "x": 12.0 + 0.2 * i, "y": 3.0 + 0.05 * i} for i in range(1, 41)]  # to (20, 5)
        r = esp.post(f"/api/robots/{RID}/telemetry", json=samples, headers=ingest)
        assert r.status_code == 200, r.text
        # the view's bounds hold the whole trail (x 12..20 m, y 3..5 m)
        page.wait_for_function(
            """() => { const m = window.__abhsmc.map, v = m.view, r = m.layers.ring;
                       return r && r.last('x_m') === 20 && v.x0 <= 12 && v.x0 + v.wM >= 20 &&
                              v.y1 - v.hM <= 3 && v.y1 >= 5; }""", timeout=10_000)
        assert "this robot has no map" in page.evaluate("window.__abhsmc.map.noMapText")
        assert page.is_visible("#map-attach")
        # "fit" keeps the trail in view; "follow" centres the robot at its last pose (20, 5)
        page.click("#zoom-fit")
        v = page.evaluate("window.__abhsmc.map.view")
        assert v["x0"] <= 12 and v["x0"] + v["wM"] >= 20
        page.click("#follow-btn")
        page.wait_for_function("""() => { const v = window.__abhsmc.map.view;
            return Math.abs(v.x0 + v.wM / 2 - 20) < 0.05 && Math.abs(v.y1 - v.hM / 2 - 5) < 0.05; }""",
                               timeout=10_000)
        page.click("#follow-btn")

        # the robot posts its map: 10..22 m x 0..8 m at 0.1 m, free but for a wall at x 15..15.5 m
        cells = [[100 if 50 <= c < 55 else 0 for c in range(120)] for _ in range(80)]
        grid = OccupancyGrid.from_cells(cells, 0.1, Pose2D(x=10.0, y=0.0))
        r = esp.put(f"/api/robots/{RID}/map", content=grid.to_json(), headers=ingest)
        assert r.status_code == 200, r.text
        page.wait_for_function("() => { const m = window.__abhsmc.map; return m.grid && m.grid.x0 === 10 && "
                               "m.grid.width === 120 && m.gridDraws >= 1; }", timeout=10_000)
        page.click("#zoom-fit")
        # drawn: the wall is dark on the base canvas, the free floor far from it light
        shade = page.evaluate("""() => { const m = window.__abhsmc.map, c = document.getElementById('map-base');
            const ctx = c.getContext('2d'), k = c.width / m.cssW;
            const at = (x, y) => { const [px, py] = m.worldToCanvas(x, y);
                                   return Array.from(ctx.getImageData(Math.round(px * k), Math.round(py * k), 1, 1).data); };
            return { wall: at(15.25, 4.0), floor: at(20.5, 7.0) }; }""")
        assert sum(shade["wall"][:3]) < 3 * 100, shade
        assert sum(shade["floor"][:3]) > 3 * 200, shade

        # the page attaches a ROS map (.yaml + .pgm): 4 x 3 cells of 0.5 m from (11, 1)
        page.click("#map-attach summary")
        pgm = b"P5\n4 3\n255\n" + bytes([254, 254, 0, 254] * 3)
        page.set_input_files("#map-attach-files", files=[
            {"name": "room.yaml", "mimeType": "text/yaml",
             "buffer": b"image: room.pgm\nresolution: 0.5\norigin: [11.0, 1.0, 0.0]\n"},
            {"name": "room.pgm", "mimeType": "image/x-portable-graymap", "buffer": pgm}])
        page.click("#map-attach-form button[type=submit]")
        page.wait_for_function("() => { const g = window.__abhsmc.map.grid; return g && g.x0 === 11 && "
                               "g.width === 4 && g.height === 3; }", timeout=10_000)
        # the map reaches the page over the websocket, possibly before the attach request's own answer
        page.wait_for_function("() => document.getElementById('map-attach-feedback').textContent"
                               ".includes('map attached')", timeout=10_000)
        assert "map attached: 4×3 cells of 0.5 m" in page.inner_text("#map-attach-feedback")
        got = esp.get(f"/api/robots/{RID}/map").json()
        assert got["data"] == [0, 0, 100, 0] * 3 and got["info"]["resolution"] == 0.5
