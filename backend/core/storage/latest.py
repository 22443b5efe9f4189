"""Reads of the latest table (the newest message per robot and topic), shared by the SQL implementations of
:class:`~backend.core.storage.interface.Storage` through their ``query``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


class LatestReads:
    """``get_latest``, ``latest_of`` and ``robots_with_latest`` over a ``query(sql, params) -> rows`` method
    (portable SQL)."""

    def query(self, sql: str, params: Sequence[Any] = ()) -> list[tuple]:
        """Rows of a read-only statement: the storage class that mixes this in defines it."""
        raise NotImplementedError(f"{type(self).__name__} must define query(sql, params)")

    def get_latest(self, robot_id: str, topic: str) -> tuple[float, str] | None:
        """The robot's newest ``topic``: ``(t_s, JSON)``, or None."""
        rows = self.query("SELECT t_s, payload FROM latest WHERE robot_id = ? AND topic = ?", (robot_id, topic))
        return (rows[0][0], rows[0][1]) if rows else None

    def latest_of(self, topic: str) -> list[tuple[str, float, str]]:
        """``(robot_id, t_s, JSON)`` of every robot's newest ``topic``, by robot id."""
        rows = self.query("SELECT robot_id, t_s, payload FROM latest WHERE topic = ? ORDER BY robot_id", (topic,))
        return [(r[0], r[1], r[2]) for r in rows]

    def robots_with_latest(self, topic: str) -> list[str]:
        """The ids of the robots that have a newest ``topic`` stored (its payload is not read), sorted."""
        return [r[0] for r in self.query("SELECT robot_id FROM latest WHERE topic = ? ORDER BY robot_id", (topic,))]
