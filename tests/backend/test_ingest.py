"""ESP32 ingest route ``POST /api/robots/{id}/telemetry`` on the real service (uvicorn with the service's Title-Case HTTP protocol, SQLite file)."""

from __future__ import annotations

import json
import math
import sqlite3

import httpx
import pytest
from service_support import AppServer as LiveServer
from service_support import EspClient

from backend.core.samples import SampleValidationError, parse_samples

TOKEN = "ingest-test-token"


def make_app(data_dir, **overrides):
    from backend.app import create_app
    from backend.core.settings import Settings

    kw = {"data_dir": data_dir, "zenoh_enabled": False, "ingest_token": TOKEN, "control_token": "control",
          "retention_days": 0, **overrides}
    return create_app(Settings(**kw))


def rows(db, robot_id):
    from backend.core.storage import TELEMETRY_COLUMNS

    conn = sqlite3.connect(db)
    try:
        got = conn.execute(f"SELECT source, {', '.join(TELEMETRY_COLUMNS)} FROM telemetry WHERE robot_id = ? "
                           "ORDER BY rowid", (robot_id,)).fetchall()
    finally:
        conn.close()
    return [{"source": r[0], **{k: v for k, v in zip(TELEMETRY_COLUMNS, r[1:], strict=True) if v is not None}}
            for r in got]


@pytest.fixture()
def server(tmp_path):
    with LiveServer(make_app(tmp_path)) as srv:
        srv.db = tmp_path / "abhsmc.sqlite3"
        yield srv


@pytest.fixture()
def client(server):
    with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10) as c:
        yield c


def post(client, robot_id, body, **kw):
    return client.post(f"/api/robots/{robot_id}/telemetry", content=body if isinstance(body, bytes)
                       else json.dumps(body).encode(), **kw)


def test_single_sample_with_aliases_stored_after_commit(server, client):
    r = post(client, "esp1", {"t": 1.5, "v": 0.2, "vr": 0.25, "w": 0.1, "wr": 0.12, "ex": 0.01, "ey": -0.02,
                              "etheta": 0.003, "dist": 2.5, "x": 1.0, "y": 2.0, "theta": 0.5})
    assert r.status_code == 200 and r.json() == {"stored": 1, "robot_id": "esp1"}
    (row,) = rows(server.db, "esp1")  # readable by another connection as soon as the answer arrived
    assert row["source"] == "http"
    expected = {"t_robot_s": 1.5, "v_mps": 0.2, "v_r_mps": 0.25, "omega_radps": 0.1, "omega_r_radps": 0.12,
                "e_x_m": 0.01, "e_y_m": -0.02, "e_theta_rad": 0.003, "distance_to_goal_m": 2.5, "x_m": 1.0,
                "y_m": 2.0, "theta_rad": 0.5}
    assert {k: row[k] for k in expected} == expected
    assert row["t_wall_s"] > 1.6e9  # receive time filled in
    live, _ = server.app.state.hub.recent_telemetry("esp1", 0.0)
    assert [s["t_robot_s"] for s in live] == [1.5]


def test_batch_full_names_and_no_content_type(server):
    # the way an ESP32 HTTPClient sends it: no Content-Type header at all, keep-alive
    body = json.dumps([{"t_robot_s": 0.02 * i, "v_mps": 0.1 * i, "controller_id": "abhsmc",
                        "nav_state": "following", "seq": i} for i in range(50)]).encode()
    esp = EspClient(server.port)
    try:
        r = esp.request("POST", "/api/robots/esp2/telemetry", body, headers={"Authorization": f"Bearer {TOKEN}"})
        assert r["status"] == 200 and json.loads(r["body"]) == {"stored": 50, "robot_id": "esp2"}
        r = esp.request("POST", f"/api/robots/esp2/telemetry?auth={TOKEN}", b'{"t": 9}')  # Firebase-style auth
        assert r["status"] == 200
    finally:
        esp.close()
    got = rows(server.db, "esp2")
    assert [g["seq"] for g in got[:50]] == list(range(50))
    assert got[49]["v_mps"] == pytest.approx(4.9) and got[0]["nav_state"] == "following"
    assert len(got) == 51


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded", "application/json"])
def test_any_content_type_accepted(server, client, content_type):
    r = post(client, "esp3", {"t": 1}, headers={"Content-Type": content_type})
    assert r.status_code == 200


# (case, body, field named in the error)
BAD = [
    ("NaN", b'{"t": 1, "v": NaN}', "v"),
    ("+inf", b'{"t": 1, "w": Infinity}', "w"),
    ("-inf", b'{"t": 1, "ex": -Infinity}', "ex"),
    ("string for number", b'{"t": 1, "v": "0.2"}', "v"),
    ("bool for number", b'{"t": 1, "vr": true}', "vr"),
    ("missing time", b'{"v": 1}', "t_robot_s"),
    ("negative distance", b'{"t": 1, "dist": -0.5}', "dist"),
    ("negative robot time", b'{"t": -1}', "t"),
    ("unknown nav_state", b'{"t": 1, "nav_state": "flying"}', "nav_state"),
    ("unknown field", b'{"t": 1, "vel": 1}', "vel"),
    ("alias and full name", b'{"t": 1, "v": 1, "v_mps": 1}', "v_mps"),
    ("other robot in body", b'{"t": 1, "robot_id": "someone_else"}', "robot_id"),
    ("not an object", b'[1, 2]', "body"),
    ("empty array", b"[]", "body"),
    ("not JSON", b"{t: 1}", "body"),
    ("empty body", b"", "body"),
]


