"""The Firebase adapter: its REST routes, and its service made at start-up on ``app.state.firebase``."""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from typing import Any

from fastapi import APIRouter, FastAPI

from backend.adapters.firebase.commands import FirebaseCommands
from backend.adapters.firebase.router import router
from backend.adapters.firebase.wiring import make_firebase_service
from backend.core.components import Components
from backend.core.settings import Settings


class FirebaseAdapter:
    """``GET/PUT/PATCH/POST/DELETE /<path>.json`` over the service's storage and ingest."""

    name = "firebase"

    def __init__(self) -> None:
        self.commands: FirebaseCommands | None = None

    def enabled(self, settings: Settings) -> bool:
        return True

    def routers(self) -> Sequence[APIRouter]:
        return [router]

    async def start(self, app: FastAPI, core: Components) -> None:
        app.state.firebase = make_firebase_service(core.settings, core.storage, core.ingest)
        # the commands of Firebase robots are written under robots/<id>/commands, their acks read back
        self.commands = FirebaseCommands(app.state.firebase, core, asyncio.get_running_loop())
        self.commands.install()

    async def stop(self) -> None:
        if self.commands is not None:
            self.commands.uninstall()
            self.commands = None

    def stats(self) -> dict[str, Any] | None:
        if self.commands is None:
            return None
        return {"commands_mirrored": self.commands.mirrored, "acks": self.commands.acks}
