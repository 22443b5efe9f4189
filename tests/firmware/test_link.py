"""The Mega's serial link: the Python codec (``firmware.link``) against the C one the board runs
(``firmware/mega2560/link.c``, compiled here for the host), and the board's range checks against the
gain specification the service uses."""

from __future__ import annotations

import binascii
import ctypes
import math
import random
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from controller import kernel_abi as K
from controller.gains import GainError, gains_from_dict
from controller.specs import gain_specs
from firmware import link as L

REPO = Path(__file__).resolve().parents[2]
MEGA = REPO / "firmware" / "mega2560"


@pytest.fixture(scope="module")
def clink(tmp_path_factory):
    """link.c as a host shared library."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no host C compiler (apt-get install gcc)")
    so = tmp_path_factory.mktemp("clink") / "liblink.so"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-Wno-unused-const-variable", "-shared",
                    "-fPIC", f"-I{REPO / 'firmware' / 'law'}", str(MEGA / "link.c"), "-o", str(so), "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    lib.link_crc16.restype = ctypes.c_uint16
    lib.link_crc16.argtypes = [ctypes.c_void_p, ctypes.c_size_t]
    for f in ("link_cobs_encode", "link_cobs_decode"):
        getattr(lib, f).restype = ctypes.c_size_t
        getattr(lib, f).argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    lib.link_decode.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    lib.link_encode.restype = ctypes.c_size_t
    lib.link_encode.argtypes = [ctypes.c_uint8, ctypes.c_uint8, ctypes.c_void_p, ctypes.c_void_p]
    lib.link_check_config.argtypes = [ctypes.c_void_p, ctypes.c_uint8]
    return lib


def c_decode(lib, block: bytes):
    """(error code, re-encoded wire bytes or None) of the C codec."""
    t, s, body = ctypes.create_string_buffer(1), ctypes.create_string_buffer(1), ctypes.create_string_buffer(512)
    err = lib.link_decode(block, len(block), t, s, body)
    if err:
        return err, None, body
    out = ctypes.create_string_buffer(256)
    n = lib.link_encode(t.raw[0], s.raw[0], body, out)
    return 0, out.raw[:n], body


def messages(rng: random.Random) -> list:
    f = lambda: rng.uniform(-50, 50)  # noqa: E731
    gains = tuple(math.inf if i == L.G_TLIM else f() for i in range(L.NG))
    return [
        L.Config(kind=1, variant=1, n_neurons=30, period_us=20000, gains=gains, b1=0.71, b2=1.43, width0=1.0,
                 flags=1, timeout_periods=7, telemetry_every=5, torque_full_scale_nm=5.0, counts_per_rev=2400,
                 wheel_radius_m=0.07, half_track_m=0.19),
        L.Gain(index=rng.randrange(L.NG), value=f()),
        L.State(t_ms=rng.randrange(2**32), xm=tuple(f() for _ in range(5)), ref=tuple(f() for _ in range(9)),
                v_r=f(), w_r=f(), goal=(f(), f())),
        L.Query(),
        L.Output(step=rng.randrange(2**32), state_seq=7, status=0x13, age_periods=3, step_cycles=123456,
                 torque_nm=(f(), f()), enc_counts=(-rng.randrange(2**31), rng.randrange(2**31)),
                 wheel_rad_s=(f(), f()), frames_ok=99, frames_bad=3),
        L.Status(frames_ok=5, bad=tuple(rng.randrange(65536) for _ in range(9)), overruns=1, timeouts=2,
                 stack_peak_bytes=600, static_ram_bytes=3000, reset_flags=1, configured=1, gains_applied=4,
                 steps=1000, step_cycles_max=300000, f_cpu_hz=16_000_000, period_us=20000, i2c_frames=30,
                 i2c_errors=0, reserved=0),
    ]


def test_crc_check_value_both_sides(clink):
    assert L.crc16(b"123456789") == 0x29B1 == clink.link_crc16(b"123456789", 9)
    rng = random.Random(3)
    for n in range(0, 300, 7):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert L.crc16(data) == binascii.crc_hqx(data, 0xFFFF) == clink.link_crc16(data, n)


def test_cobs_round_trip_and_equal_to_c(clink):
    rng = random.Random(4)
    cases = [b"\x00", b"\x00\x00", b"\x11\x00\x22", bytes(range(1, 255)), bytes(range(1, 256)), bytes(600)]
    cases += [bytes(rng.choice([0, 0, rng.randrange(256)]) for _ in range(rng.randrange(1, 700))) for _ in range(50)]
    for data in cases:
        enc = L.cobs_encode(data)
        assert 0 not in enc and len(enc) <= len(data) + len(data) // 254 + 1
        assert L.cobs_decode(enc) == data
        out = ctypes.create_string_buffer(len(enc) + 8)
        n = clink.link_cobs_encode(data, len(data), out)
        assert out.raw[:n] == enc
        back = ctypes.create_string_buffer(len(data) + 8)
        n = clink.link_cobs_decode(enc, len(enc), back)
        assert back.raw[:n] == data


def test_every_message_goes_through_the_c_codec_unchanged(clink):
    rng = random.Random(5)
    for _ in range(30):
        for seq, msg in enumerate(messages(rng)):
            wire = L.encode(msg, seq)
            assert wire[0] == 0 and wire[-1] == 0 and 0 not in wire[1:-1]
            err, again, _ = c_decode(clink, wire[1:-1])
            assert err == 0 and again == wire  # C parsed every field and wrote the same bytes
            got_seq, back = L.decode(wire[1:-1])
            assert got_seq == seq and L.encode(back, seq) == wire


def test_the_c_encoder_writes_the_frame_and_nothing_past_it(clink):
    """The encoder builds each packet where its COBS block goes; the longest frame (a CONFIG) fills its
    LINK_MAX_ENCODED bytes exactly, one more than the board's receive buffer, and not a byte past them."""
    rng = random.Random(8)
    for seq, msg in enumerate(messages(rng)):
        wire = L.encode(msg, seq)
        _, _, body = c_decode(clink, wire[1:-1])
        out = ctypes.create_string_buffer(b"\xa5" * 300, 300)
        n = clink.link_encode(L.packet(msg, seq)[1], seq, body, out)
        assert out.raw[:n] == wire and out.raw[n:] == b"\xa5" * (300 - n)
    assert len(L.encode(messages(rng)[0])) == L.MAX_BLOCK + 1


