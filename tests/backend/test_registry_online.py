"""``RobotRegistry.online_source``, the ingest routes' cheap question, answers what ``info`` says."""

from __future__ import annotations

import time

from backend.core.hub import Hub
from backend.core.registry import RobotRegistry
from backend.core.settings import Settings


def test_online_source_agrees_with_info():
    registry = RobotRegistry(Hub(Settings(zenoh_enabled=False)), online_timeout_s=5.0)
    now = time.time()
    registry.seen("fresh", "zenoh", now=now)
    registry.seen("stale", "ros2", now=now - 60.0)
    registry.seen("moved", "zenoh", now=now)
    registry.seen("moved", "http", now=now)  # last heard over HTTP
    assert registry.online_source("fresh") == "zenoh"
    assert registry.online_source("stale") is None
    assert registry.online_source("moved") == "http"
    assert registry.online_source("never") is None
    for robot_id in ("fresh", "stale", "moved"):
        info = registry.info(robot_id)
        assert registry.online_source(robot_id) == (info["source"] if info["online"] else None)
