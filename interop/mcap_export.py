"""One robot's recording as an MCAP file (profile ``ros2``): what ``ros2 bag play`` and Foxglove open.

(With ``records="json"`` the file declares no profile: see :func:`profile_of`.)

Pure: :func:`iter_recording` takes iterables of our records (telemetry samples, events, and timed
wire messages: map, plans, scan, status, gains) and yields the bytes of the file as they are written, one
MCAP chunk at a time, so a long range is never held in memory; :func:`write_recording` writes them to a
binary stream.

Topics
------
==================  ===============================  ==========================================================
topic               schema (encoding)                from
==================  ===============================  ==========================================================
``/odom``           ``nav_msgs/msg/Odometry`` (cdr)  each sample with x, y, theta, v, omega: pose in ``map``,
                                                     twist (v, omega) in ``base_link`` (a ROS 2 robot: its
                                                     own frames, see below)
``/tf``             ``tf2_msgs/msg/TFMessage`` (cdr) each sample with x, y, theta: map -> base_link (a ROS
                                                     2 robot: the transforms it sent)
``/tf_static``      ``tf2_msgs/msg/TFMessage`` (cdr) a ROS 2 robot's static transforms
``/cmd_vel``        ``geometry_msgs/msg/Twist``      each sample with v_r, omega_r: the reference velocity
``/reference``      ``geometry_msgs/msg/PoseStamped`` each sample with x_r, y_r, theta_r: the reference pose
``/map``            ``nav_msgs/msg/OccupancyGrid``   each map message
``/plan``           ``nav_msgs/msg/Path``            each global plan
``/local_plan``     ``nav_msgs/msg/Path``            each local plan
``/scan``           ``sensor_msgs/msg/LaserScan``    each scan message
``/telemetry``      see below                        every sample
``/events``         see below                        every event
``/status``         see below                        each status message
``/gains``          see below                        each gains message
==================  ===============================  ==========================================================

Our own records go one of two ways (``records``):

* ``"cdr"`` (default): every topic is CDR, because rosbag2's reader refuses a file whose topics do not
  all share one serialization format. ``/telemetry`` is ``abhsmc_msgs/msg/Telemetry``
  (:data:`TELEMETRY_MSG`: one field per Telemetry field; a missing number is NaN, a missing ``seq`` -1, a
  missing string empty), ``/events`` is ``rcl_interfaces/msg/Log`` (``function`` = the event kind,
  ``msg`` = ``"<kind>: <detail as JSON>"``, ``name`` = ``<robot>/<source>``), ``/status`` and ``/gains``
  are ``std_msgs/msg/String`` holding the message's JSON. ``ros2 bag play`` publishes everything but
  ``/telemetry``, whose type it skips with a warning; Foxglove decodes ``/telemetry`` from the definition
  the file carries.
* ``"json"``: ``/telemetry`` is JSON ``abhsmc.Telemetry`` (``None`` fields left out), ``/events`` JSON
  ``foxglove.Log`` with ``kind``, ``detail``, ``source``, ``t_wall_s`` and ``t_robot_s`` alongside,
  ``/status`` and ``/gains`` JSON with the models' JSON Schemas: the easiest to read anywhere, but such a
  file does not play with ``ros2 bag play``; its profile is empty (no well-known profile), not ``ros2``.

Frames. A simulated or HTTP robot has none of its own: its pose is ``map -> base_link``. A ROS 2 robot's
are kept as it sent them: the ``frames`` records among the messages (what the service stored each time
they changed: :data:`FRAMES_KEYS`) name its odometry frames (``odom_frame``, ``base_frame``), the frame
of the stored pose (``pose_frame``, ``map`` when the service had the robot's ``map -> odom``) with the
transform back to the odometry frame (``pose_to_odom``: ``[x_m, y_m, theta_rad]`` of ``pose_frame`` in
``odom_frame``, or null), whether the robot sent ``odom_frame -> base_frame`` on ``tf`` (``odom_tf``),
and the other transforms received on ``tf`` and ``tf_static`` (``tf``, ``tf_static``: ``[parent, child,
x_m, y_m, theta_rad]`` each). From the first such record on, ``/odom`` is in ``odom_frame`` with child
``base_frame`` (the pose as the robot sent it), ``/tf`` holds the received transforms at each record
and ``odom_frame -> base_frame`` at each sample only when ``odom_tf``, and ``/tf_static`` the static
ones; no transform is made up.

A topic without a message is left out. Every message is logged (and published) at its time [s] ``t``
(the sample's ``t_wall_s``, else ``time_origin_s + t_robot_s``); ROS header stamps are that time too. The
ROS 2 messages are CDR with the ``ros2msg`` definition text of :mod:`interop.ros2msg` (ROS 2 Jazzy).
Messages are written in time order, so the three inputs must each be in time order.
"""

