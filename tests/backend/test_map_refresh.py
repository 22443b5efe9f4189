"""A map built while driving, through the whole service: the robot announces a new revision in its status,
the service fetches the map again (at most once a second per robot), drops the cached encodings of the
old one and sends the new one to the subscribed pages (real zenoh peers, uvicorn, SQLite, websockets)."""

from __future__ import annotations

import base64
import json
import math
import threading
import time
import zlib

import numpy as np
from service_support import FakeRobot
from support import wait_for
from test_service_ws import _recv_until
from websockets.sync.client import connect

from backend.core.maps import REFRESH_CPU_FACTOR, REFRESH_S
from protocol.messages import OccupancyGrid, Pose2D, Status


def built_grid(revision: int, n_occupied: int) -> OccupancyGrid:
    """A 20 x 30 map of unknown cells with ``n_occupied`` occupied cells on its first row, the rest of that
    row free."""
    cells = np.full((20, 30), -1, dtype=np.int8)
    cells[0, :] = 0
    cells[0, :n_occupied] = 100
    return OccupancyGrid.from_cells(cells, 0.1, Pose2D(x=-1.0, y=-1.0), revision=revision, stamp_s=float(revision))


def _occupied(map_json: dict) -> int:
    raw = zlib.decompress(base64.b64decode(map_json["data_zlib_b64"]))
    return int((np.frombuffer(raw, dtype=np.int8) >= 65).sum())


class CountingFetches:
    """Wraps the gateway's map query to count the fetches the service makes (and their times); with
    ``burn_cpu_s`` each fetch also costs that much thread CPU time (a map that is expensive to handle)."""

    def __init__(self, gateway, burn_cpu_s: float = 0.0):
        self.inner = gateway.get_map
        self.burn_cpu_s = burn_cpu_s
        self.times: list[float] = []
        self.lock = threading.Lock()

    def __call__(self, robot_id: str):
        with self.lock:
            self.times.append(time.monotonic())
        t0 = time.thread_time()
        while time.thread_time() - t0 < self.burn_cpu_s:
            pass
        return self.inner(robot_id)


def _announce(robot: FakeRobot, revision: int | None, seq: int | None = None) -> None:
    robot.put("status", Status(nav_state="following", controller_id="abhsmc", kind="sim", map_revision=revision,
                               seq=seq))


def _may_fetch(maps, robot_id: str) -> bool:
    """True once the service would start a fetch of the robot's map now (none in flight, the interval since
    the last one over)."""
    with maps._lock:
        return robot_id not in maps._fetching and time.monotonic() >= maps._not_before.get(robot_id, -math.inf)


def test_a_new_revision_is_fetched_cached_anew_and_streamed(live, robot_factory, monkeypatch):
    robot = robot_factory("builder1", built_grid(0, 2))
    wait_for(lambda: live.parts.latest.get("builder1", "map") is not None, 10, "the first map")
    with connect(live.ws_url, open_timeout=5) as ws:
        json.loads(ws.recv(timeout=5))  # hello
        ws.send(json.dumps({"type": "subscribe", "robots": ["builder1"], "map_encoding": "zlib_b64"}))
        snap = _recv_until(ws, lambda m: m["type"] == "snapshot")[-1]
        assert snap["map"]["revision"] == 0 and _occupied(snap["map"]) == 2
        before = live.http.get("/api/robots/builder1/map").json()  # the cached list form of revision 0
        assert before["revision"] == 0 and sum(v >= 65 for v in before["data"]) == 2
        wait_for(lambda: _may_fetch(live.parts.maps, "builder1"), 10, "the end of the refresh interval")
        robot.grid = built_grid(1, 5)
        _announce(robot, 1)
        got = _recv_until(ws, lambda m: m["type"] == "map")[-1]
        assert got["robot_id"] == "builder1" and got["encoding"] == "zlib_b64"
        assert got["map"]["revision"] == 1 and _occupied(got["map"]) == 5
        # REST serves the new map, not the cached form of the old one
        after = live.http.get("/api/robots/builder1/map").json()
        assert after["revision"] == 1 and sum(v >= 65 for v in after["data"]) == 5
        # the same revision announced again fetches nothing
        fetches = CountingFetches(live.parts.maps.gateway)
        monkeypatch.setattr(live.parts.maps.gateway, "get_map", fetches)
        wait_for(lambda: _may_fetch(live.parts.maps, "builder1"), 10, "the end of the refresh interval")
        for seq in range(1, 6):
            _announce(robot, 1, seq)

        def handled() -> bool:  # the service took the fifth status in, and no fetch is in flight
            status = live.parts.latest.get("builder1", "status")
            return status is not None and status.seq == 5 and _may_fetch(live.parts.maps, "builder1")

        wait_for(handled, 10, "the five statuses to be handled")
        assert fetches.times == []
        # a restarted robot counts its revisions anew: another revision, so it is fetched
        robot.grid = built_grid(0, 1)
        _announce(robot, 0)
        got = _recv_until(ws, lambda m: m["type"] == "map")[-1]
        assert got["map"]["revision"] == 0 and _occupied(got["map"]) == 1
        assert len(fetches.times) == 1
    # the database holds the newest map (once the writer committed it)
    def stored_is_newest():
        g = OccupancyGrid.model_validate_json(live.parts.storage.get_latest("builder1", "map")[1])
        return g.revision == 0 and int((g.cells() >= 65).sum()) == 1

    wait_for(stored_is_newest, 10, "the newest map stored")


