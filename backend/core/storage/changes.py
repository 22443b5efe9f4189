"""Reads of the changes table (each stored change of a plan or of a ROS 2 robot's frames), shared by the
SQL implementations of :class:`~backend.core.storage.interface.Storage` through their ``query``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


class ChangeReads:
    """``changes_after`` and ``change_before`` over a ``query(sql, params) -> rows`` method (portable SQL)."""

    def query(self, sql: str, params: Sequence[Any] = ()) -> list[tuple]:
        """Rows of a read-only statement: the storage class that mixes this in defines it."""
        raise NotImplementedError(f"{type(self).__name__} must define query(sql, params)")

    def changes_after(self, robot_id: str, topic: str, first_s: float, last_s: float, after: tuple[float, int],
                      limit: int) -> list[tuple[int, float, str]]:
        """One page of the robot's stored changes of ``topic`` (``plan/global``, ``plan/local``, ``frames``)
        in ``[first_s, last_s]`` ordered by ``(t_s, id)``, after ``after`` = ``(t_s, id)``: rows
        ``(id, t_s, JSON)``, at most ``limit``."""
        sql = ("SELECT id, t_s, payload FROM changes WHERE robot_id = ? AND topic = ? AND t_s >= ? AND t_s <= ? "
               "AND (t_s > ? OR (t_s = ? AND id > ?)) ORDER BY t_s, id LIMIT ?")
        last_t, last_id = after
        return self.query(sql, (robot_id, topic, first_s, last_s, last_t, last_t, last_id, int(limit)))

    def change_before(self, robot_id: str, topic: str, t_s: float) -> tuple[int, float, str] | None:
        """The robot's newest stored change of ``topic`` received before ``t_s`` (the one in force at
        ``t_s``): ``(id, t_s, JSON)``, or None."""
        rows = self.query("SELECT id, t_s, payload FROM changes WHERE robot_id = ? AND topic = ? AND t_s < ? "
                          "ORDER BY t_s DESC, id DESC LIMIT 1", (robot_id, topic, t_s))
        return (int(rows[0][0]), float(rows[0][1]), rows[0][2]) if rows else None