from __future__ import annotations

import heapq
import json
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, BinaryIO, Literal

from interop import cdr_planar, ros2msg
from interop import foxglove_json as fj
from protocol.messages import TELEMETRY_FIELDS, Gains, LaserScan, Message, OccupancyGrid, Path, Status

#: bytes of uncompressed messages per MCAP chunk (the memory a writer holds, besides the chunk index)
CHUNK_BYTES = 1024 * 1024
#: telemetry samples between two progress reports
PROGRESS_EVERY = 1000

ROS_TOPICS: dict[str, str] = {
    "/odom": ros2msg.ODOMETRY, "/tf": ros2msg.TF_MESSAGE, "/cmd_vel": ros2msg.TWIST,
    "/reference": ros2msg.POSE_STAMPED, "/map": ros2msg.OCCUPANCY_GRID, "/plan": ros2msg.PATH,
    "/local_plan": ros2msg.PATH, "/scan": ros2msg.LASER_SCAN, "/tf_static": ros2msg.TF_MESSAGE,
}
#: the keys of a ``frames`` record (module docstring)
FRAMES_KEYS = ("odom_frame", "base_frame", "pose_frame", "pose_to_odom", "odom_tf", "tf", "tf_static")
#: the same topics' types when ``records="cdr"``
TELEMETRY_TYPE = "abhsmc_msgs/msg/Telemetry"
RECORD_TOPICS_CDR: dict[str, str] = {"/telemetry": TELEMETRY_TYPE, "/events": "rcl_interfaces/msg/Log",
                                     "/status": "std_msgs/msg/String", "/gains": "std_msgs/msg/String"}
_TEXT_FIELDS = ("robot_id", "controller_id", "nav_state", "run_id")
_INT_FIELDS = ("seq",)


#: the fields of ``abhsmc_msgs/msg/Telemetry`` in order, with their ROS types
TELEMETRY_CDR_FIELDS: tuple[tuple[str, cdr_planar.FieldKind], ...] = tuple(
    (f, "string" if f in _TEXT_FIELDS else ("int64" if f in _INT_FIELDS else "float64"))
    for f in TELEMETRY_FIELDS if f != "schema_version")


def _telemetry_msg() -> str:
    lines = ["# One telemetry sample of an ABHSMC robot (protocol.messages.Telemetry); SI units in the names.",
             "# A number the sample did not carry is NaN, a missing seq -1, a missing string empty."]
    lines += [f"{kind} {f}" for f, kind in TELEMETRY_CDR_FIELDS]
    return "\n".join(lines) + "\n"


def telemetry_cdr_values(sample: dict[str, Any]) -> dict[str, Any]:
    """The ``abhsmc_msgs/msg/Telemetry`` field values of a sample: a number it did not carry is NaN, a
    missing ``seq`` -1, a missing string empty."""
    out: dict[str, Any] = {}
    for f, kind in TELEMETRY_CDR_FIELDS:
        v = sample.get(f)
        if kind == "string":
            out[f] = "" if v is None else str(v)
        elif kind == "int64":
            out[f] = -1 if v is None else int(v)
        else:
            out[f] = math.nan if v is None else float(v)
    return out


@lru_cache(maxsize=1)
def telemetry_encoder() -> Callable[[dict[str, Any]], bytes]:
    """The CDR encoder of :func:`telemetry_cdr_values` (:func:`interop.cdr_planar.flat_encoder`)."""
    return cdr_planar.flat_encoder(TELEMETRY_CDR_FIELDS)


#: ``ros2msg`` definition of ``abhsmc_msgs/msg/Telemetry``
TELEMETRY_MSG = _telemetry_msg()
#: rcl_interfaces/msg/Log levels
_ROS_INFO, _ROS_WARN = 20, 30


