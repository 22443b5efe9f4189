"""The ROS 2 bridge: robots running ROS 2 with rmw_zenoh appear on the dashboard, with no code on them.

It joins the ROS 2 graph on the service's own zenoh session (:class:`backend.core.bridge.ZenohBridge`) the
way an rmw_zenoh node does (:mod:`interop.rmw_zenoh`), decodes the standard messages in CDR
(:mod:`interop.ros2msg`) and turns them into ours with the pure functions of
:mod:`backend.adapters.ros2.decode`; goals and cancels go out through :mod:`backend.adapters.ros2.nav2`:

==============  ============================  ================================================
topic           type                          becomes
==============  ============================  ================================================
``odom``        ``nav_msgs/msg/Odometry``     telemetry: x, y, theta (map frame when ``tf``
                                              gives map -> odom), v, omega; stored at
                                              ``ABHSMC_ROS2_TELEMETRY_HZ``
``cmd_vel``     ``geometry_msgs/msg/Twist``   the reference v_r, omega_r of the next telemetry
                                              sample, with e_v = v - v_r, e_omega = omega - omega_r
``scan``        ``sensor_msgs/msg/LaserScan`` the robot's scan (``ABHSMC_ROS2_SCAN_HZ``)
``map``         ``nav_msgs/msg/OccupancyGrid`` the robot's map (stored when it changes)
``plan``        ``nav_msgs/msg/Path``         the global plan (Nav2's planner server)
``local_plan``  ``nav_msgs/msg/Path``         the local plan (Nav2's controller server)
``tf``          ``tf2_msgs/msg/TFMessage``    map -> odom, to put odometry and local plans in
                                              the map frame; base -> laser, to draw scans from
                                              the laser's pose
``tf_static``   ``tf2_msgs/msg/TFMessage``    the fixed frames (base_link -> laser)
==============  ============================  ================================================

and of Nav2's ``navigate_to_pose`` action:

``navigate_to_pose/_action/status`` (``action_msgs/msg/GoalStatusArray``)
    the robot's ``nav_state`` (:func:`~backend.adapters.ros2.decode.nav_state_of`): a status message on each change, with a
    ``nav_state`` event on each transition; also in the telemetry's ``nav_state``
``navigate_to_pose/_action/feedback`` (``nav2_msgs/action/NavigateToPose_FeedbackMessage``)
    ``distance_remaining`` of the running goal, as the telemetry's ``distance_to_goal_m``

and of its ``navigate_through_poses`` action, for the missions this service sends
(:class:`~backend.adapters.ros2.mission.MissionRun`, one goal per leg between waits, a loop sent again):

``navigate_through_poses/_action/status`` (``action_msgs/msg/GoalStatusArray``)
    the end of each leg (succeeded: the wait, then the next leg; aborted or canceled: the mission ends)
``navigate_through_poses/_action/feedback`` (``nav2_msgs/action/NavigateThroughPoses_FeedbackMessage``)
    ``number_of_poses_remaining``: the waypoint the robot is on, in the status's ``mission``

The service appears in the ROS graph as node ``abhsmc_service``: a subscription token (``MS``) per topic
above and watched namespace, declared as rmw_zenoh declares its subscriptions, so ``ros2 topic info``
lists it.

A robot is a ROS namespace (``/tb3_0``; the root namespace ``/`` is one robot), mapped to a robot id
by ``ABHSMC_ROS2_NAMESPACES`` or, when that is empty, automatically (``/tb3_0`` -> ``tb3_0``, ``/``
-> ``ABHSMC_ROS2_ROOT_ROBOT_ID``) for every namespace that publishes odometry. Such a robot is ``kind: real``, ``source: ros2`` and is stored and
streamed like any other (:class:`backend.core.ingest.Ingest`).

Goals go back as Nav2 expects them: a ``geometry_msgs/msg/PoseStamped`` (frame ``map``, stamp now)
on the namespace's ``goal_pose``, from a publisher whose liveliness token ROS tools see. Cancel stops the
mission, if one runs, and calls the ``cancel_goal`` service of Nav2's ``navigate_to_pose`` action (every
goal of it; after a mission, of ``navigate_through_poses`` too). Gains, controller
switching and obstacles are refused with the reason.

Every sample that cannot be used — a key that is not rmw_zenoh's, a namespace without a robot id,
the wrong message type on a topic, a missing or garbage attachment, CDR that does not decode, values
our shapes refuse — is counted by reason (:meth:`Ros2Bridge.stats`, in ``GET /api/stats``) and logged
once per topic; the bridge carries on.
"""

