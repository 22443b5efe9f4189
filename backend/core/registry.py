"""The robot registry: every robot heard from, with kind, source, first/last seen and ``online``."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from backend.core.capabilities import Capabilities
from backend.core.errors import NotFound
from backend.core.hub import Hub
from protocol.live import RobotAdded, RobotInfo


class RobotRegistry:
    """Robots by id (thread-safe); a newly seen robot is announced to live clients.

    Parameters
    ----------
    hub : Hub
        Live clients (announcements) and the newest status of each robot (``nav_state``, controller).
    online_timeout_s : float
        A robot counts as online this long after its last message [s].
    """

    def __init__(self, hub: Hub, online_timeout_s: float, capabilities: Capabilities | None = None):
        self.hub = hub
        #: what each robot can do (declared, or inferred from its source): in :meth:`info` as ``capabilities``
        self.capabilities = capabilities if capabilities is not None else Capabilities()
        self.online_timeout_s = float(online_timeout_s)
        self._robots: dict[str, dict[str, Any]] = {}
        self._lock = threading.Lock()
        #: called with ``(robot_id, source)`` after a robot is seen for the first time
        self.on_new: list[Callable[[str, str], None]] = []

    def load(self, rows: list[dict[str, Any]]) -> None:
        """Robots stored by an earlier run (``Storage.list_robots`` rows)."""
        with self._lock:
            for r in rows:
                self._robots[r["robot_id"]] = dict(r)

    def seen(self, robot_id: str, source: str, kind: str | None = None, now: float | None = None) -> None:
        """Record that ``robot_id`` was heard from over ``source`` (``zenoh``, ``http``, ``firebase``)."""
        now = time.time() if now is None else now
        new = False
        with self._lock:
            r = self._robots.get(robot_id)
            if r is None:
                r = self._robots[robot_id] = {"robot_id": robot_id, "kind": kind or ("sim" if source == "zenoh" else "real"),
                                              "source": source, "first_seen_s": now, "last_seen_s": now}
                new = True
            else:
                r["last_seen_s"] = max(r["last_seen_s"], now)
                r["source"] = source
                if kind:
                    r["kind"] = kind
        if new:
            self.hub.broadcast(RobotAdded(robot=RobotInfo(**self.info(robot_id))))
            for fn in self.on_new:
                fn(robot_id, source)

    def online_source(self, robot_id: str) -> str | None:
        """The transport ``robot_id`` was last heard over if it is online now, else None (also if unknown).

        What :meth:`info` says in ``source`` and ``online``, without building the rest of it (the ingest
        routes ask on every request)."""
        with self._lock:
            r = self._robots.get(robot_id)
            if r is None:
                return None
            last_seen_s, source = r["last_seen_s"], r["source"]
        return source if time.time() - last_seen_s <= self.online_timeout_s else None

    def info(self, robot_id: str) -> dict[str, Any]:
        """Robot row + ``online`` + newest ``nav_state`` / ``controller_id`` + ``capabilities``
        (:meth:`backend.core.capabilities.Capabilities.of`; REST and snapshots).

        Raises
        ------
        NotFound
            Nothing was ever received from ``robot_id``.
        """
        with self._lock:
            r = dict(self._robots.get(robot_id) or {})
        if not r:
            raise NotFound(f"unknown robot {robot_id!r}: no message from it has been received")
        r["online"] = time.time() - r["last_seen_s"] <= self.online_timeout_s
        st = self.hub.get_latest(robot_id, "status")
        r["nav_state"] = st.nav_state if st is not None else None
        r["controller_id"] = st.controller_id if st is not None else None
        r["capabilities"] = self.capabilities.of(robot_id, r["source"], r.get("kind"))
        return r

    def list(self) -> list[dict[str, Any]]:
        """:meth:`info` of every robot, by id."""
        with self._lock:
            ids = sorted(self._robots)
        return [self.info(r) for r in ids]

    def count(self, sources: tuple[str, ...], since_s: float = float("-inf")) -> int:
        """How many robots were last heard from over one of ``sources``, at ``since_s`` (unix s) or later."""
        with self._lock:
            return sum(1 for r in self._robots.values() if r["source"] in sources and r["last_seen_s"] >= since_s)

    def source_of(self, robot_id: str) -> str | None:
        """The source a robot was last heard from over (``zenoh``, ``http``, ``firebase``, ``ros2``), or None."""
        with self._lock:
            r = self._robots.get(robot_id)
            return r["source"] if r is not None else None

    def known(self, robot_id: str) -> bool:
        with self._lock:
            return robot_id in self._robots

    def require(self, robot_id: str) -> None:
        """Raise :class:`NotFound` (404) for a robot never heard from."""
        if not self.known(robot_id):
            raise NotFound(f"unknown robot {robot_id!r}: no message from it has been received")
