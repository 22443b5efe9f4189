"""Batched storage writer: one thread, one transaction per batch.

Zenoh samples are enqueued without waiting (:meth:`BatchWriter.put_telemetry_rows` etc.) and committed
by the writer thread in batches by time: a commit holds what arrived within ``gather_s`` of its first
item (at most ``max_batch`` rows), so at any rate there are at most about ``1 / gather_s`` commits a
second and each costs its fixed part (transaction, robots table, write-ahead log append) once for many
samples, while the thread sleeps in between instead of competing for the interpreter lock. When the
writer is behind (its next item already waited longer than ``gather_s``) it commits at once, and an HTTP
batch waiting for its commit (:meth:`submit`) is never held back. The time from enqueue to commit is
measured (``stats()["commit_delay_p99_s"]``, ``["max_commit_delay_s"]``).

The queue of those best-effort puts is bounded twice: in bytes (``max_queue_bytes``, an estimate of the
memory each queued item holds) and in time (``max_queue_delay_s``: while the item the writer takes next
waited longer than this, the disk is not keeping up). A put past either bound is dropped and counted
(``stats()["dropped_telemetry"]``, ``["dropped_items"]``), so a flood faster than the disk can never
grow the service's memory nor the commit delay without bound.

The HTTP path uses :meth:`BatchWriter.submit` which returns a :class:`concurrent.futures.Future` that
resolves only after the rows are committed (answer 2xx only then); concurrent HTTP requests share
commits (group commit).
"""

from __future__ import annotations

import concurrent.futures
import logging
import queue
import threading
import time
from collections import deque
from typing import Any

from backend.core.storage import Storage, WriteBatch

log = logging.getLogger("abhsmc.writer")

_STOP = object()

#: estimated memory of one queued telemetry sample (a dict of about 20 fields, its floats and strings)
#: [bytes]; measured with tracemalloc over 10^5 samples from the zenoh path: 1.3-1.5 kB
SAMPLE_BYTES = 1500
#: estimated overhead of one queued item besides its samples or text [bytes]
ITEM_BYTES = 200
#: default bound of the best-effort queue [bytes] (about 22,000 samples)
MAX_QUEUE_BYTES = 32 * 1024 * 1024
#: default bound of the time an item may wait in the queue before best-effort puts are dropped [s]
MAX_QUEUE_DELAY_S = 0.5
#: the time bound applies once the queue holds this much [bytes] (about 700 samples): a robot at a few
#: hundred samples/s never loses one to a disk that stalls for a moment
DELAY_BOUND_FROM_BYTES = 1024 * 1024
#: default time over which best-effort items are gathered into one commit [s]
GATHER_S = 0.02


