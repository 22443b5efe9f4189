"""What HTTP and Firebase robots declared, and the map one posted, outlive a restart of a real ``abhsmc
serve`` on the same data directory: before the robots post again, the restarted service answers the same
capabilities (REST and the websocket snapshot the page reads), serves the same map cells, and queues the
page's goal for them instead of refusing it."""

from __future__ import annotations

import json

import httpx
import numpy as np
from support import free_port, terminate
from test_durability import TOKEN, _start
from websockets.sync.client import connect

from protocol.messages import OccupancyGrid, Pose2D

ING = {"Authorization": f"Bearer {TOKEN}"}
CTL = {"Authorization": "Bearer control"}  # the control token test_durability's server runs with


def _cells() -> np.ndarray:
    rng = np.random.default_rng(11)
    return rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(7, 10))


def _seen(port: int) -> dict:
    """What the service says of each robot: capabilities (REST), the map's cells, and the snapshot the page
    gets over the websocket (its robot's capabilities and whether it carries the map)."""
    out = {}
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as c:
        for rid in ("esp1", "fb1", "plain1"):
            caps = c.get(f"/api/robots/{rid}/capabilities").json()
            r = c.get(f"/api/robots/{rid}/map")
            cells = OccupancyGrid.model_validate_json(r.text).cells().tolist() if r.status_code == 200 else None
            out[rid] = {"can": caps["can"], "declared": caps["declared"], "cells": cells}
    with connect(f"ws://127.0.0.1:{port}/ws", open_timeout=10) as ws:
        assert json.loads(ws.recv(10))["type"] == "hello"
        ws.send(json.dumps({"type": "subscribe", "robots": ["esp1", "fb1", "plain1"]}))
        snaps = {}
        while len(snaps) < 3:
            m = json.loads(ws.recv(10))
            if m["type"] == "snapshot":
                snaps[m["robot_id"]] = m
    for rid, snap in snaps.items():
        out[rid]["snapshot_can"] = snap["robot"]["capabilities"]["can"]
        out[rid]["snapshot_map"] = snap["map"] is not None
    return out


def test_declared_capabilities_and_the_posted_map_survive_a_restart(tmp_path):
    cells = _cells()
    grid = OccupancyGrid.from_cells(cells, 0.1, Pose2D(x=-0.5, y=-0.35), compress=False)
    port = free_port()
    proc = _start(tmp_path, port)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as c:
            for rid in ("esp1", "plain1"):
                assert c.post(f"/api/robots/{rid}/telemetry", json={"t": 1.0, "x": 0.1}, headers=ING).status_code == 200
            r = c.put("/api/robots/esp1/capabilities", json={"accepts": ["goal", "cancel", "gains"]}, headers=ING)
            assert r.status_code == 200, r.text
            assert c.put("/api/robots/esp1/map", content=grid.to_json(), headers=ING).status_code == 200
            auth = {"auth": TOKEN}
            assert c.put("/robots/fb1/state.json", params=auth, content=b'{"t": 1.0, "v": 0.1}').status_code == 200
            assert c.put("/robots/fb1/capabilities.json", params=auth,
                         content=b'{"goal": true, "mission": true}').status_code == 200
        before = _seen(port)
    finally:
        terminate(proc)
    assert before["esp1"]["can"] == ["telemetry", "goal", "cancel", "gains", "map"]
    assert before["esp1"]["cells"] == cells.tolist()
    assert before["fb1"]["can"] == ["telemetry", "goal", "mission"] and before["fb1"]["cells"] is None
    assert before["plain1"] == {"can": ["telemetry"], "declared": False, "cells": None,
                                "snapshot_can": ["telemetry"], "snapshot_map": False}

    proc = _start(tmp_path, port)  # the same data directory; no robot posts again
    try:
        after = _seen(port)
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as c:
            r = c.post("/api/robots/esp1/goal", json={"x_m": 0.2, "y_m": 0.1}, headers=CTL)
            assert r.status_code == 200, r.text  # queued in its mailbox, not "has not said it accepts goals"
            queued = c.get("/api/robots/esp1/mailbox").json()["commands"]
            assert [q["kind"] for q in queued] == ["goal"]
            r = c.post("/api/robots/plain1/goal", json={"x_m": 0.2, "y_m": 0.1}, headers=CTL)
            assert r.status_code == 409 and "has not said it accepts goals" in r.json()["detail"], r.text
    finally:
        terminate(proc)
    assert after == before
    assert after["esp1"]["snapshot_can"] == after["esp1"]["can"] and after["esp1"]["snapshot_map"] is True
