"""The I2C telemetry frame: the Python codec (``firmware.common.i2c_frame``) against the C header both
sketches compile (``firmware/common/abhsmc_i2c_frame.h``), byte for byte, and against an independent CRC."""

from __future__ import annotations

import binascii
import math
import random
import shutil
import struct
import subprocess
from pathlib import Path

import pytest

from firmware.common import i2c_frame as F

REPO = Path(__file__).resolve().parents[2]
HEADER_DIR = REPO / "firmware" / "common"


def test_crc_check_value_and_independent_implementation():
    assert F.crc16(b"123456789") == 0x29B1  # the catalogued check value of CRC-16/CCITT-FALSE
    rng = random.Random(5)
    for n in range(0, 40):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert F.crc16(data) == binascii.crc_hqx(data, 0xFFFF)


def test_layout_offsets_and_sizes():
    frame = F.encode_values(F.KIND_ERRORS, 0x1234, 0xA1B2C3D4, [1.0, -2.0, 0.5, 3.0], flags=F.FLAG_BRAKING)
    assert len(frame) == F.FRAME_BYTES == 27 <= 32  # one AVR Wire transaction
    assert frame[:9] == bytes([1, 2, 1, 0x34, 0x12, 0xD4, 0xC3, 0xB2, 0xA1])
    assert struct.unpack("<4f", frame[9:25]) == (1.0, -2.0, 0.5, 3.0)
    assert struct.unpack("<H", frame[25:])[0] == F.crc16(frame[:25])
    status = F.encode_status(9, 10, controller=2, neurons=30, load_permille=1001, i2c_failed=65535)
    assert len(status) == 27
    assert status[9:13] == bytes([2, 30, 0xE9, 0x03]) and status[23:25] == b"\xff\xff"


def test_round_trip_is_exact_in_float32():
    rng = random.Random(1)
    for _ in range(200):
        vals = [rng.uniform(-5, 5) for _ in range(3)] + [rng.uniform(0, 50)]
        fr = F.decode(F.encode_values(F.KIND_ERRORS, rng.randrange(65536), rng.randrange(2**32), vals, 5))
        assert fr.values == tuple(struct.unpack("<f", struct.pack("<f", v))[0] for v in vals)
        assert fr.flags == 5
    fr = F.decode(F.encode_status(65535, 2**32 - 1, flags=0x0F, controller=3, neurons=30,
                                  **{k: i * 1000 + 7 for i, k in enumerate(F.STATUS_FIELDS)}))
    assert (fr.seq, fr.t_ms, fr.flags, fr.controller, fr.neurons) == (65535, 2**32 - 1, 0x0F, 3, 30)
    assert fr.status == {k: i * 1000 + 7 for i, k in enumerate(F.STATUS_FIELDS)}


def test_host_records_are_length_prefixed():
    assert F.host_records([b"ab", b"", bytes(27)]) == b"\x02ab\x00\x1b" + bytes(27)
    with pytest.raises(F.FrameError, match="at most 255"):
        F.host_records([bytes(256)])


def _bad_frames() -> dict[str, bytes]:
    good = F.encode_values(F.KIND_MOTION, 1, 2, [0.1, 0.2, 0.3, 0.4])

    def recrc(b: bytes) -> bytes:
        return b[:25] + struct.pack("<H", F.crc16(b[:25]))

    return {
        "short": good[:-1],
        "long": good + b"\x00",
        "crc": good[:-1] + bytes([good[-1] ^ 0x01]),
        "flipped payload bit": good[:12] + bytes([good[12] ^ 0x10]) + good[13:],
        "version": recrc(b"\x02" + good[1:]),
        "kind": recrc(good[:1] + b"\x07" + good[2:]),
        "nan": recrc(good[:9] + struct.pack("<f", math.nan) + good[13:]),
        "inf": recrc(good[:13] + struct.pack("<f", -math.inf) + good[17:]),
        "negative distance": F.encode_values(F.KIND_ERRORS, 1, 2, [0, 0, 0, -0.5]),
    }


@pytest.mark.parametrize("name", list(_bad_frames()))
def test_bad_frames_are_refused_with_a_reason(name):
    with pytest.raises(F.FrameError):
        F.decode(_bad_frames()[name])


