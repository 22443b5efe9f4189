"""The health of the SQLite file: why it cannot be opened (:class:`StorageUnusable`, exit 3 at start-up),
why a running service cannot read or write it (:func:`unavailable_reason`, 503), the start-up checks, and
the problem in force (:class:`Health`, shown in ``/api/health`` and ``/api/stats``)."""

from __future__ import annotations

import logging
import os
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any

from backend.core.errors import StorageUnavailable


class StorageUnusable(Exception):
    """The database file cannot be used at all: corrupt, read-only, or its directory cannot be written.

    Raised when the storage is opened, before anything is served; ``str(exc)`` is one line naming the
    file, what is wrong and what to do (``abhsmc serve`` prints it and exits with status 3).

    Attributes
    ----------
    path : Path
        The database file.
    problem : str
        What is wrong (``"corrupt"``, ``"read-only"``, ``"directory"``, ``"locked"``, ``"full"``).
    """

    def __init__(self, path: Path, problem: str, message: str):
        super().__init__(message)
        self.path = path
        self.problem = problem


def _writable_dir(directory: Path) -> bool:
    return os.access(directory, os.W_OK | os.X_OK)


def unusable_reason(path: Path, exc: BaseException) -> StorageUnusable:
    """The :class:`StorageUnusable` an error raised while opening ``path`` stands for."""
    text = str(exc)
    low = text.lower()
    directory = path.parent
    if isinstance(exc, OSError):
        what = exc.strerror or text
        return StorageUnusable(path, "directory", f"cannot create the data directory {directory} ({what}); "
                               "create it writable for this user, or choose another --data-dir")
    if "readonly" in low or "read-only" in low or "unable to open" in low:
        if not _writable_dir(directory):
            return StorageUnusable(path, "read-only", f"database {path}: its directory {directory} is not "
                                   "writable (SQLite writes its -wal and -shm files beside the database); make "
                                   "the directory writable for this user, or choose another --data-dir")
        return StorageUnusable(path, "read-only", f"database {path} is read-only ({text}); make the file "
                               "writable for this user (e.g. chmod u+w), or choose another --data-dir")
    if "locked" in low or "busy" in low:
        return StorageUnusable(path, "locked", f"database {path} is in use by another process ({text}); stop "
                               "the other service using this data directory, or choose another --data-dir")
    if "disk is full" in low or "disk i/o" in low:
        return StorageUnusable(path, "full", f"database {path}: {text}; free space on its disk, or choose "
                               "another --data-dir")
    return StorageUnusable(path, "corrupt", f"database {path} is not a usable SQLite database ({text}); move "
                           "it aside (keep it for recovery) or restore a backup; a new empty database is "
                           "created on the next start")


# SQLite's primary result codes (``sqlite3.Error.sqlite_errorcode & 0xff``)
_SQLITE_IOERR, _SQLITE_CORRUPT, _SQLITE_FULL, _SQLITE_NOTADB = 10, 11, 13, 26


def unavailable_reason(path: Path, exc: BaseException) -> StorageUnavailable | None:
    """The :class:`~backend.core.errors.StorageUnavailable` (503) a database error of a running service
    stands for (disk full, a corrupt page, an I/O error), or None for any other error."""
    code = getattr(exc, "sqlite_errorcode", None)
    primary = code & 0xFF if isinstance(code, int) else None
    low = str(exc).lower()
    if primary == _SQLITE_FULL or "disk is full" in low:
        return StorageUnavailable(f"the disk of the database {path} is full ({exc}); nothing was stored. Free "
                                  "space on it: the service resumes storing by itself", "full", 30.0)
    if primary in (_SQLITE_CORRUPT, _SQLITE_NOTADB) or "malformed" in low:
        return StorageUnavailable(f"the database {path} is corrupt where this request needs it ({exc}); stop "
                                  "the service, move the file aside and restore a backup (abhsmc serve "
                                  "--integrity-check full lists the damage)", "corrupt", 3600.0)
    if primary == _SQLITE_IOERR or "disk i/o" in low:
        return StorageUnavailable(f"the database {path} could not be read or written ({exc}); check its disk",
                                  "io", 30.0)
    return None


def check_integrity(conn: sqlite3.Connection, path: Path, full: bool) -> None:
    """``PRAGMA quick_check`` (or ``integrity_check``) on ``conn``: raise :class:`StorageUnusable` naming
    the first problem SQLite reports."""
    pragma = "integrity_check" if full else "quick_check"
    rows = conn.execute(f"PRAGMA {pragma}(3)").fetchall()
    found = [str(r[0]) for r in rows]
    if found != ["ok"]:
        first = " ".join(found[0].split())[:200]
        raise StorageUnusable(path, "corrupt", f"database {path} failed its start-up check ({pragma}: "
                              f"{first}{'; ...' if len(found) > 1 else ''}); move it aside (keep it for "
                              "recovery, e.g. sqlite3 .recover) or restore a backup; a new empty database is "
                              "created on the next start")


def probe_write(conn: sqlite3.Connection) -> None:
    """Write the header's ``user_version`` back unchanged, rolled back: SQLite opens a file it may not
    write read-only and, when the schema is already there, nothing before this would write."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        version = int(conn.execute("PRAGMA user_version").fetchone()[0])
        conn.execute(f"PRAGMA user_version = {version}")
    finally:
        conn.execute("ROLLBACK")


class Health:
    """The problem in force of one database file: the newest write failure (disk full, I/O) until a write
    succeeds again, and the first corrupt page a read met (until the service restarts on a repaired file)."""

    def __init__(self, path: Path):
        self.path = path
        self._lock = threading.Lock()
        self._write_problem: dict[str, Any] | None = None
        self._read_problem: dict[str, Any] | None = None

    def note(self, exc: BaseException, write: bool) -> StorageUnavailable | None:
        """Translate ``exc`` (:func:`unavailable_reason`) and remember it for :meth:`condition`."""
        err = unavailable_reason(self.path, exc)
        if err is not None:
            entry = {"problem": err.problem, "message": str(err), "since_s": time.time(),
                     "during": "write" if write else "read"}
            with self._lock:
                if write and err.problem != "corrupt":
                    old = self._write_problem
                    self._write_problem = entry if old is None or old["problem"] != err.problem else old
                else:
                    self._read_problem = self._read_problem or entry
        return err

    def wrote(self) -> None:
        """A write succeeded: a write failure in force is over."""
        if self._write_problem is not None:
            with self._lock:
                if self._write_problem is not None:
                    logging.getLogger("abhsmc.storage").warning("database %s: writes work again after %s",
                                                                self.path, self._write_problem["problem"])
                    self._write_problem = None

    def condition(self) -> dict[str, Any] | None:
        """None while the database works; else ``{"problem": "full"|"io"|"corrupt", "message", "since_s",
        "during": "write"|"read"}``: the current write failure, else the first corrupt page a read met."""
        with self._lock:
            problem = self._write_problem or self._read_problem
            return dict(problem) if problem else None


__all__ = ["Health", "StorageUnusable", "check_integrity", "probe_write", "unavailable_reason", "unusable_reason"]