from __future__ import annotations

import itertools
import json
import logging
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from backend.adapters.ros2 import decode as D
from backend.adapters.ros2.commands import Ros2Commands
from backend.adapters.ros2.decode import (
    NAV_STATUS,
    SOURCE,
    THROUGH_FEEDBACK,
    THROUGH_STATUS,
    TOPICS,
    RobotState,
)
from backend.adapters.ros2.mission import MissionRun, Missions
from backend.adapters.ros2.nav2 import Nav2Client
from backend.core.events import EventLog
from backend.core.ingest import Ingest
from backend.core.registry import RobotRegistry
from backend.core.settings import Settings
from backend.core.storage import WriteBatch
from interop import rmw_zenoh as rz
from interop import ros2msg as rm
from protocol import keys
from protocol.messages import (
    Message,
)

log = logging.getLogger("abhsmc.ros2")

#: topics whose publishers are transient local (Nav2's map_server publishes the map once, a static
#: transform publisher its transforms once, an action server its newest status): their subscriber asks
#: the publishers' caches for the newest sample, as rmw_zenoh's transient-local subscriptions do with
#: zenoh's advanced publisher/subscriber
TRANSIENT_LOCAL = ("map", "tf_static", NAV_STATUS, THROUGH_STATUS)
#: the QoS each subscription announces in its liveliness token (what the usual ROS subscriber of the
#: topic asks for); the default profile for the others
SUBSCRIPTION_QOS: dict[str, rz.Qos] = {
    "scan": rz.QOS_SENSOR_DATA,
    "map": rz.QOS_LATCHED,
    "tf": rz.QOS_TF,
    "tf_static": rz.QOS_TF_STATIC,
    NAV_STATUS: rz.QOS_LATCHED,
    THROUGH_STATUS: rz.QOS_LATCHED,
}
#: samples waiting for the bridge's thread; more are dropped and counted (bounded memory)
QUEUE_CAPACITY = 4_096
#: bytes of payload waiting for the bridge's thread at most [bytes]
QUEUE_MAX_BYTES = 64 * 1024 * 1024
#: robots the automatic mode creates at most (each namespace with odometry is one)
MAX_AUTO_ROBOTS = 256
#: data keys whose parse (topic, namespace, type) is remembered; past that, keys are parsed every time
MAX_ROUTES = 10_000
#: liveliness entities remembered for diagnostics
MAX_ENTITIES = 4_096
#: transient-local samples of namespaces that are not (yet) robots, kept for when they become one: the
#: newest per namespace and topic, at most this many and this many bytes
MAX_HELD = 256
MAX_HELD_BYTES = 32 * 1024 * 1024
#: the node name the service appears under in the ROS graph
NODE_NAME = "abhsmc_service"


@dataclass
class _Robot(RobotState):
    """A robot's decoding state and the zenoh entities declared for it."""

    goal_pub: Any = None
    goal_token: Any = None
    goal_key: str = ""
    goal_seq: int = 0
    goal_gid: bytes = b""
    cancel_token: Any = None
    cancel_seq: int = 0
    cancel_gid: bytes = b""
    sub_tokens: list = field(default_factory=list)
    #: service clients other than navigate_to_pose's cancel: service -> [liveliness token, gid, sequence]
    clients: dict = field(default_factory=dict)
    #: the goal id of the last mission leg sent to navigate_through_poses (None: none, or cancelled)
    through_poses_goal: bytes | None = None
    #: the robot's mission, running or ended (None: none sent by this service)
    mission_run: MissionRun | None = None


