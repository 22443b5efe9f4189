"""Heavy reads run on the budget's own few threads, and the service shortens the GIL switch interval."""

from __future__ import annotations

import asyncio
import sys
import threading

import pytest
from fastapi import HTTPException

from backend.core.budget import READER_THREADS, ReadBudget
from backend.core.components import GIL_SWITCH_INTERVAL_S


def test_a_history_read_runs_on_a_reader_thread_and_its_refusal_reaches_the_caller():
    budget = ReadBudget(4, 2**20)
    try:
        assert budget.run(lambda: threading.current_thread().name).startswith("heavy-read")
        held = [budget.take(0, "export") for _ in range(4)]

        def read():
            with budget.take(0, "history read"):
                return "read"

        with pytest.raises(HTTPException) as exc:
            budget.run(read)
        assert exc.value.status_code == 503
        for lease in held:
            lease.release()
        assert budget.run(read) == "read"
    finally:
        budget.close()


def test_streams_share_at_most_the_reader_threads_chunk_by_chunk():
    budget = ReadBudget(8, 2**30)
    seen: set[str] = set()

    def chunks(k: int):
        for i in range(20):
            seen.add(threading.current_thread().name)
            yield f"{k}:{i}"

    async def drain(k: int) -> list[str]:
        lease = budget.take(0, "CSV export")
        return [c async for c in lease.stream(chunks(k))]

    async def main():
        return await asyncio.gather(*(drain(k) for k in range(6)))

    try:
        out = asyncio.run(main())
        assert out == [[f"{k}:{i}" for i in range(20)] for k in range(6)]
        assert budget.stats()["running"] == 0  # every lease given back at its stream's end
        assert 1 <= len(seen) <= READER_THREADS
        assert all(name.startswith("heavy-read") for name in seen)
    finally:
        budget.close()


def test_the_running_service_switches_threads_at_most_every_millisecond(tmp_path):
    from service_support import LiveServer

    before = sys.getswitchinterval()
    try:
        sys.setswitchinterval(0.005)
        server = LiveServer(tmp_path)  # started at once
        try:
            assert sys.getswitchinterval() == pytest.approx(GIL_SWITCH_INTERVAL_S)
        finally:
            server.stop()
    finally:
        sys.setswitchinterval(before)


def test_with_every_slot_taken_heavy_reads_are_refused_before_the_database_is_asked(tmp_path):
    from service_support import INGEST, LiveServer

    srv = LiveServer(tmp_path, max_heavy_reads=1, ingest_rate_hz=0, ingest_token_rate_hz=0, zenoh_enabled=False)
    storage = srv.parts.storage
    asked: list[str] = []
    names = ("telemetry_page", "check_readable", "telemetry_span", "telemetry_rows_after", "iter_telemetry")
    real = {n: getattr(storage, n) for n in names}

    def counted(name):
        def call(*a, **k):
            asked.append(name)
            return real[name](*a, **k)
        return call

    try:
        for i in range(20):
            r = srv.http.post("/api/robots/p1/telemetry", json={"t": 1.0 + i * 0.1, "v": 0.1},
                              headers={"Authorization": f"Bearer {INGEST}"})
            assert r.status_code == 200
        paths = ["/api/robots/p1/telemetry", "/api/robots/p1/telemetry.csv", "/api/robots/p1/export.mcap",
                 "/api/robots/p1/replay"]
        for n in names:
            setattr(storage, n, counted(n))
        held = srv.parts.reads.take(0, "export")  # the one slot, taken
        for path in paths:
            r = srv.http.get(path)
            assert r.status_code == 503, (path, r.text)
            assert r.headers["Retry-After"].isdigit()
            assert "ABHSMC_MAX_HEAVY_READS" in r.json()["detail"]
        assert asked == []  # nothing counted, no page checked: the refusals cost the database nothing
        held.release()
        for path in paths:
            assert srv.http.get(path).status_code == 200, path
        assert asked  # and once a slot is free the reads reach the database as before
        assert srv.parts.reads.stats()["running"] == 0
    finally:
        for n, f in real.items():
            setattr(storage, n, f)
        srv.stop()