def _corrupted(rng: random.Random) -> list[tuple[int, bytes]]:
    """(expected error, block) pairs."""
    state = L.State(1, (0.1,) * 5, (0.2,) * 9)
    pkt = L.packet(state, 3)

    def repack(p: bytes) -> bytes:
        return p[:-2] + struct.pack("<H", L.crc16(p[:-2]))

    nan = repack(pkt[:7] + struct.pack("<f", math.nan) + pkt[11:])
    inf = repack(pkt[:31] + struct.pack("<f", -math.inf) + pkt[35:])
    out = [
        (L.E_CRC, L.cobs_encode(pkt[:-1] + bytes([pkt[-1] ^ 0x40]))),
        (L.E_CRC, L.cobs_encode(pkt[:20] + bytes([pkt[20] ^ 1]) + pkt[21:])),
        (L.E_LENGTH, L.cobs_encode(pkt[:4])),
        (L.E_LENGTH, L.cobs_encode(repack(pkt[:40] + pkt[-2:]))),  # truncated, CRC made to match
        (L.E_VERSION, L.cobs_encode(repack(bytes([2]) + pkt[1:]))),
        (L.E_TYPE, L.cobs_encode(repack(pkt[:1] + bytes([0x7F]) + pkt[2:]))),
        (L.E_NONFINITE, L.cobs_encode(nan)),
        (L.E_NONFINITE, L.cobs_encode(inf)),
        (L.E_COBS, bytes([20]) + bytes(range(1, 14))),  # a frame's length, but the run goes past the end
        (L.E_LENGTH, bytes([5, 1, 2])),  # no frame's length
        (L.E_OVERFLOW, bytes([1]) * (L.MAX_BLOCK + 1)),
    ]
    for _ in range(200):  # random blocks: whatever they are, both sides agree and none is taken as valid
        blk = bytes(rng.randrange(1, 256) for _ in range(rng.randrange(1, 120)))
        out.append((None, blk))
    return out


def test_bad_frames_get_the_same_error_on_both_sides(clink):
    for expected, block in _corrupted(random.Random(6)):
        err, _, _ = c_decode(clink, block)
        with pytest.raises(L.LinkError) as exc:
            L.decode(block)
        assert err == exc.value.code != 0
        if expected is not None:
            assert err == expected, L.ERRORS[err]


def _config(controller_id: str, **over) -> L.Config:
    g = gains_from_dict(controller_id, None)
    G = g.to_array("corrected")
    for k, v in over.items():
        G[int(k)] = v
    n = int(G[K.G_N_NEURONS])
    return L.Config(kind={"bhsmc": 0, "abhsmc": 1, "rbfn_sosmc": 2}[controller_id], variant=1, n_neurons=n,
                    period_us=20000, gains=tuple(float(x) for x in G), b1=0.71, b2=1.43,
                    width0=float(getattr(g, "width0", 1.0)))


