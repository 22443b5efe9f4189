"""One budget for the heavy reads of the whole service: history reads, CSV and MCAP exports.

Each heavy read takes a lease before it touches the database: at most ``max_reads`` run at once and
together they may hold at most ``max_bytes`` of estimated memory. Past either, the request is answered
``503`` with ``Retry-After`` and the reason, before any row is read. Streamed exports (CSV, MCAP) hold
their lease until their last byte has been sent or the client has gone, so stalled downloads count
too, until the client has read nothing for ``export_send_timeout_s``: then :class:`LeasedStreamingResponse`
gives the slot back and closes the connection. Ingest never takes a lease: robots are served whatever the readers do, and the few reads allowed
at once leave the server's worker threads and the database to them.

The reads themselves run on the budget's own few threads (:data:`READER_THREADS`; :meth:`ReadBudget.run`,
:meth:`Lease.stream`), which the reads allowed at once share chunk by chunk. Their Python work holds the
GIL, so more threads would read no faster together and only make the event loop (health, live
websockets, ingest) wait longer for the GIL after each of its system calls. (A lower scheduling priority
for these threads was tried and made it worse on a loaded machine: a reader preempted while it holds the
GIL keeps the event loop waiting.)
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import threading
from collections.abc import AsyncIterator, Callable, Iterable
from typing import Any, TypeVar

from fastapi import HTTPException
from fastapi.responses import StreamingResponse

log = logging.getLogger("abhsmc.reads")

#: estimated memory of one value of a history read [bytes]: the float array (8), the database
#: cursor's chunk of Python floats and tuples while it is copied, the served lists
HISTORY_VALUE_BYTES = 40
#: estimated memory of one streamed export while it runs (one chunk of rows and its text) [bytes]
STREAM_BYTES = 8 * 1024 * 1024
#: ``Retry-After`` of a refused read [s]
RETRY_AFTER_S = 2
#: threads the heavy reads run on, at most: their Python work holds the GIL, so more threads than this
#: read no faster together and only make the event loop wait longer for the GIL between its system calls
READER_THREADS = 2

T = TypeVar("T")
_END = object()


def _next(it):
    return next(it, _END)


class Lease:
    """A reservation of :class:`ReadBudget`; :meth:`release` gives it back (once, whoever calls it)."""

    def __init__(self, budget: ReadBudget, nbytes: int):
        self._budget = budget
        self.nbytes = nbytes
        self._released = False

    def release(self) -> None:
        with self._budget._lock:
            if self._released:
                return
            self._released = True
            self._budget.reads -= 1
            self._budget.bytes -= self.nbytes

    def __enter__(self) -> Lease:
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    async def stream(self, chunks: Iterable) -> AsyncIterator:
        """``chunks`` (a blocking iterator, advanced in the thread pool) as an async iterator; the lease is
        released when they end or fail, or when the client goes away: the response's coroutine is cancelled
        and the cancellation reaches this frame, so nothing waits for a garbage collection."""
        loop = asyncio.get_running_loop()
        it = iter(chunks)
        try:
            while (chunk := await loop.run_in_executor(self._budget.executor, _next, it)) is not _END:
                yield chunk
        finally:
            self.release()
            close = getattr(chunks, "close", None)
            if close is not None:
                try:
                    close()
                except ValueError:  # "generator already executing": a thread still runs it; it ends there
                    pass

    def __del__(self):  # a stream that was never iterated (the client left before the first byte)
        if not self._released:
            self.release()


class ReadBudget:
    """Concurrent heavy reads and their estimated bytes, shared by every reader (thread-safe).

    Parameters
    ----------
    max_reads : int
        Heavy reads running at once (``ABHSMC_MAX_HEAVY_READS``).
    max_bytes : int
        Their estimated memory together [bytes] (``ABHSMC_HEAVY_READ_BYTES``). One read larger than
        this alone is still admitted when nothing else runs (it is capped by its own row limit).
    """

    def __init__(self, max_reads: int, max_bytes: int):
        self.max_reads = int(max_reads)
        self.max_bytes = int(max_bytes)
        self.reads = 0
        self.bytes = 0
        self.refused = 0
        self.admitted = 0
        self._lock = threading.RLock()  # re-entrant: a lease's __del__ may run inside take()
        self._executor: concurrent.futures.ThreadPoolExecutor | None = None

    @property
    def executor(self) -> concurrent.futures.ThreadPoolExecutor:
        """The readers' threads (:data:`READER_THREADS` at most), started when first used;
        the reads allowed at once share them chunk by chunk."""
        with self._lock:
            if self._executor is None:
                self._executor = concurrent.futures.ThreadPoolExecutor(
                    max(1, min(self.max_reads, READER_THREADS)), thread_name_prefix="heavy-read")
            return self._executor

    def run(self, fn: Callable[..., T], *args: Any) -> T:
        """``fn(*args)`` on a reader thread; the calling (worker) thread waits for it, its answer or error."""
        return self.executor.submit(fn, *args).result()

    def close(self) -> None:
        """Stop the readers' threads (at shutdown); a read still running finishes on its own."""
        with self._lock:
            ex, self._executor = self._executor, None
        if ex is not None:
            ex.shutdown(wait=False, cancel_futures=True)

    def _refuse(self, reason: str) -> HTTPException:
        self.refused += 1
        return HTTPException(503, f"busy: {reason}; retry after {RETRY_AFTER_S} s",
                             headers={"Retry-After": str(RETRY_AFTER_S)})

    def _no_slot(self) -> str | None:
        if self.reads >= self.max_reads:
            return (f"{self.reads} history reads and exports are running, the limit is {self.max_reads} "
                    "(ABHSMC_MAX_HEAVY_READS)")
        return None

    def precheck(self) -> None:
        """``HTTPException(503)`` with ``Retry-After`` at once when every read slot is taken, before a read
        counts its rows or checks its pages: a crowd of refused requests then costs the database (and the
        cores the event loop needs) nothing. :meth:`take` still decides, once the size is known."""
        with self._lock:
            reason = self._no_slot()
            if reason is not None:
                raise self._refuse(reason)

    def take(self, nbytes: int, what: str) -> Lease:
        """A lease for a read of about ``nbytes`` bytes, or ``HTTPException(503)`` with ``Retry-After``."""
        nbytes = max(0, int(nbytes))
        with self._lock:
            reason = self._no_slot()
            if reason is None and self.reads and self.bytes + nbytes > self.max_bytes:
                reason = (f"the running reads hold about {self.bytes // 2**20} MiB and this {what} needs about "
                          f"{nbytes // 2**20} MiB, over the budget of {self.max_bytes // 2**20} MiB "
                          "(ABHSMC_HEAVY_READ_BYTES); a narrower time range or fewer fields need less")
            if reason is not None:
                raise self._refuse(reason)
            self.reads += 1
            self.bytes += nbytes
            self.admitted += 1
        return Lease(self, nbytes)

    def stats(self) -> dict[str, int]:
        with self._lock:
            return {"running": self.reads, "bytes": self.bytes, "max_reads": self.max_reads,
                    "max_bytes": self.max_bytes, "admitted": self.admitted, "refused": self.refused}


