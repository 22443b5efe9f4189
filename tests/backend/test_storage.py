"""Storage (real SQLite file, WAL), batched writer and min/max downsampling: known answers."""

from __future__ import annotations

import sqlite3
import threading
import time

import numpy as np
import pytest

from backend.core.downsample import minmax_downsample, row_stride_indices
from backend.core.storage import TELEMETRY_COLUMNS, SqliteStorage, Storage, WriteBatch
from backend.core.writer import BatchWriter
from protocol.messages import TELEMETRY_FIELDS


@pytest.fixture
def storage(tmp_path):
    s = SqliteStorage(tmp_path / "db" / "t.sqlite3")
    yield s
    s.close()


def test_schema_wal_and_protocol(storage, tmp_path):
    assert isinstance(storage, Storage)
    assert storage.query("PRAGMA journal_mode")[0][0] == "wal"
    cols = [r[1] for r in storage.query("PRAGMA table_info(telemetry)")]  # (cid, name, type, ...)
    assert cols == ["source", "t_recv_s", *TELEMETRY_COLUMNS]
    assert list(TELEMETRY_COLUMNS) == [f for f in TELEMETRY_FIELDS if f != "schema_version"]


def test_telemetry_round_trip_and_ranges(storage):
    samples = [{"t_robot_s": i * 0.02, "t_wall_s": 1000.0 + i, "seq": i, "v_mps": 0.1 * i, "nav_state": "following",
                "controller_id": "abhsmc"} for i in range(10)]
    assert storage.insert_telemetry("r1", samples, "http", kind="real", t_recv_s=2000.0) == 10
    assert storage.count_telemetry() == 10 and storage.count_telemetry("r1") == 10 and storage.count_telemetry("x") == 0
    rows = storage.telemetry("r1", 1003.0, 1005.0, ["seq", "v_mps"])
    assert rows == [(1003.0, 3, pytest.approx(0.3)), (1004.0, 4, pytest.approx(0.4)), (1005.0, 5, pytest.approx(0.5))]
    assert storage.telemetry("r1", None, None, ["seq"], limit=2, newest_first=True) == [(1009.0, 9), (1008.0, 8)]
    latest = storage.latest_telemetry("r1")
    assert latest["seq"] == 9 and latest["robot_id"] == "r1" and "x_m" not in latest
    r = storage.get_robot("r1")
    assert r == {"robot_id": "r1", "kind": "real", "source": "http", "first_seen_s": 2000.0, "last_seen_s": 2000.0}
    with pytest.raises(ValueError, match="unknown telemetry column"):
        storage.telemetry("r1", None, None, ["v_mps; DROP TABLE telemetry"])
    # missing t_wall_s -> the receive time
    storage.insert_telemetry("r2", [{"t_robot_s": 1.0}], "http", t_recv_s=3000.0)
    assert storage.telemetry("r2", None, None, ["t_robot_s"]) == [(3000.0, 1.0)]


def test_robot_upsert_keeps_first_seen_and_kind(storage):
    b = WriteBatch()
    b.touch("r1", "sim", "zenoh", 10.0)
    storage.write_batch(b)
    b = WriteBatch()
    b.touch("r1", None, "zenoh", 20.0)
    storage.write_batch(b)
    b = WriteBatch()
    b.touch("r1", None, "zenoh", 15.0)  # an older timestamp never moves last_seen back
    storage.write_batch(b)
    assert storage.get_robot("r1") == {"robot_id": "r1", "kind": "sim", "source": "zenoh", "first_seen_s": 10.0,
                                       "last_seen_s": 20.0}