def test_encoder_refuses_what_does_not_fit():
    with pytest.raises(F.FrameError, match="16-bit"):
        F.encode_values(F.KIND_MOTION, 70000, 0, [0, 0, 0, 0])
    with pytest.raises(F.FrameError, match="unknown status field"):
        F.encode_status(0, 0, load=3)
    with pytest.raises(F.FrameError, match="unknown sample field"):
        F.encode_sample(0, 0, {"v": 1.0})


@pytest.fixture(scope="module")
def c_codec(tmp_path_factory) -> Path:
    cc = shutil.which("gcc")
    if cc is None:
        pytest.fail("gcc is needed for the firmware tests: apt-get install gcc")
    exe = tmp_path_factory.mktemp("codec") / "frame_codec"
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{HEADER_DIR}",
                    str(Path(__file__).with_name("frame_codec_main.c")), "-o", str(exe)], check=True)
    return exe


def test_c_header_and_python_agree_byte_for_byte(c_codec):
    rng = random.Random(2)
    lines, expected, frames = [], [], []
    for _ in range(100):
        kind = rng.choice([F.KIND_MOTION, F.KIND_ERRORS])
        seq, t, flags = rng.randrange(65536), rng.randrange(2**32), rng.randrange(256)
        vals = [struct.unpack("<f", struct.pack("<f", rng.uniform(-9, 9)))[0] for _ in range(3)]
        vals.append(abs(vals[0]))
        lines.append(f"E {kind} {seq} {t} {flags} " + " ".join(f"{v:.9g}" for v in vals))
        frame = F.encode_values(kind, seq, t, vals, flags)
        expected.append(frame.hex())
        frames.append(frame)
        counters = [rng.randrange(65536) for _ in F.STATUS_FIELDS]
        ctrl, neurons = rng.randrange(4), rng.randrange(256)
        lines.append(f"S {seq} {t} {flags} {ctrl} {neurons} " + " ".join(map(str, counters)))
        frame = F.encode_status(seq, t, flags=flags, controller=ctrl, neurons=neurons,
                                **dict(zip(F.STATUS_FIELDS, counters, strict=True)))
        expected.append(frame.hex())
        frames.append(frame)
    bad = list(_bad_frames().values())
    lines += [f"D {f.hex()}" for f in frames + bad]
    out = subprocess.run([str(c_codec)], input="\n".join(lines) + "\n", capture_output=True, text=True,
                         check=True).stdout.split("\n")
    assert out[:len(expected)] == expected  # C encodes what Python encodes
    decoded = out[len(expected):len(expected) + len(frames) + len(bad)]
    for line, frame in zip(decoded[:len(frames)], frames, strict=True):  # C decodes what Python decodes
        rc, kind, seq, t, flags, *rest = line.split()
        fr = F.decode(frame)
        assert (int(rc), int(kind), int(seq), int(t), int(flags)) == (0, fr.kind, fr.seq, fr.t_ms, fr.flags)
        if fr.kind == F.KIND_STATUS:
            assert [int(x) for x in rest[4:]] == [fr.controller, fr.neurons, *fr.status.values()]
        else:
            # %.9g round-trips binary32: the printed value is the same float32
            assert struct.pack("<4f", *(float(x) for x in rest[:4])) == struct.pack("<4f", *fr.values)
    codes = [int(line.split()[0]) for line in decoded[len(frames):]]
    # short, long -> length; crc, flipped bit -> crc; version; kind; nan, inf, negative distance -> value
    assert codes == [-1, -1, -4, -4, -2, -3, -5, -5, -5]


def test_header_builds_for_the_atmega2560(tmp_path):
    cc = shutil.which("avr-gcc")
    if cc is None:
        pytest.fail("avr-gcc is needed for the firmware tests: apt-get install gcc-avr avr-libc")
    src = tmp_path / "use.c"
    src.write_text('#include "abhsmc_i2c_frame.h"\nuint8_t out[ABHSMC_FRAME_BYTES]; abhsmc_frame_t fr;\n'
                   "int use(void) { abhsmc_frame_encode(&fr, out); return abhsmc_frame_decode(out, sizeof out, &fr); }\n")
    subprocess.run([cc, "-mmcu=atmega2560", "-std=c99", "-Os", "-Wall", "-Wextra", "-Werror", f"-I{HEADER_DIR}",
                    "-c", str(src), "-o", str(tmp_path / "use.o")], check=True)
