"""The ROS 2 adapter: a :class:`~backend.adapters.ros2.transport.Ros2Bridge` on the service's zenoh
session while the app runs, when ``ABHSMC_ROS2_ENABLED``; its counters in ``GET /api/stats`` under
``ros2``."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Sequence
from typing import Any

from fastapi import APIRouter, FastAPI

from backend.adapters.ros2.transport import Ros2Bridge
from backend.core.components import Components
from backend.core.gateway import CommandGateway
from backend.core.settings import Settings

log = logging.getLogger("abhsmc.ros2")


class Ros2Adapter:
    """ROS 2 robots over rmw_zenoh: their messages go to the ingest, their commands through the gateway
    (:meth:`~backend.core.gateway.CommandGateway.add_target`)."""

    name = "ros2"

    def __init__(self) -> None:
        self.bridge: Ros2Bridge | None = None
        self.error: str | None = None
        self._enabled = False
        self._gateway: CommandGateway | None = None

    def enabled(self, settings: Settings) -> bool:
        return settings.ros2_enabled

    def routers(self) -> Sequence[APIRouter]:
        return []

    async def start(self, app: FastAPI, core: Components) -> None:
        """Join the ROS graph on the gateway's zenoh session; without one, or when joining fails, the
        reason is kept in :attr:`error` (shown in ``/api/stats``) and the rest of the service runs on."""
        self._enabled = True
        gateway = core.gateway
        if gateway.bridge is None:
            self.error = f"the ROS 2 bridge needs the zenoh session, which is not running: {gateway.error}"
        else:
            bridge = Ros2Bridge(core.settings, core.ingest, core.registry, core.events)
            try:
                await asyncio.to_thread(bridge.start, gateway.bridge.session)
            except Exception as exc:
                self.error = f"the ROS 2 bridge failed to start: {exc}"
            else:
                self.bridge = bridge
                self._gateway = gateway
                gateway.add_target(bridge)
        if self.error:
            log.error("%s", self.error)

    async def stop(self) -> None:
        bridge, self.bridge = self.bridge, None
        if bridge is not None:
            if self._gateway is not None:
                self._gateway.remove_target(bridge)
            await asyncio.to_thread(bridge.close)

    def stats(self) -> dict[str, Any] | None:
        out: dict[str, Any] = {"enabled": self._enabled, "running": self.bridge is not None, "error": self.error}
        if self.bridge is not None:
            out.update(self.bridge.stats())
        return out
