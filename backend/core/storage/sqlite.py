"""The SQLite implementation of :class:`~backend.core.storage.interface.Storage` (WAL, one writer
connection, a reader per thread): :class:`SqliteStorage`; see :mod:`backend.core.storage`."""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
import operator
import sqlite3
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from backend.core.storage.changes import ChangeReads
from backend.core.storage.health import (
    Health,
    StorageUnusable,
    check_integrity,
    probe_write,
    unusable_reason,
)
from backend.core.storage.interface import (
    TELEMETRY_COLUMNS,
    TEXT_COLUMNS,
    RobotSeen,
    TelemetryCursor,
    TelemetryPage,
    Transaction,
    WriteBatch,
)
from backend.core.storage.latest import LatestReads


def _column_type(column: str) -> str:
    return "TEXT" if column in TEXT_COLUMNS else ("INTEGER" if column == "seq" else "REAL")


_DDL = f"""
CREATE TABLE IF NOT EXISTS robots (
    robot_id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    source TEXT NOT NULL,
    first_seen_s REAL NOT NULL,
    last_seen_s REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS telemetry (
    source TEXT NOT NULL,
    t_recv_s REAL NOT NULL,
    {", ".join(f"{c} {_column_type(c)}" + (" NOT NULL" if c in ("robot_id", "t_robot_s", "t_wall_s") else "") for c in TELEMETRY_COLUMNS)}
);
CREATE INDEX IF NOT EXISTS telemetry_robot_time ON telemetry (robot_id, t_wall_s);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY,
    robot_id TEXT NOT NULL,
    t_wall_s REAL NOT NULL,
    t_robot_s REAL,
    kind TEXT NOT NULL,
    detail TEXT NOT NULL,
    source TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS events_robot_time ON events (robot_id, t_wall_s);
CREATE TABLE IF NOT EXISTS latest (
    robot_id TEXT NOT NULL,
    topic TEXT NOT NULL,
    t_s REAL NOT NULL,
    payload TEXT NOT NULL,
    PRIMARY KEY (robot_id, topic)
);
CREATE TABLE IF NOT EXISTS firebase_nodes (path TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS scans (
    id INTEGER PRIMARY KEY,
    robot_id TEXT NOT NULL,
    t_s REAL NOT NULL,
    payload TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS scans_robot_time ON scans (robot_id, t_s);
CREATE TABLE IF NOT EXISTS changes (
    id INTEGER PRIMARY KEY,
    robot_id TEXT NOT NULL,
    topic TEXT NOT NULL,
    t_s REAL NOT NULL,
    payload TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS changes_robot_topic_time ON changes (robot_id, topic, t_s);
"""

#: run after the migration (an older file gets its run_id column first)
_DDL_AFTER_MIGRATION = "CREATE INDEX IF NOT EXISTS telemetry_robot_run ON telemetry (robot_id, run_id, t_wall_s);"

_INSERT_TELEMETRY = (
    f"INSERT INTO telemetry (source, t_recv_s, {', '.join(TELEMETRY_COLUMNS)}) "
    f"VALUES ({', '.join('?' for _ in range(len(TELEMETRY_COLUMNS) + 2))})"
)
#: rows per multi-row INSERT (x 31 parameters = 31,744, under SQLite's default limit of 32,766)
INSERT_ROWS_PER_STATEMENT = 1024
#: ``INSERT ... VALUES (...), (...)`` of k rows, for k = 1024 and every power of two below it
_INSERT_TELEMETRY_ROWS = {
    k: _INSERT_TELEMETRY + "".join(f", ({', '.join('?' for _ in range(len(TELEMETRY_COLUMNS) + 2))})"
                                   for _ in range(k - 1))
    for k in {INSERT_ROWS_PER_STATEMENT, *(1 << j for j in range(INSERT_ROWS_PER_STATEMENT.bit_length()))}
}