class _Stalled(Exception):
    """The client took no bytes of a streamed download for the send time-out."""


class LeasedStreamingResponse(StreamingResponse):
    """A streamed download (CSV, MCAP) that gives its read slot back when the client stops reading.

    Each chunk must be taken by the connection within ``send_timeout_s``; a client that has read nothing
    for that long (its socket buffers full) stalls the download: the body (:meth:`Lease.stream`) is closed,
    which releases its :class:`Lease` and the database cursor, and the connection is closed without the
    rest of the file. A client that reads slowly but steadily is never cut.

    Parameters
    ----------
    content : async iterator
        The body, normally ``lease.stream(chunks)``.
    send_timeout_s : float
        Longest wait for the client to take one chunk [s] (``ABHSMC_EXPORT_SEND_TIMEOUT_S``).
    """

    def __init__(self, content, *, send_timeout_s: float, **kwargs):
        super().__init__(content, **kwargs)
        self.send_timeout_s = float(send_timeout_s)
        #: True once the download was cut because the client stopped reading
        self.stalled = False

    async def stream_response(self, send) -> None:
        async def timed_send(message) -> None:
            try:
                await asyncio.wait_for(send(message), self.send_timeout_s)
            except TimeoutError:
                raise _Stalled from None

        try:
            await super().stream_response(timed_send)
        except _Stalled:
            self.stalled = True
            log.warning("download stalled: the client read nothing for %g s; its read slot is released and "
                        "the connection closed (ABHSMC_EXPORT_SEND_TIMEOUT_S)", self.send_timeout_s)
            close = getattr(self.body_iterator, "aclose", None)
            if close is not None:
                await close()  # Lease.stream's finally: release the lease, close the cursor
