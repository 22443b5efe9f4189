"""Little-endian CDR of the planar messages a recording writes for every telemetry sample, packed directly.

An MCAP export writes four or five messages per sample (``/odom``, ``/tf``, ``/cmd_vel``, ``/reference``,
``/telemetry``). Built as rosbags message objects and serialized by its type store, each costs tens of
microseconds (one object per nested field, a definition lookup per nested type); these encoders pack the
same bytes with a few :mod:`struct` calls. They are byte-for-byte those of
:func:`interop.ros2msg.encode` of the matching builder (``odometry``, ``tf_message``, ``twist``,
``pose_stamped``), and :func:`flat_encoder` those of the type store for a message of only ``float64``,
``int64`` and ``string`` fields, which ``tests/test_cdr_planar.py`` checks over random values.

CDR as ROS 2 puts it on the wire: a 4-byte encapsulation header (``00 01 00 00``, little-endian CDR), then
the fields in order, each aligned to its own size from the end of the header (8 for ``float64`` and
``int64``, 4 for ``int32``/``uint32`` and for a string's length); a string is its UTF-8 length plus one, the
bytes, and a NUL; a sequence is its ``uint32`` count, then the elements.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from typing import Any, Literal

from interop.ros2msg import Transform2D, stamp_parts

#: the encapsulation header of little-endian CDR
HEADER = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_ZEROS36 = bytes(36 * 8)


def _align(buf: bytearray, n: int) -> None:
    pad = -(len(buf) - 4) % n
    if pad:
        buf += bytes(pad)


def _string(buf: bytearray, s: str) -> None:
    data = s.encode()
    _align(buf, 4)
    buf += _U32.pack(len(data) + 1)
    buf += data
    buf += b"\x00"


def _header(buf: bytearray, frame_id: str, t_s: float) -> None:
    _align(buf, 4)
    buf += _STAMP.pack(*stamp_parts(t_s))
    _string(buf, frame_id)


def _finite(name: str, *values: float) -> None:
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")


_POSE = struct.Struct("<7d")  # position x, y, z; orientation x, y, z, w


def _pose(buf: bytearray, x_m: float, y_m: float, yaw_rad: float) -> None:
    half = 0.5 * float(yaw_rad)
    _align(buf, 8)
    buf += _POSE.pack(float(x_m), float(y_m), 0.0, 0.0, 0.0, math.sin(half), math.cos(half))


_TWIST = struct.Struct("<6d")  # linear x, y, z; angular x, y, z


def odometry(x_m: float, y_m: float, theta_rad: float, v_mps: float, omega_radps: float, t_s: float,
             frame_id: str = "odom", child_frame_id: str = "base_link") -> bytes:
    """``nav_msgs/msg/Odometry`` of a planar pose and body twist, covariances zero (as
    :func:`interop.ros2msg.odometry`)."""
    _finite("odometry values", x_m, y_m, theta_rad, v_mps, omega_radps)
    buf = bytearray(HEADER)
    _header(buf, frame_id, t_s)
    _string(buf, child_frame_id)
    _pose(buf, x_m, y_m, theta_rad)
    buf += _ZEROS36
    buf += _TWIST.pack(float(v_mps), 0.0, 0.0, 0.0, 0.0, float(omega_radps))
    buf += _ZEROS36
    return bytes(buf)


def tf_message(transforms: Sequence[Transform2D]) -> bytes:
    """``tf2_msgs/msg/TFMessage`` of planar transforms (as :func:`interop.ros2msg.tf_message`)."""
    buf = bytearray(HEADER)
    buf += _U32.pack(len(transforms))
    for t in transforms:
        _finite("transform values", t.x_m, t.y_m, t.theta_rad)
        _header(buf, t.parent, t.stamp_s)
        _string(buf, t.child)
        _pose(buf, t.x_m, t.y_m, t.theta_rad)  # translation (x, y, 0) and rotation: the same seven doubles
    return bytes(buf)


def twist(v_mps: float, omega_radps: float) -> bytes:
    """``geometry_msgs/msg/Twist`` of a planar velocity (as :func:`interop.ros2msg.twist`)."""
    _finite("twist values", v_mps, omega_radps)
    return HEADER + _TWIST.pack(float(v_mps), 0.0, 0.0, 0.0, 0.0, float(omega_radps))


def pose_stamped(x_m: float, y_m: float, theta_rad: float, t_s: float, frame_id: str = "map") -> bytes:
    """``geometry_msgs/msg/PoseStamped`` (as :func:`interop.ros2msg.pose_stamped`)."""
    _finite("pose values", x_m, y_m, theta_rad)
    buf = bytearray(HEADER)
    _header(buf, frame_id, t_s)
    _pose(buf, x_m, y_m, theta_rad)
    return bytes(buf)


FieldKind = Literal["float64", "int64", "string"]


def flat_encoder(fields: Sequence[tuple[str, FieldKind]]) -> Callable[[dict[str, Any]], bytes]:
    """An encoder of a message whose fields, in order, are ``(name, kind)``: it takes a dict holding a value
    of every field (a float, an int, a str) and returns the CDR bytes.

    Consecutive numbers are packed by one :class:`struct.Struct` (8-byte fields need no padding between
    them); a string ends such a run, and the next run is aligned to 8 after it.
    """
    runs: list[tuple[str, Any, tuple[str, ...]]] = []
    names: list[str] = []
    codes = ""

    def close() -> None:
        nonlocal names, codes
        if names:
            runs.append(("n", struct.Struct("<" + codes), tuple(names)))
            names, codes = [], ""

    for name, kind in fields:
        if kind == "string":
            close()
            runs.append(("s", None, (name,)))
        elif kind in ("float64", "int64"):
            names.append(name)
            codes += "d" if kind == "float64" else "q"
        else:
            raise ValueError(f"field {name!r}: kind must be float64, int64 or string, got {kind!r}")
    close()

    def encode(values: dict[str, Any]) -> bytes:
        buf = bytearray(HEADER)
        for what, st, keys in runs:
            if what == "s":
                _string(buf, values[keys[0]])
            else:
                _align(buf, 8)
                buf += st.pack(*[values[k] for k in keys])
        return bytes(buf)

    return encode