def insert_telemetry_rows(conn: sqlite3.Connection, rows: Sequence[tuple]) -> None:
    """INSERT ``rows`` (parameters of :data:`_INSERT_TELEMETRY`) in this order, up to
    :data:`INSERT_ROWS_PER_STATEMENT` per statement.

    One statement per row (``executemany``) gives the interpreter lock away and takes it back once per
    row; under concurrent reads each take-back waits for the readers' threads, and a commit of thousands
    of rows waited seconds. A multi-row statement does so once per thousand rows: while the zenoh receive
    thread validates, the interpreter hands the lock back only every switch interval (5 ms by default,
    1 ms while the service runs), so with statements of 256 rows the writer could not commit more than
    about 50,000 rows/s however fast SQLite was (measured at 5 ms).
    """
    i, n = 0, len(rows)
    while i < n:
        k = INSERT_ROWS_PER_STATEMENT if n - i >= INSERT_ROWS_PER_STATEMENT else 1 << ((n - i).bit_length() - 1)
        conn.execute(_INSERT_TELEMETRY_ROWS[k], list(itertools.chain.from_iterable(rows[i:i + k])))
        i += k


_UPSERT_ROBOT = (
    "INSERT INTO robots (robot_id, kind, source, first_seen_s, last_seen_s) VALUES (?, ?, ?, ?, ?) "
    "ON CONFLICT (robot_id) DO UPDATE SET last_seen_s = MAX(robots.last_seen_s, excluded.last_seen_s), "
    "source = excluded.source, kind = COALESCE(?, robots.kind)"
)
#: robots per multi-row upsert (x 5 parameters)
UPSERT_ROBOTS_PER_STATEMENT = 1000


def upsert_robots(conn: sqlite3.Connection, robots: Iterable[RobotSeen]) -> None:
    """Note ``robots`` as seen (:data:`_UPSERT_ROBOT` for each) in one statement per
    :data:`UPSERT_ROBOTS_PER_STATEMENT` robots of an unknown kind, and one per as many of a known kind.

    One statement per robot took the interpreter lock back once per robot (a commit of ten robots' samples
    waited up to ten switch intervals for it while the zenoh receive thread validated)."""
    robots = list(robots)
    unknown = [r for r in robots if r.kind is None]
    known = [r for r in robots if r.kind is not None]
    for group, set_kind in ((unknown, ""), (known, ", kind = excluded.kind")):
        for i in range(0, len(group), UPSERT_ROBOTS_PER_STATEMENT):
            part = group[i:i + UPSERT_ROBOTS_PER_STATEMENT]
            conn.execute(
                "INSERT INTO robots (robot_id, kind, source, first_seen_s, last_seen_s) VALUES "
                + ", ".join(["(?, ?, ?, ?, ?)"] * len(part))
                + " ON CONFLICT (robot_id) DO UPDATE SET last_seen_s = MAX(robots.last_seen_s, excluded.last_seen_s), "
                "source = excluded.source" + set_kind,
                [v for r in part for v in (r.robot_id, r.kind or "sim", r.source, r.t_s, r.t_s)],
            )


_UPSERT_LATEST = (
    "INSERT INTO latest (robot_id, topic, t_s, payload) VALUES (?, ?, ?, ?) "
    "ON CONFLICT (robot_id, topic) DO UPDATE SET t_s = excluded.t_s, payload = excluded.payload"
)
_INSERT_EVENT = (
    "INSERT INTO events (robot_id, t_wall_s, t_robot_s, kind, detail, source) VALUES (?, ?, ?, ?, ?, ?)"
)


_GET_COLUMNS = operator.itemgetter(*TELEMETRY_COLUMNS)
_T_WALL = TELEMETRY_COLUMNS.index("t_wall_s")


def telemetry_rows(telemetry: Iterable[tuple[str, float, dict[str, Any]]]) -> list[tuple]:
    """INSERT parameters for ``(source, t_recv_s, sample)`` triples (fast path for complete dicts)."""
    out = []
    for source, t, d in telemetry:
        try:
            r = _GET_COLUMNS(d)
        except KeyError:
            out.append(telemetry_row(source, t, d))
            continue
        if r[_T_WALL] is None:
            out.append(telemetry_row(source, t, d))
        else:
            out.append((source, t) + r)
    return out


