"""Ingest limits on the real service: hostile JSON shapes, batches above the burst, the per-token rate,
out-of-range integers, each refused with a message and never costing another robot a sample."""

from __future__ import annotations

import json
import threading

import httpx
import pytest
from test_ingest import TOKEN, LiveServer, client, make_app, post, rows, server  # noqa: F401 (fixtures)


@pytest.mark.parametrize("depth", [33, 3000, 100_000])
def test_deeply_nested_json_is_422_with_the_limit(server, client, depth):
    r = post(client, "esp1", b"[" * depth + b"]" * depth)
    assert r.status_code == 422, r.text
    assert "at most 32 levels" in r.json()["message"]
    assert rows(server.db, "esp1") == []


def test_nesting_inside_a_string_does_not_count(server, client):
    r = post(client, "esp1", {"t": 1.0, "note": "[" * 5000})
    assert r.status_code == 422  # unknown field 'note', not a nesting error
    assert "unknown field 'note'" in r.json()["message"]


def test_integer_literal_over_4300_digits_is_422(server, client):
    r = post(client, "esp1", b'{"t": 1, "seq": ' + b"9" * 5000 + b"}")
    assert r.status_code == 422, r.text
    assert "integer literal of 5000 digits" in r.json()["message"]
    assert rows(server.db, "esp1") == []


