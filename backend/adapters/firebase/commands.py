"""Commands and capabilities of robots that use the Firebase API, written in their part of the tree.

* Every command queued in the mailbox of a robot whose source is ``firebase``
  (:mod:`backend.core.mailbox`) is written to ``robots/<id>/commands/<command_id>`` as
  ``{command_id, seq, kind, payload, state, created_s, expires_s}`` (and, once answered, ``accepted`` and
  ``reason``), so a Firebase-ESP-Client stream on ``robots/<id>/commands`` receives it; its state follows
  the mailbox (``pending``, ``delivered``, ``acknowledged``, ``expired``) and a command the mailbox drops
  is deleted from the tree.
* The robot acknowledges by writing ``robots/<id>/commands/<command_id>/ack``: ``true``, ``false``, or
  ``{"accepted": bool, "reason": "..."}``.
* The robot says what it accepts by writing ``robots/<id>/capabilities``: a list of names, or
  ``{"goal": true, ...}`` (:mod:`backend.core.capabilities`).

A stream that receives the command marks it ``delivered`` only when the robot acknowledges it (the
service cannot tell which stream is the robot's); a robot that reads ``GET .../commands`` over REST
instead marks it delivered on that read.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

from backend.adapters.firebase import tree as T
from backend.adapters.firebase.service import FirebaseService
from backend.core.capabilities import CapabilityError
from backend.core.components import Components
from backend.core.errors import ServiceError
from backend.core.mailbox import Command

log = logging.getLogger("abhsmc.firebase")


def tree_view(cmd: Command) -> dict[str, Any]:
    """The command as written in the tree (no nulls: a null deletes in Firebase)."""
    return {k: v for k, v in cmd.view().items() if v is not None and not (k == "payload" and v == {})}


def parse_ack(value: Any) -> tuple[bool, str | None] | None:
    """``(accepted, reason)`` of an ``ack`` node, or None when it is not one (absent or malformed)."""
    if isinstance(value, bool):
        return value, None
    if isinstance(value, dict) and isinstance(value.get("accepted"), bool):
        reason = value.get("reason")
        return value["accepted"], (str(reason)[:500] if reason is not None else None)
    return None


class FirebaseCommands:
    """Keeps the Firebase robots' ``commands`` nodes in step with their mailboxes, and reads their acks and
    capability declarations from the writes they make."""

    def __init__(self, service: FirebaseService, core: Components, loop: asyncio.AbstractEventLoop) -> None:
        self.service = service
        self.core = core
        self.loop = loop
        self.mirrored = 0
        self.acks = 0

    def install(self) -> None:
        self.core.mailbox.on_change.append(self._changed)
        self.service.committed_hooks.append(self._committed)

    def uninstall(self) -> None:
        if self._changed in self.core.mailbox.on_change:
            self.core.mailbox.on_change.remove(self._changed)
        if self._committed in self.service.committed_hooks:
            self.service.committed_hooks.remove(self._committed)

    # ------------------------------------------------------------------ mailbox -> tree
    def _changed(self, cmd: Command, change: str) -> None:
        """A mailbox change (any thread): the robot's command node is written on the loop, in order."""
        if self.core.registry.source_of(cmd.robot_id) != "firebase" or self.loop.is_closed():
            return
        path = ("robots", cmd.robot_id, "commands", cmd.command_id)
        body = None if change == "dropped" else tree_view(cmd)
        self.loop.call_soon_threadsafe(lambda: asyncio.ensure_future(self._write(path, body)))

    async def _write(self, path: T.Path, body: dict[str, Any] | None) -> None:
        try:
            if body is None:
                await self.service.write("DELETE", path, None)
            else:  # PATCH: the robot's own ``ack`` child stays
                await self.service.write("PATCH", path, body)
            self.mirrored += 1
        except Exception:
            log.exception("firebase: writing %s failed", T.path_str(path))

    # ------------------------------------------------------------------ tree -> mailbox
    def _committed(self, path: T.Path, updates: list[T.Update]) -> None:
        for where, value in updates:
            if len(where) < 3 or where[0] != "robots":
                continue
            rid, part = where[1], where[2]
            if part == "capabilities":
                self._declared(rid)
            elif part == "commands":
                if len(where) == 3:
                    ids = list(value) if isinstance(value, dict) else []
                elif len(where) == 4 or where[4] == "ack":
                    ids = [where[3]]
                else:
                    continue
                for cid in ids:
                    self._acked(rid, str(cid))

    def _declared(self, rid: str) -> None:
        from backend.core.routers.mailbox import declare

        core = self.core
        if core.registry.source_of(rid) not in ("firebase", "http"):
            return
        value = T.export(self.service.get(("robots", rid, "capabilities")))
        if value is None:
            return
        try:
            declare(core.registry, core.capabilities, core.hub, core.events, rid, value)
        except CapabilityError as exc:
            core.events.add(rid, "capabilities_refused", {"error": str(exc)}, None, "service")

    def _acked(self, rid: str, cid: str) -> None:
        answer = parse_ack(T.export(self.service.get(("robots", rid, "commands", cid, "ack"))))
        if answer is None:
            return
        cmd = self.core.mailbox.get(rid, cid)
        if cmd is None or (cmd.state == "acknowledged" and cmd.accepted == answer[0]):
            return
        try:
            self.core.mailbox.ack(rid, cid, *answer)
            self.acks += 1
        except ServiceError as exc:  # expired, or answered otherwise: said in the events
            self.core.events.add(rid, "command_ack_refused", {"command_id": cid, "error": str(exc)}, None, "service")
