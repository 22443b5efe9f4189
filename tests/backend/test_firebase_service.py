"""FirebaseService on a real SQLite file: group commit, commit-failure handling, memory == database."""

from __future__ import annotations

import asyncio
import sqlite3

import pytest

from backend.adapters.firebase import store as S
from backend.adapters.firebase.service import CommitFailed, FirebaseService
from backend.adapters.firebase.wiring import StorageCommitBackend
from backend.core.storage import SqliteStorage


class FlakyBackend(StorageCommitBackend):
    """Fault injection: the next ``fail_next`` commits raise like a full disk would."""

    fail_next = 0
    commits = 0

    def commit(self, updates, samples):
        self.commits += 1
        if self.fail_next:
            self.fail_next -= 1
            raise sqlite3.OperationalError("database or disk is full")
        super().commit(updates, samples)


@pytest.fixture
def flaky(tmp_path):
    """The app's commit backend over a real SqliteStorage, and a separate connection reading the file."""
    storage = SqliteStorage(tmp_path / "t.sqlite3")
    conn = sqlite3.connect(tmp_path / "t.sqlite3", check_same_thread=False)
    yield FlakyBackend(storage), conn
    conn.close()
    storage.close()


def stored_tree(conn):
    """The tree as committed to the database file."""
    return S.tree_from_rows(conn.execute("SELECT path, value FROM firebase_nodes").fetchall())


def test_commit_failure_refuses_the_write_and_those_planned_on_it(flaky):
    backend, conn = flaky
    svc = FirebaseService(backend, clock_ms=lambda: 1_000)

    async def scenario():
        assert await svc.write("PUT", ("a",), 1) == 1
        backend.fail_next = 1
        # two writes in flight together: the second is planned on top of the first
        r = await asyncio.gather(svc.write("PUT", ("b",), {"x": 1}),
                                 svc.write("PATCH", ("b",), {"y": {".sv": {"increment": 1}}}),
                                 return_exceptions=True)
        assert all(isinstance(e, CommitFailed) for e in r), r
        assert await svc.write("PUT", ("d",), 4) == 4
        assert await svc.write("PATCH", ("b",), {"y": {".sv": {"increment": 1}}}) == {"y": 1}

    asyncio.run(scenario())
    assert svc.tree.root == {"a": 1, "d": 4, "b": {"y": 1}}
    assert stored_tree(conn) == svc.tree.root  # memory and database agree


def test_many_concurrent_writes_share_commits(flaky):
    backend, conn = flaky
    svc = FirebaseService(backend)

    async def scenario():
        await asyncio.gather(*(svc.write("PUT", ("k", str(i)), i) for i in range(200)))

    asyncio.run(scenario())
    assert stored_tree(conn) == {"k": {str(i): i for i in range(200)}} == svc.tree.root
    assert backend.commits < 200  # grouped


@pytest.mark.parametrize("ops", [
    [("PUT", ("a", "b"), 5), ("PUT", ("a", "b", "c"), 6)],        # primitive replaced by an object
    [("PUT", ("a",), {"b": {"c": 1}, "d": 2}), ("PUT", ("a", "b"), 3)],  # object replaced by a primitive
    [("PUT", (), 7), ("PUT", ("x",), 1)],                           # the root as a primitive
    [("PUT", ("a",), [1, 2, 3]), ("DELETE", ("a", "1"), None)],
])
def test_rows_round_trip(flaky, ops):
    backend, conn = flaky
    svc = FirebaseService(backend)

    async def scenario():
        for m, p, b in ops:
            await svc.write(m, p, b)

    asyncio.run(scenario())
    assert stored_tree(conn) == svc.tree.root
    assert FirebaseService(backend).tree.root == svc.tree.root  # a restarted service sees the same tree