@lru_cache(maxsize=1)
def record_typestore():
    """A rosbags type store (ROS 2 Jazzy) with ``abhsmc_msgs/msg/Telemetry`` registered (our own copy:
    the shared codec's store stays as it is)."""
    from rosbags.typesys import get_types_from_msg, get_typestore

    store = get_typestore(ros2msg.STORE)
    store.register(get_types_from_msg(TELEMETRY_MSG, TELEMETRY_TYPE))
    return store


def telemetry_from_cdr(msg) -> dict[str, Any]:
    """The sample of a decoded ``abhsmc_msgs/msg/Telemetry`` (NaN, -1 and empty strings back to missing)."""
    out: dict[str, Any] = {}
    for f in TELEMETRY_FIELDS:
        if f == "schema_version":
            continue
        v = getattr(msg, f)
        if f in _TEXT_FIELDS:
            v = v or None
        elif f in _INT_FIELDS:
            v = None if v < 0 else int(v)
        else:
            v = None if math.isnan(v) else float(v)
        if v is not None:
            out[f] = v
    return out
#: wire-message topic (``plan/global``...) -> recording topic
MESSAGE_TOPICS: dict[str, str] = {"map": "/map", "plan/global": "/plan", "plan/local": "/local_plan", "scan": "/scan",
                                  "status": "/status", "gains": "/gains"}


def _event_schema() -> dict[str, Any]:
    s = json.loads(json.dumps(fj.SCHEMAS["foxglove.Log"]))
    s["properties"].update({
        "kind": {"type": "string", "description": "event kind (nav_state, goal, gains, ...)"},
        "detail": {"type": "object", "description": "the event's details"},
        "source": {"type": "string", "description": "robot or service"},
        "t_wall_s": {"type": "number", "description": "wall-clock time, unix epoch [s]"},
        "t_robot_s": {"type": "number", "description": "robot time [s]"},
    })
    return s


def json_schemas() -> dict[str, tuple[str, dict[str, Any]]]:
    """JSON topic -> (schema name, JSON Schema)."""
    status, gains = Status.model_json_schema(), Gains.model_json_schema()
    status["title"], gains["title"] = "abhsmc.Status", "abhsmc.Gains"
    return {"/telemetry": ("abhsmc.Telemetry", fj.telemetry_schema()), "/events": ("foxglove.Log", _event_schema()),
            "/status": ("abhsmc.Status", status), "/gains": ("abhsmc.Gains", gains)}


@dataclass
class RecordingStats:
    """What a recording holds: messages per topic, time span [s], bytes written."""

    messages: dict[str, int] = field(default_factory=dict)
    first_s: float | None = None
    last_s: float | None = None
    bytes: int = 0
    telemetry: int = 0
    #: records left out because one of their values could not be encoded (e.g. a non-finite number)
    skipped: int = 0


