"""The newest state of each robot for readers: REST routes and websocket snapshots."""

from __future__ import annotations

import time
from typing import Any

from backend.core.hub import Hub, compact_sample
from backend.core.ingest import LATEST_MODELS
from backend.core.maps import MapCache
from backend.core.registry import RobotRegistry
from backend.core.storage import Storage
from protocol.live import Plans, RobotInfo, Snapshot, dumps
from protocol.messages import Message, Telemetry

#: telemetry columns read for a snapshot when the in-memory ring is empty
_SNAPSHOT_COLUMNS = tuple(c for c in Telemetry.model_fields if c not in ("schema_version", "robot_id"))


class LatestState:
    """Memory first (the hub), then the database; results are cached in the hub."""

    def __init__(self, storage: Storage, hub: Hub, registry: RobotRegistry, maps: MapCache):
        self.storage = storage
        self.hub = hub
        self.registry = registry
        self.maps = maps

    def get(self, robot_id: str, topic: str) -> Message | None:
        """Newest message of ``topic`` (a key of :data:`backend.core.ingest.LATEST_MODELS`)."""
        if topic == "map":
            return self.maps.latest(robot_id)
        m = self.hub.get_latest(robot_id, topic)
        if m is not None or topic == "scan":
            return m
        row = self.storage.get_latest(robot_id, topic)
        if row is None:
            return None
        m = LATEST_MODELS[topic].model_validate_json(row[1])
        self.hub.set_latest(robot_id, topic, m)
        return m

    def telemetry(self, robot_id: str) -> dict[str, Any] | None:
        """The newest telemetry sample (``None`` fields left out)."""
        recent, _ = self.hub.recent_telemetry(robot_id, 0.0)
        if recent:
            return compact_sample(recent[-1])
        return self.storage.latest_telemetry(robot_id)

    def snapshot(self, robot_id: str, seconds: float, map_encoding: str) -> tuple[str, int]:
        """The websocket snapshot text of one robot (blocking: may read the database) and its ring sequence."""
        info = RobotInfo(**self.registry.info(robot_id))
        since = time.time() - seconds
        samples, n = self.hub.recent_telemetry(robot_id, since)
        if samples:
            tel = [compact_sample(s) for s in samples]
        else:
            rows = self.storage.telemetry(robot_id, since, None, _SNAPSHOT_COLUMNS, limit=20_000)
            tel = [compact_sample({"robot_id": robot_id, **dict(zip(_SNAPSHOT_COLUMNS, r[1:], strict=True))})
                   for r in rows]
        # built from validated parts: model_construct skips validating them (and the samples) again
        snap = Snapshot.model_construct(
            type="snapshot", robot_id=robot_id, robot=info, status=self.get(robot_id, "status"),
            gains=self.get(robot_id, "gains"),
            plans=Plans.model_construct(global_=self.get(robot_id, "plan/global"), local=self.get(robot_id, "plan/local")),
            scan=self.get(robot_id, "scan"), map_encoding=map_encoding, map=self.maps.form(robot_id, map_encoding),
            telemetry_s=seconds, telemetry=tel,
        )
        return dumps(snap), n
