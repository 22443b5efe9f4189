"""The rmw_zenoh wire conventions: data key expressions, the sample attachment, liveliness tokens.

Pure string and byte functions (no zenoh session here), written from the design document of
``rmw_zenoh_cpp`` (``docs/design.md`` of the ros2/rmw_zenoh repository):

Data keys
    A topic is published on ``<domain_id>/<fully qualified name>/<type name>/<type hash>``. The
    fully qualified name loses its leading ``/`` (a key cannot start with one) and keeps its inner
    slashes, so ``/tb3_0/odom`` is the two chunks ``tb3_0/odom``. The type name is the DDS form
    ``nav_msgs::msg::dds_::Odometry_`` of ``nav_msgs/msg/Odometry``; the type hash is ``RIHS01_<hex>``
    (``TypeHashNotSupported`` on Humble). Example from the document:
    ``0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18``.

Attachment
    Every sample carries the publisher's sequence number (int64), source timestamp (int64, ns since
    the epoch) and GID (16 bytes), serialized with zenoh's own serializer: two little-endian int64
    then the GID as a byte sequence (a LEB128 length, 16, and the bytes): 33 bytes in all. The first
    zenoh-cpp based releases wrote a string key (``"sequence_number"``, ``"source_timestamp"``,
    ``"source_gid"``) before each value; :func:`decode_attachment` reads both layouts.

Liveliness tokens (discovery)
    Every entity declares ``@ros2_lv/<domain_id>/<zid>/<node_id>/<entity_id>/<kind>/<enclave>/
    <namespace>/<node_name>`` (kind ``NN`` node, ``MP`` publisher, ``MS`` subscription, ``SS``
    service server, ``SC`` service client); publishers, subscriptions and services append
    ``/<topic name>/<type name>/<type hash>/<qos>``. Names are *mangled*: every ``/`` becomes ``%``,
    and an empty enclave or namespace is a lone ``%``. Example (a ``listener`` subscribing to
    ``/chatter``):
    ``@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/RIHS01_df66.../::,10:,:,:,,``.

Actions
    An action is not an rmw entity: its client library builds it of three services and two topics
    under ``<action name>/_action/`` (``send_goal``, ``cancel_goal``, ``get_result``; ``status`` of type
    ``action_msgs/msg/GoalStatusArray`` and ``feedback``), which rmw_zenoh keys like any other. The
    type of an action's own messages keeps its ``action`` part: Nav2's feedback is
    ``0/tb3_0/navigate_to_pose/_action/feedback/nav2_msgs::action::dds_::NavigateToPose_FeedbackMessage_/<hash>``.
    The status publisher is transient local with depth 1 (``rcl_action``'s status QoS), so a late
    subscriber still gets the newest status from the publisher's cache.

QoS string
    ``<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:<liveliness>,<s>,<ns>``
    with the enum values of ``rmw/types.h`` (reliability 1 reliable / 2 best effort, durability
    1 transient local / 2 volatile, history 1 keep last / 2 keep all, liveliness 1 automatic); a
    field at its default is left empty, so the default profile is ``::,10:,:,:,,``.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass

#: the key prefix of every liveliness token (a zenoh admin-like hermetic space)
LIVELINESS_PREFIX = "@ros2_lv"
#: the type-hash chunk of distributions without type hashes (Humble)
NO_TYPE_HASH = "TypeHashNotSupported"
#: entity kinds of a liveliness token
ENTITY_KINDS = ("NN", "MP", "MS", "SS", "SC")
#: length of a GID [bytes]
GID_LEN = 16

_ROS_TYPE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(msg|srv|action)/([A-Za-z][A-Za-z0-9_]*)\Z")
_DDS_TYPE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)::(msg|srv|action)::dds_::([A-Za-z][A-Za-z0-9_]*)_\Z")
_HASH_RE = re.compile(r"^(RIHS01_[0-9a-f]{64}|TypeHashNotSupported)\Z")
_NAME_TOKEN_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\Z")


class RmwZenohError(ValueError):
    """A key expression, attachment or token that does not follow the rmw_zenoh conventions."""


# --------------------------------------------------------------------------- names and types


def validate_ros_name(name: str, what: str = "name") -> str:
    """Check a fully qualified ROS name (``/``, ``/odom``, ``/tb3_0/odom``) and return it.

    Raises
    ------
    RmwZenohError
        Not absolute, an empty or invalid token (letters, digits, ``_``; not starting with a digit),
        or a trailing ``/``.
    """
    if not isinstance(name, str) or not name.startswith("/"):
        raise RmwZenohError(f"{what} {name!r} must be a fully qualified ROS name starting with '/', e.g. '/tb3_0'")
    if name == "/":
        return name
    for tok in name[1:].split("/"):
        if not tok or not _NAME_TOKEN_RE.match(tok) or tok[0].isdigit():
            raise RmwZenohError(f"{what} {name!r} has an invalid part {tok!r}: use letters, digits and '_', "
                                "not starting with a digit, separated by single '/'")
    return name


def join_name(namespace: str, name: str) -> str:
    """The fully qualified name of ``name`` in ``namespace``: ``join_name('/tb3_0', 'odom') == '/tb3_0/odom'``."""
    validate_ros_name(namespace, "namespace")
    return ("" if namespace == "/" else namespace) + "/" + name


def split_name(fq_name: str) -> tuple[str, str]:
    """``(namespace, base name)`` of a fully qualified name: ``'/tb3_0/odom' -> ('/tb3_0', 'odom')``."""
    validate_ros_name(fq_name)
    ns, _, base = fq_name.rpartition("/")
    return (ns or "/"), base


def mangle(name: str) -> str:
    """A ROS name as one key chunk: every ``/`` becomes ``%``; an empty name is ``%``."""
    return name.replace("/", "%") if name and name != "/" else "%"


def demangle(chunk: str) -> str:
    """Inverse of :func:`mangle` for a namespace or topic chunk (``%`` alone is the root ``/``)."""
    return "/" if chunk == "%" else chunk.replace("%", "/")


def dds_type_name(ros_type: str) -> str:
    """``nav_msgs/msg/Odometry`` -> ``nav_msgs::msg::dds_::Odometry_``."""
    m = _ROS_TYPE_RE.match(ros_type)
    if not m:
        raise RmwZenohError(f"type {ros_type!r} is not of the form 'pkg/msg/Name'")
    return f"{m[1]}::{m[2]}::dds_::{m[3]}_"


def ros_type_name(dds_type: str) -> str:
    """``nav_msgs::msg::dds_::Odometry_`` -> ``nav_msgs/msg/Odometry``."""
    m = _DDS_TYPE_RE.match(dds_type)
    if not m:
        raise RmwZenohError(f"type {dds_type!r} is not of the form 'pkg::msg::dds_::Name_'")
    return f"{m[1]}/{m[2]}/{m[3]}"


def _check_domain(domain_id: int) -> int:
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or domain_id < 0:
        raise RmwZenohError(f"domain id must be a non-negative integer, got {domain_id!r}")
    return domain_id


def _check_hash(type_hash: str) -> str:
    if not _HASH_RE.match(type_hash):
        raise RmwZenohError(f"type hash {type_hash!r} is neither 'RIHS01_<64 hex digits>' nor {NO_TYPE_HASH!r}")
    return type_hash


# --------------------------------------------------------------------------- data keys


@dataclass(frozen=True)
class TopicKey:
    """A parsed data key: ``topic`` fully qualified (``/tb3_0/odom``), ``ros_type`` as ``pkg/msg/Name``."""

    domain_id: int
    topic: str
    ros_type: str
    type_hash: str


def topic_key(domain_id: int, topic: str, ros_type: str, type_hash: str) -> str:
    """The data key of a topic: ``topic_key(0, '/chatter', 'std_msgs/msg/String', 'RIHS01_df66...')``
    is ``0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66...``."""
    _check_domain(domain_id)
    validate_ros_name(topic, "topic")
    if topic == "/":
        raise RmwZenohError("a topic name cannot be '/' alone")
    return f"{domain_id}/{topic[1:]}/{dds_type_name(ros_type)}/{_check_hash(type_hash)}"


def parse_topic_key(key: str) -> TopicKey:
    """Inverse of :func:`topic_key`.

    Raises
    ------
    RmwZenohError
        Fewer than four chunks, a non-numeric domain, or a malformed name, type or hash.
    """
    parts = key.split("/")
    if len(parts) < 4:
        raise RmwZenohError(f"key {key!r} is not '<domain_id>/<topic>/<type>/<type hash>'")
    if not parts[0].isdigit():
        raise RmwZenohError(f"key {key!r} does not start with a numeric domain id")
    topic = "/" + "/".join(parts[1:-2])
    validate_ros_name(topic, "topic")
    return TopicKey(int(parts[0]), topic, ros_type_name(parts[-2]), _check_hash(parts[-1]))


def _check_relative(name: str) -> str:
    toks = name.split("/")
    if not name or not all(_NAME_TOKEN_RE.match(t) for t in toks):
        raise RmwZenohError(f"topic name {name!r} is not a relative ROS name ('odom', "
                            "'navigate_to_pose/_action/status')")
    return name


def topic_selector(domain_id: int, name: str) -> str:
    """Key expression matching topic ``name`` (relative, one or more tokens) in every namespace, of any
    type and hash: ``topic_selector(0, 'odom') == '0/**/odom/*/*'`` (``**`` matches zero or more chunks),
    ``topic_selector(0, 'navigate_to_pose/_action/status') == '0/**/navigate_to_pose/_action/status/*/*'``."""
    _check_domain(domain_id)
    return f"{domain_id}/**/{_check_relative(name)}/*/*"


def namespace_of(fq_name: str, name: str) -> str | None:
    """The namespace in which ``fq_name`` is the relative topic ``name``, or None if it is not.

    ``namespace_of('/tb3_0/navigate_to_pose/_action/status', 'navigate_to_pose/_action/status') == '/tb3_0'``;
    ``namespace_of('/odom', 'odom') == '/'``; ``namespace_of('/tb3_0/odom_raw', 'odom') is None``.
    """
    validate_ros_name(fq_name)
    _check_relative(name)
    if fq_name == "/" + name:
        return "/"
    if fq_name.endswith("/" + name):
        return fq_name[: -len(name) - 1]
    return None


def service_selector(domain_id: int, service: str, ros_service_type: str) -> str:
    """Key expression a service client queries: the service's data key with any type hash.

    ``service_selector(0, '/tb3_0/navigate_to_pose/_action/cancel_goal', 'action_msgs/srv/CancelGoal')`` is
    ``0/tb3_0/navigate_to_pose/_action/cancel_goal/action_msgs::srv::dds_::CancelGoal_/*``. The server's
    queryable has the concrete hash; the wildcard matches it without computing the service's hash.
    """
    _check_domain(domain_id)
    validate_ros_name(service, "service")
    return f"{domain_id}/{service[1:]}/{dds_type_name(ros_service_type)}/*"


# --------------------------------------------------------------------------- attachment


@dataclass(frozen=True)
class Attachment:
    """The attachment of an rmw_zenoh sample.

    Attributes
    ----------
    sequence_number : int
        Per-publisher counter, from 1.
    source_timestamp_ns : int
        Publication time, nanoseconds since the unix epoch [ns].
    source_gid : bytes
        The publisher's 16-byte GID.
    """

    sequence_number: int
    source_timestamp_ns: int
    source_gid: bytes


def _leb128(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _read_leb128(data: bytes, pos: int) -> tuple[int, int]:
    n = shift = 0
    for i in range(pos, min(len(data), pos + 10)):
        b = data[i]
        n |= (b & 0x7F) << shift
        if not b & 0x80:
            return n, i + 1
        shift += 7
    raise RmwZenohError("attachment has a truncated length prefix")


def encode_attachment(att: Attachment) -> bytes:
    """The 33-byte attachment: int64 sequence number, int64 timestamp [ns], LEB128 16, the GID."""
    if len(att.source_gid) != GID_LEN:
        raise RmwZenohError(f"a GID has {GID_LEN} bytes, got {len(att.source_gid)}")
    for name, v in (("sequence_number", att.sequence_number), ("source_timestamp_ns", att.source_timestamp_ns)):
        if not -(2**63) <= v < 2**63:
            raise RmwZenohError(f"{name} {v} does not fit a signed 64-bit integer")
    return struct.pack("<qq", att.sequence_number, att.source_timestamp_ns) + _leb128(GID_LEN) + bytes(att.source_gid)


_KEYS = (b"sequence_number", b"source_timestamp", b"source_gid")


def _decode_keyed(data: bytes) -> Attachment:
    pos = 0
    values: list = []
    for i, name in enumerate(_KEYS):
        n, pos = _read_leb128(data, pos)
        if data[pos:pos + n] != name:
            raise RmwZenohError(f"attachment field {i} is not {name.decode()!r}")
        pos += n
        if i < 2:
            if pos + 8 > len(data):
                raise RmwZenohError(f"attachment is truncated in {name.decode()!r}")
            values.append(struct.unpack_from("<q", data, pos)[0])
            pos += 8
    n, pos = _read_leb128(data, pos)
    if n != GID_LEN or pos + n != len(data):
        raise RmwZenohError(f"attachment GID has {len(data) - pos} bytes after a length of {n}; expected {GID_LEN}")
    return Attachment(values[0], values[1], data[pos:])


def decode_attachment(data: bytes | bytearray | memoryview | None) -> Attachment:
    """Parse an attachment (either layout, see the module docstring).

    Raises
    ------
    RmwZenohError
        Missing, of the wrong length, or with a GID that is not 16 bytes.
    """
    if data is None:
        raise RmwZenohError("the sample has no attachment (rmw_zenoh publishers always send one)")
    b = bytes(data)
    if len(b) == 33 and b[16] == GID_LEN:
        seq, ts = struct.unpack_from("<qq", b, 0)
        return Attachment(seq, ts, b[17:])
    if b[:1] == bytes([len(_KEYS[0])]) and b[1:1 + len(_KEYS[0])] == _KEYS[0]:
        return _decode_keyed(b)
    raise RmwZenohError(f"attachment of {len(b)} bytes is neither the 33-byte (sequence number, timestamp, "
                        "GID) layout nor the keyed one")


# --------------------------------------------------------------------------- QoS


@dataclass(frozen=True)
class Qos:
    """The QoS of an endpoint as its liveliness token carries it (``None`` = the rmw default).

    Attributes
    ----------
    reliability : int or None
        1 reliable, 2 best effort (default: reliable).
    durability : int or None
        1 transient local, 2 volatile (default: volatile).
    history : int or None
        1 keep last, 2 keep all (default: keep last).
    depth : int
        History depth [samples].
    """

    reliability: int | None = None
    durability: int | None = None
    history: int | None = None
    depth: int = 10


#: the QoS of ``rclcpp::SensorDataQoS`` (best effort, keep last 5), as Nav2 subscribes to scans
QOS_SENSOR_DATA = Qos(reliability=2, depth=5)
#: reliable, transient local, keep last 1: a map (``map_server``) or an action's status
QOS_LATCHED = Qos(durability=1, depth=1)
#: reliable, transient local, keep last 100: ``tf2_ros``'s static transform listener
QOS_TF_STATIC = Qos(durability=1, depth=100)
#: reliable, volatile, keep last 100: ``tf2_ros``'s transform listener
QOS_TF = Qos(depth=100)


def qos_string(qos: Qos = Qos()) -> str:
    """The QoS chunk of a token; the default profile gives ``::,10:,:,:,,``."""
    def f(v):
        return "" if v is None else str(v)

    return f"{f(qos.reliability)}:{f(qos.durability)}:{f(qos.history)},{qos.depth}:,:,:,,"


def parse_qos(text: str) -> Qos:
    """Reliability, durability, history and depth of a QoS chunk (deadline, lifespan, liveliness ignored).

    Raises
    ------
    RmwZenohError
        Not six ``:``-separated fields, or a field that is not an integer.
    """
    parts = text.split(":")
    if len(parts) != 6:
        raise RmwZenohError(f"QoS {text!r} does not have the 6 ':'-separated fields of rmw_zenoh")
    try:
        hist, _, depth = parts[2].partition(",")
        return Qos(int(parts[0]) if parts[0] else None, int(parts[1]) if parts[1] else None,
                   int(hist) if hist else None, int(depth) if depth else 10)
    except ValueError:
        raise RmwZenohError(f"QoS {text!r} has a field that is not an integer") from None


# --------------------------------------------------------------------------- liveliness tokens


@dataclass(frozen=True)
class Entity:
    """A parsed liveliness token.

    ``namespace`` and ``topic`` are fully qualified ROS names (``/`` for the root namespace);
    ``topic``, ``ros_type``, ``type_hash`` and ``qos`` are ``None`` for a node (``NN``).
    """

    domain_id: int
    zid: str
    node_id: int
    entity_id: int
    kind: str
    enclave: str
    namespace: str
    node_name: str
    topic: str | None = None
    ros_type: str | None = None
    type_hash: str | None = None
    qos: Qos | None = None


def liveliness_selector(domain_id: int) -> str:
    """Key expression of every liveliness token of a domain: ``@ros2_lv/<domain_id>/**``."""
    return f"{LIVELINESS_PREFIX}/{_check_domain(domain_id)}/**"


def node_token(domain_id: int, zid: str, node_id: int, namespace: str, node_name: str, enclave: str = "/") -> str:
    """The ``NN`` token of a node (its entity id is its node id)."""
    return _token(domain_id, zid, node_id, node_id, "NN", enclave, namespace, node_name)


def endpoint_token(domain_id: int, zid: str, node_id: int, entity_id: int, kind: str, namespace: str,
                   node_name: str, topic: str, ros_type: str, type_hash: str, qos: Qos = Qos(),
                   enclave: str = "/") -> str:
    """The token of a publisher (``MP``), subscription (``MS``) or service (``SS``/``SC``)."""
    if kind not in ("MP", "MS", "SS", "SC"):
        raise RmwZenohError(f"endpoint kind {kind!r} is not one of MP, MS, SS, SC")
    validate_ros_name(topic, "topic")
    base = _token(domain_id, zid, node_id, entity_id, kind, enclave, namespace, node_name)
    return f"{base}/{mangle(topic)}/{dds_type_name(ros_type)}/{_check_hash(type_hash)}/{qos_string(qos)}"


def _token(domain_id, zid, node_id, entity_id, kind, enclave, namespace, node_name) -> str:
    _check_domain(domain_id)
    if not re.fullmatch(r"[0-9a-f]{1,32}", zid):
        raise RmwZenohError(f"zenoh id {zid!r} is not 1..32 lowercase hex digits")
    validate_ros_name(namespace, "namespace")
    if not _NAME_TOKEN_RE.match(node_name):
        raise RmwZenohError(f"node name {node_name!r} is not a single ROS name token")
    return (f"{LIVELINESS_PREFIX}/{domain_id}/{zid}/{int(node_id)}/{int(entity_id)}/{kind}/{mangle(enclave)}/"
            f"{mangle(namespace)}/{node_name}")


def parse_token(key: str) -> Entity:
    """Inverse of :func:`node_token` / :func:`endpoint_token`.

    Raises
    ------
    RmwZenohError
        Not under ``@ros2_lv``, an unknown entity kind, or the wrong number of chunks for the kind.
    """
    parts = key.split("/")
    if len(parts) < 9 or parts[0] != LIVELINESS_PREFIX:
        raise RmwZenohError(f"liveliness token {key!r} is not '@ros2_lv/<domain>/<zid>/<node>/<entity>/<kind>/...'")
    _, dom, zid, nid, eid, kind, enclave, ns, node = parts[:9]
    if kind not in ENTITY_KINDS:
        raise RmwZenohError(f"liveliness token {key!r} has unknown entity kind {kind!r}")
    if not (dom.isdigit() and nid.isdigit() and eid.isdigit()):
        raise RmwZenohError(f"liveliness token {key!r} has a non-numeric domain, node or entity id")
    base = dict(domain_id=int(dom), zid=zid, node_id=int(nid), entity_id=int(eid), kind=kind,
                enclave=demangle(enclave), namespace=demangle(ns), node_name=node)
    if kind == "NN":
        if len(parts) != 9:
            raise RmwZenohError(f"node token {key!r} has {len(parts)} chunks; expected 9")
        return Entity(**base)
    if len(parts) != 13:
        raise RmwZenohError(f"{kind} token {key!r} has {len(parts)} chunks; expected 13")
    topic = demangle(parts[9])
    validate_ros_name(topic, "topic")
    return Entity(**base, topic=topic, ros_type=ros_type_name(parts[10]), type_hash=_check_hash(parts[11]),
                  qos=parse_qos(parts[12]))