class Inbox:
    """The raw samples between zenoh's callbacks and the bridge's thread, bounded in count and bytes,
    and the transient-local samples held for namespaces that are no robot yet.

    Parameters
    ----------
    counts : dict
        The bridge's counters; ``queue_full``, ``held`` and ``replayed`` are counted here.
    """

    def __init__(self, counts: dict[str, int]):
        self.counts = counts
        self._q: queue.Queue = queue.Queue(QUEUE_CAPACITY)
        self._bytes = 0
        self._lock = threading.Lock()
        #: (namespace, topic) -> (key, payload, attachment) of transient-local samples that came before their
        #: namespace was a robot (automatic mode: a map or tf_static from the publisher's cache often arrives
        #: before the first odometry); replayed when the robot appears
        self._held: dict[tuple[str, str], tuple[str, bytes, bytes | None]] = {}
        self._held_bytes = 0

    def put(self, item: tuple[str, bytes, bytes | None]) -> bool:
        """Queue ``(key, payload, attachment)``; False (counted as ``queue_full``) past either bound."""
        with self._lock:
            if self._bytes + len(item[1]) > QUEUE_MAX_BYTES:
                self.counts["queue_full"] += 1
                return False
            try:
                self._q.put_nowait(item)
            except queue.Full:
                self.counts["queue_full"] += 1
                return False
            self._bytes += len(item[1])
            return True

    def get_batch(self, timeout_s: float, most: int) -> list[tuple[str, bytes, bytes | None]]:
        """Up to ``most`` queued samples, waiting at most ``timeout_s`` for the first; [] if none came."""
        try:
            batch = [self._q.get(timeout=timeout_s)]
        except queue.Empty:
            return []
        while len(batch) < most:
            try:
                batch.append(self._q.get_nowait())
            except queue.Empty:
                break
        with self._lock:
            self._bytes -= sum(len(p) for _, p, _ in batch)
        return batch

    def qsize(self) -> int:
        return self._q.qsize()

    def hold(self, namespace: str, base: str, key: str, payload: bytes, att: bytes | None) -> None:
        """Keep the newest transient-local sample of a namespace that is no robot yet (bounded)."""
        with self._lock:
            old = self._held.pop((namespace, base), None)
            if old is not None:
                self._held_bytes -= len(old[1])
            if len(self._held) >= MAX_HELD or self._held_bytes + len(payload) > MAX_HELD_BYTES:
                return
            self._held[(namespace, base)] = (key, payload, att)
            self._held_bytes += len(payload)
            self.counts["held"] += 1

    def replay(self, namespace: str) -> None:
        """Queue the held samples of a namespace that just became a robot, as if they came now."""
        with self._lock:
            items = [self._held.pop(k) for k in [k for k in self._held if k[0] == namespace]]
            for _key, payload, _att in items:
                self._held_bytes -= len(payload)
        for item in items:
            if self.put(item):
                self.counts["replayed"] += 1