def _c_check(lib, cfg: L.Config, max_neurons: int = 30) -> int:
    _, _, body = c_decode(lib, L.encode(cfg)[1:-1])
    return lib.link_check_config(body, max_neurons)


def _index_of(controller_id: str, name: str) -> int | None:
    """The gain-vector index of a gain stored as itself (by changing it in the gain class)."""
    base = gains_from_dict(controller_id, None)
    v = getattr(base, name)
    moved = gains_from_dict(controller_id, {name: v * 0.5 if name == "den_floor" else v * 1.25})
    a, b = base.to_array("corrected"), moved.to_array("corrected")
    diff = [i for i in range(K.NG) if a[i] != b[i]]
    return diff[0] if len(diff) == 1 and b[diff[0]] == getattr(moved, name) else None


@pytest.mark.parametrize("controller_id", ["bhsmc", "abhsmc", "rbfn_sosmc"])
def test_the_board_takes_the_ranges_the_gain_classes_take(clink, controller_id):
    assert _c_check(clink, _config(controller_id)) == L.E_OK
    checked = 0
    for name, spec in gain_specs(controller_id).items():
        if spec["type"] != "number" or name == "width0":
            continue
        i = _index_of(controller_id, name)
        if i is None:
            continue
        lo, hi = spec["minimum"], spec["maximum"]
        probes = [lo - 1.0, lo, lo + 1e-3] + ([hi - 1e-3, hi, hi + 1.0] if hi is not None else [1e6])
        for x in probes:
            try:
                gains_from_dict(controller_id, {name: x})
                python_ok = True
            except GainError:
                python_ok = False
            # ties between gains (b_min <= width0 <= b_max) are not single-gain ranges: skip those probes
            if not python_ok and lo < x and (hi is None or x < hi):
                continue
            assert (_c_check(clink, _config(controller_id, **{str(i): x})) == L.E_OK) == python_ok, (name, x)
            checked += 1
    assert checked >= 30


def test_config_refusals(clink):
    good = _config("abhsmc")
    assert _c_check(clink, good, max_neurons=30) == L.E_OK
    assert _c_check(clink, good, max_neurons=20) == L.E_RANGE  # more neurons than the build has room for
    for change in ({"period_us": 500}, {"period_us": 40000}, {"timeout_periods": 0}, {"b2": -1.0},
                   {"n_neurons": 29}, {"width0": 20.0}, {"kind": 3}, {"variant": 2}):
        bad = L.Config(**{**good.__dict__, **change})
        assert _c_check(clink, bad) == L.E_RANGE, change
    G = list(good.gains)
    G[K.G_TLIM] = -1.0  # a negative actuator limit
    assert _c_check(clink, L.Config(**{**good.__dict__, "gains": tuple(G)})) == L.E_RANGE
    # the adaptation is a choice (no range row): the lumped one is taken, any other value refused
    lumped = _config("abhsmc", **{str(K.G_ADAPT): K.ADAPT_LUMPED})
    assert _c_check(clink, lumped) == L.E_OK
    for adapt in (2.0, 0.5, -1.0):
        assert _c_check(clink, _config("abhsmc", **{str(K.G_ADAPT): adapt})) == L.E_RANGE, adapt


def test_the_layout_numbers_are_the_kernels(clink):
    """The link's gain vector is the kernel's whole vector (generated, not written by hand), on both sides:
    the Python codec's and the C codec's CONFIG payload hold 40 bytes of settings and NG float32 gains."""
    assert (L.NG, L.G_TLIM) == (K.NG, K.G_TLIM)
    clink.link_payload_length.argtypes = [ctypes.c_uint8]
    assert clink.link_payload_length(L.T_CONFIG) == 40 + 4 * K.NG
    cfg = _config("abhsmc", **{str(K.G_B2_MIN): 0.375})
    got = L.decode(L.encode(cfg)[1:-1])[1].gains
    assert len(got) == K.NG and got == tuple(float(np.float32(g)) for g in cfg.gains)
    _, _, body = c_decode(clink, L.encode(cfg)[1:-1])
    gains = struct.unpack_from(f"<{K.NG}f", body.raw, 40)  # link_config_t: 40 bytes, then the gains
    assert gains[K.G_B2_MIN] == 0.375 and gains[K.G_TLIM] == math.inf