def telemetry_row(source: str, t_recv_s: float, sample: dict[str, Any]) -> tuple:
    """The INSERT parameters of one sample (missing ``t_wall_s`` = receive time)."""
    g = sample.get
    row = [source, t_recv_s]
    for c in TELEMETRY_COLUMNS:
        v = g(c)
        if c == "t_wall_s" and v is None:
            v = t_recv_s
        row.append(v)
    return tuple(row)


def robot_time_range(robot_id: str, start_s: float | None, end_s: float | None) -> tuple[str, list[Any]]:
    """``WHERE`` clause and parameters selecting one robot's rows with ``start_s <= t_wall_s <= end_s``
    (either bound optional); portable SQL, shared by the telemetry and event queries."""
    where = " WHERE robot_id = ?"
    params: list[Any] = [robot_id]
    if start_s is not None:
        where += " AND t_wall_s >= ?"
        params.append(start_s)
    if end_s is not None:
        where += " AND t_wall_s <= ?"
        params.append(end_s)
    return where, params


def page_where(robot_id: str, start_s: float | None, end_s: float | None, run_id: str | None,
               after: TelemetryCursor | None, through: TelemetryCursor | None = None) -> tuple[str, list[Any]]:
    """The WHERE clause and parameters of one robot's telemetry in a time range, optionally one run, after
    the cursor ``after`` and up to and including ``through`` (a page of a paged read)."""
    where, params = robot_time_range(robot_id, start_s, end_s)
    if run_id is not None:
        where += " AND run_id = ?"
        params.append(run_id)
    if after is not None:
        where += " AND (t_wall_s > ? OR (t_wall_s = ? AND rowid > ?))"
        params += [after.t_wall_s, after.t_wall_s, after.row_id]
    if through is not None:
        where += " AND (t_wall_s < ? OR (t_wall_s = ? AND rowid <= ?))"
        params += [through.t_wall_s, through.t_wall_s, through.row_id]
    return where, params


class _SqliteTransaction:
    """:class:`Transaction` over the writer connection (valid inside ``SqliteStorage.transaction()`` only)."""

    def __init__(self, conn: sqlite3.Connection):
        self._conn = conn

    def _execute(self, sql: str, params: Sequence[Any] = ()) -> int:
        """One statement of this module's own SQL; the number of rows it changed."""
        return self._conn.execute(sql, tuple(params)).rowcount

    def replace_subtree(self, path: str, leaves: Sequence[tuple[str, str]], ancestors: Sequence[str] = ()) -> None:
        c = self._conn
        if ancestors:
            c.executemany("DELETE FROM firebase_nodes WHERE path = ?", [(a,) for a in ancestors])
        # keys never hold '/', so the subtree is path itself and path/ <= p < path0 ('0' follows '/')
        c.execute("DELETE FROM firebase_nodes WHERE path = ? OR (path >= ? AND path < ?)",
                  (path, path + "/", path + "0"))
        if leaves:
            c.executemany("INSERT INTO firebase_nodes (path, value) VALUES (?, ?)", leaves)

    def write_batch(self, batch: WriteBatch) -> None:
        c = self._conn
        if batch.rows:
            insert_telemetry_rows(c, batch.rows)
        if batch.telemetry:
            insert_telemetry_rows(c, telemetry_rows(batch.telemetry))
        if batch.latest:
            c.executemany(_UPSERT_LATEST, batch.latest)
        if batch.scans:
            c.executemany("INSERT INTO scans (robot_id, t_s, payload) VALUES (?, ?, ?)", batch.scans)
        if batch.changes:
            c.executemany("INSERT INTO changes (robot_id, topic, t_s, payload) VALUES (?, ?, ?, ?)", batch.changes)
        if batch.events:
            c.executemany(
                _INSERT_EVENT,
                [(r, tw, tr, k, json.dumps(d, separators=(",", ":")), s) for r, tw, tr, k, d, s in batch.events],
            )
        if batch.robots:
            upsert_robots(c, batch.robots.values())


_ROBOT_COLUMNS = ("robot_id", "kind", "source", "first_seen_s", "last_seen_s")
_EVENT_COLUMNS = ("id", "robot_id", "t_wall_s", "t_robot_s", "kind", "detail", "source")