def test_events_latest_and_prune(storage):
    b = WriteBatch()
    b.events += [("r1", 100.0 + i, float(i), "goal" if i % 2 else "nav_state", {"i": i}, "robot") for i in range(6)]
    b.latest.append(("r1", "status", 100.0, '{"nav_state":"idle"}'))
    b.latest.append(("r1", "status", 101.0, '{"nav_state":"following"}'))
    b.scans += [("r1", 100.0 + i, f'{{"i":{i}}}') for i in range(4)]
    b.changes += [("r1", "plan/global", 100.0 + i, f'{{"p":{i}}}') for i in range(4)]
    b.changes.append(("r1", "plan/local", 101.5, '{"l":0}'))
    storage.write_batch(b)
    ev = storage.events("r1", None, None, 3)
    assert [e["detail"]["i"] for e in ev] == [3, 4, 5]  # newest 3, oldest first
    assert [e["detail"]["i"] for e in storage.events("r1", None, None, 10, kind="goal")] == [1, 3, 5]
    assert storage.get_latest("r1", "status") == (101.0, '{"nav_state":"following"}')
    assert storage.get_latest("r1", "map") is None
    storage.insert_telemetry("r1", [{"t_robot_s": 0.0, "t_wall_s": 50.0}, {"t_robot_s": 1.0, "t_wall_s": 150.0}], "http")
    page = storage.scans_after("r1", 100.5, 200.0, (100.5, -1), 2)
    assert [(t, p) for _i, t, p in page] == [(101.0, '{"i":1}'), (102.0, '{"i":2}')]
    # the plan in force at 102.5 is the newest received before it; the changes of one topic after it
    assert storage.change_before("r1", "plan/global", 102.5)[1:] == (102.0, '{"p":2}')
    assert storage.change_before("r1", "plan/global", 100.0) is None
    assert [(t, p) for _i, t, p in storage.changes_after("r1", "plan/global", 101.0, 200.0, (101.0, -1), 2)] == [
        (101.0, '{"p":1}'), (102.0, '{"p":2}')]
    assert [t for _i, t, _p in storage.changes_after("r1", "plan/local", 0.0, 1e9, (0.0, -1), 10)] == [101.5]
    assert storage.prune(102.5) == {"telemetry": 1, "events": 3, "scans": 3, "changes": 4}
    assert storage.count_telemetry("r1") == 1
    assert [t for _i, t, _p in storage.scans_after("r1", 0.0, 1e9, (0.0, -1), 10)] == [103.0]
    assert [t for _i, t, _p in storage.changes_after("r1", "plan/global", 0.0, 1e9, (0.0, -1), 10)] == [103.0]


def test_transaction_rolls_back_and_replaces_json_subtrees(storage):
    with storage.transaction() as tx:
        tx.replace_subtree("/a", [("/a/x", "1"), ("/a/y", "2")])
        tx.replace_subtree("/ab", [("/ab", "3")])
    with pytest.raises(RuntimeError), storage.transaction() as tx:
        tx.replace_subtree("/b", [("/b", "4")])
        raise RuntimeError("boom")
    assert sorted(storage.tree_leaves()) == [("/a/x", "1"), ("/a/y", "2"), ("/ab", "3")]
    # a primitive on the way down becomes an object; the sibling /ab (same first letter) stays
    with storage.transaction() as tx:
        tx.replace_subtree("/a/x/z", [("/a/x/z", "5")], ancestors=["", "/a", "/a/x"])
    assert sorted(storage.tree_leaves()) == [("/a/x/z", "5"), ("/a/y", "2"), ("/ab", "3")]
    with storage.transaction() as tx:  # the whole subtree at /a, nothing else
        tx.replace_subtree("/a", [])
    assert storage.tree_leaves() == [("/ab", "3")]
    with pytest.raises(sqlite3.OperationalError):  # readers are read-only
        storage.query("INSERT INTO firebase_nodes VALUES ('c', '3')")


def test_committed_rows_visible_to_a_new_connection(storage):
    """Committed = on disk for another process (what the kill -9 durability relies on)."""
    storage.insert_telemetry("r1", [{"t_robot_s": 1.0, "t_wall_s": 1.0}], "http")
    other = sqlite3.connect(storage.path)
    assert other.execute("SELECT COUNT(*) FROM telemetry").fetchone()[0] == 1
    other.close()


