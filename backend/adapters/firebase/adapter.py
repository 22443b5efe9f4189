"""The Firebase adapter: its REST routes, and its service made at start-up on ``app.state.firebase``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from fastapi import APIRouter, FastAPI

from backend.adapters.firebase.router import router
from backend.adapters.firebase.wiring import make_firebase_service
from backend.core.components import Components
from backend.core.settings import Settings


class FirebaseAdapter:
    """``GET/PUT/PATCH/POST/DELETE /<path>.json`` over the service's storage and ingest."""

    name = "firebase"

    def enabled(self, settings: Settings) -> bool:
        return True

    def routers(self) -> Sequence[APIRouter]:
        return [router]

    async def start(self, app: FastAPI, core: Components) -> None:
        app.state.firebase = make_firebase_service(core.settings, core.storage, core.ingest)

    async def stop(self) -> None:
        return None

    def stats(self) -> dict[str, Any] | None:
        return None
