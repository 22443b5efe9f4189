"""Plans kept each time they change: a real service (uvicorn, SQLite file) is offered plans as a robot
publishes them (again and again, mostly unchanged), and its MCAP export holds one ``/plan`` message per
change, at the change's receive time, with that change's poses; changes faster than
``ABHSMC_PLAN_STORE_HZ`` are stored at that rate, and the newest plan closes the recording."""

from __future__ import annotations

import pytest
from test_mcap_export import INGEST, T0, VIEWER, Service, _get, read_mcap, sample

from backend.core.changes import ChangeGate
from interop import ros2msg
from protocol.messages import Path, Pose2D

#: 1/16 s: exact in binary, so receive times T0 + k/16 are exact too (T0 = 1.8e9 has 2^-22 s steps)
STEP_S = 1.0 / 16.0


def plan(kind: str, shift: float, stamp_s: float) -> Path:
    return Path(kind=kind, stamp_s=stamp_s, poses=[Pose2D(x=shift, y=0.0), Pose2D(x=shift + 1.0, y=2.0, theta=0.5)])


def test_gate_stores_changes_only_and_at_most_at_its_rate():
    g = ChangeGate(4.0)
    assert g.offer("r", "plan/global", "A", 0.0)
    assert not g.offer("r", "plan/global", "A", 9.0)  # unchanged: never again
    assert g.offer("r", "plan/global", "B", 10.0)
    assert not g.offer("r", "plan/global", "C", 10.1)  # changed, but 0.1 s after the last stored one
    assert g.offer("r", "plan/global", "C", 10.25)  # the next message after 1/4 s: still C, stored now
    assert g.offer("r", "plan/local", "A", 10.26)  # each topic (and robot) on its own
    assert g.offer("q", "plan/global", "A", 10.26)
    assert (g.stored, g.unchanged, g.deferred) == (5, 1, 1)
    with pytest.raises(ValueError, match="rate_hz must be > 0"):
        ChangeGate(0.0)


def test_export_holds_each_plan_change_at_its_time(tmp_path):
    s = Service(tmp_path)
    try:
        samples = [sample(i) for i in range(200)]  # T0 .. T0 + 3.98 s
        r = s.http.post("/api/robots/r1/telemetry", json=samples, headers={"Authorization": f"Bearer {INGEST}"})
        assert r.status_code == 200, r.text
        ingest = s.app.state.ingest
        # the global plan, published 16 times a second for 3 s, changes at k = 0, 16, 32 (1 s apart)
        for k in range(48):
            ingest.record_latest("r1", "plan/global", plan("global", float(k // 16), 0.1 * k), "zenoh",
                                 T0 + STEP_S * k)
        # the local plan changes with every message, 16 times a second for 2 s: stored 4 times a second
        for k in range(32):
            ingest.record_latest("r1", "plan/local", plan("local", 0.01 * k, 0.1 * k), "zenoh", T0 + STEP_S * k)
        assert s.app.state.writer.flush(10)
        stored = s.app.state.storage.changes_after("r1", "plan/global", 0.0, 2e9, (0.0, -1), 100)
        assert [t for _i, t, _p in stored] == [T0, T0 + 1.0, T0 + 2.0]

        r = _get(s)
        assert r.status_code == 200, r.text
        _, topics, _ = read_mcap(r.content)
        glob = topics["/plan"]
        assert len(glob) == len(stored) == 3
        assert [t for t, *_ in glob] == [round((T0 + j) * 1e9) for j in range(3)]
        assert [ros2msg.path_from_msg(m).poses[0].x for *_, m in glob] == [0.0, 1.0, 2.0]
        loc = topics["/local_plan"]
        # k = 0, 4, ..., 28 at the store rate, then the newest one (k = 31), which differs from k = 28
        want_k = [*range(0, 32, 4), 31]
        assert [t for t, *_ in loc] == [round((T0 + STEP_S * k) * 1e9) for k in want_k]
        assert [ros2msg.path_from_msg(m).poses[0].x for *_, m in loc] == pytest.approx([0.01 * k for k in want_k])

        # the page's replay reads the same changes, each with its receive time
        rep = s.http.get("/api/robots/r1/replay", headers={"Authorization": f"Bearer {VIEWER}"}).json()
        assert [p["t_s"] for p in rep["global"]] == [T0, T0 + 1.0, T0 + 2.0]
        assert [p["poses"][0]["x"] for p in rep["global"]] == [0.0, 1.0, 2.0]
        assert [p["t_s"] for p in rep["local"]] == [T0 + STEP_S * k for k in want_k]
        assert rep["scans"] == [] and rep["truncated"] is False and rep["samples"] == 200

        # a span that starts between two changes begins with the plan in force then, at its start
        r = _get(s, f"?start_s={T0 + 1.5!r}&end_s={T0 + 3.0!r}")
        _, topics, _ = read_mcap(r.content)
        glob = topics["/plan"]
        first = min(d["t_wall_s"] for d in samples if d["t_wall_s"] >= T0 + 1.5)
        assert [t for t, *_ in glob] == [round(first * 1e9), round((T0 + 2.0) * 1e9)]
        assert [ros2msg.path_from_msg(m).poses[0].x for *_, m in glob] == [1.0, 2.0]
        rep = s.http.get("/api/robots/r1/replay", params={"start_s": T0 + 1.5, "end_s": T0 + 3.0},
                         headers={"Authorization": f"Bearer {VIEWER}"}).json()
        assert [p["t_s"] for p in rep["global"]] == [first, T0 + 2.0]
        r = s.http.get("/api/robots/r1/replay", params={"start_s": T0 + 100.0},
                       headers={"Authorization": f"Bearer {VIEWER}"})
        assert r.status_code == 404 and "no telemetry" in r.json()["detail"]
    finally:
        s.stop()
