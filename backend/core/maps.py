"""The map cache: each robot's newest OccupancyGrid in both encodings, fetched from the robot if needed.

A robot that builds its map while driving announces the revision its ``map`` queryable serves in every
status (``Status.map_revision``, at least once a second). :meth:`MapCache.notice` compares it with the
revision held: another revision means the held map is stale, so it is fetched again, at most once per
:data:`REFRESH_S` per robot whatever the robot announces (a failed fetch waits :data:`RETRY_S`), and no
sooner than :data:`REFRESH_CPU_FACTOR` times the CPU time the previous fetch cost the service (query,
validation, storing, encodings), so a huge map is refreshed less often instead of keeping a core busy. The new
map replaces the old one in memory and in the database, the cached encodings of the old one are
dropped, and each subscribed page gets a ``map`` message (coalesced per client: a slow page only ever
receives the newest map).

A robot may also *publish* its map (a put on ``robots/<id>/map``, or the ROS 2 ``map`` topic).
:meth:`MapCache.offer` takes those under the same rule: at most one stored map per :data:`REFRESH_S` per
robot; a map that arrives sooner waits as the robot's pending map (a newer one replaces it) and is stored
when the interval ends, so the last map a robot sends is never lost and a robot that floods maps costs
the service one store a second.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import OrderedDict

from backend.core.gateway import CommandGateway
from backend.core.hub import Hub
from backend.core.registry import RobotRegistry
from backend.core.storage import Storage
from backend.core.writer import BatchWriter
from protocol.live import MapUpdate
from protocol.messages import OccupancyGrid

log = logging.getLogger("abhsmc.maps")

ENCODINGS = ("list", "zlib_b64")
#: a map query that failed is not repeated for this long [s]
RETRY_S = 10.0
#: a robot's map is fetched again at most this often, however often its revision changes [s]
REFRESH_S = 1.0
#: the next fetch of a robot's map waits at least this many times the CPU time the last one cost, so
#: refreshing one robot's map takes at most about 1/20 of a core however large the map is
REFRESH_CPU_FACTOR = 20.0
#: the encoded maps kept for the next reader, all robots together [bytes, estimated]; the least recently
#: read go first, and a map larger than this alone is encoded again for each reader (a 4000 x 4000 map in
#: ``list`` form is some 150 MB, and one was kept for every robot ever read)
FORMS_MAX_BYTES = 64 * 1024 * 1024


class MapCache:
    """Stores, serves and streams maps; ``list`` and ``zlib_b64`` forms are made once per map."""

    def __init__(self, storage: Storage, writer: BatchWriter, hub: Hub, registry: RobotRegistry,
                 gateway: CommandGateway):
        self.storage = storage
        self.writer = writer
        self.hub = hub
        self.registry = registry
        self.gateway = gateway
        self._lock = threading.Lock()
        self._fetching: set[str] = set()
        #: monotonic time before which no new fetch of the robot's map starts
        self._not_before: dict[str, float] = {}
        self._forms: OrderedDict[tuple[str, str], tuple[OccupancyGrid, OccupancyGrid, str, int]] = OrderedDict()
        self._forms_bytes = 0
        self._forms_lock = threading.Lock()
        #: published maps: monotonic time of the last store, and the newest map waiting for its turn
        self._offered_at: dict[str, float] = {}
        self._pending: dict[str, tuple[OccupancyGrid, str]] = {}

    # ------------------------------------------------------------------ in
    def store(self, robot_id: str, grid: OccupancyGrid, source: str, now: float) -> None:
        """Keep a robot's new map (compressed), store it and send it to subscribed clients."""
        if grid.robot_id != robot_id:
            grid = grid.model_copy(update={"robot_id": robot_id})
        self.registry.seen(robot_id, source, None, now)
        grid = grid.compressed()
        self.hub.set_latest(robot_id, "map", grid)
        self.writer.put_latest(robot_id, "map", now, grid.to_json(), source, None)
        for enc in ENCODINGS:
            if self.hub.wanted(robot_id, map_encoding=enc):
                form = self.form(robot_id, enc)
                if form is not None:
                    self.hub.publish(MapUpdate(robot_id=robot_id, encoding=enc, map=form), key="map",
                                     map_encoding=enc)

    def offer(self, robot_id: str, grid: OccupancyGrid, source: str, now: float) -> bool:
        """A map the robot published: stored now if the robot's last published map was stored at least
        :data:`REFRESH_S` ago, else kept as its pending map and stored when the interval ends.

        Returns
        -------
        bool
            True if stored now, False if pending."""
        mono = time.monotonic()
        with self._lock:
            due = self._offered_at.get(robot_id, -math.inf) + REFRESH_S
            if mono < due:
                waiting = robot_id in self._pending
                self._pending[robot_id] = (grid, source)
                if not waiting:
                    timer = threading.Timer(due - mono, self._flush, args=(robot_id,))
                    timer.daemon = True
                    timer.start()
                return False
            self._offered_at[robot_id] = mono
        self.store(robot_id, grid, source, now)
        return True

    def _flush(self, robot_id: str) -> None:
        with self._lock:
            pending = self._pending.pop(robot_id, None)
            if pending is None:
                return
            self._offered_at[robot_id] = time.monotonic()
        try:
            self.store(robot_id, pending[0], pending[1], time.time())
        except Exception as exc:  # a timer thread: log, never raise into nowhere
            log.warning("storing the pending map of robot %s failed: %s", robot_id, exc)

    def notice(self, robot_id: str, revision: int | None, source: str = "zenoh") -> None:
        """A status of the robot arrived: fetch its map if none is held, or if the robot announces a
        ``revision`` other than the held map's (its map changed, or it restarted and counts anew)."""
        held = self.hub.get_latest(robot_id, "map")
        if held is None or (revision is not None and held.revision != revision):
            self.request(robot_id, source)

    def request(self, robot_id: str, source: str = "zenoh") -> None:
        """Fetch the robot's map in the background: one fetch in flight per robot, the next one no sooner
        than :data:`REFRESH_S` after a fetch that brought a map, :data:`RETRY_S` after one that did not."""
        if source != "zenoh" or not self.gateway.running:
            return
        now = time.monotonic()
        with self._lock:
            if robot_id in self._fetching or now < self._not_before.get(robot_id, -math.inf):
                return
            self._fetching.add(robot_id)
            self._not_before[robot_id] = now + RETRY_S

        def run() -> None:
            got = None
            cpu0 = time.thread_time()
            try:
                got = self.fetch(robot_id)
            except Exception as exc:
                log.warning("fetching the map of robot %s failed: %s", robot_id, exc)
            finally:
                cpu_s = time.thread_time() - cpu0
                with self._lock:
                    self._fetching.discard(robot_id)
                    if got is not None:
                        self._not_before[robot_id] = max(now + REFRESH_S,
                                                         time.monotonic() + REFRESH_CPU_FACTOR * cpu_s)

        threading.Thread(target=run, name=f"map-{robot_id}", daemon=True).start()

    def fetch(self, robot_id: str) -> OccupancyGrid | None:
        """Query the map now (blocking, up to the command timeout); store and publish it."""
        grid = self.gateway.get_map(robot_id)
        if grid is not None:
            self.store(robot_id, grid, "zenoh", time.time())
        return grid

    # ------------------------------------------------------------------ out
    def latest(self, robot_id: str) -> OccupancyGrid | None:
        """The newest map (memory, then the database)."""
        grid = self.hub.get_latest(robot_id, "map")
        if grid is None:
            row = self.storage.get_latest(robot_id, "map")
            if row is None:
                return None
            grid = OccupancyGrid.model_validate_json(row[1])
            self.hub.set_latest(robot_id, "map", grid)
        return grid

    def _cached(self, robot_id: str, encoding: str) -> tuple[OccupancyGrid, str] | None:
        grid = self.latest(robot_id)
        if grid is None:
            return None
        key = (robot_id, encoding)
        with self._forms_lock:
            hit = self._forms.get(key)
            if hit is not None and hit[0] is grid:
                self._forms.move_to_end(key)
                return hit[1], hit[2]
        if encoding == "list" and grid.data is None:
            form = grid.model_copy(update={"data": [int(v) for v in grid.cells().ravel()], "data_zlib_b64": None})
        else:
            form = grid.compressed()
        text = form.to_json()
        # the text, and for a list of cells the list too (a pointer per cell, about four times the text)
        cost = len(text) * (5 if form.data is not None else 1)
        with self._forms_lock:
            old = self._forms.pop(key, None)
            if old is not None:
                self._forms_bytes -= old[3]
            if cost <= FORMS_MAX_BYTES:
                self._forms[key] = (grid, form, text, cost)
                self._forms_bytes += cost
                while self._forms_bytes > FORMS_MAX_BYTES:
                    _, (*_, dropped) = self._forms.popitem(last=False)
                    self._forms_bytes -= dropped
        return form, text

    def forms_bytes(self) -> int:
        """The estimated bytes of the encoded maps kept (at most :data:`FORMS_MAX_BYTES`)."""
        return self._forms_bytes

    def form(self, robot_id: str, encoding: str = "list") -> OccupancyGrid | None:
        """The newest map in ``list`` (plain ``data``) or ``zlib_b64`` encoding; cached per map."""
        hit = self._cached(robot_id, encoding)
        return None if hit is None else hit[0]

    def json(self, robot_id: str, encoding: str = "list") -> str | None:
        """:meth:`form` as JSON text (``GET /api/robots/{id}/map``); cached per map."""
        hit = self._cached(robot_id, encoding)
        return None if hit is None else hit[1]
