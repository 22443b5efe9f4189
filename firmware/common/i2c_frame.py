"""The I2C telemetry frame from the Arduino Mega 2560 to the ESP32, in Python.

The same layout as ``firmware/common/abhsmc_i2c_frame.h`` (the C definition both sketches compile;
this module is its host-side twin, used to feed the ESP32 logic in tests and in the loop). A telemetry
sample is three 27-byte frames, one I2C write transaction each, sent at 10 Hz:

======  ====  ==========================================================================
offset  size  field
======  ====  ==========================================================================
0       1     version (1)
1       1     kind: 1 motion, 2 errors, 3 status
2       1     flags: bit 0 braking, bit 1 link lost, bit 2 overrun, bit 3 goal reached
3       2     seq, sample counter (uint16, wraps)
5       4     t_ms, Mega ``millis()`` at the sampled control step [ms] (uint32)
9       16    payload: motion ``v, v_r, omega, omega_r`` [m/s, m/s, rad/s, rad/s]; errors
              ``e_x, e_y, e_theta, distance`` [m, m, rad, m] (float32 each); status: controller
              (uint8), neurons (uint8), then uint16 ``load_permille, step_us_max, serial_ok,
              serial_bad, overruns, link_losses, i2c_failed``
25      2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of bytes 0..24
======  ====  ==========================================================================

Little-endian throughout.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

VERSION = 1
FRAME_BYTES = 27
I2C_ADDRESS = 0x42
TELEMETRY_RATE_HZ = 10

KIND_MOTION = 1
KIND_ERRORS = 2
KIND_STATUS = 3

FLAG_BRAKING = 0x01
FLAG_LINK_LOST = 0x02
FLAG_OVERRUN = 0x04
FLAG_GOAL = 0x08

#: controller byte -> the id the service knows the law by (0: none running)
CONTROLLERS: dict[int, str | None] = {0: None, 1: "bhsmc", 2: "abhsmc", 3: "rbfn_sosmc"}
CONTROLLER_CODES: dict[str, int] = {v: k for k, v in CONTROLLERS.items() if v is not None}

_HEAD = struct.Struct("<BBBHI")
_FLOATS = struct.Struct("<4f")
_STATUS = struct.Struct("<BB7H")
_CRC = struct.Struct("<H")

MOTION_FIELDS = ("v_mps", "v_r_mps", "omega_radps", "omega_r_radps")
ERROR_FIELDS = ("e_x_m", "e_y_m", "e_theta_rad", "distance_to_goal_m")
STATUS_FIELDS = ("load_permille", "step_us_max", "serial_ok", "serial_bad", "overruns", "link_losses", "i2c_failed")


class FrameError(ValueError):
    """A frame that a receiver must refuse; the message says what is wrong."""


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (``crc16(b"123456789") == 0x29B1``)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


@dataclass(frozen=True)
class Frame:
    """One decoded frame; ``values`` holds the four floats of a motion or errors frame (their field
    names are :data:`MOTION_FIELDS` / :data:`ERROR_FIELDS`), ``status`` the counters of a status frame."""

    kind: int
    seq: int
    t_ms: int
    flags: int = 0
    values: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    controller: int = 0
    neurons: int = 0
    status: dict[str, int] = field(default_factory=dict)


def _check_uint(name: str, value: int, bits: int) -> None:
    if not isinstance(value, int) or not 0 <= value < (1 << bits):
        raise FrameError(f"{name} = {value!r} does not fit an unsigned {bits}-bit field (0..{(1 << bits) - 1})")


def _finish(head_and_payload: bytes) -> bytes:
    return head_and_payload + _CRC.pack(crc16(head_and_payload))


def encode_values(kind: int, seq: int, t_ms: int, values, flags: int = 0) -> bytes:
    """A motion or errors frame of four float32 values (rounded to float32 as the Mega holds them)."""
    if kind not in (KIND_MOTION, KIND_ERRORS):
        raise FrameError(f"kind {kind!r} carries no float values; use {KIND_MOTION} (motion) or {KIND_ERRORS} (errors)")
    _check_uint("seq", seq, 16)
    _check_uint("t_ms", t_ms, 32)
    _check_uint("flags", flags, 8)
    vals = tuple(float(v) for v in values)
    if len(vals) != 4:
        raise FrameError(f"a frame carries 4 values, got {len(vals)}")
    return _finish(_HEAD.pack(VERSION, kind, flags, seq, t_ms) + _FLOATS.pack(*vals))


def encode_status(seq: int, t_ms: int, *, flags: int = 0, controller: int = 0, neurons: int = 0,
                  **counters: int) -> bytes:
    """A status frame; ``counters`` are the :data:`STATUS_FIELDS` (missing ones are 0)."""
    unknown = set(counters) - set(STATUS_FIELDS)
    if unknown:
        raise FrameError(f"unknown status field(s) {sorted(unknown)}; the status frame has {list(STATUS_FIELDS)}")
    _check_uint("seq", seq, 16)
    _check_uint("t_ms", t_ms, 32)
    _check_uint("flags", flags, 8)
    _check_uint("controller", controller, 8)
    _check_uint("neurons", neurons, 8)
    vals = [counters.get(k, 0) for k in STATUS_FIELDS]
    for k, v in zip(STATUS_FIELDS, vals, strict=True):
        _check_uint(k, v, 16)
    return _finish(_HEAD.pack(VERSION, KIND_STATUS, flags, seq, t_ms) + _STATUS.pack(controller, neurons, *vals))


def encode_sample(seq: int, t_ms: int, sample: dict[str, float], *, flags: int = 0, controller: int = 0,
                  neurons: int = 0, **counters: int) -> list[bytes]:
    """The three frames (motion, errors, status) of one sample given by its contract field names
    (:data:`MOTION_FIELDS` + :data:`ERROR_FIELDS`; a missing one is sent as 0)."""
    unknown = set(sample) - set(MOTION_FIELDS) - set(ERROR_FIELDS)
    if unknown:
        raise FrameError(f"unknown sample field(s) {sorted(unknown)}; the frames carry "
                         f"{list(MOTION_FIELDS + ERROR_FIELDS)}")
    return [
        encode_values(KIND_MOTION, seq, t_ms, [sample.get(k, 0.0) for k in MOTION_FIELDS], flags),
        encode_values(KIND_ERRORS, seq, t_ms, [sample.get(k, 0.0) for k in ERROR_FIELDS], flags),
        encode_status(seq, t_ms, flags=flags, controller=controller, neurons=neurons, **counters),
    ]


def host_records(transactions) -> bytes:
    """I2C write transactions as the ESP32 host build reads them on its input (``firmware/esp32/host``):
    per transaction one length byte, then its bytes."""
    out = bytearray()
    for t in transactions:
        if len(t) > 255:
            raise FrameError(f"an I2C transaction of {len(t)} bytes does not fit the host record (at most 255)")
        out.append(len(t))
        out += t
    return bytes(out)


def decode(data: bytes) -> Frame:
    """Validate and decode one frame, as the ESP32 does.

    Raises
    ------
    FrameError
        Wrong length, version or kind, CRC mismatch, a NaN or infinite value, or a negative distance.
    """
    if len(data) != FRAME_BYTES:
        raise FrameError(f"a frame is {FRAME_BYTES} bytes, got {len(data)}")
    version, kind, flags, seq, t_ms = _HEAD.unpack_from(data, 0)
    if version != VERSION:
        raise FrameError(f"frame version {version}, this receiver reads version {VERSION}")
    (crc,) = _CRC.unpack_from(data, FRAME_BYTES - 2)
    if crc != crc16(data[:-2]):
        raise FrameError(f"CRC mismatch: frame says {crc:#06x}, bytes give {crc16(data[:-2]):#06x}")
    if kind == KIND_STATUS:
        controller, neurons, *vals = _STATUS.unpack_from(data, _HEAD.size)
        return Frame(kind, seq, t_ms, flags, controller=controller, neurons=neurons,
                     status=dict(zip(STATUS_FIELDS, vals, strict=True)))
    if kind not in (KIND_MOTION, KIND_ERRORS):
        raise FrameError(f"unknown frame kind {kind}; known: 1 motion, 2 errors, 3 status")
    values = _FLOATS.unpack_from(data, _HEAD.size)
    if not all(math.isfinite(v) for v in values):
        raise FrameError(f"non-finite value in a {'motion' if kind == KIND_MOTION else 'errors'} frame: {values}")
    if kind == KIND_ERRORS and not values[3] >= 0.0:
        raise FrameError(f"distance to goal {values[3]} is negative")
    return Frame(kind, seq, t_ms, flags, values=values)


__all__ = [
    "CONTROLLERS", "CONTROLLER_CODES", "ERROR_FIELDS", "FLAG_BRAKING", "FLAG_GOAL", "FLAG_LINK_LOST",
    "FLAG_OVERRUN", "FRAME_BYTES", "I2C_ADDRESS", "KIND_ERRORS", "KIND_MOTION", "KIND_STATUS", "MOTION_FIELDS",
    "STATUS_FIELDS", "TELEMETRY_RATE_HZ", "VERSION", "Frame", "FrameError", "crc16", "decode", "encode_sample",
    "encode_status", "encode_values", "host_records",
]
