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