def test_writer_batches_concurrent_producers_without_loss(storage):
    w = BatchWriter(storage, max_batch=500, max_queue_delay_s=60.0)  # no loss: the time bound is tested in test_floods
    w.start()
    n_threads, per = 4, 2500

    def produce(k):
        for i in range(per):
            w.put_telemetry(f"r{k}", {"robot_id": f"r{k}", "t_robot_s": i * 0.02, "t_wall_s": 1e9 + i, "seq": i},
                            "zenoh")

    threads = [threading.Thread(target=produce, args=(k,)) for k in range(n_threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert w.flush(10)
    st = w.stats()
    assert storage.count_telemetry() == n_threads * per == st["committed_telemetry"]
    assert st["batches"] < n_threads * per  # batched, not one commit per sample
    assert st["max_batch"] <= 500
    for k in range(n_threads):
        seqs = [r[1] for r in storage.telemetry(f"r{k}", None, None, ["seq"])]
        assert seqs == list(range(per))
    # the HTTP path: the future resolves only after the commit
    b = WriteBatch()
    b.telemetry.append(("http", time.time(), {"robot_id": "h", "t_robot_s": 0.0}))
    w.submit(b).result(5)
    assert storage.count_telemetry("h") == 1
    w.stop()
    assert w.submit(WriteBatch()).exception(1) is not None  # stopped writer refuses instead of hanging


def _brute_minmax(t, v, max_points):
    nb = max_points // 2
    b = np.minimum(((t - t[0]) / (t[-1] - t[0]) * nb).astype(int), nb - 1)
    out = set()
    for k in np.unique(b):
        idx = np.flatnonzero(b == k)
        out.add(idx[np.argmin(v[idx])])
        out.add(idx[np.argmax(v[idx])])
    return sorted(out)


def test_minmax_downsample_matches_brute_force_and_keeps_spikes():
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0, 100, 20_000))
    v = np.sin(t) + 0.1 * rng.standard_normal(t.size)
    v[7777] = 40.0  # a one-sample spike
    v[12345] = -35.0
    tt, vv = minmax_downsample(t, v, 500)
    assert tt.size <= 500
    assert vv.max() == 40.0 and vv.min() == -35.0
    keep = _brute_minmax(t, v, 500)
    np.testing.assert_array_equal(tt, t[keep])
    np.testing.assert_array_equal(vv, v[keep])
    # every bucket's envelope is preserved exactly
    assert np.all(np.diff(tt) >= 0)


def test_minmax_downsample_edge_cases():
    t = np.arange(10.0)
    v = np.arange(10.0)
    tt, vv = minmax_downsample(t, v, 20)
    assert tt is t or np.array_equal(tt, t)
    tt, vv = minmax_downsample(np.zeros(100), np.arange(100.0), 10)  # zero time span
    assert tt.size <= 10 and vv.min() == 0 and vv.max() == 99
    with pytest.raises(ValueError):
        minmax_downsample(t, v, 1)


def test_row_stride_keeps_the_ends_and_spreads_evenly():
    assert row_stride_indices(0, 10).tolist() == []
    assert row_stride_indices(7, 10).tolist() == list(range(7))
    for n, m in ((1000, 7), (20_001, 20_000), (12_345, 100), (3, 2)):
        idx = row_stride_indices(n, m)
        assert idx[0] == 0 and idx[-1] == n - 1 and len(idx) == m and np.all(np.diff(idx) > 0)
        gaps = np.diff(idx)
        assert gaps.max() - gaps.min() <= 1, (n, m)
    with pytest.raises(ValueError):
        row_stride_indices(10, 1)


def test_zenoh_path_commits_within_100_ms(storage):
    """The writer never waits for a batch to fill: at the demo-scale rate of 10 robots x 50 Hz the
    enqueue-to-commit delay stays under the 100 ms bound (p99), and a lone sample is committed at once."""
    w = BatchWriter(storage, max_batch=5000)
    w.start()
    try:
        t0 = time.monotonic()
        w.put_telemetry("lone", {"robot_id": "lone", "t_robot_s": 0.0, "t_wall_s": 1e9}, "zenoh")
        while storage.count_telemetry("lone") == 0:
            assert time.monotonic() - t0 < 2.0, "a single sample was not committed"
            time.sleep(0.001)
        n, period_s = 0, 0.02  # 10 robots, one sample each every 20 ms, for 2 s
        start = time.monotonic()
        for k in range(100):
            for r in range(10):
                w.put_telemetry(f"r{r}", {"robot_id": f"r{r}", "t_robot_s": k * period_s, "t_wall_s": 1e9 + k}, "zenoh")
                n += 1
            time.sleep(max(0.0, start + (k + 1) * period_s - time.monotonic()))
        assert w.flush(10)
        assert storage.count_telemetry() == n + 1
        p = w.commit_delay_percentiles((50, 99))
        assert p[99] < 0.1, p
    finally:
        w.stop()


