"""A database that cannot store or serve, against a real service on loopback: a full disk answers 503 with
its reason, shows in /api/health and /api/stats and heals by itself; a file with corrupt interior pages
stops ``abhsmc serve`` with exit status 3 and one line, and a read that meets a corrupt page answers 503
instead of a broken CSV or MCAP stream."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from conftest import CONTROL, INGEST
from support import AppServer

ING = {"Authorization": f"Bearer {INGEST}"}
VIEW = {"Authorization": f"Bearer {CONTROL}"}
REPO = Path(__file__).resolve().parents[2]


def _settings(tmp_path, **overrides):
    from backend.core.settings import Settings

    values = dict(data_dir=tmp_path, ingest_token=INGEST, control_token=CONTROL, zenoh_enabled=False,
                  foxglove_enabled=False, retention_days=0)
    values.update(overrides)
    return Settings(**values)


def _batch(n: int, t0: float = 1.0) -> list[dict]:
    return [{"t": t0 + i * 0.01, "x": 0.001 * i, "y": 0.5, "theta": 0.1, "run_id": f"run-{i % 7}"} for i in range(n)]


def _set_max_pages(storage, pages: int) -> None:
    # SQLite's own limit on the file's size: past it every write fails with SQLITE_FULL ("database or disk
    # is full"), exactly as on a full disk
    with storage._lock:
        storage._w.execute(f"PRAGMA max_page_count = {int(pages)}")


def test_a_full_disk_answers_503_with_its_reason_and_heals_by_itself(tmp_path):
    from backend.app import create_app
    from backend.core.storage import SqliteStorage

    settings = _settings(tmp_path)
    storage = SqliteStorage(settings.db_path)
    with AppServer(create_app(settings, storage)) as srv, httpx.Client(base_url=srv.url, timeout=30.0) as http:
        assert http.post("/api/robots/r1/telemetry", json=_batch(10), headers=ING).status_code == 200
        assert http.get("/api/health").json()["status"] == "ok"
        pages = storage.query("PRAGMA page_count")[0][0]
        _set_max_pages(storage, pages)

        r = http.post("/api/robots/r1/telemetry", json=_batch(1500, 100.0), headers=ING)
        assert r.status_code == 503, r.text
        assert r.json()["storage"] == "full" and "full" in r.json()["detail"]
        assert int(r.headers["Retry-After"]) >= 1
        health = http.get("/api/health").json()
        assert health["status"] == "degraded" and health["storage"]["problem"] == "full"
        assert http.get("/api/stats", headers=VIEW).json()["storage"]["problem"] == "full"
        r = http.put("/big.json", json={"v": "x" * 200_000}, headers=ING)
        assert r.status_code == 503 and r.headers["content-type"].startswith("application/json")
        # reads still work
        assert http.get("/api/robots/r1/telemetry.csv", headers=VIEW).text.count("\n") == 11

        _set_max_pages(storage, 1 << 30)  # space is back
        assert http.post("/api/robots/r1/telemetry", json=_batch(1500, 100.0), headers=ING).status_code == 200
        health = http.get("/api/health").json()
        assert health["status"] == "ok" and health["storage"] is None
        assert http.get("/api/robots/r1/telemetry.csv", headers=VIEW).text.count("\n") == 1511


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0 or not Path("/proc/mounts").exists(),
                    reason="mounting a tmpfs needs root")
def test_a_real_full_tmpfs_answers_503_and_heals(tmp_path):
    from backend.app import create_app

    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        settings = _settings(mnt / "data")
        with AppServer(create_app(settings)) as srv, httpx.Client(base_url=srv.url, timeout=30.0) as http:
            filler = mnt / "filler"
            with open(filler, "wb", buffering=0) as f:  # fill the disk up (unbuffered: closing has nothing left to write)
                try:
                    while True:
                        f.write(b"\0" * 65536)
                except OSError:
                    pass
            statuses = [http.post("/api/robots/r1/telemetry", json=_batch(1500, 1.0 + 100 * k), headers=ING)
                        .status_code for k in range(4)]
            assert 503 in statuses and 500 not in statuses, statuses
            assert http.get("/api/health").json()["status"] == "degraded"
            filler.unlink()
            assert http.post("/api/robots/r1/telemetry", json=_batch(100, 900.0), headers=ING).status_code == 200
            assert http.get("/api/health").json()["status"] == "ok"
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _filled_database(tmp_path) -> Path:
    from backend.core.storage import SqliteStorage, WriteBatch

    db = tmp_path / "abhsmc.sqlite3"
    st = SqliteStorage(db)
    for rid in ("bad", "good"):
        b = WriteBatch()
        for s in _batch(3000):
            b.telemetry.append(("http", 1.0, {**{"t_robot_s": s["t"], "t_wall_s": s["t"], "x_m": s["x"],
                                                 "run_id": s["run_id"]}, "robot_id": rid}))
        b.touch(rid, "real", "http", 1.0)
        st.write_batch(b)
    st.close()
    return db


def _corrupt(db: Path, pagetype: str, which: float) -> None:
    """Overwrite one page of the telemetry table (``which`` = its position among those pages, 0..1)."""
    conn = sqlite3.connect(db)
    size = conn.execute("PRAGMA page_size").fetchone()[0]
    pages = [r[0] for r in conn.execute("SELECT pageno FROM dbstat WHERE name='telemetry' AND pagetype=? "
                                        "ORDER BY pageno", (pagetype,))]
    conn.close()
    assert pages, pagetype
    page = pages[int(which * (len(pages) - 1))]
    with open(db, "r+b") as f:
        f.seek((page - 1) * size + 8)
        f.write(b"\xa5" * (size - 16))


def test_corrupt_interior_pages_stop_serve_with_exit_3_and_one_line(tmp_path):
    db = _filled_database(tmp_path)
    _corrupt(db, "internal", 0.0)
    env = {**os.environ, "PYTHONPATH": str(REPO), "ABHSMC_ZENOH_ENABLED": "false",
           "ABHSMC_FOXGLOVE_ENABLED": "false", "ABHSMC_INGEST_TOKEN": INGEST, "ABHSMC_CONTROL_TOKEN": CONTROL}
    for extra in ([], ["--integrity-check", "full"]):
        proc = subprocess.run([sys.executable, "-m", "abhsmc", "serve", "--port", "0", "--data-dir", str(tmp_path),
                               *extra], env=env, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 3, (proc.returncode, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "failed its start-up check" in lines[0] and str(db) in lines[0], proc.stderr
        assert "Traceback" not in proc.stderr


def test_a_read_that_meets_a_corrupt_page_answers_503_not_a_broken_stream(tmp_path):
    from backend.app import create_app

    db = _filled_database(tmp_path)
    _corrupt(db, "leaf", 0.25)  # a page of the first robot's rows
    settings = _settings(tmp_path, integrity_check="off")
    with AppServer(create_app(settings)) as srv, httpx.Client(base_url=srv.url, timeout=30.0) as http:
        for path in ("/api/robots/bad/telemetry.csv", "/api/robots/bad/export.mcap",
                     "/api/robots/bad/telemetry?fields=x_m&start_s=0"):
            r = http.get(path, headers=VIEW)
            assert r.status_code == 503, (path, r.status_code, r.text[:200])
            assert r.json()["storage"] == "corrupt" and "corrupt" in r.json()["detail"]
        # the other robot's rows are on sound pages
        r = http.get("/api/robots/good/telemetry.csv?fields=x_m", headers=VIEW)
        assert r.status_code == 200 and r.text.count("\n") == 3001
        health = http.get("/api/health").json()
        assert health["status"] == "degraded" and health["storage"]["problem"] == "corrupt"
