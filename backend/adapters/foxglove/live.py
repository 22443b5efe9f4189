"""Live data for the Foxglove app: a Foxglove WebSocket server fed from the hub (:class:`FoxgloveLive`).

Channels (one set per robot, created when the robot's first message arrives or, for robots already
stored, when the server starts); every channel is JSON with a JSON Schema (:mod:`interop.foxglove_json`):

=========================  ========================  ==================================================
topic                      schema                    what
=========================  ========================  ==================================================
``/<id>/telemetry``        ``abhsmc.Telemetry``      every sample (fields of protocol.messages.Telemetry)
``/<id>/pose``             ``foxglove.PoseInFrame``  the pose of each sample, in ``map``
``/tf``                    ``foxglove.FrameTransform`` map -> ``<id>/base_link`` of each sample
``/<id>/plan/global``      ``foxglove.PosesInFrame`` the A* plan
``/<id>/plan/local``       ``foxglove.PosesInFrame`` the TEB plan
``/<id>/scan``             ``foxglove.LaserScan``    the lidar scan at the sensor pose, in ``map``
``/<id>/map``              ``foxglove.Grid``         the occupancy grid (INT8 field ``occupancy``)
``/<id>/events``           ``foxglove.Log``          events (goals, gains, navigator transitions, ...)
=========================  ========================  ==================================================

Design
------
* The hub calls this object (a :class:`backend.core.hub.LiveListener`) on the producer's thread; it only puts
  the message on a bounded queue (:data:`QUEUE_LEN` messages, :data:`MAX_PENDING_SAMPLES` telemetry
  samples; beyond that a message is dropped and counted), and one worker thread converts and logs. So a Foxglove client never slows the ingest, and nothing is encoded
  for a channel no client subscribes to.
* Per client, the SDK queues at most ``foxglove_backlog`` messages and drops the oldest data message when
  the queue is full (bounded memory per client).
* The map and the plans change rarely: when a client subscribes to one of them, the newest one is sent
  again, so a client that connects late sees them at once.
* The protocol carries no token and the SDK offers no hook to check one, so the server binds loopback by
  default; a non-loopback host or a service whose reading needs ``ABHSMC_VIEWER_TOKEN`` needs
  ``ABHSMC_FOXGLOVE_ALLOW_UNAUTHENTICATED=true``. It offers no capability a client could use to send
  anything (no client publish, services or parameters): there is no path to a command.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from typing import Any

from backend.core.hub import Hub, compact_sample
from backend.core.latest import LatestState
from backend.core.registry import RobotRegistry
from backend.core.settings import Settings
from interop import foxglove_json as fj
from protocol.live import EventUpdate, LiveMessage
from protocol.messages import LaserScan, OccupancyGrid, Path

log = logging.getLogger("abhsmc.foxglove")

#: messages waiting for the worker; beyond this new ones are dropped (and counted)
QUEUE_LEN = 20_000
#: telemetry samples waiting for the worker; a batch that would exceed this is dropped (and counted)
MAX_PENDING_SAMPLES = 50_000
#: at most this many robots get channels (each robot has 7)
MAX_ROBOTS = 1000
#: per-robot channels: suffix -> schema name
ROBOT_CHANNELS: dict[str, str] = {
    "telemetry": "abhsmc.Telemetry",
    "pose": "foxglove.PoseInFrame",
    "plan/global": "foxglove.PosesInFrame",
    "plan/local": "foxglove.PosesInFrame",
    "scan": "foxglove.LaserScan",
    "map": "foxglove.Grid",
    "events": "foxglove.Log",
}
TF_TOPIC = "/tf"
#: a latched message is sent this long after the subscription [s]
RESEND_DELAY_S = 0.1
#: channels whose newest message is sent again when a client subscribes
LATCHED = ("map", "plan/global", "plan/local")


def robot_topic(robot_id: str, suffix: str) -> str:
    """The Foxglove topic of a robot's channel, ``/<robot_id>/<suffix>``."""
    return f"/{robot_id}/{suffix}"


def schema_of(name: str) -> dict[str, Any]:
    """The JSON Schema a channel of schema ``name`` is advertised with."""
    return fj.telemetry_schema() if name == "abhsmc.Telemetry" else fj.SCHEMAS[name]


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


class _Listener:
    """The SDK's server listener: subscriptions are handed to the worker (never work on the SDK's thread)."""

    def __init__(self, owner: FoxgloveLive):
        self.owner = owner

    def on_subscribe(self, client, channel) -> None:
        # the subscription is in place once this callback has returned: send the latched message after it
        timer = threading.Timer(RESEND_DELAY_S, self.owner._offer, (("subscribed", channel.topic),))
        timer.daemon = True
        timer.start()

    def on_unsubscribe(self, client, channel) -> None:
        return None