def test_reads_return_plain_data(storage):
    """Nothing a reader gets is a driver's row object: tuples, dicts, numbers and strings only."""
    storage.insert_telemetry("r1", [{"t_robot_s": 1.0, "t_wall_s": 10.0, "v_mps": 0.5}], "http")
    storage.write_batch(WriteBatch(events=[("r1", 11.0, 1.0, "goal", {"x_m": 1.0}, "robot")]))
    results = [storage.query("SELECT robot_id, v_mps FROM telemetry"), storage.list_robots(),
               storage.get_robot("r1"), storage.telemetry("r1", None, None, ["v_mps"]),
               storage.latest_telemetry("r1"), storage.events("r1", None, None, 10)]

    def plain(v):
        assert not isinstance(v, sqlite3.Row)
        if isinstance(v, dict):
            return all(isinstance(k, str) and plain(x) for k, x in v.items())
        if isinstance(v, (list, tuple)):
            return all(plain(x) for x in v)
        return v is None or isinstance(v, (str, int, float))

    assert all(plain(r) for r in results)
    assert results[0] == [("r1", 0.5)] and results[3] == [(10.0, 0.5)]
    assert results[1][0]["robot_id"] == "r1" and results[1][0]["kind"] == "real"
    assert results[5][0]["detail"] == {"x_m": 1.0}


def test_runs_listed_and_filtered(storage):
    a = [{"t_robot_s": i * 0.02, "t_wall_s": 1000.0 + i, "seq": i, "run_id": "20261216T100000Z-aaaaaa"}
         for i in range(3)]
    b = [{"t_robot_s": i * 0.02, "t_wall_s": 2000.0 + i, "seq": i, "run_id": "20261216T110000Z-bbbbbb"}
         for i in range(5)]
    storage.insert_telemetry("r1", a + b + [{"t_robot_s": 0.0, "t_wall_s": 500.0}], "zenoh", kind="sim")
    assert storage.runs("r1") == [
        {"run_id": None, "first_s": 500.0, "last_s": 500.0, "samples": 1},
        {"run_id": "20261216T100000Z-aaaaaa", "first_s": 1000.0, "last_s": 1002.0, "samples": 3},
        {"run_id": "20261216T110000Z-bbbbbb", "first_s": 2000.0, "last_s": 2004.0, "samples": 5},
    ]
    assert storage.runs("r1", limit=1) == [storage.runs("r1")[-1]]  # the newest
    assert storage.runs("nobody") == []
    rows = storage.telemetry("r1", None, None, ["seq", "run_id"], run_id="20261216T110000Z-bbbbbb")
    assert [r[1] for r in rows] == [0, 1, 2, 3, 4] and {r[2] for r in rows} == {"20261216T110000Z-bbbbbb"}
    assert storage.telemetry("r1", 1001.0, None, ["seq"], run_id="20261216T100000Z-aaaaaa") == [(1001.0, 1), (1002.0, 2)]


def test_older_file_without_run_id_is_migrated(tmp_path):
    """A database written before telemetry had a run_id column opens, gets the column (old rows NULL)
    and stores new samples with their run id."""
    path = tmp_path / "old.sqlite3"
    old_cols = [c for c in TELEMETRY_COLUMNS if c != "run_id"]
    conn = sqlite3.connect(path)
    conn.execute(f"CREATE TABLE telemetry (source TEXT NOT NULL, t_recv_s REAL NOT NULL, "
                 f"{', '.join(c + (' TEXT' if c in ('robot_id', 'controller_id', 'nav_state') else ' REAL') for c in old_cols)})")
    conn.execute("INSERT INTO telemetry (source, t_recv_s, robot_id, t_robot_s, t_wall_s, seq) "
                 "VALUES ('zenoh', 10.0, 'r1', 0.5, 10.0, 7)")
    conn.commit()
    conn.close()
    s = SqliteStorage(path)
    try:
        cols = [r[1] for r in s.query("PRAGMA table_info(telemetry)")]
        assert "run_id" in cols and set(cols) == {"source", "t_recv_s", *TELEMETRY_COLUMNS}
        s.insert_telemetry("r1", [{"t_robot_s": 0.0, "t_wall_s": 20.0, "seq": 0, "run_id": "new-run"}], "zenoh")
        assert s.telemetry("r1", None, None, ["seq", "run_id"]) == [(10.0, 7, None), (20.0, 0, "new-run")]
        assert [r["run_id"] for r in s.runs("r1")] == [None, "new-run"]
    finally:
        s.close()
    SqliteStorage(path).close()  # opening a migrated file again changes nothing