def check_schema(conn: sqlite3.Connection, path: Path) -> None:
    """A file opened read-only must be one this service wrote, at this version (nothing is added to it)."""
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    missing = sorted({"robots", "telemetry", "events", "latest"} - tables)
    if missing:
        raise StorageUnusable(path, "schema", f"{path} holds no data of this service (no {', '.join(missing)} "
                              "table); give the data directory abhsmc serve writes to")
    have = {r[1] for r in conn.execute("PRAGMA table_info(telemetry)").fetchall()}
    if lacking := [c for c in TELEMETRY_COLUMNS if c not in have]:
        raise StorageUnusable(path, "schema", f"{path} was written by an older version (its telemetry has no "
                              f"{', '.join(lacking)}); start abhsmc serve on it once to bring it up to date, "
                              "then read it again")


def migrate(conn: sqlite3.Connection, path: Path) -> None:
    """Bring a file written by an older version up to date: add each telemetry column it lacks
    (``run_id`` came later; old rows keep NULL there)."""
    have = {r[1] for r in conn.execute("PRAGMA table_info(telemetry)").fetchall()}
    for c in TELEMETRY_COLUMNS:
        if c not in have:
            logging.getLogger("abhsmc.storage").info("adding column telemetry.%s to %s", c, path)
            conn.execute(f"ALTER TABLE telemetry ADD COLUMN {c} {_column_type(c)}")


