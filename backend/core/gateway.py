"""The command gateway: the service's zenoh link to the robots (commands and map queries).

It starts and stops the :class:`~backend.core.bridge.ZenohBridge` (whose received messages go to the
``on_batch`` callback given to :meth:`CommandGateway.start`), forwards commands and records each
command's outcome as an event. Commands for a robot that an adapter reaches another way (a ROS 2 robot:
a goal is published to Nav2, the rest refused with the reason) go to the :class:`CommandTarget` the
adapter added with :meth:`CommandGateway.add_target` instead.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any, Protocol

from backend.core.bridge import OnBatch, ZenohBridge
from backend.core.errors import RobotRefused, ZenohUnavailable
from backend.core.events import EventLog
from backend.core.settings import Settings
from protocol.messages import CommandReply, Message, OccupancyGrid

log = logging.getLogger("abhsmc.gateway")


class CommandTarget(Protocol):
    """Robots an adapter reaches without the zenoh command queries (added with
    :meth:`CommandGateway.add_target`)."""

    def owns(self, robot_id: str) -> bool:
        """True if commands for ``robot_id`` go here."""
        ...

    def command(self, robot_id: str, topic: str, cmd: Message) -> CommandReply:
        """Forward ``cmd`` (``topic`` as in :mod:`protocol.keys`, e.g. ``cmd/goal``); blocking."""
        ...


class CommandGateway:
    """Commands to robots over zenoh; ``running`` is False when the bridge is off or failed to start."""

    def __init__(self, settings: Settings, events: EventLog):
        self.settings = settings
        self.events = events
        self.bridge: ZenohBridge | None = None
        self.error: str | None = None
        #: robots reached another way, asked in order (:meth:`add_target`)
        self.targets: list[CommandTarget] = []

    @property
    def running(self) -> bool:
        return self.bridge is not None

    async def start(self, on_batch: OnBatch) -> None:
        """Open the zenoh session (if enabled); a failure is kept in :attr:`error` (REST still works)."""
        if not self.settings.zenoh_enabled:
            return
        bridge = ZenohBridge(self.settings, on_batch)
        try:
            await asyncio.to_thread(bridge.start)
            self.bridge = bridge
        except Exception as exc:  # e.g. the zenoh port is taken: commands get 503
            # zenoh's messages end with the Rust source location ("  at /root/.cargo/..."): not for users
            reason = str(exc).split("  at ", 1)[0].strip()
            hint = ""
            if self.settings.zenoh_mode == "client":
                hint = ("; is the router running, and does it accept this service's zenoh user, password and "
                        "CA (ABHSMC_ZENOH_USER, ABHSMC_ZENOH_PASSWORD_FILE, ABHSMC_ZENOH_TLS_ROOT_CA)?")
            self.error = f"zenoh bridge failed to start: {reason}{hint}"
            log.error("%s", self.error)

    async def stop(self) -> None:
        if self.bridge is not None:
            bridge, self.bridge = self.bridge, None
            await asyncio.to_thread(bridge.close)

    def add_target(self, target: CommandTarget) -> None:
        """Send the commands for the robots ``target`` owns to it."""
        self.targets.append(target)

    def remove_target(self, target: CommandTarget) -> None:
        if target in self.targets:
            self.targets.remove(target)

    def target_of(self, robot_id: str) -> CommandTarget | None:
        """The target owning ``robot_id``, or None for a robot commanded over zenoh."""
        for target in list(self.targets):
            if target.owns(robot_id):
                return target
        return None

    def get_map(self, robot_id: str) -> OccupancyGrid | None:
        """Ask the robot for its map (blocking up to the command timeout); None if it does not answer."""
        bridge = self.bridge
        if bridge is None:
            return None
        return bridge.get_map(robot_id, self.settings.command_timeout_s)

    def command(self, robot_id: str, topic: str, cmd: Message) -> CommandReply:
        """Forward a command (blocking up to the command timeout); returns the accepted reply.

        Raises
        ------
        ZenohUnavailable, RobotTimeout, RobotBadReply, RobotRefused
        """
        target = self.target_of(robot_id)
        bridge = self.bridge
        if bridge is None and target is None:
            raise ZenohUnavailable(self.error or "the zenoh bridge is disabled (ABHSMC_ZENOH_ENABLED=false)")
        body = cmd.model_dump(mode="json", exclude_none=True)
        body.pop("schema_version", None)
        try:
            if target is not None:
                reply = target.command(robot_id, topic, cmd)
            else:
                reply = bridge.command(robot_id, topic, cmd, self.settings.command_timeout_s)
        except Exception as exc:
            self.events.add(robot_id, "command_failed", {"command": topic, "request": body, "error": str(exc)},
                            None, "service")
            raise
        if reply.accepted and target is not None and getattr(target, "records_events", False):
            return reply  # the target records the command's events itself (the mailbox: queued, delivered, ...)
        detail: dict[str, Any] = {"command": topic, "request": body, "accepted": reply.accepted}
        if reply.reason:
            detail["reason"] = reply.reason
        if reply.detail:
            detail["reply"] = reply.detail
        self.events.add(robot_id, "command" if reply.accepted else "command_refused", detail, None, "service")
        if not reply.accepted:
            raise RobotRefused(f"robot {robot_id} refused {topic}: {reply.reason}", reason=reply.reason,
                               detail=reply.detail)
        return reply

    def stats(self) -> dict[str, Any]:
        return {"enabled": self.settings.zenoh_enabled, "running": self.running, "error": self.error,
                "received": self.bridge.received if self.bridge is not None else 0}