@pytest.mark.parametrize("n", [1, 3, 255, 256, 257, 777])
def test_multi_row_inserts_store_the_rows_in_order_as_one_statement_per_row_does(tmp_path, n):
    from backend.core.storage.sqlite import _INSERT_TELEMETRY, insert_telemetry_rows

    rng = np.random.default_rng(n)
    rows = []
    for i in range(n):
        d = {c: None for c in TELEMETRY_COLUMNS}
        d.update(robot_id=f"m{i % 3}", t_robot_s=float(i), t_wall_s=float(rng.random()), seq=i,
                 x_m=float(rng.normal()), controller_id="abhsmc" if i % 2 else None)
        rows.append(("zenoh", 1.5 + i, *(d[c] for c in TELEMETRY_COLUMNS)))
    got = []
    for name, write in (("multi", lambda c: insert_telemetry_rows(c, rows)),
                        ("each", lambda c: c.executemany(_INSERT_TELEMETRY, rows))):
        s = SqliteStorage(tmp_path / f"{name}.sqlite3")
        with s.transaction() as tx:
            write(tx._conn)
        got.append(s.query("SELECT rowid, * FROM telemetry ORDER BY rowid"))
        s.close()
    assert len(got[0]) == n and got[0] == got[1]
    assert [r[1:] for r in got[0]] == rows


def test_rows_decoded_before_the_writer_read_back_as_sample_dicts_do(tmp_path):
    from backend.core.storage.sqlite import telemetry_row

    s = SqliteStorage(tmp_path / "rows.sqlite3")
    w = BatchWriter(s, gather_s=0.05)
    w.start()
    try:
        samples = [{"robot_id": f"g{i % 2}", "t_robot_s": i * 0.02, "t_wall_s": 1e9 + i, "seq": i, "v_mps": 0.5}
                   for i in range(600)]
        assert w.put_telemetry_rows([telemetry_row("zenoh", 2e9, d) for d in samples[:300]], {"g0", "g1"},
                                    "zenoh", 2e9)
        assert w.put_telemetry_many([(d["robot_id"], d) for d in samples[300:]], "zenoh", 2e9)
        assert w.flush()
        assert w.stats()["committed_telemetry"] == 600
        for rid in ("g0", "g1"):
            rows = s.telemetry(rid, None, None, ["seq", "v_mps"])
            assert [r[1] for r in rows] == list(range(0 if rid == "g0" else 1, 600, 2))
            assert {r[2] for r in rows} == {0.5}
        assert {r["robot_id"] for r in s.list_robots()} == {"g0", "g1"}
    finally:
        w.stop()
        s.close()


def test_the_writer_gathers_best_effort_items_into_one_commit_but_never_holds_back_a_waiting_batch(tmp_path):
    s = SqliteStorage(tmp_path / "gather.sqlite3")
    w = BatchWriter(s, gather_s=30.0)  # a window far longer than the test
    w.start()
    try:
        for i in range(10):
            assert w.put_telemetry("g", {"robot_id": "g", "t_robot_s": i * 0.1, "t_wall_s": 1e9 + i, "seq": i},
                                   "zenoh")
        assert w.stats()["batches"] == 0  # gathered, not yet committed
        b = WriteBatch()
        b.telemetry.append(("http", 2e9, {"robot_id": "h", "t_robot_s": 0.0, "t_wall_s": 2e9}))
        w.submit(b).result(10)  # the waiting HTTP batch ends the window at once, far before 30 s ...
        st = w.stats()
        assert st["batches"] == 1 and st["committed_telemetry"] == 11  # ... in one commit with the gathered
        assert [r[1] for r in s.telemetry("g", None, None, ["seq"])] == list(range(10))
    finally:
        w.stop()
        s.close()