def test_depth_limit_is_a_setting(tmp_path):
    with LiveServer(make_app(tmp_path, max_json_depth=2)) as srv, \
            httpx.Client(base_url=srv.url, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        assert post(c, "esp1", [{"t": 1.0}]).status_code == 200
        r = post(c, "esp1", [[{"t": 1.0}]])
        assert r.status_code == 422
        assert "at most 2 levels" in r.json()["message"]


def test_a_valid_batch_still_passes(server, client):
    r = post(client, "esp1", json.dumps([{"t": i * 0.01, "seq": i} for i in range(10)]).encode())
    assert r.status_code == 200, r.text
    assert [x["seq"] for x in rows(server.db, "esp1")] == list(range(10))


def test_batch_above_the_burst_is_413_naming_the_burst_even_after_waiting(tmp_path):
    with LiveServer(make_app(tmp_path, ingest_rate_hz=100, ingest_burst=50)) as srv, \
            httpx.Client(base_url=srv.url, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        big = [{"t": i * 0.01} for i in range(51)]
        for _ in range(2):  # the bucket is full from the start: waiting would not help, and the answer says so
            r = post(c, "esp1", big)
            assert r.status_code == 413, r.text
            assert "Retry-After" not in r.headers
            body = r.json()
            assert body["burst"] == 50
            assert "51 samples exceeds the ingest burst of 50" in body["detail"]
            assert "batches of at most 50" in body["detail"]
        assert rows(tmp_path / "abhsmc.sqlite3", "esp1") == []
        r = post(c, "esp1", big[:50])  # exactly the burst passes
        assert r.status_code == 200, r.text
        assert len(rows(tmp_path / "abhsmc.sqlite3", "esp1")) == 50


def test_per_token_limit_holds_across_robot_ids(tmp_path):
    # each robot stays far below its own limit; together they exceed the token's
    with LiveServer(make_app(tmp_path, ingest_rate_hz=1000, ingest_burst=2000, ingest_token_rate_hz=1,
                             ingest_token_burst=30)) as srv, \
            httpx.Client(base_url=srv.url, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        answers = [post(c, f"r{i}", [{"t": j * 0.01} for j in range(10)]) for i in range(5)]
        assert [r.status_code for r in answers] == [200, 200, 200, 429, 429]
        r = answers[3]
        assert r.json()["limit"] == "token"
        assert "per-token limit" in r.json()["detail"] and "exceed 1 samples/s (burst 30)" in r.json()["detail"]
        assert int(r.headers["Retry-After"]) >= 1
        db = tmp_path / "abhsmc.sqlite3"
        assert [len(rows(db, f"r{i}")) for i in range(5)] == [10, 10, 10, 0, 0]
        # a batch above the token's burst can never pass: 413 naming that burst
        r = post(c, "r9", [{"t": j * 0.01} for j in range(31)])
        assert r.status_code == 413 and r.json()["limit"] == "token" and r.json()["burst"] == 30


def test_per_robot_429_names_its_limit(tmp_path):
    with LiveServer(make_app(tmp_path, ingest_rate_hz=1, ingest_burst=5)) as srv, \
            httpx.Client(base_url=srv.url, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        assert post(c, "esp1", [{"t": j * 0.01} for j in range(5)]).status_code == 200
        r = post(c, "esp1", {"t": 1.0})
        assert r.status_code == 429 and r.json()["limit"] == "robot"
        assert "per-robot limit" in r.json()["detail"]
        # the robot's refusal took nothing of the token's budget, and another robot still passes
        assert post(c, "esp2", [{"t": j * 0.01} for j in range(5)]).status_code == 200


def test_token_refusal_gives_back_the_robots_budget(tmp_path):
    with LiveServer(make_app(tmp_path, ingest_rate_hz=0.001, ingest_burst=10, ingest_token_rate_hz=0.001,
                             ingest_token_burst=10)) as srv, \
            httpx.Client(base_url=srv.url, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        assert post(c, "a", [{"t": j * 0.01} for j in range(10)]).status_code == 200  # the token's budget is spent
        r = post(c, "b", [{"t": j * 0.01} for j in range(10)])
        assert r.status_code == 429 and r.json()["limit"] == "token"
        # robot b's own bucket is still full: the token refusal did not spend it
        assert srv.app.state.components.ingest.limiter.take("b", 10) == 0.0


@pytest.mark.parametrize("field,value", [("seq", 2**63), ("seq", -1), ("seq", 10**99), ("t", -1)])
def test_out_of_range_number_is_422_before_the_writer(server, client, field, value, caplog):
    writer = server.app.state.components.writer
    enqueued = writer.stats()["enqueued_telemetry"]
    r = post(client, "esp1", {"t": 1.0, field: value} if field != "t" else {"t": value})
    # refused by validation: the writer was never handed the row, so it never failed on it nor retried it
    assert writer.stats()["enqueued_telemetry"] == enqueued
    assert not _failed_writes(caplog)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"][:2] == ["body", field]
    assert rows(server.db, "esp1") == []


def _failed_writes(caplog) -> list[str]:
    """The writer's "storage write failed" reports (each failed attempt of a commit is retried after
    0.2 s or more: a row that reached SQLite and failed there would cost every request of its commit)."""
    return [r.getMessage() for r in caplog.records if r.name == "abhsmc.writer" and "write failed" in r.getMessage()]


def test_bad_rows_of_one_robot_never_cost_another_robot_a_sample(server, caplog):
    """Two robots post concurrently; one sends only out-of-range rows, the other's every sample is stored
    and no commit it waited for ever failed (so none was retried or delayed)."""
    stop = threading.Event()
    bad_answers: list[int] = []

    def bad_robot():
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30) as c:
            i = 0
            while not stop.is_set():
                r = post(c, "bad", [{"t": i * 0.01, "seq": 2**63 + i}, {"t": i * 0.01 + 0.005, "seq": i}])
                bad_answers.append(r.status_code)
                i += 1

    th = threading.Thread(target=bad_robot, daemon=True)
    th.start()
    sent = 0
    try:
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30) as c:
            for i in range(300):
                r = post(c, "good", [{"t": i * 0.01, "seq": 2 * i}, {"t": i * 0.01 + 0.005, "seq": 2 * i + 1}])
                assert r.status_code == 200, r.text
                assert r.json()["stored"] == 2
                sent += 2
    finally:
        stop.set()
        th.join(30)
    assert len(bad_answers) > 10 and set(bad_answers) == {422}
    assert rows(server.db, "bad") == []
    assert [x["seq"] for x in rows(server.db, "good")] == list(range(sent))
    writer = server.app.state.components.writer.stats()
    assert writer["failed_telemetry"] == 0 and writer["last_error"] is None
    assert not _failed_writes(caplog)


@pytest.mark.parametrize("body,says", [
    (b"[" * 3000 + b"]" * 3000, "nested too deeply"),
    (b'{"x_m": ' + b"[" * 100_000 + b"]" * 100_000 + b"}", "nested too deeply"),
    (b'{"x_m": ' + b"9" * 5000 + b"}", "more than 4300 digits"),
])
def test_other_json_routes_say_what_is_wrong(tmp_path, body, says):
    with LiveServer(make_app(tmp_path)) as srv, \
            httpx.Client(base_url=srv.url, headers={"Authorization": "Bearer control"}) as c:
        r = c.post("/api/robots/r1/goal", content=body, headers={"Content-Type": "application/json"})
        assert r.status_code == 400, r.text
        assert says in r.json()["detail"]
        # an ordinary bad body keeps FastAPI's answer
        r = c.post("/api/robots/r1/goal", content=b"{", headers={"Content-Type": "application/json"})
        assert r.status_code == 422
