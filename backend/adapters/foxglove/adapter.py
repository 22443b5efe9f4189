"""The Foxglove adapter: the Foxglove WebSocket server (``app.state.foxglove``) and ``GET /api/foxglove``."""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from typing import Any

from fastapi import APIRouter, FastAPI, Request

from backend.adapters.foxglove.live import FoxgloveLive
from backend.core.auth import ViewerAuth
from backend.core.components import Components
from backend.core.settings import Settings

router = APIRouter(prefix="/api", tags=["interop"])

#: what ``GET /api/foxglove`` answers when the server was never started (``ABHSMC_FOXGLOVE_ENABLED=false``)
NOT_STARTED: dict[str, Any] = {"running": False, "url": None, "error": None, "channels": 0, "logged": 0,
                               "dropped": 0}


@router.get("/foxglove", tags=["meta"])
def foxglove_info(request: Request, _: ViewerAuth) -> dict[str, Any]:
    """The Foxglove WebSocket server: whether it runs, its ``ws://`` URL (open it in the Foxglove app as a
    Foxglove WebSocket connection), why it does not run, and its counters."""
    fg = getattr(request.app.state, "foxglove", None)
    if fg is None:
        return dict(NOT_STARTED)
    return fg.stats()


class FoxgloveAdapter:
    """Runs a :class:`FoxgloveLive` while the app runs, when ``ABHSMC_FOXGLOVE_ENABLED``."""

    name = "foxglove"

    def __init__(self) -> None:
        self.live: FoxgloveLive | None = None

    def enabled(self, settings: Settings) -> bool:
        return settings.foxglove_enabled

    def routers(self) -> Sequence[APIRouter]:
        return [router]

    async def start(self, app: FastAPI, core: Components) -> None:
        self.live = FoxgloveLive(core.settings, core.hub, core.latest, core.registry)
        app.state.foxglove = self.live
        await asyncio.to_thread(self.live.start)

    async def stop(self) -> None:
        if self.live is not None:
            await asyncio.to_thread(self.live.stop)

    def stats(self) -> dict[str, Any] | None:
        return None
