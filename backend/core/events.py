"""The event log: store an event and stream it to live clients (one place for both)."""

from __future__ import annotations

import time
from typing import Any, Literal

from backend.core.hub import Hub
from backend.core.writer import BatchWriter
from protocol.live import EventRecord, EventUpdate


class EventLog:
    """Goals, gain changes, controller switches, navigator transitions, refusals, invalid messages."""

    def __init__(self, writer: BatchWriter, hub: Hub):
        self.writer = writer
        self.hub = hub

    def add(self, robot_id: str, kind: str, detail: dict[str, Any], t_robot_s: float | None,
            source: Literal["robot", "service"], t_wall_s: float | None = None) -> None:
        """Store an event (batched with telemetry) and publish it to live clients."""
        t = t_wall_s or time.time()
        self.writer.put_event(robot_id, t, t_robot_s, kind, detail, source)
        self.hub.publish(EventUpdate(robot_id=robot_id, event=EventRecord(
            t_wall_s=t, t_robot_s=t_robot_s, kind=kind, detail=detail, source=source)))