def test_pushes_under_robot_telemetry_are_trimmed_to_the_newest(flaky):
    backend, conn = flaky
    svc = FirebaseService(backend, max_pushes=20, trim_slack=5)

    async def scenario():
        names = []
        for i in range(60):
            names.append((await svc.write("POST", ("robots", "r1", "telemetry"), {"t": i * 0.1, "v": 0.5}))["name"])
        return names

    names = asyncio.run(scenario())
    kept = svc.tree.get(("robots", "r1", "telemetry"))
    assert 20 <= len(kept) <= 25 and list(kept) == sorted(kept)
    assert set(kept) == set(names[-len(kept):])  # the newest survive
    stored = [r[0] for r in conn.execute("SELECT t_robot_s FROM telemetry WHERE robot_id = 'r1' ORDER BY rowid")]
    assert stored == pytest.approx([i * 0.1 for i in range(60)])  # every push became a sample; trimming made none
    assert stored_tree(conn) == svc.tree.root


def test_a_big_read_lets_the_loop_run_and_reads_one_state_of_the_tree(flaky, monkeypatch):
    """A read of more than BIG_READ_VALUES values is encoded a piece at a time with the event loop running
    between pieces, and a write committed meanwhile waits for it: the read is the tree as it was when it
    began, never half before and half after a write; the write is answered, and read, after it."""
    import json

    from backend.adapters.firebase import pieces as P
    from backend.adapters.firebase import readgate as FS
    from backend.adapters.firebase import tree as T

    monkeypatch.setattr(FS, "BIG_READ_VALUES", 50)
    monkeypatch.setattr(FS, "BIG_READ_SLICE_S", 0.0)  # a pause after every piece
    monkeypatch.setattr(P, "RENDER_PIECE_VALUES", 4)
    backend, conn = flaky
    svc = FirebaseService(backend)
    committed = []
    arrive = svc._committed

    def committed_spy(items, error):
        committed.append(len(items))
        arrive(items, error)

    svc._committed = committed_spy
    real_pieces = P.render_pieces

    def pieces_until_a_commit_arrives(node, out, pretty=False):
        gen = real_pieces(node, out, pretty)
        yield next(gen)  # the first piece (k0) is encoded ...
        while not committed:  # ... then the write's commit reaches the loop mid-read
            yield
        yield from gen

    monkeypatch.setattr(P, "render_pieces", pieces_until_a_commit_arrives)

    async def scenario():
        await svc.write("PUT", ("big",), {f"k{i:03d}": {"a": i, "b": -i} for i in range(100)})
        committed.clear()
        ticks = 0
        done = asyncio.Event()

        async def ticker():
            nonlocal ticks
            while not done.is_set():
                ticks += 1
                await asyncio.sleep(0)

        tick = asyncio.create_task(ticker())
        read = asyncio.create_task(svc.render(("big",)))
        await asyncio.sleep(0)
        write = asyncio.create_task(svc.write("PATCH", ("big",), {"k000/a": 1000, "k099/a": 1099}))
        body = json.loads(await read)
        assert not write.done()  # answered once the tree moves again
        await write
        done.set()
        await tick
        return ticks, body, json.loads(await svc.render(("big",)))

    ticks, before, after = asyncio.run(scenario())
    assert ticks > 20  # the loop ran other work while the read was encoded
    assert (before["k000"]["a"], before["k099"]["a"]) == (0, 99)  # one state: both before the write
    assert (after["k000"]["a"], after["k099"]["a"]) == (1000, 1099)
    assert after == T.export(svc.tree.root["big"]) and stored_tree(conn) == svc.tree.root


def test_a_stream_on_a_big_node_starts_with_the_same_snapshot_and_hears_what_follows(flaky, monkeypatch):
    from backend.adapters.firebase import pieces as P
    from backend.adapters.firebase import readgate as FS
    from backend.adapters.firebase import tree as T
    from backend.adapters.firebase.service import sse_event

    monkeypatch.setattr(FS, "BIG_READ_VALUES", 20)
    monkeypatch.setattr(FS, "BIG_READ_SLICE_S", 0.0)
    monkeypatch.setattr(P, "RENDER_PIECE_VALUES", 3)
    backend, _ = flaky
    svc = FirebaseService(backend)

    async def scenario():
        await svc.write("PUT", ("big",), {f"k{i}": {"a": i, "b": [i, -i]} for i in range(30)})
        want = sse_event("put", {"path": "/", "data": T.export(svc.get(("big",)))})
        listener, _ = await asyncio.gather(svc.subscribe(("big",)), svc.write("PUT", ("big", "k1", "a"), 7))
        first = await listener.queue.get()
        second = await asyncio.wait_for(listener.queue.get(), 5)
        return want, first, second

    want, first, second = asyncio.run(scenario())
    assert first == want  # the snapshot of before the write, byte for byte as a small node's
    assert second == sse_event("put", {"path": "/k1/a", "data": 7})  # and the write after it


