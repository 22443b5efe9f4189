"""Big reads of the Firebase tree, encoded a piece at a time while the service keeps serving.

A read of more than :data:`BIG_READ_VALUES` values is encoded with :func:`pieces.render_pieces`, pausing
every :data:`BIG_READ_SLICE_S` so the event loop serves everyone else between pieces (one ``json.dumps``
of a million values held every robot's ingest and every live page for 3 s). The read is one state of the
tree: the commits that arrive while it is encoded wait (:meth:`ReadGate.hold`) and apply, in order, once
no big read is being encoded, before the next one starts. A failed commit does not wait: the committer
holds the writes planned on it until they are refused, so it applies at once with those before it, and
the reads being encoded give up (503, read again).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import Any

from backend.adapters.firebase import pieces as P
from backend.adapters.firebase import tree as T

#: a read of more values than this is encoded a piece at a time
BIG_READ_VALUES = 10_000
#: the longest a big read holds the event loop between two pauses [s]
BIG_READ_SLICE_S = 0.005
#: big reads encoded at once (each holds its whole encoding in memory until it is sent)
BIG_READS_AT_ONCE = 2


class CommitFailed(Exception):
    """The database refused a commit (HTTP 503); nothing of the write is stored."""


class ReadGate:
    """Holds commits back while big reads are encoded; ``apply(items, error)`` applies one commit's
    result to the tree (on the event loop, in commit order)."""

    def __init__(self, apply: Callable[[list[Any], BaseException | None], None]) -> None:
        self._apply = apply
        self._readers = 0
        self._held: list[tuple[list[Any], BaseException | None]] = []
        self._released: asyncio.Event | None = None
        self._slots: asyncio.Semaphore | None = None
        self._aborts = 0

    async def render(self, node_now: Callable[[], T.Node | None], pretty: bool = False) -> bytes:
        """The encoding of the node ``node_now()`` returns (the committed value, read again after any wait)."""
        node = node_now()
        if P.count_upto(node, BIG_READ_VALUES + 1) <= BIG_READ_VALUES:
            return (T.dumps_pretty if pretty else T.dumps_compact)(T.export(node))
        if self._slots is None:
            self._slots = asyncio.Semaphore(BIG_READS_AT_ONCE)
        async with self._slots:
            while self._held:  # commits held back by an earlier big read go first
                if self._released is None:
                    self._released = asyncio.Event()
                await self._released.wait()
            out: list[bytes] = []
            self._readers += 1
            aborts = self._aborts
            try:
                node = node_now()
                since = time.perf_counter()
                for _ in P.render_pieces(node, out, pretty):
                    if time.perf_counter() - since >= BIG_READ_SLICE_S:
                        await asyncio.sleep(0)
                        if self._aborts != aborts:
                            raise CommitFailed("the database failed a commit while this read was being "
                                               "encoded; read again")
                        since = time.perf_counter()
            finally:
                self._readers -= 1
                if not self._readers and self._held:
                    asyncio.get_running_loop().call_soon(self._release)
        return b"".join(out)

    def hold(self, items: list[Any], error: BaseException | None) -> bool:
        """Take a commit's result if a big read is being encoded (or earlier ones wait); False: apply it now."""
        if not (self._readers or self._held):
            return False
        self._held.append((items, error))
        if error is not None:
            self._aborts += 1
            self._release(force=True)
        return True

    def _release(self, force: bool = False) -> None:
        if self._readers and not force:
            return
        held, self._held = self._held, []
        try:
            for items, error in held:
                self._apply(items, error)
        finally:
            if self._released is not None:
                self._released.set()
                self._released = None
