"""Zenoh bridge: subscribes to every robot's messages and sends commands as zenoh queries.

* One subscriber on ``robots/**`` receives telemetry, plans, scans, status and gains of all robots into
  a zenoh FIFO; a receive thread drains it in batches into the ``on_batch`` callback it was given
  (the app passes :meth:`backend.core.ingest.Ingest.handle_batch`: validation, storage, fan-out).
* :meth:`ZenohBridge.get_map` queries ``robots/<id>/map`` (OccupancyGrid is served by a queryable).
* :meth:`ZenohBridge.command` sends a command as a query on ``robots/<id>/cmd/<name>`` and returns the
  robot's :class:`~protocol.messages.CommandReply`; no reply within the timeout raises
  :class:`~backend.core.errors.RobotTimeout` (HTTP 504).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from pydantic import ValidationError

from backend.core.errors import RobotBadReply, RobotTimeout
from backend.core.settings import Settings
from protocol import keys
from protocol.messages import CommandReply, Message, OccupancyGrid

#: what the bridge hands every received batch to: ``on_batch([(key_expr, payload), ...], "zenoh")``
OnBatch = Callable[[list[tuple[str, bytes]], str], None]

log = logging.getLogger("abhsmc.bridge")

#: samples zenoh may queue for the service before it applies back-pressure
FIFO_CAPACITY = 65_536
#: most samples handled per batch
MAX_RX_BATCH = 2_000


class ZenohBridge:
    """Owns the service's zenoh session.

    Parameters
    ----------
    settings : Settings
        Zenoh mode and endpoints (:meth:`Settings.zenoh_config`).
    on_batch : callable
        Called on the receive thread with each batch of received samples; exceptions are logged.
    """

    def __init__(self, settings: Settings, on_batch: OnBatch):
        self.settings = settings
        self.on_batch = on_batch
        self.session = None
        self._sub = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.received = 0
        self.batches = 0
        self.handle_s = 0.0
        self.handle_cpu_s = 0.0
        #: CPU time of the receive thread, handling included [s] (receiving = this - handle_cpu_s)
        self.thread_cpu_s = 0.0

    def start(self) -> None:
        import zenoh

        conf = self.settings.zenoh_config()
        self.session = zenoh.open(conf)
        # samples queue up in zenoh's own FIFO (no GIL needed); one thread drains it in batches. When the
        # FIFO is full zenoh applies back-pressure instead of dropping (publishers using BLOCK wait).
        self._sub = self.session.declare_subscriber(keys.ALL, zenoh.handlers.FifoChannel(FIFO_CAPACITY))
        self._thread = threading.Thread(target=self._drain, name="abhsmc-zenoh-rx", daemon=True)
        self._thread.start()
        log.info("zenoh bridge up (%s, listen=%s, connect=%s)", self.settings.zenoh_mode,
                 self.settings.zenoh_listen, self.settings.zenoh_connect)

    def close(self) -> None:
        self._stop.set()
        # closing the session closes the subscriber's channel, which ends the receive thread's blocking
        # recv() at once (undeclaring the subscriber while recv() holds it is refused: "Already borrowed",
        # and the join then waited its whole timeout at every shutdown)
        if self.session is not None:
            try:
                self.session.close()
            except Exception:  # noqa: BLE001 - closing already
                pass
        if self._thread is not None:
            self._thread.join(2.0)
            if self._thread.is_alive():
                log.warning("the zenoh receive thread did not end within 2 s of the session closing")
            self._thread = None
        self._sub = None
        self.session = None

    def _drain(self) -> None:
        sub = self._sub
        c_start = time.thread_time()
        while not self._stop.is_set():
            try:
                first = sub.recv()
            except Exception:  # the subscriber was undeclared (shutdown)
                return
            batch = [(str(first.key_expr), first.payload.to_bytes())]
            while len(batch) < MAX_RX_BATCH:
                try:
                    s = sub.try_recv()
                except Exception:
                    s = None
                if s is None:
                    break
                batch.append((str(s.key_expr), s.payload.to_bytes()))
            self.received += len(batch)
            t0 = time.perf_counter()
            c0 = time.thread_time()
            try:
                self.on_batch(batch, "zenoh")
            except Exception:  # never let one bad message kill the receive thread
                log.exception("failed to handle a batch of %d zenoh samples", len(batch))
            c1 = time.thread_time()
            self.handle_s += time.perf_counter() - t0
            self.handle_cpu_s += c1 - c0
            self.thread_cpu_s = c1 - c_start
            self.batches += 1

    # ------------------------------------------------------------------ queries
    def _get(self, key: str, payload: bytes | None, timeout_s: float):
        t0 = time.monotonic()
        kwargs = {"timeout": timeout_s}
        if payload is not None:
            kwargs["payload"] = payload
        replies = self.session.get(key, **kwargs)
        for reply in replies:
            return reply, time.monotonic() - t0
        return None, time.monotonic() - t0

    def get_map(self, robot_id: str, timeout_s: float) -> OccupancyGrid | None:
        """Query the robot's map; None if it does not answer (the caller decides what that means)."""
        if self.session is None:
            return None
        reply, _ = self._get(keys.map(robot_id), None, timeout_s)
        if reply is None or reply.ok is None:
            return None
        try:
            return OccupancyGrid.from_bytes(reply.ok.payload.to_bytes())
        except ValidationError as exc:
            log.warning("robot %s answered the map query with an invalid OccupancyGrid: %s", robot_id, exc)
            return None

    def command(self, robot_id: str, topic: str, cmd: Message, timeout_s: float) -> CommandReply:
        """Send ``cmd`` on ``robots/<id>/<topic>`` and return the robot's reply.

        Raises
        ------
        RobotTimeout
            No reply within ``timeout_s``.
        RobotBadReply
            The reply is an error reply or not a valid CommandReply.
        """
        reply, elapsed = self._get(keys.key(robot_id, topic), cmd.to_bytes(), timeout_s)
        if reply is None:
            if elapsed < 0.8 * timeout_s:
                raise RobotTimeout(
                    f"robot {robot_id} did not answer {topic} within {timeout_s:g} s (no reply on "
                    f"{keys.key(robot_id, topic)}; is the robot process running and connected to zenoh?)"
                )
            raise RobotTimeout(f"robot {robot_id} did not answer {topic} within {timeout_s:g} s")
        if reply.ok is None:
            try:
                text = reply.err.payload.to_bytes().decode("utf-8", "replace")
            except Exception:
                text = "(unreadable)"
            if text == "Timeout":  # zenoh's own error reply when the query times out
                raise RobotTimeout(f"robot {robot_id} did not answer {topic} within {timeout_s:g} s")
            raise RobotBadReply(f"robot {robot_id} answered {topic} with an error reply: {text[:500]}")
        try:
            return CommandReply.from_bytes(reply.ok.payload.to_bytes())
        except ValidationError as exc:
            raise RobotBadReply(
                f"robot {robot_id} answered {topic} with something that is not a CommandReply: "
                f"{exc.errors(include_url=False)[0]['msg']}"
            ) from None