class BatchWriter:
    """Single writer thread in front of a :class:`~backend.core.storage.Storage`."""

    def __init__(self, storage: Storage, max_batch: int = 5000, max_queue_bytes: int = MAX_QUEUE_BYTES,
                 max_queue_delay_s: float = MAX_QUEUE_DELAY_S, gather_s: float = GATHER_S):
        self.storage = storage
        self.gather_s = float(gather_s)
        self.max_batch = int(max_batch)
        self.max_queue_bytes = int(max_queue_bytes)
        self.max_queue_delay_s = float(max_queue_delay_s)
        #: enqueue time (monotonic) of the item at the head of the queue (the one the writer took last,
        #: or the first put into an empty queue)
        self._taken_t = float("inf")
        self._last_write_s = 0.0
        #: estimated bytes held by the queue (best-effort puts and HTTP batches alike)
        self.queued_bytes = 0
        self.dropped_telemetry = 0
        self.dropped_items = 0
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="abhsmc-writer", daemon=True)
        self._started = False
        self._lock = threading.Lock()
        self.enqueued = 0
        self.committed_telemetry = 0
        self.failed_telemetry = 0
        self.batches = 0
        self.max_commit_delay_s = 0.0
        self.max_batch_seen = 0
        self.write_s = 0.0
        self._delays: deque[tuple[float, int]] = deque(maxlen=100_000)
        self.write_cpu_s = 0.0
        self.last_error: str | None = None

    def start(self) -> None:
        if not self._started:
            self._started = True
            self._thread.start()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Commit everything queued, then stop the thread."""
        if self._started and self._thread.is_alive():
            self._q.put((_STOP, None, time.monotonic(), 0))
            self._thread.join(timeout_s)

    # ---------------------------------------------------------------- producers (any thread)
    def _offer(self, tag: str, payload: Any, nbytes: int, n_samples: int = 0) -> bool:
        """Queue a best-effort item unless the queue would hold more than ``max_queue_bytes``, or the
        items the writer takes now waited longer than ``max_queue_delay_s``."""
        now = time.monotonic()
        with self._lock:
            # the wait of the queue's head plus the last commit's duration: what a new item would wait
            lagging = (self.queued_bytes > DELAY_BOUND_FROM_BYTES
                       and now - self._taken_t + self._last_write_s > self.max_queue_delay_s)
            if lagging or self.queued_bytes + nbytes > self.max_queue_bytes:
                self.dropped_items += 1
                self.dropped_telemetry += n_samples
                return False
            if self.queued_bytes == 0:  # the queue was empty: this item is its head
                self._taken_t = now
            self.queued_bytes += nbytes
            self.enqueued += n_samples
        self._q.put((tag, payload, now, nbytes))
        return True

    def put_telemetry(self, robot_id: str, sample: dict[str, Any], source: str, kind: str | None = None,
                      t_recv_s: float | None = None) -> bool:
        """Queue one sample; False if the queue is full (the sample is dropped and counted)."""
        return self._offer("t", (robot_id, sample, source, kind, t_recv_s or time.time()),
                           ITEM_BYTES + SAMPLE_BYTES, 1)

    def put_telemetry_many(self, items: list[tuple[str, dict[str, Any]]], source: str, t_recv_s: float,
                           kind: str | None = None) -> bool:
        """Enqueue ``(robot_id, sample)`` pairs as one queue item; False if it was dropped (queue full)."""
        return self._offer("m", (items, source, kind, t_recv_s), ITEM_BYTES + SAMPLE_BYTES * len(items), len(items))

    def put_telemetry_rows(self, rows: list[tuple], robot_ids: set[str], source: str, t_recv_s: float,
                           kind: str | None = None) -> bool:
        """Enqueue samples already in their stored form (:attr:`WriteBatch.rows`) of the robots
        ``robot_ids`` as one queue item; False if it was dropped (queue full)."""
        return self._offer("r", (rows, robot_ids, source, kind, t_recv_s), ITEM_BYTES + SAMPLE_BYTES * len(rows),
                           len(rows))

    def put_latest(self, robot_id: str, topic: str, t_s: float, text: str, source: str = "zenoh",
                   kind: str | None = None) -> bool:
        return self._offer("l", (robot_id, topic, t_s, text, source, kind), ITEM_BYTES + len(text))

    def put_scan(self, robot_id: str, t_s: float, text: str) -> bool:
        """Queue one scan (LaserScan JSON) for the scans table; False if dropped (queue full)."""
        return self._offer("s", (robot_id, t_s, text), ITEM_BYTES + len(text))

    def put_change(self, robot_id: str, topic: str, t_s: float, text: str) -> bool:
        """Queue one changed message (JSON) for the changes table; False if dropped (queue full)."""
        return self._offer("c", (robot_id, topic, t_s, text), ITEM_BYTES + len(text))

    def put_event(self, robot_id: str, t_wall_s: float, t_robot_s: float | None, kind: str,
                  detail: dict[str, Any], source: str = "robot") -> bool:
        return self._offer("e", (robot_id, t_wall_s, t_robot_s, kind, detail, source),
                           ITEM_BYTES + 100 * (1 + len(detail)))

    def submit(self, batch: WriteBatch) -> concurrent.futures.Future:
        """Commit ``batch`` (with whatever else is queued); the future resolves after the commit."""
        fut: concurrent.futures.Future = concurrent.futures.Future()
        if not self._started or not self._thread.is_alive():
            fut.set_exception(RuntimeError("the storage writer is not running"))
            return fut
        nbytes = ITEM_BYTES + SAMPLE_BYTES * batch.samples + sum(len(x[3]) for x in batch.latest)
        with self._lock:  # never dropped: the caller waits for the commit (back-pressure on HTTP clients)
            if self.queued_bytes == 0:
                self._taken_t = time.monotonic()
            self.enqueued += batch.samples
            self.queued_bytes += nbytes
        self._q.put(("b", (batch, fut), time.monotonic(), nbytes))
        return fut

    def flush(self, timeout_s: float = 10.0) -> bool:
        """Wait until everything enqueued before this call is committed."""
        fut = self.submit(WriteBatch())
        try:
            fut.result(timeout_s)
            return True
        except Exception:
            return False

    # ---------------------------------------------------------------- writer thread
    def _run(self) -> None:
        stop = False
        while not stop:
            try:
                item = self._q.get(timeout=0.5)
            except queue.Empty:
                continue
            batch = WriteBatch()
            futures: list[concurrent.futures.Future] = []
            first_t = item[2]
            n = 0
            taken = 0
            while True:
                tag, payload, t_enq, nbytes = item
                self._taken_t = t_enq
                taken += nbytes
                if tag is _STOP:
                    stop = True
                elif tag == "r":
                    rows, robot_ids, source, kind, t_recv = payload
                    batch.rows.extend(rows)
                    for robot_id in robot_ids:
                        batch.touch(robot_id, kind, source, t_recv)
                    n += len(rows)
                elif tag == "t":
                    robot_id, sample, source, kind, t_recv = payload
                    batch.telemetry.append((source, t_recv, sample))
                    batch.touch(robot_id, kind, source, t_recv)
                    n += 1
                elif tag == "m":
                    items, source, kind, t_recv = payload
                    tel = batch.telemetry
                    last_rid = None
                    for robot_id, sample in items:
                        tel.append((source, t_recv, sample))
                        if robot_id != last_rid:
                            batch.touch(robot_id, kind, source, t_recv)
                            last_rid = robot_id
                    n += len(items)
                elif tag == "l":
                    robot_id, topic, t_s, text, source, kind = payload
                    batch.latest.append((robot_id, topic, t_s, text))
                    batch.touch(robot_id, kind, source, time.time())
                elif tag == "e":
                    batch.events.append(payload)
                elif tag == "s":
                    batch.scans.append(payload)
                elif tag == "c":
                    batch.changes.append(payload)
                elif tag == "b":
                    b, fut = payload
                    batch.absorb(b)
                    n += b.samples
                    futures.append(fut)
                if n >= self.max_batch:
                    break
                try:
                    item = self._q.get_nowait()
                except queue.Empty:
                    # gather until the first item is gather_s old, unless someone waits for this commit
                    wait = first_t + self.gather_s - time.monotonic()
                    if stop or futures or wait <= 0:
                        break
                    try:
                        item = self._q.get(timeout=wait)
                    except queue.Empty:
                        break
            with self._lock:
                self.queued_bytes -= taken
            self._commit(batch, futures, first_t)

    def _commit(self, batch: WriteBatch, futures: list, first_t: float) -> None:
        err: Exception | None = None
        t_write = time.perf_counter()
        c_write = time.thread_time()
        for attempt in range(3):
            try:
                self.storage.write_batch(batch)
                err = None
                break
            except Exception as exc:  # disk full, locked for too long...: retry, then report
                err = exc
                log.error("storage write failed (attempt %d): %s", attempt + 1, exc)
                time.sleep(0.2 * (attempt + 1))
        delay = time.monotonic() - first_t
        with self._lock:
            self._last_write_s = time.perf_counter() - t_write
            self.write_s += self._last_write_s
            self.write_cpu_s += time.thread_time() - c_write
            self.batches += 1
            samples = batch.samples
            self.max_batch_seen = max(self.max_batch_seen, samples)
            if err is None:
                self.committed_telemetry += samples
                self.max_commit_delay_s = max(self.max_commit_delay_s, delay)
                if samples:
                    self._delays.append((delay, samples))
            else:
                self.failed_telemetry += samples
                self.last_error = str(err)
        for f in futures:
            if err is None:
                f.set_result(None)
            else:
                f.set_exception(err)

    def commit_delay_percentiles(self, qs=(50, 99, 100)) -> dict[int, float]:
        """Enqueue-to-commit delay [s] of telemetry batches, percentiles weighted by samples."""
        with self._lock:
            d = sorted(self._delays)
        total = sum(n for _, n in d)
        out: dict[int, float] = {}
        for q in qs:
            if not d:
                out[q] = float("nan")
                continue
            target, acc = q / 100.0 * total, 0
            for delay, n in d:
                acc += n
                if acc >= target:
                    out[q] = delay
                    break
            else:
                out[q] = d[-1][0]
        return out

    def stats(self) -> dict[str, Any]:
        p = self.commit_delay_percentiles((50, 99))
        with self._lock:
            return {
                "commit_delay_p50_s": None if p[50] != p[50] else round(p[50], 6),
                "commit_delay_p99_s": None if p[99] != p[99] else round(p[99], 6),
                "enqueued_telemetry": self.enqueued,
                "committed_telemetry": self.committed_telemetry,
                "failed_telemetry": self.failed_telemetry,
                "batches": self.batches,
                "max_batch": self.max_batch_seen,
                "write_s": round(self.write_s, 3),
                "write_cpu_s": round(self.write_cpu_s, 3),
                "max_commit_delay_s": round(self.max_commit_delay_s, 6),
                "queued_items": self._q.qsize(),
                "queued_bytes": self.queued_bytes,
                "max_queue_bytes": self.max_queue_bytes,
                "max_queue_delay_s": self.max_queue_delay_s,
                "gather_s": self.gather_s,
                "dropped_telemetry": self.dropped_telemetry,
                "dropped_items": self.dropped_items,
                "last_error": self.last_error,
            }
