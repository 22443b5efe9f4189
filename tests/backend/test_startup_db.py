"""An unusable database stops ``abhsmc serve`` and ``abhsmc demo`` at start-up with ONE line on stderr
(the file, what is wrong, what to do), no traceback, exit status 3, and the file left as it was:
random bytes, a truncated SQLite file, a read-only file, a read-only directory. Real processes.

When the tests run as root, the commands run without the capabilities that let root write a file or
directory whatever its mode bits say (``setpriv`` drops CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH and
CAP_FOWNER), so a read-only file is read-only to them as it is to any user."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from support import free_port

from abhsmc.errors import EXIT_DATA_STORE
from backend.core.settings import DB_FILENAME
from backend.core.storage import SqliteStorage, StorageUnusable

ROOT = os.geteuid() == 0
#: run as root without the permission-bypassing capabilities
UNPRIVILEGED = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search,-fowner", "--"] if ROOT else []


@pytest.fixture
def shared_dir(tmp_path):
    """A scratch directory; made writable again at the end so it can be removed."""
    yield tmp_path
    for p in [tmp_path, *tmp_path.rglob("*")]:
        if p.is_dir():
            p.chmod(0o755)


def _good_db(path: Path, samples: int = 3000) -> bytes:
    s = SqliteStorage(path)
    s.insert_telemetry("r1", [{"t_robot_s": float(i), "v_mps": 0.1} for i in range(samples)], "http")
    s.close()
    return path.read_bytes()


def _make(kind: str, data_dir: Path) -> Path:
    """A data directory whose database is unusable in the way ``kind`` says; returns the database path."""
    data_dir.mkdir(parents=True, exist_ok=True)
    db = data_dir / DB_FILENAME
    if kind == "random":
        db.write_bytes(os.urandom(8192))
    elif kind == "truncated":
        good = _good_db(data_dir / "whole.sqlite3")
        (data_dir / "whole.sqlite3").unlink()
        db.write_bytes(good[: len(good) * 3 // 4 // 4096 * 4096])
    elif kind == "header_only":
        db.write_bytes(_good_db(data_dir / "whole.sqlite3")[:100])
        (data_dir / "whole.sqlite3").unlink()
    elif kind == "readonly_file":
        _good_db(db)
        db.chmod(0o444)
    elif kind == "readonly_dir":
        _good_db(db)
        data_dir.chmod(0o555)
    else:  # pragma: no cover
        raise ValueError(kind)
    return db


def _run(command: list[str], repo_root: Path, cwd: Path, timeout: float = 90.0) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ABHSMC_")}
    env.update(PYTHONPATH=str(repo_root), ABHSMC_ZENOH_ENABLED="false", PYTHONDONTWRITEBYTECODE="1",
               NUMBA_CACHE_DIR=str(cwd / "numba-cache"))
    return subprocess.run([*UNPRIVILEGED, sys.executable, "-m", "abhsmc.cli", *command], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


EXPECT = {
    "random": ("is not a usable SQLite database", "file is not a database", "move it aside"),
    "truncated": ("is not a usable SQLite database", "malformed", "move it aside"),
    "header_only": ("is not a usable SQLite database", "malformed", "move it aside"),
    "readonly_file": ("is read-only", "make the file writable", "--data-dir"),
    "readonly_dir": ("is not writable", "make the directory writable", "--data-dir"),
}


def _assert_one_line(result: subprocess.CompletedProcess, db: Path, kind: str, prefix: str) -> None:
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert result.returncode == EXIT_DATA_STORE, (result.returncode, result.stderr)
    assert len(lines) == 1, result.stderr
    (line,) = lines
    assert line.startswith(prefix) and str(db) in line, line
    for part in EXPECT[kind]:
        assert part in line, (part, line)
    assert "Traceback" not in result.stderr + result.stdout


@pytest.mark.parametrize("kind", list(EXPECT))
def test_serve_refuses_an_unusable_database_in_one_line(kind, shared_dir, repo_root):
    data_dir = shared_dir / "data"
    db = _make(kind, data_dir)
    before = db.read_bytes()
    result = _run(["serve", "--port", str(free_port()), "--data-dir", str(data_dir)], repo_root, shared_dir)
    _assert_one_line(result, db, kind, "abhsmc serve: error: database ")
    assert db.read_bytes() == before, "the file is left exactly as it was"
    assert not (data_dir / (DB_FILENAME + "-wal")).exists() or kind == "readonly_file"


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["random", "readonly_dir"])
def test_demo_refuses_an_unusable_database_before_starting_anything(kind, shared_dir, repo_root):
    data_dir = shared_dir / "data"
    db = _make(kind, data_dir)
    before = db.read_bytes()
    result = _run(["demo", "--port", "0", "--data-dir", str(data_dir)], repo_root, shared_dir)
    _assert_one_line(result, db, kind, "abhsmc demo: error: database ")
    assert "ABHSMC demo is running" not in result.stdout
    assert db.read_bytes() == before


def test_a_directory_that_cannot_be_created(shared_dir, repo_root):
    parent = shared_dir / "locked"
    parent.mkdir()
    parent.chmod(0o555)
    data_dir = parent / "data"
    result = _run(["serve", "--port", str(free_port()), "--data-dir", str(data_dir)], repo_root, shared_dir)
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert result.returncode == EXIT_DATA_STORE and len(lines) == 1, result.stderr
    assert f"cannot create the data directory {data_dir}" in lines[0] and "--data-dir" in lines[0]


def test_storage_error_says_what_is_wrong_and_a_moved_aside_file_is_replaced(tmp_path):
    db = tmp_path / DB_FILENAME
    db.write_bytes(b"SQLite format 3\x00" + os.urandom(4000))
    with pytest.raises(StorageUnusable) as exc:
        SqliteStorage(db)
    assert exc.value.problem == "corrupt" and exc.value.path == db
    db.rename(tmp_path / "aside.sqlite3")  # what the message tells the user to do
    s = SqliteStorage(db)
    assert s.count_telemetry() == 0
    s.close()


def test_a_database_in_use_is_told_apart_from_a_corrupt_one(tmp_path):
    """The classification of SQLite's "locked" error (another service on the same data directory)."""
    import sqlite3

    from backend.core.storage import unusable_reason

    err = unusable_reason(tmp_path / DB_FILENAME, sqlite3.OperationalError("database is locked"))
    assert err.problem == "locked" and "another process" in str(err) and "not a usable" not in str(err)