class Ros2Bridge(Ros2Commands):
    """Subscribes to the ROS 2 topics of every watched namespace and publishes goals.

    Parameters
    ----------
    settings : Settings
        ``ros2_*`` settings (domain, namespaces, rates).
    ingest : Ingest
        Where decoded messages go (storage, live clients).
    registry : RobotRegistry
        Robots known to the service.
    events : EventLog
        A newly seen ROS 2 robot is noted as an event.
    """

    def __init__(self, settings: Settings, ingest: Ingest, registry: RobotRegistry, events: EventLog):
        self.settings = settings
        self.ingest = ingest
        self.registry = registry
        self.events = events
        self.domain_id = settings.ros2_domain_id
        self.session = None
        self._nav2: Nav2Client | None = None
        self._subs: list = []
        self._tokens: list = []
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        #: a robot's status is built and published under it (Nav2's status on the bridge's thread, a
        #: mission's progress on its own): one sequence, one nav_state
        self._status_lock = threading.Lock()
        self._missions: Missions | None = None
        self._robots: dict[str, _Robot] = {}  # by namespace
        self._by_id: dict[str, _Robot] = {}
        self.counts: dict[str, int] = {k: 0 for k in (
            "received", "accepted", "rate_skipped", "unchanged", "queue_full", "too_large", "bad_key", "unmapped",
            "wrong_type", "bad_attachment", "bad_cdr", "invalid", "bad_token", "held", "replayed")}
        self._inbox = Inbox(self.counts)
        for ns, rid in settings.ros2_namespaces.items():
            self._add_robot(ns, rid)
        self._entity_ids = itertools.count(1)
        self._token_q: queue.SimpleQueue[_Robot] = queue.SimpleQueue()  # robots whose tokens are to declare
        self._routes: dict[str, tuple[rz.TopicKey, str, str] | None] = {}  # key -> (parsed, topic name, namespace)
        self._zid = ""
        self.last_errors: dict[str, str] = {}
        self._diag_lock = threading.Lock()  # last_errors, _logged and entities change on two threads
        self._logged: set[tuple[str, str]] = set()
        self.entities: dict[str, rz.Entity] = {}

    # ------------------------------------------------------------------ lifecycle
    def start(self, session) -> None:
        """Subscribe on ``session`` (the service's zenoh session) and announce the service's node."""
        self.session = session
        self._zid = str(session.info.zid())
        self._nav2 = Nav2Client(session, self.domain_id, self._zid, NODE_NAME, self._entity_ids, self._lock)
        self._missions = Missions(self._nav2, self.settings.command_timeout_s, self._lock, self._status_lock,
                                  lambda r, st, now: self._latest(r, "status", st, now))
        import zenoh.ext

        for name in TOPICS:
            sel = rz.topic_selector(self.domain_id, name)
            if name in TRANSIENT_LOCAL:
                # late joining: the newest sample cached by a transient-local publisher (map_server's map)
                self._subs.append(zenoh.ext.declare_advanced_subscriber(
                    session, sel, self._on_sample,
                    history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1)))
            else:
                self._subs.append(session.declare_subscriber(sel, self._on_sample))
        self._subs.append(session.liveliness().declare_subscriber(
            rz.liveliness_selector(self.domain_id), self._on_token, history=True))
        self._tokens.append(session.liveliness().declare_token(
            rz.node_token(self.domain_id, self._zid, 0, "/", NODE_NAME)))
        with self._lock:
            robots = list(self._robots.values())
        for r in robots:
            self._token_q.put(r)
        self._declare_pending_tokens()
        self._thread = threading.Thread(target=self._run, name="abhsmc-ros2", daemon=True)
        self._thread.start()
        log.info("ROS 2 bridge up (domain %d, namespaces %s)", self.domain_id,
                 self.settings.ros2_namespaces or "automatic")

    def close(self) -> None:
        self._stop.set()
        with self._lock:
            robots = list(self._robots.values())
        for r in robots:
            if r.mission_run is not None:
                r.mission_run.stop("the service stopped", report=False)
        for obj in [*self._subs, *self._tokens, *[r.goal_pub for r in robots], *[r.goal_token for r in robots],
                    *[r.cancel_token for r in robots], *[t for r in robots for t in r.sub_tokens],
                    *[c[0] for r in robots for c in r.clients.values()]]:
            if obj is None:
                continue
            try:
                obj.undeclare()
            except Exception:  # the session is closing already
                pass
        self._subs, self._tokens = [], []
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None

    # ------------------------------------------------------------------ robots
    def _add_robot(self, namespace: str, robot_id: str) -> _Robot:
        r = _Robot(robot_id, namespace)
        self._robots[namespace] = r
        self._by_id[robot_id] = r
        if self.session is not None:
            self._token_q.put(r)  # declared on the bridge's thread, not in a zenoh callback
        self._inbox.replay(namespace)
        return r

    def _declare_pending_tokens(self) -> None:
        """Declare the subscription tokens (``MS``) of robots added since the last call, one per topic."""
        while True:
            try:
                r = self._token_q.get_nowait()
            except queue.Empty:
                return
            if r.sub_tokens or self.session is None:
                continue
            for name, typ in TOPICS.items():
                thash = rm.type_hash(typ) if typ in rm.TYPES else rz.NO_TYPE_HASH
                tok = rz.endpoint_token(self.domain_id, self._zid, 0, next(self._entity_ids), "MS", "/", NODE_NAME,
                                        rz.join_name(r.namespace, name), typ, thash,
                                        SUBSCRIPTION_QOS.get(name, rz.Qos()))
                try:
                    r.sub_tokens.append(self.session.liveliness().declare_token(tok))
                except Exception as exc:  # the session is closing
                    log.warning("subscription token %s not declared: %s", tok, exc)
                    return

    def _robot_for(self, namespace: str, create: bool = False) -> _Robot | None:
        """The robot of a namespace; in automatic mode a new namespace becomes a robot if ``create``
        (its odometry was seen: a shared ``/tf`` or ``/map`` alone makes no robot)."""
        with self._lock:
            r = self._robots.get(namespace)
            if r is not None or self.settings.ros2_namespaces or not create:
                return r
            rid = (self.settings.ros2_root_robot_id if namespace == "/"
                   else namespace.strip("/").replace("/", "_"))
            try:
                keys.validate_robot_id(rid)
            except ValueError:
                return None
            if rid in self._by_id or len(self._by_id) >= MAX_AUTO_ROBOTS:
                return None  # e.g. /a/b and /a_b: the first keeps the id
            return self._add_robot(namespace, rid)

    def owns(self, robot_id: str) -> bool:
        """True if ``robot_id`` is a ROS 2 robot of this bridge (configured or seen)."""
        with self._lock:
            return robot_id in self._by_id

    def namespace_of(self, robot_id: str) -> str | None:
        with self._lock:
            r = self._by_id.get(robot_id)
        return None if r is None else r.namespace

    def _seen(self, r: _Robot, now: float) -> None:
        if not self.registry.known(r.robot_id):
            # the robot's row is written as a real robot before anything else of it
            batch = WriteBatch()
            batch.touch(r.robot_id, "real", SOURCE, now)
            self.ingest.writer.submit(batch)
            self.registry.seen(r.robot_id, SOURCE, "real", now)
            self.events.add(r.robot_id, "ros2_robot", {"namespace": r.namespace, "domain_id": self.domain_id},
                            None, "service")
        else:
            self.registry.seen(r.robot_id, SOURCE, "real", now)

    # ------------------------------------------------------------------ receiving
    def _on_sample(self, sample) -> None:
        """zenoh callback: queue the raw sample (decoding happens on the bridge's thread)."""
        self.counts["received"] += 1
        key = str(sample.key_expr)
        if len(sample.payload) > rm.MAX_PAYLOAD_BYTES:
            self._bad("too_large", key, f"payload of {len(sample.payload)} bytes exceeds {rm.MAX_PAYLOAD_BYTES}")
            return
        payload = sample.payload.to_bytes()
        att = sample.attachment
        self._inbox.put((key, payload, None if att is None else att.to_bytes()))

    def _run(self) -> None:
        while not self._stop.is_set():
            self._declare_pending_tokens()
            batch = self._inbox.get_batch(0.25, 500)
            if not batch:
                continue
            tel: list[tuple[str, dict[str, Any]]] = []
            for key, payload, att in batch:
                try:
                    self._handle(key, payload, att, tel)
                except Exception as exc:  # never let one sample stop the bridge
                    self._bad("invalid", key, f"{type(exc).__name__}: {exc}")
            if tel:
                now = time.time()
                self.ingest.writer.put_telemetry_many(tel, SOURCE, now, kind="real")
                self.ingest.hub.publish_telemetry_many(tel, SOURCE)

    def _bad(self, reason: str, topic: str, detail: str) -> None:
        with self._diag_lock:
            self._note_bad(reason, topic, detail)

    def _note_bad(self, reason: str, topic: str, detail: str) -> None:
        self.counts[reason] += 1
        msg = detail[:500]
        self.last_errors.pop(f"{reason} {topic[:200]}", None)  # re-insert: the newest come last
        self.last_errors[f"{reason} {topic[:200]}"] = msg
        if len(self.last_errors) > 256:
            self.last_errors.pop(next(iter(self.last_errors)))
        if (reason, topic) not in self._logged and len(self._logged) < 10_000:
            self._logged.add((reason, topic))
            log.warning("ROS 2 sample on %s dropped (%s: %s); later ones like it are only counted", topic, reason, msg)

    def _handle(self, key: str, payload: bytes, att: bytes | None, tel: list) -> None:
        if key in self._routes:
            route = self._routes[key]
        else:
            try:
                tk = rz.parse_topic_key(key)
            except rz.RmwZenohError as exc:
                self._bad("bad_key", key, str(exc))
                return
            found = next(((b, ns) for b in TOPICS if (ns := rz.namespace_of(tk.topic, b)) is not None), None)
            route = None if found is None or tk.domain_id != self.domain_id else (tk, *found)
            if len(self._routes) < MAX_ROUTES:
                self._routes[key] = route
        if route is None:
            return
        tk, base, ns = route
        expected = TOPICS[base]
        r = self._robot_for(ns, create=base == "odom" and tk.ros_type == expected)
        if r is None:
            if base in TRANSIENT_LOCAL and not self.settings.ros2_namespaces and tk.ros_type == expected:
                self._inbox.hold(ns, base, key, payload, att)  # published once: kept until its robot appears
                return
            self._bad("unmapped", tk.topic, f"namespace {ns!r} has no robot id (ABHSMC_ROS2_NAMESPACES)")
            return
        if tk.ros_type != expected:
            self._bad("wrong_type", tk.topic, f"{tk.topic} carries {tk.ros_type}, expected {expected}")
            return
        try:
            rz.decode_attachment(att)
        except rz.RmwZenohError as exc:
            self._bad("bad_attachment", tk.topic, str(exc))
            return
        mono = time.monotonic()
        st = self.settings
        rate_hz = {"scan": st.ros2_scan_hz, "plan": st.ros2_plan_hz, "local_plan": st.ros2_plan_hz,
                   "map": st.ros2_map_hz}.get(base)
        if rate_hz is not None and not D.keep(r, base, rate_hz, mono):
            self.counts["rate_skipped"] += 1
            return
        try:
            msg = rm.decode(payload, expected)
        except rm.CdrError as exc:
            self._bad("bad_cdr", tk.topic, str(exc))
            return
        try:
            kept = self._apply(r, base, msg, mono, tel)
        except ValueError as exc:  # includes pydantic's ValidationError: values our shapes refuse
            self._bad("invalid", tk.topic, str(exc).replace("\n", " "))
            return
        if kept:
            self.counts["accepted"] += 1

    def _apply(self, r: _Robot, base: str, msg, mono: float, tel: list) -> bool:
        """Apply one decoded message (:func:`backend.adapters.ros2.decode.apply`), then store and stream
        what it gave; True if it was kept."""
        now = time.time()
        if base == NAV_STATUS:
            with self._lock:  # send_goal sets sent_goal on a request's thread
                sent = r.sent_goal
            goals = rm.goal_states_from_msg(msg)
            with self._status_lock:
                got = D.status_of(r, goals, now, sent)
                if got is not None:
                    st, took = got
                    if took:
                        with self._lock:
                            if r.sent_goal is sent:
                                r.sent_goal = None
                    self._latest(r, "status", st, now)
            return True
        if base == THROUGH_STATUS:  # a mission's legs end here
            goals = rm.goal_states_from_msg(msg)
            run = r.mission_run
            if run is not None:
                run.on_status(goals)
            return True
        out = D.apply(r, base, msg, mono, now, self.settings.ros2_telemetry_hz)
        if base == THROUGH_FEEDBACK and r.mission_run is not None and r.through_feedback is not None:
            r.mission_run.on_feedback(r.through_feedback.goal_id, r.through_feedback.poses_remaining)
        if out.skipped is not None:
            self.counts[out.skipped] += 1
        if out.missing_laser_tf is not None:
            with self._diag_lock:
                if (r.robot_id, out.missing_laser_tf) not in self._logged and len(self._logged) < 10_000:
                    self._logged.add((r.robot_id, out.missing_laser_tf))
                    log.warning("robot %s: no transform from %s to the laser frame %s on tf/tf_static; its scans "
                                "are drawn from the base", r.robot_id, r.base_frame, out.missing_laser_tf)
        if out.telemetry is not None:
            self._seen(r, now)
            tel.append((r.robot_id, out.telemetry))
        for topic, m in out.latest:
            self._latest(r, topic, m, now)
        if base in ("odom", "tf", "tf_static") and out.kept:
            self._frames(r, now)
        return out.kept

    def _frames(self, r: _Robot, now: float) -> None:
        """Store the robot's frames as received when they changed (its recordings keep them)."""
        rec = D.frames_record(r)
        if rec is not None:
            text = json.dumps(rec, sort_keys=True, allow_nan=False)
            self.ingest.record_change(r.robot_id, "frames", text, text, now)

    def _latest(self, r: _Robot, topic: str, m: Message, now: float) -> None:
        self._seen(r, now)
        self.ingest.record_latest(r.robot_id, topic, m, SOURCE, now)

    # ------------------------------------------------------------------ discovery
    def _on_token(self, sample) -> None:
        key = str(sample.key_expr)
        try:
            ent = rz.parse_token(key)
        except rz.RmwZenohError as exc:
            self._bad("bad_token", "@ros2_lv", str(exc))
            return
        import zenoh

        with self._diag_lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self.entities.pop(key, None)
                return
            if len(self.entities) < MAX_ENTITIES:
                self.entities[key] = ent
        if ent.kind == "MP" and ent.topic is not None:
            ns, base = rz.split_name(ent.topic)
            if base == "odom" and ent.ros_type == rm.ODOMETRY and ent.zid != self._zid:
                r = self._robot_for(ns, create=True)
                if r is not None:
                    self._seen(r, time.time())

    # ------------------------------------------------------------------ diagnostics
    def stats(self) -> dict[str, Any]:
        with self._lock:
            robots = {r.robot_id: r.namespace for r in self._robots.values()}
        with self._diag_lock:
            ents = list(self.entities.values())
            errors = dict(list(self.last_errors.items())[-20:])
        nodes = sorted({f"{e.namespace.rstrip('/')}/{e.node_name}" for e in ents if e.kind == "NN" and e.zid != self._zid})
        return {"domain_id": self.domain_id, "robots": robots, "counts": dict(self.counts),
                "errors": errors, "nodes": nodes[:200],
                "queued": self._inbox.qsize()}
