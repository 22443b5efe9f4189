"""The serial link of the Arduino Mega 2560: the host side of ``firmware/mega2560/link.c``.

A frame is the packet ``[version u8][type u8][seq u8][payload][crc16 u16 LE]``, COBS-encoded and
put between two 0x00 delimiters.  The CRC is CRC-16/CCITT-FALSE over version, type, seq and payload;
numbers are little-endian, reals float32.  Each type has a fixed payload (the ``struct`` formats
below, field for field the C structs of ``link.h``).  ``docs/firmware.md`` lists the fields.

Nothing here imports the rest of the project: the navigation computer needs only this file, its generated
layout ``firmware/link_layout.py`` (the gain vector's length and slots, from ``controller/kernel_abi.py``,
the same numbers the board reads from ``firmware/law/law_layout.h``) and numpy-free Python to talk to the
board.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from firmware.link_layout import G_TLIM, NG

VERSION = 1
T_CONFIG, T_GAIN, T_STATE, T_QUERY = 0x01, 0x02, 0x03, 0x04
T_OUTPUT, T_STATUS = 0x81, 0x82
CFG_ENCODER_VELOCITY = 0x01
ST_CONFIGURED, ST_BRAKE, ST_TIMEOUT, ST_OVERRUN, ST_NONFINITE = 0x01, 0x02, 0x04, 0x08, 0x10
#: parse results, as ``enum link_error`` of link.h
ERRORS = ("ok", "cobs", "length", "crc", "version", "type", "nonfinite", "range", "overflow")
E_OK, E_COBS, E_LENGTH, E_CRC, E_VERSION, E_TYPE, E_NONFINITE, E_RANGE, E_OVERFLOW = range(9)
#: the board's receive buffer [bytes of one COBS block]; a longer block is dropped and counted
MAX_BLOCK = 3 + (40 + 4 * NG) + 2 + (3 + (40 + 4 * NG) + 2) // 254 + 2

_FORMATS = {
    T_CONFIG: struct.Struct(f"<BBBBIHH4fHH2f{NG}f"),
    T_GAIN: struct.Struct("<B3xf"),
    T_STATE: struct.Struct("<I18f"),
    T_QUERY: struct.Struct("<"),
    T_OUTPUT: struct.Struct("<IBBHI2f2i2fII4x"),
    T_STATUS: struct.Struct("<I9H4HBBH5IHH"),
}


class LinkError(ValueError):
    """A frame that does not parse; ``code`` is one of the ``E_*`` constants."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF); ``crc16(b"123456789") == 0x29B1``."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: ``data`` with no zero byte left (one code byte per run)."""
    out = bytearray([0])
    code_at, code = 0, 1
    for b in data:
        if b == 0:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
        else:
            out.append(b)
            code += 1
            if code == 0xFF:
                out[code_at] = code
                code_at, code = len(out), 1
                out.append(0)
    out[code_at] = code
    return bytes(out)


def cobs_decode(block: bytes) -> bytes:
    """Undo :func:`cobs_encode`; raises :class:`LinkError` (E_COBS) on a malformed block."""
    out = bytearray()
    i, n = 0, len(block)
    while i < n:
        code = block[i]
        i += 1
        if code == 0 or i + code - 1 > n:
            raise LinkError(E_COBS, f"bad COBS code {code} at byte {i - 1} of a {n}-byte block")
        run = block[i:i + code - 1]
        if 0 in run:
            raise LinkError(E_COBS, "zero byte inside a COBS block")
        out += run
        i += code - 1
        if code != 0xFF and i < n:
            out.append(0)
    if not out:
        raise LinkError(E_COBS, "empty COBS block")
    return bytes(out)


@dataclass(frozen=True)
class Config:
    """CONFIG: the controller, the period and the robot constants, and the whole gain vector."""

    kind: int
    variant: int
    n_neurons: int
    period_us: int
    gains: tuple[float, ...]
    b1: float
    b2: float
    width0: float = 1.0
    flags: int = 0
    timeout_periods: int = 5
    telemetry_every: int = 0
    torque_full_scale_nm: float = 10.0
    counts_per_rev: int = 2400
    wheel_radius_m: float = 0.07
    half_track_m: float = 0.19

    def values(self) -> tuple:
        if len(self.gains) != NG:
            raise ValueError(f"Config.gains must have {NG} values, got {len(self.gains)}")
        return (self.kind, self.variant, self.flags, self.n_neurons, self.period_us, self.timeout_periods,
                self.telemetry_every, self.b1, self.b2, self.width0, self.torque_full_scale_nm,
                self.counts_per_rev, 0, self.wheel_radius_m, self.half_track_m, *self.gains)

    @classmethod
    def from_values(cls, v: tuple) -> Config:
        return cls(kind=v[0], variant=v[1], flags=v[2], n_neurons=v[3], period_us=v[4], timeout_periods=v[5],
                   telemetry_every=v[6], b1=v[7], b2=v[8], width0=v[9], torque_full_scale_nm=v[10],
                   counts_per_rev=v[11], wheel_radius_m=v[13], half_track_m=v[14], gains=tuple(v[15:]))


@dataclass(frozen=True)
class Gain:
    """GAIN: one entry of the gain vector (``index``, layout of ``controller/kernel_abi.py``)."""

    index: int
    value: float

    def values(self) -> tuple:
        return (self.index, self.value)

    @classmethod
    def from_values(cls, v: tuple) -> Gain:
        return cls(*v)


@dataclass(frozen=True)
class State:
    """STATE: what one control period needs: measured ``[x, y, theta, v, omega]`` and the reference
    ``[x_r, y_r, theta_r, x_r', y_r', theta_r', x_r'', y_r'', theta_r'']``, v_r, omega_r and the goal."""

    t_ms: int
    xm: tuple[float, ...]
    ref: tuple[float, ...]
    v_r: float = 0.0
    w_r: float = 0.0
    goal: tuple[float, float] = (0.0, 0.0)

    def values(self) -> tuple:
        if len(self.xm) != 5 or len(self.ref) != 9:
            raise ValueError("State.xm needs 5 values and State.ref 9")
        return (self.t_ms, *self.xm, *self.ref, self.v_r, self.w_r, *self.goal)

    @classmethod
    def from_values(cls, v: tuple) -> State:
        return cls(t_ms=v[0], xm=tuple(v[1:6]), ref=tuple(v[6:15]), v_r=v[15], w_r=v[16], goal=(v[17], v[18]))


@dataclass(frozen=True)
class Query:
    """QUERY: ask the board for a STATUS frame."""

    def values(self) -> tuple:
        return ()

    @classmethod
    def from_values(cls, v: tuple) -> Query:
        return cls()


@dataclass(frozen=True)
class Output:
    """OUTPUT: the torques ``[T1 right, T2 left]`` [N m] of one control step and its counters."""

    step: int
    state_seq: int
    status: int
    age_periods: int
    step_cycles: int
    torque_nm: tuple[float, float]
    enc_counts: tuple[int, int]
    wheel_rad_s: tuple[float, float]
    frames_ok: int
    frames_bad: int

    def values(self) -> tuple:
        return (self.step, self.state_seq, self.status, self.age_periods, self.step_cycles, *self.torque_nm,
                *self.enc_counts, *self.wheel_rad_s, self.frames_ok, self.frames_bad)

    @classmethod
    def from_values(cls, v: tuple) -> Output:
        return cls(step=v[0], state_seq=v[1], status=v[2], age_periods=v[3], step_cycles=v[4],
                   torque_nm=(v[5], v[6]), enc_counts=(v[7], v[8]), wheel_rad_s=(v[9], v[10]),
                   frames_ok=v[11], frames_bad=v[12])


@dataclass(frozen=True)
class Status:
    """STATUS: error counters by kind (``bad``, indexed like :data:`ERRORS`), memory and timing."""

    frames_ok: int
    bad: tuple[int, ...]
    overruns: int
    timeouts: int
    stack_peak_bytes: int
    static_ram_bytes: int
    reset_flags: int
    configured: int
    gains_applied: int
    steps: int
    step_cycles_max: int
    f_cpu_hz: int
    period_us: int
    i2c_frames: int
    i2c_errors: int
    reserved: int = field(default=0, repr=False)

    def values(self) -> tuple:
        return (self.frames_ok, *self.bad, self.overruns, self.timeouts, self.stack_peak_bytes,
                self.static_ram_bytes, self.reset_flags, self.configured, self.gains_applied, self.steps,
                self.step_cycles_max, self.f_cpu_hz, self.period_us, self.i2c_frames, self.i2c_errors, self.reserved)

    @classmethod
    def from_values(cls, v: tuple) -> Status:
        return cls(frames_ok=v[0], bad=tuple(v[1:10]), overruns=v[10], timeouts=v[11], stack_peak_bytes=v[12],
                   static_ram_bytes=v[13], reset_flags=v[14], configured=v[15], gains_applied=v[16], steps=v[17],
                   step_cycles_max=v[18], f_cpu_hz=v[19], period_us=v[20], i2c_frames=v[21], i2c_errors=v[22],
                   reserved=v[23])

    @property
    def frames_bad(self) -> int:
        return sum(self.bad[1:])


MESSAGES = {T_CONFIG: Config, T_GAIN: Gain, T_STATE: State, T_QUERY: Query, T_OUTPUT: Output, T_STATUS: Status}
TYPE_OF = {cls: t for t, cls in MESSAGES.items()}


def packet(msg, seq: int = 0) -> bytes:
    """The packet of a message (before COBS): header, payload and CRC."""
    t = TYPE_OF[type(msg)]
    body = bytes([VERSION, t, seq & 0xFF]) + _FORMATS[t].pack(*msg.values())
    return body + struct.pack("<H", crc16(body))


def encode(msg, seq: int = 0) -> bytes:
    """The wire bytes of one frame: ``0x00``, the COBS block of :func:`packet`, ``0x00``."""
    return b"\x00" + cobs_encode(packet(msg, seq)) + b"\x00"


def parse(pkt: bytes):
    """``(seq, message)`` of a decoded packet; :class:`LinkError` with the board's error code otherwise.

    Checks, in the board's order: length, CRC, version, type, payload length, finite reals (the actuator
    limit of a CONFIG may be +inf).  Ranges are the board's business (``link_check_config``)."""
    if len(pkt) < 5:
        raise LinkError(E_LENGTH, f"a packet has at least 5 bytes, got {len(pkt)}")
    (crc,) = struct.unpack_from("<H", pkt, len(pkt) - 2)
    if crc16(pkt[:-2]) != crc:
        raise LinkError(E_CRC, "CRC mismatch")
    if pkt[0] != VERSION:
        raise LinkError(E_VERSION, f"frame version {pkt[0]}, this link speaks version {VERSION}")
    t = pkt[1]
    if t not in _FORMATS:
        raise LinkError(E_TYPE, f"unknown frame type 0x{t:02x}")
    fmt = _FORMATS[t]
    if len(pkt) - 5 != fmt.size:
        raise LinkError(E_LENGTH, f"type 0x{t:02x} has a {fmt.size}-byte payload, got {len(pkt) - 5}")
    v = fmt.unpack_from(pkt, 3)
    msg = MESSAGES[t].from_values(v)
    if t == T_CONFIG:
        reals = [*v[7:11], v[13], v[14], *v[15:]]
    elif t == T_GAIN:
        reals = [v[1]]
    elif t == T_STATE:
        reals = list(v[1:])
    else:
        reals = []
    tlim_at = 6 + G_TLIM  # among the CONFIG reals: 4 constants, 2 lengths, then the gains
    for i, x in enumerate(reals):
        if not math.isfinite(x) and not (t == T_CONFIG and i == tlim_at and x == math.inf):
            raise LinkError(E_NONFINITE, f"type 0x{t:02x}: a NaN or infinite number in the payload")
    return pkt[2], msg


#: COBS block lengths of the frame types: every packet is shorter than 254 bytes, so its block is one
#: byte longer; a block of another length is refused before decoding
BLOCK_LENGTHS = frozenset(5 + f.size + 1 for f in _FORMATS.values())


def decode(block: bytes):
    """``(seq, message)`` of one COBS block (no delimiters)."""
    if len(block) > MAX_BLOCK:
        raise LinkError(E_OVERFLOW, f"a {len(block)}-byte block is longer than the board's {MAX_BLOCK}")
    if len(block) not in BLOCK_LENGTHS:
        raise LinkError(E_LENGTH, f"a {len(block)}-byte block is no frame's length ({sorted(BLOCK_LENGTHS)})")
    return parse(cobs_decode(block))


class Receiver:
    """Split a byte stream at 0x00 delimiters into decoded messages (errors collected, never raised)."""

    def __init__(self):
        self._buf = bytearray()
        self.errors: list[int] = []

    def feed(self, data: bytes) -> list:
        """The ``(seq, message)`` pairs completed by ``data``."""
        out = []
        for b in data:
            if b != 0:
                self._buf.append(b)
                continue
            if self._buf:
                try:
                    out.append(decode(bytes(self._buf)))
                except LinkError as exc:
                    self.errors.append(exc.code)
                self._buf.clear()
        return out