class FoxgloveLive:
    """The Foxglove WebSocket server of the service (started by the app's lifespan).

    Parameters
    ----------
    settings : Settings
        ``foxglove_*`` settings (host, port, backlog, whether unauthenticated reading is allowed).
    hub : Hub
        Where live data fans out; this object subscribes with :meth:`Hub.add_listener`.
    latest : LatestState
        The newest map/plans of a robot (sent again to a client that subscribes late).
    registry : RobotRegistry
        Robots known at start-up get their channels at once.
    """

    def __init__(self, settings: Settings, hub: Hub, latest: LatestState, registry: RobotRegistry):
        self.settings = settings
        self.hub = hub
        self.latest = latest
        self.registry = registry
        self.server = None
        self.error: str | None = None
        self.dropped = 0
        self.logged = 0
        self._queue: queue.Queue = queue.Queue(QUEUE_LEN)
        self._pending = 0
        self._pending_lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._context = None
        self._channels: dict[str, Any] = {}
        self._robots: set[str] = set()
        #: robots whose channels were asked of the worker (set on the producer threads)
        self._offered: set[str] = set()
        self._refused_robots = False

    # ------------------------------------------------------------------ life cycle
    @property
    def running(self) -> bool:
        return self.server is not None

    @property
    def url(self) -> str | None:
        """``ws://host:port`` of the running server (None when it does not run)."""
        if self.server is None:
            return None
        host = self.settings.foxglove_host
        return f"ws://{'[' + host + ']' if ':' in host else host}:{self.server.port}"

    def start(self) -> None:
        """Start the server (blocking, short). A refused start (port in use, reading needs a viewer token)
        is logged and kept in :attr:`error`; the rest of the service runs on."""
        st = self.settings
        if not st.foxglove_enabled:
            return
        if st.viewer_token is not None and not st.foxglove_allow_unauthenticated:
            self.error = ("not started: reading needs ABHSMC_VIEWER_TOKEN, and the Foxglove WebSocket protocol "
                          "carries no token; set ABHSMC_FOXGLOVE_ALLOW_UNAUTHENTICATED=true to serve live data "
                          f"to anyone who can reach {st.foxglove_host}:{st.foxglove_port}")
            log.warning("Foxglove server %s", self.error)
            return
        import foxglove

        self._context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name="abhsmc", host=st.foxglove_host, port=st.foxglove_port, capabilities=[],
                server_listener=_Listener(self), context=self._context,
                message_backlog_size=st.foxglove_backlog,
            )
        except RuntimeError as exc:
            self.error = (f"not started: cannot listen on {st.foxglove_host}:{st.foxglove_port} ({exc}); "
                          "set ABHSMC_FOXGLOVE_PORT to a free port (0 = any) or ABHSMC_FOXGLOVE_ENABLED=false")
            log.warning("Foxglove server %s", self.error)
            self._context = None
            return
        self._thread = threading.Thread(target=self._work, name="abhsmc-foxglove", daemon=True)
        self._thread.start()
        self._channel(TF_TOPIC, "foxglove.FrameTransform")
        for robot in self.registry.list():
            self._offer(("robot", robot["robot_id"]))
        self.hub.add_listener(self)
        log.info("Foxglove WebSocket server on %s", self.url)

    def stop(self) -> None:
        self.hub.remove_listener(self)
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(5.0)
            self._thread = None
        if self.server is not None:
            try:
                self.server.stop()
            except Exception as exc:  # already stopped
                log.debug("stopping the Foxglove server: %s", exc)
            self.server = None
        for ch in self._channels.values():
            try:
                ch.close()
            except Exception:
                pass
        self._channels.clear()

    def stats(self) -> dict[str, Any]:
        return {"running": self.running, "url": self.url, "error": self.error, "channels": len(self._channels),
                "logged": self.logged, "dropped": self.dropped}

    # ------------------------------------------------------------------ hub listener (producer threads)
    def _offer(self, item) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def _wants_telemetry(self, robot_id: str) -> bool:
        """True if a client listens to one of the channels a robot's samples go to. A robot without
        channels yet gets them made by the worker (no client can listen before they exist)."""
        if robot_id not in self._robots:
            if robot_id not in self._offered:
                self._offered.add(robot_id)
                self._offer(("robot", robot_id))
            return False
        chs = self._channels
        return any(ch is not None and ch.has_sinks() for ch in (
            chs.get(robot_topic(robot_id, "telemetry")), chs.get(robot_topic(robot_id, "pose")), chs.get(TF_TOPIC)))

    def on_telemetry(self, items: list[tuple[str, dict[str, Any]]]) -> None:
        # on the ingest thread: samples nobody listens to are left here, so a server without clients
        # costs the ingest path one check per robot and batch, not a hand-over per sample
        wanted: dict[str, bool] = {}
        for robot_id, _ in items:
            if robot_id not in wanted:
                wanted[robot_id] = self._wants_telemetry(robot_id)
        if not any(wanted.values()):
            return
        items = [it for it in items if wanted[it[0]]]
        if not items:
            return
        n = len(items)
        with self._pending_lock:
            if self._pending + n > MAX_PENDING_SAMPLES:
                self.dropped += n
                return
            self._pending += n
        try:
            self._queue.put_nowait(("telemetry", items))
        except queue.Full:
            self.dropped += n
            with self._pending_lock:
                self._pending -= n

    def on_latest(self, robot_id: str, topic: str, message: Any) -> None:
        if topic in ("map", "plan/global", "plan/local", "scan"):
            self._offer(("latest", robot_id, topic, message))
        elif robot_id not in self._robots:  # status, gains: a robot heard from gets its channels
            self._offer(("robot", robot_id))

    def on_publish(self, message: LiveMessage) -> None:
        if isinstance(message, EventUpdate):
            self._offer(("event", message))

    # ------------------------------------------------------------------ worker thread
    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                self._handle(item)
            except Exception:  # one bad message never stops the stream
                log.exception("Foxglove: could not send %s", item[0])

    def _handle(self, item) -> None:
        kind = item[0]
        if kind == "telemetry":
            try:
                for robot_id, sample in item[1]:
                    self._telemetry(robot_id, sample)
            finally:
                with self._pending_lock:
                    self._pending -= len(item[1])
        elif kind == "latest":
            _, robot_id, topic, message = item
            if self._robot(robot_id):
                self._send_latest(robot_id, topic, message, time.time())
        elif kind == "event":
            m: EventUpdate = item[1]
            if self._robot(m.robot_id):
                ch = self._channels[robot_topic(m.robot_id, "events")]
                if ch.has_sinks():
                    e = m.event
                    self._log(ch, fj.log_message(e.t_wall_s, m.robot_id, e.kind, e.detail, e.source), e.t_wall_s)
        elif kind == "subscribed":
            self._resend(item[1])
        elif kind == "robot":
            self._robot(item[1])

    def _channel(self, topic: str, schema_name: str):
        from foxglove import Channel

        ch = self._channels.get(topic)
        if ch is None:
            ch = self._channels[topic] = Channel(topic, schema=schema_of(schema_name), context=self._context)
        return ch

    def _robot(self, robot_id: str) -> bool:
        """Make the robot's channels if it has none; False if the robot limit is reached."""
        if robot_id in self._robots:
            return True
        if len(self._robots) >= MAX_ROBOTS:
            if not self._refused_robots:
                self._refused_robots = True
                log.warning("Foxglove: more than %d robots; robot %s and later ones get no channels", MAX_ROBOTS,
                            robot_id)
            return False
        for suffix, schema_name in ROBOT_CHANNELS.items():
            self._channel(robot_topic(robot_id, suffix), schema_name)
        self._robots.add(robot_id)
        return True

    def _log(self, ch, message: dict[str, Any], t_s: float) -> None:
        ch.log(message, log_time=_ns(t_s))
        self.logged += 1

    def _telemetry(self, robot_id: str, sample: dict[str, Any]) -> None:
        if not self._robot(robot_id):
            return
        t = sample.get("t_wall_s") or time.time()
        ch = self._channels[robot_topic(robot_id, "telemetry")]
        if ch.has_sinks():
            self._log(ch, compact_sample(sample), t)
        x, y, th = sample.get("x_m"), sample.get("y_m"), sample.get("theta_rad")
        if x is None or y is None or th is None:
            return
        pose = self._channels[robot_topic(robot_id, "pose")]
        if pose.has_sinks():
            self._log(pose, fj.pose_message(t, x, y, th), t)
        tf = self._channels[TF_TOPIC]
        if tf.has_sinks():
            self._log(tf, fj.transform_message(t, robot_id, x, y, th), t)

    def _send_latest(self, robot_id: str, topic: str, message: Any, t_s: float) -> None:
        ch = self._channels[robot_topic(robot_id, topic)]
        if not ch.has_sinks():
            return
        if isinstance(message, Path):
            self._log(ch, fj.path_message(t_s, message), t_s)
        elif isinstance(message, LaserScan):
            self._log(ch, fj.scan_message(t_s, message), t_s)
        elif isinstance(message, OccupancyGrid):
            self._log(ch, fj.grid_message(t_s, message), t_s)

    def _resend(self, topic: str) -> None:
        parts = topic.strip("/").split("/", 1)
        if len(parts) != 2 or parts[1] not in LATCHED or parts[0] not in self._robots:
            return
        robot_id, suffix = parts
        message = self.latest.get(robot_id, suffix)
        if message is not None:
            self._send_latest(robot_id, suffix, message, time.time())