class SqliteStorage(ChangeReads, LatestReads):
    """SQLite (WAL) implementation of :class:`Storage`.

    Parameters
    ----------
    path : str or Path
        Database file; its directory is created. ``":memory:"`` is not supported (readers need the file).
    integrity_check : {"off", "quick", "full"}
        Check of an existing file before it is used: ``quick`` (``PRAGMA quick_check``: every page readable
        and well formed, corrupt interior pages included), ``full`` (``PRAGMA integrity_check``: also every
        index against its table; slower), ``off``.

    Raises
    ------
    StorageUnusable
        The file is corrupt (random bytes, a truncated file, a damaged page), read-only, or its directory
        cannot be created or written; the message says which and what to do. Nothing has been changed then.
    """

    def __init__(self, path: str | Path, integrity_check: str = "off", read_only: bool = False):
        self.path = Path(path)
        #: opened for reading only (exports): nothing is created, migrated or checkpointed, writes fail
        self.read_only = read_only
        self._lock = threading.RLock()
        self._local = threading.local()
        self._readers: list[sqlite3.Connection] = []
        self._readers_lock = threading.Lock()
        self._closed = False
        self._health = Health(self.path)
        try:
            if not read_only:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            self._w = self._connect()
        except (OSError, sqlite3.Error) as exc:
            raise unusable_reason(self.path, exc) from None
        self._ckpt = None
        try:
            if integrity_check != "off":
                check_integrity(self._w, self.path, integrity_check == "full")
            if read_only:
                check_schema(self._w, self.path)
                return
            self._w.execute("PRAGMA journal_mode=WAL")
            # checkpoints (copying the WAL into the database file, with an fsync) run on their own thread
            # and connection, so a commit never waits for one
            self._w.execute("PRAGMA wal_autocheckpoint=0")
            self._w.executescript(_DDL)
            migrate(self._w, self.path)
            self._w.executescript(_DDL_AFTER_MIGRATION)
            self._w.commit()
            probe_write(self._w)
        except StorageUnusable:
            with contextlib.suppress(sqlite3.Error):
                self._w.close()
            raise
        except sqlite3.Error as exc:
            with contextlib.suppress(sqlite3.Error):
                self._w.close()
            raise unusable_reason(self.path, exc) from None
        self._stop_ckpt = threading.Event()
        self._ckpt = threading.Thread(target=self._checkpointer, name="abhsmc-sqlite-checkpoint", daemon=True)
        self._ckpt.start()

    # ------------------------------------------------------------------ connections
    def _connect(self) -> sqlite3.Connection:
        if self.read_only:  # (as_uri percent-encodes the path)
            return sqlite3.connect(self.path.resolve().as_uri() + "?mode=ro", uri=True, timeout=30.0,
                                   check_same_thread=False, isolation_level=None)
        conn = sqlite3.connect(self.path, timeout=30.0, check_same_thread=False, isolation_level=None)
        conn.execute("PRAGMA busy_timeout=30000")
        conn.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: a commit survives a process crash
        return conn

    def _checkpointer(self, interval_s: float = 1.0) -> None:
        conn = self._connect()
        try:
            while not self._stop_ckpt.wait(interval_s):
                try:
                    conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
                except sqlite3.Error as exc:  # busy or I/O trouble: try again next time
                    logging.getLogger("abhsmc.storage").debug("checkpoint skipped: %s", exc)
        finally:
            conn.close()

    def _reader(self) -> sqlite3.Connection:
        if self._closed:
            raise RuntimeError("storage is closed")
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = self._connect()
            conn.execute("PRAGMA query_only=ON")
            self._local.conn = conn
            with self._readers_lock:
                self._readers.append(conn)
        return conn

    @contextlib.contextmanager
    def transaction(self) -> Iterator[Transaction]:
        """Write transaction on the writer connection; commit on exit, rollback on an exception.

        A full disk, an I/O error or a corrupt page raises :class:`~backend.core.errors.StorageUnavailable`
        (nothing of the transaction is kept) and is reported by :meth:`condition` until a write succeeds.
        """
        with self._lock:
            if self._closed:
                raise RuntimeError("storage is closed")
            try:
                self._w.execute("BEGIN IMMEDIATE")
                try:
                    yield _SqliteTransaction(self._w)
                except BaseException:
                    if self._w.in_transaction:
                        with contextlib.suppress(sqlite3.Error):
                            self._w.execute("ROLLBACK")
                    raise
                self._w.execute("COMMIT")
            except sqlite3.Error as exc:
                if self._w.in_transaction:
                    with contextlib.suppress(sqlite3.Error):
                        self._w.execute("ROLLBACK")
                err = self._health.note(exc, write=True)
                if err is None:
                    raise
                raise err from exc
        self._health.wrote()

    def condition(self) -> dict[str, Any] | None:
        """None while the database works, else its problem (:meth:`Health.condition`)."""
        return self._health.condition()

    @contextlib.contextmanager
    def _reading(self) -> Iterator[None]:
        try:
            yield
        except sqlite3.Error as exc:
            err = self._health.note(exc, write=False)
            if err is None:
                raise
            raise err from exc

    def query(self, sql: str, params: Sequence[Any] = ()) -> list[tuple]:
        """Run a read-only statement on this thread's reader connection; rows as tuples. SQLite only (not
        part of :class:`Storage`): the methods below and diagnostics use it."""
        with self._reading():
            return self._reader().execute(sql, tuple(params)).fetchall()

    def close(self) -> None:
        if self._ckpt is not None:
            self._stop_ckpt.set()
            self._ckpt.join(5.0)
        with self._lock:
            if self._closed:
                return
            self._closed = True
            if not self.read_only:
                with contextlib.suppress(sqlite3.Error):
                    self._w.execute("PRAGMA optimize")
                    self._w.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            self._w.close()
        with self._readers_lock:
            for c in self._readers:
                with contextlib.suppress(sqlite3.Error):
                    c.close()
            self._readers.clear()

    # ------------------------------------------------------------------ writes
    def write_batch(self, batch: WriteBatch) -> None:
        """Write a whole batch in one transaction (all or nothing)."""
        if not len(batch):
            return
        with self.transaction() as tx:
            tx.write_batch(batch)

    def insert_telemetry(
        self, robot_id: str, samples: Iterable[dict[str, Any]], source: str, kind: str = "real",
        t_recv_s: float | None = None,
    ) -> int:
        """Store samples of one robot and commit before returning (the HTTP-ingest path)."""
        now = time.time() if t_recv_s is None else t_recv_s
        b = WriteBatch()
        for s in samples:
            b.telemetry.append((source, now, {**s, "robot_id": robot_id}))
        b.touch(robot_id, kind, source, now)
        self.write_batch(b)
        return len(b.telemetry)

    def prune(self, before_s: float) -> dict[str, int]:
        """Delete telemetry and events with ``t_wall_s < before_s``, and scans and changes received before it."""
        with self.transaction() as tx:
            n_t = tx._execute("DELETE FROM telemetry WHERE t_wall_s < ?", (before_s,))
            n_e = tx._execute("DELETE FROM events WHERE t_wall_s < ?", (before_s,))
            n_s = tx._execute("DELETE FROM scans WHERE t_s < ?", (before_s,))
            n_c = tx._execute("DELETE FROM changes WHERE t_s < ?", (before_s,))
        return {"telemetry": n_t, "events": n_e, "scans": n_s, "changes": n_c}

    # ------------------------------------------------------------------ reads
    def list_robots(self) -> list[dict[str, Any]]:
        rows = self.query(f"SELECT {', '.join(_ROBOT_COLUMNS)} FROM robots ORDER BY robot_id")
        return [dict(zip(_ROBOT_COLUMNS, r, strict=True)) for r in rows]

    def get_robot(self, robot_id: str) -> dict[str, Any] | None:
        rows = self.query(f"SELECT {', '.join(_ROBOT_COLUMNS)} FROM robots WHERE robot_id = ?", (robot_id,))
        return dict(zip(_ROBOT_COLUMNS, rows[0], strict=True)) if rows else None

    def telemetry(
        self, robot_id: str, start_s: float | None, end_s: float | None, columns: Sequence[str],
        limit: int | None = None, newest_first: bool = False, run_id: str | None = None,
    ) -> list[tuple]:
        """Rows ``(t_wall_s, *columns)`` of one robot in ``[start_s, end_s]``, oldest first; only those of
        ``run_id`` when it is given."""
        bad = [c for c in columns if c not in TELEMETRY_COLUMNS]
        if bad:
            raise ValueError(f"unknown telemetry column(s): {', '.join(bad)}")
        sql = f"SELECT {', '.join(('t_wall_s', *columns))} FROM telemetry"
        where, params = robot_time_range(robot_id, start_s, end_s)
        if run_id is not None:
            where += " AND run_id = ?"
            params.append(run_id)
        sql += where
        sql += " ORDER BY t_wall_s DESC" if newest_first else " ORDER BY t_wall_s"
        if limit is not None:
            sql += " LIMIT ?"
            params.append(int(limit))
        with self._reading():
            return [tuple(r) for r in self._reader().execute(sql, params).fetchall()]

    def telemetry_page(
        self, robot_id: str, start_s: float | None, end_s: float | None, limit: int,
        run_id: str | None = None, after: TelemetryCursor | None = None,
    ) -> TelemetryPage:
        """The extent of the page of at most ``limit`` rows of one robot in ``[start_s, end_s]`` after
        ``after`` (oldest first; ``run_id`` keeps one run). Reads the index only, not the rows."""
        if limit < 1:
            raise ValueError(f"limit must be >= 1, got {limit}")
        where, params = page_where(robot_id, start_s, end_s, run_id, after)
        probe = self.query(f"SELECT t_wall_s, rowid FROM telemetry{where} ORDER BY t_wall_s, rowid LIMIT 2 OFFSET ?",
                           [*params, int(limit) - 1])
        if len(probe) == 2:
            return TelemetryPage(int(limit), TelemetryCursor(float(probe[0][0]), int(probe[0][1])))
        n = self.query(f"SELECT COUNT(*) FROM telemetry{where}", params)[0][0]
        return TelemetryPage(int(n), None)

    def iter_telemetry(
        self, robot_id: str, start_s: float | None, end_s: float | None, columns: Sequence[str],
        run_id: str | None = None, after: TelemetryCursor | None = None, through: TelemetryCursor | None = None,
        chunk_rows: int = 5000,
    ) -> Iterator[list[tuple]]:
        """Rows ``(t_wall_s, *columns)`` after ``after`` and up to ``through`` (both optional), oldest
        first, as lists of at most ``chunk_rows`` rows fetched from one database cursor.

        Memory is one chunk whatever the range. The generator reads on a connection of its own (so it
        can be resumed on any thread, as a streamed response does) and closes it when exhausted or
        closed; it sees one consistent snapshot of the file (WAL) from its first chunk to its last.
        """
        bad = [c for c in columns if c not in TELEMETRY_COLUMNS]
        if bad:
            raise ValueError(f"unknown telemetry column(s): {', '.join(bad)}")
        if chunk_rows < 1:
            raise ValueError(f"chunk_rows must be >= 1, got {chunk_rows}")
        where, params = page_where(robot_id, start_s, end_s, run_id, after, through)
        sql = f"SELECT {', '.join(('t_wall_s', *columns))} FROM telemetry{where} ORDER BY t_wall_s, rowid"
        if self._closed:
            raise RuntimeError("storage is closed")
        return self._chunks(sql, params, int(chunk_rows))

    def _chunks(self, sql: str, params: list[Any], chunk_rows: int) -> Iterator[list[tuple]]:
        conn = self._connect()
        try:
            with self._reading():
                conn.execute("PRAGMA query_only=ON")
                conn.execute("BEGIN")  # one read snapshot for the whole iteration
                cur = conn.execute(sql, params)
            while True:
                time.sleep(0)  # between chunks: let a thread waiting for the interpreter lock (the writer) go on
                with self._reading():
                    rows = cur.fetchmany(chunk_rows)
                if not rows:
                    return
                yield rows
        finally:
            conn.close()

    def check_readable(self, robot_id: str, start_s: float | None, end_s: float | None,
                       run_id: str | None = None) -> None:
        """Read every telemetry and event row of the range once (index and table pages), so a streamed
        export meets a corrupt page here, before its first byte, rather than mid-file.

        Raises
        ------
        StorageUnavailable
            A page the range needs is corrupt (or cannot be read).
        """
        where, params = robot_time_range(robot_id, start_s, end_s)
        tel_where, tel_params = where, list(params)
        if run_id is not None:
            tel_where += " AND run_id = ?"
            tel_params.append(run_id)
        # x_m and detail are in no index: counting them fetches every row from the table itself
        self.query(f"SELECT COUNT(x_m), COUNT(run_id), COUNT(controller_id) FROM telemetry{tel_where}", tel_params)
        self.query(f"SELECT COUNT(detail) FROM events{where}", params)
        self.query("SELECT COUNT(payload) FROM latest WHERE robot_id = ?", (robot_id,))

    def runs(self, robot_id: str, limit: int = 1000) -> list[dict[str, Any]]:
        """The robot's runs, oldest first (the newest ``limit``): ``run_id`` (None for samples that
        carried none), ``first_s`` / ``last_s`` (``t_wall_s``) and ``samples``."""
        rows = self.query(
            "SELECT run_id, MIN(t_wall_s), MAX(t_wall_s), COUNT(*) FROM telemetry WHERE robot_id = ? "
            "GROUP BY run_id ORDER BY MIN(t_wall_s) DESC LIMIT ?",
            (robot_id, int(limit)),
        )
        return [{"run_id": r[0], "first_s": r[1], "last_s": r[2], "samples": int(r[3])} for r in reversed(rows)]

    def latest_telemetry(self, robot_id: str) -> dict[str, Any] | None:
        rows = self.query(
            f"SELECT {', '.join(TELEMETRY_COLUMNS)} FROM telemetry WHERE robot_id = ? "
            "ORDER BY t_wall_s DESC LIMIT 1",
            (robot_id,),
        )
        if not rows:
            return None
        return {k: v for k, v in zip(TELEMETRY_COLUMNS, rows[0], strict=True) if v is not None}

    def count_telemetry(self, robot_id: str | None = None) -> int:
        if robot_id is None:
            return int(self.query("SELECT COUNT(*) FROM telemetry")[0][0])
        return int(self.query("SELECT COUNT(*) FROM telemetry WHERE robot_id = ?", (robot_id,))[0][0])

    def events(
        self, robot_id: str, start_s: float | None, end_s: float | None, limit: int, kind: str | None = None
    ) -> list[dict[str, Any]]:
        """Events of one robot, oldest first (the newest ``limit`` of the range)."""
        sql = f"SELECT {', '.join(_EVENT_COLUMNS)} FROM events"
        where, params = robot_time_range(robot_id, start_s, end_s)
        sql += where
        if kind is not None:
            sql += " AND kind = ?"
            params.append(kind)
        sql += " ORDER BY t_wall_s DESC, id DESC LIMIT ?"
        params.append(int(limit))
        out = []
        for r in reversed(self.query(sql, params)):
            d = dict(zip(_EVENT_COLUMNS, r, strict=True))
            d["detail"] = json.loads(d["detail"])
            out.append(d)
        return out

    def telemetry_span(
        self, robot_id: str, start_s: float | None, end_s: float | None, run_id: str | None = None,
    ) -> tuple[float | None, float | None, int]:
        """``(first t_wall_s, last t_wall_s, samples)`` of the robot's telemetry in ``[start_s, end_s]``
        (either bound optional), only of ``run_id`` when given; ``(None, None, 0)`` without any."""
        where, params = robot_time_range(robot_id, start_s, end_s)
        if run_id is not None:
            where += " AND run_id = ?"
            params.append(run_id)
        first, last, n = self.query(f"SELECT MIN(t_wall_s), MAX(t_wall_s), COUNT(*) FROM telemetry{where}",
                                    params)[0]
        return first, last, int(n)

    def telemetry_rows_after(
        self, robot_id: str, first_s: float, last_s: float, run_id: str | None, after: tuple[float, int], limit: int,
    ) -> list[tuple]:
        """One page of the robot's telemetry in ``[first_s, last_s]`` (of ``run_id`` when given) ordered by
        ``(t_wall_s, rowid)``, after ``after`` = ``(t_wall_s, rowid)`` of the last row read
        (``(-inf, -1)`` first): rows ``(rowid, *TELEMETRY_COLUMNS)``, at most ``limit``."""
        where = "robot_id = ? AND t_wall_s >= ? AND t_wall_s <= ?"
        params: list[Any] = [robot_id, first_s, last_s]
        if run_id is not None:
            where += " AND run_id = ?"
            params.append(run_id)
        sql = (f"SELECT rowid, {', '.join(TELEMETRY_COLUMNS)} FROM telemetry WHERE {where} "
               "AND (t_wall_s > ? OR (t_wall_s = ? AND rowid > ?)) ORDER BY t_wall_s, rowid LIMIT ?")
        last_t, last_id = after
        return self.query(sql, (*params, last_t, last_t, last_id, int(limit)))

    def events_after(
        self, robot_id: str, first_s: float, last_s: float, after: tuple[float, int], limit: int,
    ) -> list[tuple]:
        """One page of the robot's events in ``[first_s, last_s]`` ordered by ``(t_wall_s, id)``, after
        ``after`` = ``(t_wall_s, id)``: rows ``(id, t_wall_s, t_robot_s, kind, detail, source)`` (``detail``
        as stored JSON text), at most ``limit``."""
        sql = ("SELECT id, t_wall_s, t_robot_s, kind, detail, source FROM events WHERE robot_id = ? AND "
               "t_wall_s >= ? AND t_wall_s <= ? AND (t_wall_s > ? OR (t_wall_s = ? AND id > ?)) "
               "ORDER BY t_wall_s, id LIMIT ?")
        last_t, last_id = after
        return self.query(sql, (robot_id, first_s, last_s, last_t, last_t, last_id, int(limit)))

    def scans_after(self, robot_id: str, first_s: float, last_s: float, after: tuple[float, int],
                    limit: int) -> list[tuple[int, float, str]]:
        """One page of the robot's stored scans in ``[first_s, last_s]`` ordered by ``(t_s, id)``, after
        ``after`` = ``(t_s, id)``: rows ``(id, t_s, LaserScan JSON)``, at most ``limit``."""
        sql = ("SELECT id, t_s, payload FROM scans WHERE robot_id = ? AND t_s >= ? AND t_s <= ? AND "
               "(t_s > ? OR (t_s = ? AND id > ?)) ORDER BY t_s, id LIMIT ?")
        last_t, last_id = after
        return self.query(sql, (robot_id, first_s, last_s, last_t, last_t, last_id, int(limit)))

    def tree_leaves(self) -> list[tuple[str, str]]:
        """Every leaf of the JSON tree as ``(path, JSON text)``."""
        return self.query("SELECT path, value FROM firebase_nodes")
