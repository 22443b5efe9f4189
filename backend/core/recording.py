"""A robot's stored streams read for a recording (:func:`stored_recording`), page by page.

What the storage keeps (:mod:`backend.core.storage`) and what a recording gets of it:

* telemetry: every sample in the range (or of the run), read in pages of :data:`PAGE_ROWS` rows ordered
  by ``(t_wall_s, rowid)`` with a keyset condition, so a long range is never held in memory and no row
  is read twice or skipped when several samples share a time;
* events: every event in the time span of those samples, paged the same way;
* plans (global, local): each change stored (``ABHSMC_PLAN_STORE_HZ``, deduplicated when unchanged),
  so a recording carries the plan in force at the start of the span (logged there), then each change in
  the span at its receive time, then the newest plan if it differs from the last change (a change that
  came sooner than the store rate allows); a database without stored changes gives the newest plan as
  below;
* a ROS 2 robot's frames (``frames``: its odometry frames and the transforms received on ``tf`` and
  ``tf_static``), stored the same way: the record in force at the start (else the span's first one,
  moved to the start), then each change;
* map, status, gains: the storage keeps only the newest message of each, so a recording carries that
  one message if it was received before the end of the span, logged at its receive time or at the start
  of the span, whichever is later;
* scans: those stored (``ABHSMC_SCAN_STORE_HZ``, a few per second) in the span, at their receive
  times, paged the same way, merged in time order with the newest messages above.

The pages come from the storage's repository methods (:meth:`Storage.telemetry_span`,
:meth:`Storage.telemetry_rows_after`, :meth:`Storage.events_after`, :meth:`Storage.get_latest`).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from backend.core.ingest import LATEST_MODELS
from backend.core.storage import TELEMETRY_COLUMNS, Storage
from protocol.messages import Message

#: rows read per query
PAGE_ROWS = 2000
#: newest messages a recording carries, in this order when they share a time
LATEST_IN_RECORDING = ("map", "plan/global", "plan/local", "status", "gains")
#: of those, the ones whose every change is stored (:mod:`backend.core.changes`)
CHANGING_IN_RECORDING = ("plan/global", "plan/local")
#: the changes topic of a ROS 2 robot's frames (a JSON object, :mod:`interop.mcap_export`)
FRAMES_TOPIC = "frames"
_EVENT_COLUMNS = ("id", "t_wall_s", "t_robot_s", "kind", "detail", "source")


class NothingToRecord(LookupError):
    """The robot has no telemetry in the range (or run) asked for."""


@dataclass(frozen=True)
class StoredRecording:
    """One robot's streams in a range: :attr:`samples` telemetry rows from :attr:`first_s` to
    :attr:`last_s` (``t_wall_s``, unix s); iterate with :meth:`telemetry`, :meth:`events`,
    :meth:`messages`."""

    storage: Storage
    robot_id: str
    first_s: float
    last_s: float
    samples: int
    run_id: str | None = None

    def telemetry(self) -> Iterator[dict[str, Any]]:
        """Every sample, oldest first, as a dict of contract field names (``None`` for missing ones)."""
        last_t, last_id = float("-inf"), -1
        t_index = 1 + TELEMETRY_COLUMNS.index("t_wall_s")
        while True:
            rows = self.storage.telemetry_rows_after(self.robot_id, self.first_s, self.last_s, self.run_id,
                                                     (last_t, last_id), PAGE_ROWS)
            for r in rows:
                yield dict(zip(TELEMETRY_COLUMNS, r[1:], strict=True))
            if len(rows) < PAGE_ROWS:
                return
            last_t, last_id = rows[-1][t_index], rows[-1][0]

    def events(self) -> Iterator[dict[str, Any]]:
        """Every event in ``[first_s, last_s]``, oldest first (``detail`` parsed)."""
        last_t, last_id = float("-inf"), -1
        while True:
            rows = self.storage.events_after(self.robot_id, self.first_s, self.last_s, (last_t, last_id), PAGE_ROWS)
            for r in rows:
                d = dict(zip(_EVENT_COLUMNS, r, strict=True))
                try:
                    d["detail"] = json.loads(d["detail"])
                except (TypeError, ValueError):
                    d["detail"] = {"unreadable": str(d["detail"])[:200]}
                yield d
            if len(rows) < PAGE_ROWS:
                return
            last_t, last_id = rows[-1][1], rows[-1][0]

    def messages(self) -> Iterator[tuple[float, str, Message | dict[str, Any]]]:
        """The newest map, status and gains received before :attr:`last_s`, each at ``max(receive time,
        first_s)``, each stored change of the plans and frames (the one in force at :attr:`first_s`
        first), and the stored scans of the span, in time order."""
        import heapq

        return heapq.merge(self._latest_messages(), *(self._plans(t) for t in CHANGING_IN_RECORDING),
                           self._frames(), self._scans(), key=lambda x: x[0])

    def _changes(self, topic: str) -> Iterator[tuple[float, str]]:
        """``(t_s, JSON)`` of the change of ``topic`` in force at :attr:`first_s` (at ``first_s``), then
        of each change in the span."""
        before = self.storage.change_before(self.robot_id, topic, self.first_s)
        if before is not None:
            yield self.first_s, before[2]
        after = (float("-inf"), -1)
        while True:
            rows = self.storage.changes_after(self.robot_id, topic, self.first_s, self.last_s, after, PAGE_ROWS)
            for _cid, t_s, payload in rows:
                yield float(t_s), payload
            if len(rows) < PAGE_ROWS:
                return
            after = (rows[-1][1], rows[-1][0])

    def _plans(self, topic: str) -> Iterator[tuple[float, str, Message]]:
        from backend.core.changes import path_identity

        model = LATEST_MODELS[topic]
        last: tuple[float, object] | None = None
        for t_s, payload in self._changes(topic):
            try:
                m = model.model_validate_json(payload)
            except ValueError:  # a row edited by hand: leave it out rather than fail the export
                continue
            last = (t_s, path_identity(m))
            yield t_s, topic, m
        row = self.storage.get_latest(self.robot_id, topic)
        if row is None or row[0] > self.last_s:
            return
        try:
            m = model.model_validate_json(row[1])
        except ValueError:
            return
        t_s = max(float(row[0]), self.first_s)
        if last is None or (t_s >= last[0] and path_identity(m) != last[1]):
            yield t_s, topic, m

    def _frames(self) -> Iterator[tuple[float, str, dict[str, Any]]]:
        """The frames record in force at :attr:`first_s`, else the first one of the span, at ``first_s``
        (its samples before that record are in the same frames: none may be written as ``map ->
        base_link``), then each change."""
        first = True
        for t_s, payload in self._changes(FRAMES_TOPIC):
            try:
                d = json.loads(payload)
            except ValueError:
                continue
            if isinstance(d, dict):
                yield (self.first_s if first else t_s), FRAMES_TOPIC, d
                first = False

    def _scans(self) -> Iterator[tuple[float, str, Message]]:
        from protocol.messages import LaserScan

        after = (float("-inf"), -1)
        while True:
            rows = self.storage.scans_after(self.robot_id, self.first_s, self.last_s, after, PAGE_ROWS)
            for _sid, t_s, payload in rows:
                try:
                    m = LaserScan.model_validate_json(payload)
                except ValueError:  # a row edited by hand: leave it out rather than fail the export
                    continue
                yield float(t_s), "scan", m
            if len(rows) < PAGE_ROWS:
                return
            after = (rows[-1][1], rows[-1][0])

    def _latest_messages(self) -> list[tuple[float, str, Message]]:
        out = []
        for i, topic in enumerate(LATEST_IN_RECORDING):
            if topic in CHANGING_IN_RECORDING:
                continue  # :meth:`_plans`
            row = self.storage.get_latest(self.robot_id, topic)
            if row is None or row[0] > self.last_s:
                continue
            try:
                m = LATEST_MODELS[topic].model_validate_json(row[1])
            except ValueError:  # a row edited by hand: leave it out rather than fail the export
                continue
            out.append((max(float(row[0]), self.first_s), i, topic, m))
        out.sort(key=lambda x: (x[0], x[1]))
        return [(t, topic, m) for t, _i, topic, m in out]


def stored_recording(storage: Storage, robot_id: str, start_s: float | None = None, end_s: float | None = None,
                     run_id: str | None = None) -> StoredRecording:
    """The robot's stored streams in ``[start_s, end_s]`` (``t_wall_s``, unix s; either bound optional),
    only the samples of ``run_id`` when it is given.

    Raises
    ------
    NothingToRecord
        No sample of the robot in that range or run.
    """
    first, last, n = storage.telemetry_span(robot_id, start_s, end_s, run_id)
    if not n:
        what = f"run {run_id!r}" if run_id is not None else "that time range"
        rng = "" if start_s is None and end_s is None else f" (start_s={start_s}, end_s={end_s})"
        raise NothingToRecord(f"robot {robot_id!r} has no telemetry in {what}{rng}; see GET "
                              f"/api/robots/{robot_id}/runs for the runs and their times")
    return StoredRecording(storage, robot_id, float(first), float(last), int(n), run_id)