class _Sink:
    """The writer's output: collects written bytes until they are taken; knows its position."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.pos = 0

    def write(self, data) -> int:
        b = bytes(data)
        self.parts.append(b)
        self.pos += len(b)
        return len(b)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        return None

    def take(self) -> bytes:
        out = b"".join(self.parts)
        self.parts.clear()
        return out


def sample_time(sample: dict[str, Any], time_origin_s: float) -> float:
    """The log time [s] of a telemetry sample: ``t_wall_s``, else ``time_origin_s + t_robot_s``."""
    t = sample.get("t_wall_s")
    return float(t) if t is not None else time_origin_s + float(sample["t_robot_s"])


def _has(d: dict[str, Any], *names: str) -> bool:
    return all(d.get(n) is not None for n in names)


def profile_of(records: str) -> str:
    """The MCAP profile of a recording: ``ros2`` when every channel is CDR with a ``ros2msg`` schema
    (``records="cdr"``), else empty, MCAP's "no well-known profile": a ``records="json"`` file mixes CDR
    and JSON channels, which the ``ros2`` profile does not allow (rosbag2 readers then refuse the file
    by its profile instead of failing on its first JSON schema)."""
    return "ros2" if records == "cdr" else ""


class _Recorder:
    def __init__(self, sink: _Sink, robot_id: str, metadata: dict[str, str] | None, records: str):
        from mcap.writer import CompressionType, Writer

        self.sink = sink
        self.robot_id = robot_id
        if records not in ("cdr", "json"):
            raise ValueError(f"records must be 'cdr' or 'json', got {records!r}")
        self.w = Writer(sink, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        self.w.start(profile=profile_of(records), library="abhsmc")
        self.records = records
        self._record: list[tuple[str, float, bytes]] = []
        self.channels: dict[str, int] = {}
        self.stats = RecordingStats()
        self._json = json_schemas()
        self.frames: dict[str, Any] | None = None  # a ROS 2 robot's newest frames record
        self._static: list | None = None  # the static transforms last written
        meta = {"robot_id": robot_id, "records": records, **(metadata or {})}
        self.w.add_metadata("abhsmc", {k: str(v) for k, v in meta.items()})

    def channel(self, topic: str) -> int:
        cid = self.channels.get(topic)
        if cid is not None:
            return cid
        if topic in ROS_TOPICS:
            typename = ROS_TOPICS[topic]
            sid = self.w.register_schema(typename, "ros2msg", ros2msg.message_definition(typename).encode())
            cid = self.w.register_channel(topic, "cdr", sid, {"offered_qos_profiles": ""})
        elif self.records == "cdr":
            typename = RECORD_TOPICS_CDR[topic]
            text, _ = record_typestore().generate_msgdef(typename, ros_version=2)
            sid = self.w.register_schema(typename, "ros2msg", text.encode())
            cid = self.w.register_channel(topic, "cdr", sid, {"offered_qos_profiles": ""})
        else:
            name, schema = self._json[topic]
            sid = self.w.register_schema(name, "jsonschema", json.dumps(schema).encode())
            cid = self.w.register_channel(topic, "json", sid)
        self.channels[topic] = cid
        return cid

    def add(self, topic: str, t_s: float, data: bytes) -> None:
        """Queue one message of the record being written (:meth:`commit` writes them all)."""
        self._record.append((topic, t_s, data))

    def commit(self) -> None:
        for topic, t_s, data in self._record:
            self._write(topic, t_s, data)
        self._record.clear()

    def _write(self, topic: str, t_s: float, data: bytes) -> None:
        ns = int(round(t_s * 1e9))
        self.w.add_message(self.channel(topic), log_time=ns, data=data, publish_time=ns)
        st = self.stats
        st.messages[topic] = st.messages.get(topic, 0) + 1
        if st.first_s is None:
            st.first_s = t_s
        st.last_s = t_s

    def ros(self, topic: str, t_s: float, message) -> None:
        self.add(topic, t_s, ros2msg.encode(message, ROS_TOPICS[topic]))

    def js(self, topic: str, t_s: float, obj: dict[str, Any]) -> None:
        self.add(topic, t_s, json.dumps(obj, separators=(",", ":"), allow_nan=False).encode())

    def cdr(self, topic: str, t_s: float, typename: str, **fields) -> None:
        store = record_typestore()
        self.add(topic, t_s, bytes(store.serialize_cdr(store.types[typename](**fields), typename)))

    def text(self, topic: str, t_s: float, obj: dict[str, Any]) -> None:
        """A JSON object on a JSON topic, or as ``std_msgs/msg/String`` in a CDR recording."""
        if self.records == "json":
            self.js(topic, t_s, obj)
        else:
            self.cdr(topic, t_s, "std_msgs/msg/String",
                     data=json.dumps(obj, separators=(",", ":"), allow_nan=False))

    # ---------------------------------------------------------------- records
    def telemetry(self, t: float, d: dict[str, Any]) -> None:
        sample = {k: v for k, v in d.items() if v is not None and k != "schema_version"}
        if self.frames is not None and _has(d, "x_m", "y_m", "theta_rad"):
            self._own_frames_pose(t, d)
        elif _has(d, "x_m", "y_m", "theta_rad"):
            # the per-sample messages packed directly (interop.cdr_planar: the type store's bytes, faster)
            x, y, th = d["x_m"], d["y_m"], d["theta_rad"]
            if _has(d, "v_mps", "omega_radps"):
                self.add("/odom", t, cdr_planar.odometry(x, y, th, d["v_mps"], d["omega_radps"], t, frame_id="map",
                                                         child_frame_id="base_link"))
            self.add("/tf", t, cdr_planar.tf_message([ros2msg.Transform2D("map", "base_link", x, y, th, t)]))
        if _has(d, "v_r_mps", "omega_r_radps"):
            self.add("/cmd_vel", t, cdr_planar.twist(d["v_r_mps"], d["omega_r_radps"]))
        if _has(d, "x_r_m", "y_r_m", "theta_r_rad"):
            self.add("/reference", t, cdr_planar.pose_stamped(d["x_r_m"], d["y_r_m"], d["theta_r_rad"], t, "map"))
        if self.records == "json":
            self.js("/telemetry", t, sample)
        else:
            self.add("/telemetry", t, telemetry_encoder()(telemetry_cdr_values(sample)))
        self.stats.telemetry += 1

    def _own_frames_pose(self, t: float, d: dict[str, Any]) -> None:
        """``/odom`` (and ``odom -> base`` on ``/tf`` if the robot sent it) in a ROS 2 robot's frames."""
        f = self.frames or {}
        odom, base = str(f.get("odom_frame") or "odom"), str(f.get("base_frame") or "base_link")
        x, y, th = d["x_m"], d["y_m"], d["theta_rad"]
        back = f.get("pose_to_odom")
        if back is not None:
            x, y, th = ros2msg.Transform2D(odom, str(f.get("pose_frame")), *map(float, back), t).apply(x, y, th)
        if _has(d, "v_mps", "omega_radps"):
            self.ros("/odom", t, ros2msg.odometry(x, y, th, d["v_mps"], d["omega_radps"], t, frame_id=odom,
                                                  child_frame_id=base))
        if f.get("odom_tf"):
            self.ros("/tf", t, ros2msg.tf_message([ros2msg.Transform2D(odom, base, x, y, th, t)]))

    def frames_record(self, t: float, f: dict[str, Any]) -> None:
        """A ROS 2 robot's frames changed: note them, write the received transforms (module docstring)."""
        bad = [k for k in f if k not in FRAMES_KEYS]
        if bad:
            raise ValueError(f"unknown key(s) {bad} in a frames record; known: {', '.join(FRAMES_KEYS)}")
        self.frames = f
        odom, base = f.get("odom_frame"), f.get("base_frame")
        moving = [ros2msg.Transform2D(str(p), str(c), float(x), float(y), float(th), t)
                  for p, c, x, y, th in f.get("tf") or () if (p, c) != (odom, base)]
        if moving:
            self.ros("/tf", t, ros2msg.tf_message(moving))
        static = [list(s) for s in f.get("tf_static") or ()]
        if static and static != self._static:
            self.ros("/tf_static", t, ros2msg.tf_message(
                [ros2msg.Transform2D(str(p), str(c), float(x), float(y), float(th), t) for p, c, x, y, th in static]))
            self._static = static

    def event(self, t: float, e: dict[str, Any]) -> None:
        detail = e.get("detail") or {}
        if self.records == "cdr":
            source = e.get("source") or "robot"
            text = fj.log_message(t, self.robot_id, e["kind"], detail, source)
            self.cdr("/events", t, "rcl_interfaces/msg/Log", stamp=ros2msg.stamp(t),
                     level=_ROS_WARN if text["level"] == fj.LOG_WARNING else _ROS_INFO, name=text["name"],
                     msg=text["message"], file="", function=e["kind"], line=0)
            return
        msg = fj.log_message(t, self.robot_id, e["kind"], detail, e.get("source") or "robot")
        msg.update({"kind": e["kind"], "detail": detail, "source": e.get("source") or "robot", "t_wall_s": t})
        if e.get("t_robot_s") is not None:
            msg["t_robot_s"] = e["t_robot_s"]
        self.js("/events", t, msg)

    def message(self, t: float, topic: str, m: Message | dict[str, Any]) -> None:
        if topic == "frames" and isinstance(m, dict):
            self.frames_record(t, m)
            return
        where = MESSAGE_TOPICS.get(topic)
        if where is None:
            raise ValueError(f"no recording topic for wire topic {topic!r}; known: {', '.join(MESSAGE_TOPICS)}")
        if isinstance(m, OccupancyGrid):
            self.ros(where, t, ros2msg.occupancy_grid(m, t))
        elif isinstance(m, Path):
            self.ros(where, t, ros2msg.path(m, t))
        elif isinstance(m, LaserScan):
            self.ros(where, t, ros2msg.laser_scan(m, t))
        elif isinstance(m, Status | Gains):
            self.text(where, t, m.model_dump(mode="json", exclude_none=True))
        else:
            raise TypeError(f"cannot record a {type(m).__name__} on {topic}")