def test_a_robot_announcing_revisions_fast_is_fetched_at_most_once_a_second(live, robot_factory, monkeypatch):
    robot = robot_factory("builder2", built_grid(0, 1))
    wait_for(lambda: live.parts.latest.get("builder2", "map") is not None, 10, "the first map")
    fetches = CountingFetches(live.parts.maps.gateway)
    monkeypatch.setattr(live.parts.maps.gateway, "get_map", fetches)
    with connect(live.ws_url, open_timeout=5) as ws:
        json.loads(ws.recv(timeout=5))
        ws.send(json.dumps({"type": "subscribe", "robots": ["builder2"], "map_encoding": "zlib_b64"}))
        _recv_until(ws, lambda m: m["type"] == "snapshot")
        t0 = time.monotonic()
        revision = 0
        while time.monotonic() - t0 < 3.0:  # a new revision announced 20 times a second
            revision += 1
            robot.grid = built_grid(revision, min(revision, 30))
            _announce(robot, revision)
            time.sleep(0.05)
        maps = [m for m in _recv_all(ws, 1.5) if m["type"] == "map"]
        # then the 1 Hz heartbeat of the robot announces the newest revision again: the page gets it (at
        # once if the last fetch of the burst already got it; an announcement inside the second after a
        # fetch that started late waits for the next heartbeat, as on a real robot)
        last = maps[-1] if maps and maps[-1]["map"]["revision"] == revision else None
        for _ in range(5):
            if last is not None:
                break
            _announce(robot, revision)
            try:
                last = _recv_until(ws, lambda m: m["type"] == "map" and m["map"]["revision"] == revision, 1.2)[-1]
            except AssertionError:
                continue
        assert last is not None, "the newest revision reached the page within five heartbeats"
        assert _occupied(last["map"]) == min(revision, 30)
    assert revision >= 40
    # the rule holds between the requests; a fetch thread that starts late on a loaded machine shortens
    # the gap to the next one by its delay, hence the margin
    gaps = np.diff(fetches.times)
    assert len(fetches.times) >= 3 and (gaps >= REFRESH_S - 0.25).all(), gaps
    assert len(fetches.times) <= 3.0 / REFRESH_S + 2
    # the page received one map per fetch, each newer than the one before
    revs = [m["map"]["revision"] for m in maps]
    assert revs == sorted(set(revs)) and len(revs) <= len(fetches.times)


def test_a_map_that_is_costly_to_handle_is_refreshed_less_often(live, robot_factory, monkeypatch):
    """The next fetch waits REFRESH_CPU_FACTOR times the CPU time the last one cost the service."""
    robot = robot_factory("builder3", built_grid(0, 1))
    wait_for(lambda: live.parts.latest.get("builder3", "map") is not None, 10, "the first map")
    burn_s = 0.1
    fetches = CountingFetches(live.parts.maps.gateway, burn_cpu_s=burn_s)
    monkeypatch.setattr(live.parts.maps.gateway, "get_map", fetches)
    wait_for(lambda: _may_fetch(live.parts.maps, "builder3"), 10, "the end of the refresh interval")
    t0 = time.monotonic()
    revision = 0
    while time.monotonic() - t0 < 6.0:
        revision += 1
        robot.grid = built_grid(revision, min(revision, 30))
        _announce(robot, revision)
        time.sleep(0.05)
    wanted_gap_s = REFRESH_CPU_FACTOR * burn_s
    assert wanted_gap_s > 1.5 * REFRESH_S  # the CPU rule, not the 1 s limit, decides here
    gaps = np.diff(fetches.times)
    assert len(fetches.times) >= 2 and (gaps >= wanted_gap_s - 0.25).all(), gaps
    assert len(fetches.times) <= 6.0 / wanted_gap_s + 1




def _recv_all(ws, duration_s: float) -> list[dict]:
    got = []
    deadline = time.time() + duration_s
    while time.time() < deadline:
        try:
            got.append(json.loads(ws.recv(timeout=max(0.01, deadline - time.time()))))
        except TimeoutError:
            break
    return got


def test_a_robot_publishing_maps_fast_is_stored_once_a_second_and_its_last_map_is_kept(live, robot_factory,
                                                                                     monkeypatch):
    robot = robot_factory("publisher1", built_grid(0, 1))
    wait_for(lambda: live.parts.latest.get("publisher1", "map") is not None, 10, "the first map")
    maps = live.parts.maps
    stored: list[tuple[float, int]] = []
    inner = maps.store

    def counting_store(robot_id, grid, source, now):
        if robot_id == "publisher1":
            stored.append((time.monotonic(), grid.revision))
        inner(robot_id, grid, source, now)

    monkeypatch.setattr(maps, "store", counting_store)
    t0 = time.monotonic()
    for revision in range(1, 61):  # 60 maps in about 1.2 s, each put on robots/<id>/map
        robot.put("map", built_grid(revision, min(revision, 30)))
        time.sleep(0.02)
    wait_for(lambda: stored and stored[-1][1] == 60, 5, "the last published map stored")
    # 60 maps offered; at most one store per REFRESH_S (+ the first and the flush of the last); the
    # count, not the gaps, is asserted: a loaded machine delays a store's start, not the rule
    assert len(stored) <= (time.monotonic() - t0) / REFRESH_S + 2, stored
    held = live.parts.latest.get("publisher1", "map")
    assert held.revision == 60 and _occupied(json.loads(held.to_json())) == 30
