"""The storage interface: the columns, the write batch, the cursors and the :class:`Storage` and
:class:`Transaction` protocols (what the service needs from a database); see :mod:`backend.core.storage`."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Protocol, runtime_checkable

from protocol.messages import TELEMETRY_FIELDS

#: telemetry columns stored (contract names; ``schema_version`` is not kept)
TELEMETRY_COLUMNS: tuple[str, ...] = tuple(f for f in TELEMETRY_FIELDS if f != "schema_version")
#: numeric telemetry columns (what can be plotted / downsampled)
TEXT_COLUMNS: tuple[str, ...] = ("robot_id", "controller_id", "nav_state", "run_id")
NUMERIC_COLUMNS: tuple[str, ...] = tuple(c for c in TELEMETRY_COLUMNS if c not in TEXT_COLUMNS)
SOURCES = ("zenoh", "http", "firebase", "ros2")


@dataclass
class RobotSeen:
    """A robot touched by a batch (``kind`` None = keep the stored kind)."""

    robot_id: str
    kind: str | None
    source: str
    t_s: float


@dataclass
class WriteBatch:
    """Everything one commit writes.

    ``telemetry`` rows are ``(source, t_recv_s, sample_dict)`` with contract keys; ``latest`` entries are
    ``(robot_id, topic, t_s, json_text)``; ``events`` are ``(robot_id, t_wall_s, t_robot_s, kind,
    detail_dict, source)``; ``changes`` are ``(robot_id, topic, t_s, json_text)``: one row each time a message
    kept with its history (the plans, the frames of a ROS 2 robot) changed.
    ``rows`` is telemetry already decoded into its stored form, one tuple
    ``(source, t_recv_s, *values of TELEMETRY_COLUMNS)`` per sample with ``t_wall_s`` set (the zenoh
    path builds them once, on its receive thread, so the writer only inserts them).
    """

    telemetry: list[tuple[str, float, dict[str, Any]]] = field(default_factory=list)
    latest: list[tuple[str, str, float, str]] = field(default_factory=list)
    events: list[tuple[str, float, float | None, str, dict[str, Any], str]] = field(default_factory=list)
    robots: dict[str, RobotSeen] = field(default_factory=dict)
    scans: list[tuple[str, float, str]] = field(default_factory=list)
    changes: list[tuple[str, str, float, str]] = field(default_factory=list)
    rows: list[tuple] = field(default_factory=list)

    def absorb(self, other: WriteBatch) -> None:
        """Add everything of ``other`` to this batch (one commit for both): every list field, and the robots
        seen (the later time, the newest source and kind). Field by field from the dataclass, so a field
        added to the batch is never left out of a merge."""
        for f in fields(self):
            if f.name == "robots":
                for r in other.robots.values():
                    self.touch(r.robot_id, r.kind, r.source, r.t_s)
            else:
                getattr(self, f.name).extend(getattr(other, f.name))

    def touch(self, robot_id: str, kind: str | None, source: str, t_s: float) -> None:
        prev = self.robots.get(robot_id)
        if prev is None:
            self.robots[robot_id] = RobotSeen(robot_id, kind, source, t_s)
        else:
            prev.t_s = max(prev.t_s, t_s)
            prev.source = source
            if kind is not None:
                prev.kind = kind

    def __len__(self) -> int:
        return (len(self.telemetry) + len(self.rows) + len(self.latest) + len(self.events) + len(self.robots)
                + len(self.scans) + len(self.changes))

    @property
    def samples(self) -> int:
        """Telemetry samples in the batch (``telemetry`` and ``rows``)."""
        return len(self.telemetry) + len(self.rows)


@dataclass(frozen=True, order=True)
class TelemetryCursor:
    """A position in one robot's telemetry, in read order: ``t_wall_s`` [s], then the row's storage id.

    Written as ``"<t_wall_s>:<row id>"`` (:meth:`text`, :meth:`parse`). A cursor stays valid while
    rows are added or pruned; reading "after" it never repeats or skips a stored row.
    """

    t_wall_s: float
    row_id: int

    def text(self) -> str:
        return f"{self.t_wall_s!r}:{self.row_id}"

    @classmethod
    def parse(cls, text: str) -> TelemetryCursor:
        """The cursor written by :meth:`text`; ``ValueError`` naming the expected form otherwise."""
        t, sep, rid = text.rpartition(":")
        try:
            if not sep:
                raise ValueError
            out = cls(float(t), int(rid))
        except ValueError:
            raise ValueError(f"invalid cursor {text[:80]!r}: expected '<t_wall_s>:<row id>' as sent in "
                             "the previous page's next cursor") from None
        if out.t_wall_s != out.t_wall_s or out.t_wall_s in (float("inf"), float("-inf")) or out.row_id < 0:
            raise ValueError(f"invalid cursor {text[:80]!r}: t_wall_s must be finite and the row id >= 0")
        return out


@dataclass(frozen=True)
class TelemetryPage:
    """Where one page of at most ``limit`` rows ends: ``rows`` in it, ``through`` (its last row, when the
    range holds more rows: the next page starts after it; None when this page is the last)."""

    rows: int
    through: TelemetryCursor | None


class Transaction(Protocol):
    """One open write transaction."""

    def replace_subtree(self, path: str, leaves: Sequence[tuple[str, str]], ancestors: Sequence[str] = ()) -> None:
        """Replace the JSON tree's subtree at ``path`` (``/k1/k2``, ``""`` for the root): delete the leaves
        at ``ancestors`` (primitives on the way down that become objects) and every leaf at or under
        ``path``, then insert ``leaves`` (``(path, JSON text)`` each)."""
        ...

    def write_batch(self, batch: WriteBatch) -> None:
        """Add a :class:`WriteBatch` (telemetry, latest, events, robots) to this transaction."""
        ...


@runtime_checkable
class Storage(Protocol):
    """What the service needs from a database (SQLite today; PostgreSQL/TimescaleDB later)."""

    def write_batch(self, batch: WriteBatch) -> None: ...
    def condition(self) -> dict[str, Any] | None: ...
    def check_readable(self, robot_id: str, start_s: float | None, end_s: float | None,
                       run_id: str | None = None) -> None: ...
    def list_robots(self) -> list[dict[str, Any]]: ...
    def get_robot(self, robot_id: str) -> dict[str, Any] | None: ...
    def telemetry(
        self, robot_id: str, start_s: float | None, end_s: float | None, columns: Sequence[str],
        limit: int | None = None, newest_first: bool = False, run_id: str | None = None,
    ) -> list[tuple]: ...
    def telemetry_page(
        self, robot_id: str, start_s: float | None, end_s: float | None, limit: int,
        run_id: str | None = None, after: TelemetryCursor | None = None,
    ) -> TelemetryPage: ...
    def iter_telemetry(
        self, robot_id: str, start_s: float | None, end_s: float | None, columns: Sequence[str],
        run_id: str | None = None, after: TelemetryCursor | None = None, through: TelemetryCursor | None = None,
        chunk_rows: int = 5000,
    ) -> Iterator[list[tuple]]: ...
    def runs(self, robot_id: str, limit: int = 1000) -> list[dict[str, Any]]: ...
    def latest_telemetry(self, robot_id: str) -> dict[str, Any] | None: ...
    def count_telemetry(self, robot_id: str | None = None) -> int: ...
    def events(
        self, robot_id: str, start_s: float | None, end_s: float | None, limit: int, kind: str | None = None
    ) -> list[dict[str, Any]]: ...
    def get_latest(self, robot_id: str, topic: str) -> tuple[float, str] | None: ...
    def latest_of(self, topic: str) -> list[tuple[str, float, str]]: ...
    def robots_with_latest(self, topic: str) -> list[str]: ...

    def scans_after(self, robot_id: str, first_s: float, last_s: float, after: tuple[float, int],
                    limit: int) -> list[tuple[int, float, str]]: ...
    def changes_after(self, robot_id: str, topic: str, first_s: float, last_s: float, after: tuple[float, int],
                      limit: int) -> list[tuple[int, float, str]]: ...
    def change_before(self, robot_id: str, topic: str, t_s: float) -> tuple[int, float, str] | None: ...
    def prune(self, before_s: float) -> dict[str, int]: ...
    def transaction(self) -> contextlib.AbstractContextManager[Transaction]: ...
    def telemetry_span(
        self, robot_id: str, start_s: float | None, end_s: float | None, run_id: str | None = None,
    ) -> tuple[float | None, float | None, int]: ...
    def telemetry_rows_after(
        self, robot_id: str, first_s: float, last_s: float, run_id: str | None, after: tuple[float, int], limit: int,
    ) -> list[tuple]: ...
    def events_after(
        self, robot_id: str, first_s: float, last_s: float, after: tuple[float, int], limit: int,
    ) -> list[tuple]: ...
    def tree_leaves(self) -> list[tuple[str, str]]: ...
    def close(self) -> None: ...