@pytest.mark.parametrize("case,body,field", BAD, ids=[b[0] for b in BAD])
def test_invalid_is_422_naming_field_and_nothing_stored(server, client, case, body, field):
    r = post(client, "bad1", body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(field in [str(p) for p in d["loc"]] or f"'{field}'" in d["msg"] for d in detail), detail
    assert rows(server.db, "bad1") == []


def test_batch_is_all_or_nothing(server, client):
    batch = [{"t": 0.1, "v": 0.1}, {"t": 0.2, "v": 0.2}, {"t": 0.3, "v": "oops"}, {"t": 0.4}]
    r = post(client, "batch1", batch)
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert err["loc"] == ["body", 2, "v"] and err["field"] == "v_mps"
    assert rows(server.db, "batch1") == []


def test_auth_required(server):
    with httpx.Client(base_url=server.url, timeout=10) as c:
        for headers in ({}, {"Authorization": "Bearer nope"}, {"Authorization": "Basic " + TOKEN}):
            r = c.post("/api/robots/a1/telemetry", content=b'{"t": 1}', headers=headers)
            assert r.status_code == 401 and "ingest token" in r.json()["detail"]
        assert c.post("/api/robots/a1/telemetry", params={"auth": "nope"}, content=b'{"t": 1}').status_code == 401
    assert rows(server.db, "a1") == []


def test_bad_robot_id_is_422(client):
    r = post(client, "bad.id", {"t": 1})
    assert r.status_code == 422


def test_body_over_limit_is_413(server, client):
    big = json.dumps([{"t": i * 0.01, "v": 0.123456789, "controller_id": "abhsmc"} for i in range(30000)])
    assert len(big) > 1024 * 1024
    r = post(client, "big1", big.encode())
    assert r.status_code == 413
    assert rows(server.db, "big1") == []


def test_rate_limit_429(tmp_path):
    with LiveServer(make_app(tmp_path, ingest_rate_hz=1.0, ingest_burst=5)) as srv, httpx.Client(
        base_url=srv.url, headers={"Authorization": f"Bearer {TOKEN}"}
    ) as c:
        assert post(c, "rl1", [{"t": i} for i in range(5)]).status_code == 200
        r = post(c, "rl1", {"t": 6})
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
        assert post(c, "rl2", {"t": 1}).status_code == 200  # per robot
        assert len(rows(tmp_path / "abhsmc.sqlite3", "rl1")) == 5


def test_parse_samples_known_answers():
    (s,) = parse_samples("r", {"t": 2.0, "v": 1.0, "vr": 0.5}, now_s=1.7e9)
    assert (s.robot_id, s.t_robot_s, s.v_mps, s.v_r_mps, s.t_wall_s) == ("r", 2.0, 1.0, 0.5, 1.7e9)
    with pytest.raises(SampleValidationError) as ei:
        parse_samples("r", [{"t": 1}, {"t": math.nan}], now_s=1.7e9)
    assert ei.value.errors[0]["loc"] == ["body", 1, "t"]


def test_integers_beyond_int64_are_refused_before_storage():
    """SQL INTEGER is 64-bit: a larger seq is a 422 naming the field, never an overflow in the writer."""
    assert parse_samples("esp1", {"t": 1.0, "seq": 2**63 - 1})[0].seq == 2**63 - 1
    with pytest.raises(SampleValidationError) as err:
        parse_samples("esp1", {"t": 1.0, "seq": 2**63})
    assert err.value.errors[0]["loc"] == ["body", "seq"]


def test_a_refusal_lists_at_most_fifty_problems_and_says_it_stopped():
    """80,000 unknown keys in one sample, or 2,000 bad samples: the first 50 problems and a line that
    validation stopped (each unknown key got its "did you mean" and the list had no end: 11 s on the event
    loop and a 9 MB answer for one 869 kB body)."""
    from backend.core.samples import MAX_LISTED_ERRORS

    wide = {"t": 1.0, **{f"k{i}": 1 for i in range(80_000)}}
    firsts = []
    for payload in (wide, [{"t": 1.0, "vv": 1.0}] * 2000, [{"t": 1.0}] * 10 + [{"t": "x"}] * 100):
        with pytest.raises(SampleValidationError) as ei:
            parse_samples("r", payload, now_s=1.7e9)
        errors = ei.value.errors
        assert len(errors) == MAX_LISTED_ERRORS + 1 == 51
        assert errors[-1]["type"] == "too_many_errors" and "stopped after the first 50 problems" in errors[-1]["msg"]
        firsts.append(errors[0])
    assert firsts[0]["loc"] == ["body", "k0"] and firsts[1]["loc"] == ["body", 0, "vv"]
    assert "did you mean" in firsts[1]["msg"] and firsts[2]["loc"] == ["body", 10, "t"]
    # exactly 50 problems: all listed, no stop line
    with pytest.raises(SampleValidationError) as ei:
        parse_samples("r", [{"t": "x"}] * 50, now_s=1.7e9)
    assert len(ei.value.errors) == 50 and ei.value.errors[-1]["type"] != "too_many_errors"
