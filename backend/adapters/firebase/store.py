"""Persistence of the Firebase-compatible JSON tree in the service's SQL database.

Layout: one row per *leaf* (primitive value) of the tree::

    firebase_nodes(path TEXT PRIMARY KEY, value TEXT NOT NULL)

``path`` is the leaf's location rendered ``/k1/k2/...`` (the root itself,
when the whole database is one primitive, is ``""``), ``value`` the leaf's
JSON text.  Because keys can never contain ``/``, the rows of the subtree at
``P`` are exactly ``path = P`` or ``P/ <= path < P0`` (``'0'`` is the
character after ``'/'``), an index range scan in any SQL database.  A write
at ``P`` deletes the rows of the subtree at ``P`` and of any *ancestor* of
``P`` that held a primitive, then inserts the new leaves, inside the caller's
transaction (the same one that stores the telemetry samples a write implies).

The whole tree is also kept in memory (:class:`FirebaseTree`) so reads and
streaming never touch the disk; it is rebuilt from the rows at start-up.
Plain SQL only (no SQLite-specific functions), so the table ports to
PostgreSQL unchanged.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterable
from typing import Any

from backend.adapters.firebase import tree as T
from backend.core import strictjson

log = logging.getLogger("abhsmc.firebase")

def _p(path: T.Path) -> str:
    return "".join("/" + k for k in path)


def _leaves_of_rows(rows: Iterable[tuple[str, str]]) -> Iterable[tuple[T.Path, T.Node]]:
    for p, v in rows:
        try:
            value = json.loads(v)
        except (TypeError, ValueError):
            log.warning("firebase_nodes row %r holds no JSON value (%r); it reads as null", p, v)
            continue
        if isinstance(value, float) and not math.isfinite(value):
            log.warning("firebase_nodes row %r holds the non-finite number %s; it reads as null", p, v)
            continue
        if value is None or isinstance(value, dict | list):
            log.warning("firebase_nodes row %r holds %r, not a leaf; it reads as null", p, v)
            continue
        yield (tuple(p.split("/")[1:]) if p else ()), value


def scrub_rows(rows: Iterable[tuple[str, str]]) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """The rows with every string leaf that holds a lone surrogate repaired, and the repaired rows alone.

    Such a string (``"\\ud800"``) is no Unicode text: it cannot be served as UTF-8, so every read of its
    node and its ancestors would fail. Writes refuse it now (:mod:`backend.core.strictjson`); a tree stored
    before that is repaired at start-up, each lone surrogate replaced by U+FFFD (the replacement character).
    """
    out: list[tuple[str, str]] = []
    fixed: list[tuple[str, str]] = []
    for p, v in rows:
        if "\\u" in v:
            try:
                value = json.loads(v)
            except (TypeError, ValueError):
                value = None
            if isinstance(value, str) and strictjson.has_surrogate(value):
                v = json.dumps(strictjson.scrub(value), separators=(",", ":"))
                fixed.append((p, v))
        out.append((p, v))
    return out, fixed


def tree_from_rows(rows: Iterable[tuple[str, str]]) -> T.Node | None:
    """The tree whose leaves are the ``(path, value)`` rows of ``firebase_nodes``.

    Writes only ever store finite numbers, strings and booleans; a row that holds anything else (a
    non-finite number such as ``Infinity`` or ``1e999``, text that is not JSON — a file edited by hand)
    is left out, so the tree still loads and that leaf reads as ``null`` (absent) until it is written.
    """
    return T.from_leaves(_leaves_of_rows(rows))


def write_updates(tx: Any, updates: Iterable[T.Update]) -> None:
    """Write ``updates`` in the caller's open transaction (no commit here), through
    :meth:`backend.core.storage.Transaction.replace_subtree`."""
    for path, value in updates:
        # ancestors that were primitives are replaced by the objects on the way down
        ancestors = [_p(path[:i]) for i in range(len(path))]
        leaves = [] if value is None else [(_p(lp), json.dumps(lv, separators=(",", ":")))
                                           for lp, lv in T.leaves(value, path)]
        tx.replace_subtree(_p(path), leaves, ancestors)


class FirebaseTree:
    """The in-memory copy of the tree; mutate only after the matching rows are committed."""

    def __init__(self, root: T.Node | None = None) -> None:
        self.root = root

    def get(self, path: T.Path) -> T.Node | None:
        return T.get_node(self.root, path)

    def apply(self, updates: Iterable[T.Update]) -> None:
        for path, value in updates:
            self.root = T.apply_update(self.root, path, value)
