"""Storage behind an interface: :class:`Storage` (protocol) and :class:`SqliteStorage` (default).

What is kept
------------
* ``robots``: id, kind (``sim`` | ``real``), source (``zenoh`` | ``http`` | ``firebase``), first and last
  seen (unix s).
* ``telemetry``: one row per sample; columns = :data:`TELEMETRY_COLUMNS` (the contract's field names,
  without ``schema_version``) plus ``source`` and ``t_recv_s`` (server receive time). Range queries
  use ``t_wall_s`` (the robot's wall clock, or the receive time if the robot sent none); ``run_id``
  names the start of the robot process a sample came from; ``x_true_m, y_true_m, theta_true_rad`` hold
  a simulated robot's true pose when its ``x_m, y_m, theta_rad`` are its estimate (NULL for every other
  robot). A file written before a column existed gets
  it added at open (``ALTER TABLE ... ADD COLUMN``; older rows hold NULL there).
* ``events``: goals, gain changes, controller switches, navigator transitions, refusals.
* ``latest``: the newest message per robot and topic (``map``, ``plan/global``, ``plan/local``,
  ``status``, ``gains``, ``scan``) as JSON text, and what an HTTP or Firebase robot declared it accepts
  (topic ``capabilities``, ``{"accepts": [...]}``), so a restarted service offers the same controls.
  :meth:`Storage.latest_of` reads one topic of every robot, :meth:`Storage.robots_with_latest` only which
  robots have it.

The SQL in the methods is portable (``INSERT ... ON CONFLICT ... DO UPDATE``, ``?`` placeholders become
``%s`` in a PostgreSQL driver); only the DDL and the PRAGMAs are SQLite-specific.

* ``tree_leaves``: the leaves of a JSON tree (the Firebase-compatible database), one row per primitive
  value: ``path`` (``/k1/k2/...``, ``""`` for a primitive root) and its JSON text ``value``
  (table ``firebase_nodes``).

Repository methods, no SQL outside this module
----------------------------------------------
* recordings read a robot's streams page by page: :meth:`Storage.telemetry_span`,
  :meth:`Storage.telemetry_rows_after`, :meth:`Storage.events_after`;
* the JSON tree: :meth:`Storage.tree_leaves` reads every leaf; ``with storage.transaction() as tx:
  tx.replace_subtree(path, leaves, ancestors)`` replaces a subtree in a write transaction
  (:class:`Transaction`) on the single writer connection (serialised with the telemetry writer by a lock);
  ``tx.write_batch`` adds telemetry/robot rows to the same transaction. Committed when the block exits,
  rolled back if it raises. Committed means durable against a process crash (WAL, ``synchronous=NORMAL``).
  Reads run on a per-thread reader connection (WAL: readers never block the writer).

Every read returns plain data (tuples, dicts, numbers, strings), never a driver's row objects, so another
implementation of :class:`Storage` can return the same.

All methods are blocking; call them from a thread of the pool (``starlette.concurrency.run_in_threadpool``)
or from sync FastAPI routes, not directly from ``async def`` code on the event loop.
"""

from backend.core.storage.health import StorageUnusable, unavailable_reason, unusable_reason
from backend.core.storage.interface import (
    NUMERIC_COLUMNS,
    SOURCES,
    TELEMETRY_COLUMNS,
    TEXT_COLUMNS,
    RobotSeen,
    Storage,
    TelemetryCursor,
    TelemetryPage,
    Transaction,
    WriteBatch,
)
from backend.core.storage.sqlite import SqliteStorage, robot_time_range, telemetry_row, telemetry_rows

__all__ = [
    "NUMERIC_COLUMNS", "SOURCES", "TELEMETRY_COLUMNS", "TEXT_COLUMNS", "RobotSeen", "Storage", "TelemetryCursor",
    "TelemetryPage", "Transaction", "WriteBatch", "SqliteStorage", "StorageUnusable", "robot_time_range",
    "telemetry_row", "telemetry_rows", "unavailable_reason", "unusable_reason",
]