def test_streams_opening_on_a_big_node_count_against_the_limit_and_share_one_encoding(flaky, monkeypatch):
    from backend.adapters.firebase import pieces as P
    from backend.adapters.firebase import readgate as FS

    monkeypatch.setattr(FS, "BIG_READ_VALUES", 50)
    monkeypatch.setattr(FS, "BIG_READ_SLICE_S", 0.0)
    monkeypatch.setattr(P, "RENDER_PIECE_VALUES", 4)
    calls = []
    real = P.render_pieces
    monkeypatch.setattr(P, "render_pieces", lambda *a, **k: calls.append(1) or real(*a, **k))
    backend, _ = flaky
    svc = FirebaseService(backend, max_streams=3)

    async def scenario():
        await svc.write("PUT", ("big",), {f"k{i:03d}": {"a": i, "b": -i} for i in range(100)})

        async def open_one():  # as the router opens a stream: the limit, then the subscription
            return None if svc.streams_full() else await svc.subscribe(("big",))

        return [s for s in await asyncio.gather(*(open_one() for _ in range(10))) if s is not None]

    opened = asyncio.run(scenario())
    assert len(opened) == 3 == len(svc.listeners)  # the limit holds while the snapshot is encoded
    assert len(calls) == 1 and len({id(s.first) for s in opened}) == 1  # encoded once, one copy


def test_a_commit_that_fails_during_a_big_read_is_refused_at_once_and_the_read_gives_up(flaky, monkeypatch):
    """The committer waits for a failed commit's refusal before it commits anything planned on it; a big
    read being encoded cannot hold that back: the failure applies, the writes planned on the failed one
    are refused, and the read answers 503 (read again) instead of a tree that changed under it."""
    from backend.adapters.firebase import pieces as P
    from backend.adapters.firebase import readgate as FS

    monkeypatch.setattr(FS, "BIG_READ_VALUES", 50)
    monkeypatch.setattr(FS, "BIG_READ_SLICE_S", 0.0)
    monkeypatch.setattr(P, "RENDER_PIECE_VALUES", 4)
    backend, conn = flaky
    svc = FirebaseService(backend)
    hold = {"on": True}
    real = P.render_pieces

    def slow(node, out, pretty=False):
        yield from real(node, out, pretty)
        while hold["on"]:
            yield

    monkeypatch.setattr(P, "render_pieces", slow)

    async def scenario():
        await svc.write("PUT", ("a",), 1)
        await svc.write("PUT", ("big",), {f"k{i:03d}": i for i in range(100)})
        read = asyncio.create_task(svc.render(("big",)))
        await asyncio.sleep(0.01)
        backend.fail_next = 1
        first = asyncio.create_task(svc.write("PUT", ("a",), 5))  # fails in the database
        planned_on_it = asyncio.create_task(svc.write("PATCH", (), {"a": {".sv": {"increment": 1}}}))
        results = await asyncio.gather(first, planned_on_it, return_exceptions=True)
        hold["on"] = False
        read_result = await asyncio.gather(read, return_exceptions=True)
        return results, read_result[0]

    (first, planned), read = asyncio.run(scenario())
    assert isinstance(first, CommitFailed) and isinstance(planned, CommitFailed), (first, planned)
    assert isinstance(read, CommitFailed) and "read again" in str(read)
    assert svc.get(("a",)) == 1 and stored_tree(conn)["a"] == 1  # memory and database agree
