"""Batched validation of zenoh telemetry: one bad sample never takes its neighbours down, and payloads
cannot spill into each other when joined for batch validation."""

from __future__ import annotations

import pytest

from backend.core.components import Components
from backend.core.ingest import single_flat_object as _single_flat_object
from backend.core.settings import Settings
from backend.core.storage import SqliteStorage


@pytest.fixture
def service(tmp_path):
    st = SqliteStorage(tmp_path / "b.sqlite3")
    parts = Components.build(Settings(data_dir=tmp_path, zenoh_enabled=False), st)
    parts.writer.start()
    yield parts
    parts.writer.stop()
    st.close()


def test_batch_with_an_invalid_sample(service):
    items = [("robots/a/telemetry", b'{"t_robot_s": 1.0, "seq": 1}'),
             ("robots/b/telemetry", b'{"t_robot_s": 2.0, "seq": 2, "v_mps": NaN}'),
             ("robots/a/telemetry", b'{"t_robot_s": 3.0, "seq": 3}'),
             ("robots/a/status", b'{"nav_state": "idle"}'),
             ("robots/bad id/telemetry", b'{"t_robot_s": 4.0}'),
             ("elsewhere/a/telemetry", b'{"t_robot_s": 5.0}')]
    service.ingest.handle_batch(items)
    assert service.writer.flush()
    assert [r[1] for r in service.storage.telemetry("a", None, None, ["seq"])] == [1, 3]
    assert service.storage.count_telemetry("b") == 0 and service.storage.count_telemetry() == 2
    assert service.ingest.invalid_messages == 1
    assert service.latest.get("a", "status").nav_state == "idle"


def test_payloads_cannot_spill_into_neighbours(service):
    # joined naively these three would parse as three valid objects: {1},{2},{1,"z":"},{"}
    items = [("robots/a/telemetry", b'{"t_robot_s": 1.0},{"t_robot_s": 2.0}'),
             ("robots/b/telemetry", b'{"t_robot_s": 1.0, "z": "}'),
             ("robots/c/telemetry", b'{"}')]
    assert not _single_flat_object(items[0][1])  # two objects in one payload: never joined
    service.ingest.handle_batch(items)
    assert service.writer.flush()
    assert service.storage.count_telemetry() == 0
    assert service.ingest.invalid_messages == 3
    assert _single_flat_object(b' {"t_robot_s": 1.0, "nav_state": "idle"} ')
    # the two brace-in-string payloads alone: joined they merge into ONE element -> count check refuses it
    service.ingest.handle_batch(items[1:])
    assert service.writer.flush()
    assert service.storage.count_telemetry() == 0 and service.ingest.invalid_messages == 5


def test_strings_and_numbers_are_stored_as_validated(service):
    service.ingest.handle_batch([("robots/a/telemetry", b'{"t_robot_s": 1, "seq": 7, "x_m": 2, "nav_state": "following",'
                                                 b' "controller_id": "bhsmc"}')] * 2)
    assert service.writer.flush()
    rows = service.storage.telemetry("a", None, None, ["t_robot_s", "seq", "x_m", "nav_state", "controller_id"])
    assert rows[0][1:] == (1.0, 7, 2.0, "following", "bhsmc")
    assert isinstance(rows[0][1], float) and isinstance(rows[0][2], int)