def iter_recording(robot_id: str, telemetry: Iterable[dict[str, Any]], events: Iterable[dict[str, Any]] = (),
                   messages: Iterable[tuple[float, str, Message | dict[str, Any]]] = (), *, time_origin_s: float = 0.0,
                   metadata: dict[str, str] | None = None, progress: Callable[[int], None] | None = None,
                   stats: RecordingStats | None = None, records: Literal["cdr", "json"] = "cdr") -> Iterator[bytes]:
    """Yield the bytes of one robot's MCAP recording, a chunk at a time, as it is written.

    Parameters
    ----------
    robot_id : str
        The robot (file metadata, and the ``name`` of its event log lines).
    telemetry : iterable of dict
        Samples with contract field names (:class:`protocol.messages.Telemetry`), in time order.
    events : iterable of dict
        ``{"t_wall_s", "t_robot_s", "kind", "detail", "source"}`` in time order.
    messages : iterable of (t_s, topic, message)
        Wire messages (``map``, ``plan/global``, ``plan/local``, ``scan``, ``status``, ``gains``) and a
        ROS 2 robot's ``frames`` records (dicts, module docstring) with their time [s], in time order.
    time_origin_s : float
        Added to ``t_robot_s`` [s] for samples and events without ``t_wall_s`` (a simulated run).
    metadata : dict, optional
        Extra ``abhsmc`` metadata record entries (strings).
    progress : callable, optional
        Called with the number of telemetry samples written since its last call.
    stats : RecordingStats, optional
        Filled in while writing (counts per topic, time span, bytes).
    records : {"cdr", "json"}
        How telemetry, events, status and gains are written (module docstring); ``"cdr"`` keeps the
        file playable with ``ros2 bag play``.
    """
    sink = _Sink()
    rec = _Recorder(sink, robot_id, metadata, records)
    if stats is not None:
        rec.stats = stats
    streams = (
        ((sample_time(d, time_origin_s), 0, "t", d) for d in telemetry),
        ((float(e["t_wall_s"]) if e.get("t_wall_s") is not None else time_origin_s + float(e["t_robot_s"]), 1, "e", e)
         for e in events),
        # a frames record applies to the sample of its own time (written before it)
        ((float(t), -1 if topic == "frames" else 2, "m", (topic, m)) for t, topic, m in messages),
    )
    reported = 0
    for t, _order, kind, item in heapq.merge(*streams, key=lambda x: (x[0], x[1])):
        try:
            if kind == "t":
                rec.telemetry(t, item)
            elif kind == "e":
                rec.event(t, item)
            else:
                rec.message(t, item[0], item[1])
        except (ValueError, TypeError, KeyError, OverflowError):
            # a record that cannot be encoded (a non-finite value edited into the database, a sample
            # without robot time) is left out whole and counted; the rest of the recording goes on
            rec._record.clear()
            rec.stats.skipped += 1
            continue
        rec.commit()
        if sink.parts and sink.pos - rec.stats.bytes >= CHUNK_BYTES // 4:
            chunk = sink.take()
            rec.stats.bytes += len(chunk)
            yield chunk
        if progress is not None and rec.stats.telemetry - reported >= PROGRESS_EVERY:
            progress(rec.stats.telemetry - reported)
            reported = rec.stats.telemetry
    rec.w.add_metadata("abhsmc.summary", {"telemetry": str(rec.stats.telemetry), "skipped": str(rec.stats.skipped)})
    rec.w.finish()
    chunk = sink.take()
    rec.stats.bytes += len(chunk)
    if progress is not None and rec.stats.telemetry > reported:
        progress(rec.stats.telemetry - reported)
    yield chunk


def write_recording(out: BinaryIO, robot_id: str, telemetry: Iterable[dict[str, Any]],
                    events: Iterable[dict[str, Any]] = (), messages: Iterable[tuple[float, str, Message | dict[str, Any]]] = (),
                    **kwargs) -> RecordingStats:
    """Write :func:`iter_recording` to the binary stream ``out``; returns what was written."""
    stats = RecordingStats()
    for chunk in iter_recording(robot_id, telemetry, events, messages, stats=stats, **kwargs):
        out.write(chunk)
    return stats
