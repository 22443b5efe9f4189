"""Fixtures of the backend tests: a live service per module and synthetic robots on it (the servers and
clients themselves are in service_support.py)."""

from __future__ import annotations

import pytest
from service_support import FakeRobot, LiveServer, connect_robot

from protocol.messages import OccupancyGrid


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    s = LiveServer(tmp_path_factory.mktemp("svc"))
    yield s
    s.stop()


@pytest.fixture
def robot_factory(live):
    made: list[FakeRobot] = []

    def make(robot_id: str, grid: OccupancyGrid | None = None) -> FakeRobot:
        r = connect_robot(live, robot_id, grid)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()
