"""Bad frames on the simulated ATmega2560: random bytes, truncated frames, bad CRC, wrong version,
NaN and infinite payloads, gains out of range and a flood at full baud never reset or stall the
firmware; each is counted by kind, and none changes the torques."""

from __future__ import annotations

import math
import random
import struct

import pytest

from firmware import link as L
from pil.chip import SimulatedMega
from pil.loop import query_status

F_CPU = 16_000_000
PERIOD_US = 10_000
P_CYC = PERIOD_US * F_CPU // 1_000_000


def bhsmc_config() -> L.Config:
    from controller.gains import gains_from_dict

    G = gains_from_dict("bhsmc", None).to_array("corrected")
    return L.Config(kind=0, variant=1, n_neurons=0, period_us=PERIOD_US, gains=tuple(float(g) for g in G),
                    b1=0.19 / (0.07 * 3.818), b2=1 / (0.07 * 10), timeout_periods=5, telemetry_every=10)


def states(n: int) -> list[L.State]:
    """A robot off the paper's line, a different pose each period."""
    out = []
    for k in range(n):
        t = 0.01 * k
        out.append(L.State(t_ms=10 * k, xm=(-0.2 + 0.1 * t, 0.2, 0.05 * k % 1.0, 0.1, -0.02 * k % 0.3),
                           ref=(0.25 * t, 0.25 * t, math.pi / 4, 0.25, 0.25, 0.0, 0.0, 0.0, 0.0), v_r=0.35))
    return out


def start(chip: SimulatedMega, cfg: L.Config) -> None:
    chip.send(cfg, 0)
    s = query_status(chip, 1)
    assert s.configured and s.frames_bad == 0
    for _ in range(3):  # in step with the timer: each STATE goes right after a step's answer
        if any(isinstance(m, L.Output) for _, m in chip.run_frames(1, F_CPU).messages()):
            return
    raise AssertionError("no control step")


def drive(chip, sts, before=lambda k: b"", cfg=None):
    """Send each period's STATE (after the bytes ``before(k)``); the OUTPUT of every period."""
    start(chip, cfg or bhsmc_config())
    outs = []
    for k, st in enumerate(sts):
        chip.write(before(k))
        chip.send(st, k & 0xFF)
        ev = chip.run_frames(1, 3 * P_CYC)
        o = [m for _, m in ev.messages() if isinstance(m, L.Output)]
        assert ev.result == "ok" and len(o) == 1, (k, ev.result)
        outs.append(o[0])
    return outs


def on_time(pulses: list[tuple[int, int]]) -> None:
    """Every step starts on its tick: within 1 ms (a frame being checked when the tick comes) of
    ``first + n P``, none missing (the period is the timer's, whatever comes in)."""
    r0 = pulses[0][0]
    for n, (rise, _fall) in enumerate(pulses):
        assert abs(rise - (r0 + n * P_CYC)) < P_CYC // 10, (n, rise - (r0 + n * P_CYC))


def recrc(pkt: bytes) -> bytes:
    return pkt[:-2] + struct.pack("<H", L.crc16(pkt[:-2]))


def bad_inputs(rng: random.Random) -> list[tuple[int, bytes]]:
    """(error kind the board must count, the bytes on the wire) of every bad-frame kind."""
    st = L.State(0, (0.1,) * 5, (0.2,) * 9)
    pkt = L.packet(st, 9)
    wrap = lambda p: b"\x00" + L.cobs_encode(p) + b"\x00"  # noqa: E731
    big_gains = list(bhsmc_config().gains)
    big_gains[13] = 2.0  # G_STEER_MAX
    big = L.Config(**{**bhsmc_config().__dict__, "gains": tuple(big_gains)})
    out = [
        (L.E_CRC, wrap(pkt[:-1] + bytes([pkt[-1] ^ 0xFF]))),
        (L.E_VERSION, wrap(recrc(bytes([7]) + pkt[1:]))),
        (L.E_NONFINITE, wrap(recrc(pkt[:3] + struct.pack("<I", 0) + struct.pack("<f", math.nan) + pkt[11:]))),
        (L.E_NONFINITE, wrap(recrc(pkt[:43] + struct.pack("<f", math.inf) + pkt[47:]))),
        (L.E_LENGTH, wrap(recrc(pkt[:30] + pkt[-2:]))),
        (L.E_TYPE, wrap(recrc(pkt[:1] + b"\x55" + pkt[2:]))),
        (L.E_TYPE, L.encode(L.Output(0, 0, 0, 0, 0, (9.0, 9.0), (0, 0), (0.0, 0.0), 0, 0))),  # board -> host type
        (L.E_RANGE, L.encode(L.Gain(13, 2.0))),  # steer_max beyond 84 deg
        (L.E_RANGE, L.encode(L.Gain(0, -1.0))),  # a1 <= 0
        (L.E_RANGE, L.encode(L.Gain(24, 5.0))),  # the neuron count needs a new CONFIG
        (L.E_RANGE, L.encode(big)),  # a CONFIG with steer_max out of range: the old one stays
        (L.E_OVERFLOW, b"\x00" + bytes([0x42]) * 400 + b"\x00"),
    ]
    truncated = L.encode(st, 3)[:-12]  # cut: the next frame's leading 0x00 ends it
    out.append((_py_error(truncated[1:]), truncated))
    for _ in range(6):  # random bytes without a delimiter: one block, classified as the codec does
        blk = bytes(rng.randrange(1, 256) for _ in range(rng.randrange(1, 150)))
        out.append((_py_error(blk), blk))
    return out


def _py_error(block: bytes) -> int:
    try:
        L.decode(block)
    except L.LinkError as exc:
        return exc.code
    raise AssertionError("a valid block among the bad ones")


@pytest.fixture
def chip(mega_build):
    with SimulatedMega(mega_build.elf, mega_build.runner, F_CPU) as c:
        yield c


@pytest.fixture(scope="module")
def clean_torques(mega_build):
    with SimulatedMega(mega_build.elf, mega_build.runner, F_CPU) as c:
        return [o.torque_nm for o in drive(c, states(40))]


def test_bad_frames_are_counted_and_change_no_torque(chip, clean_torques):
    bads = bad_inputs(random.Random(11))
    sent: list[int] = []

    def before(k: int) -> bytes:
        if k % 2:  # every other period, the next bad input, then the period's valid STATE
            kind, data = bads[(k // 2) % len(bads)]
            sent.append(kind)
            return data
        return b""

    outs = drive(chip, states(40), before)
    assert [o.torque_nm for o in outs] == clean_torques  # bit for bit
    assert all(o.status == L.ST_CONFIGURED and o.age_periods == 0 for o in outs)
    assert [o.step for o in outs] == list(range(outs[0].step, outs[0].step + 40))  # no step lost, no reset
    on_time(chip.pulses[-40:])
    st = query_status(chip, 2)
    assert st.reset_flags == 1  # power-on only: the watchdog never fired
    assert st.overruns == 0 and st.timeouts == 0
    for kind in range(1, len(L.ERRORS)):
        assert st.bad[kind] == sent.count(kind), L.ERRORS[kind]
    assert st.frames_bad == len(sent) >= 19


def test_a_valid_gain_does_change_the_torques(chip, clean_torques):
    # the control of the test above: the comparison sees a gain that is taken
    outs = drive(chip, states(40), lambda k: L.encode(L.Gain(1, 14.0)) if k == 10 else b"")
    got = [o.torque_nm for o in outs]
    assert got[:10] == clean_torques[:10]
    assert all(a != b for a, b in zip(got[10:], clean_torques[10:], strict=True))  # from the step it came before
    assert query_status(chip, 2).gains_applied == 1


def test_a_broken_byte_between_frames_is_counted_and_the_next_frame_is_taken(chip, clean_torques):
    # a line held low or noise between two frames reads as 0x00 with a framing error: an empty block,
    # counted as a broken byte; the frame after it is whole and must be taken (its CRC vouches for it)
    sent = 0

    def before(k: int) -> bytes:
        nonlocal sent
        if k % 3 == 1:
            chip.write_broken(b"\x00" if k % 2 else b"\x00\x00")
            sent += 1 if k % 2 else 2
        return b""

    outs = drive(chip, states(40), before)
    assert [o.torque_nm for o in outs] == clean_torques  # every STATE taken, bit for bit
    assert all(o.status == L.ST_CONFIGURED and o.age_periods == 0 for o in outs), outs
    st = query_status(chip, 2)
    assert st.bad[L.E_OVERFLOW] == sent == 19 and st.frames_bad == sent, st


def test_a_flood_at_full_baud_brakes_on_time_out_and_the_link_recovers(chip, clean_torques):
    sts = states(40)
    drive(chip, sts[:10])
    outs = []
    for _ in range(30):  # 100,000 random bytes/s: every byte time of 1 Mbaud 8N1 is taken
        ev = chip.run_flood(1, 100_000.0, seed=5, max_cycles=3 * P_CYC)
        outs += [m for _, m in ev.messages() if isinstance(m, L.Output)]
    assert len(outs) >= 28  # one answer per period (an answer may be lost in the flood: both ways)
    on_time(chip.pulses[-30:])
    late = [o for o in outs if o.age_periods >= 5]
    assert late and all(o.status & L.ST_BRAKE and o.status & L.ST_TIMEOUT and o.torque_nm == (0.0, 0.0) for o in late)
    st = query_status(chip, 3)
    assert st.reset_flags == 1 and st.timeouts == 1 and st.frames_bad > 100
    again = []
    for k, s in enumerate(sts[10:]):  # the link is back: the same torques as without the flood
        chip.send(s, k)
        ev = chip.run_frames(1, 3 * P_CYC)
        again += [m for _, m in ev.messages() if isinstance(m, L.Output)]
    assert [o.torque_nm for o in again[1:]] == clean_torques[11:]


def test_a_gain_checked_in_the_slack_of_a_long_step_does_not_delay_the_next(mega_build):
    """ABHSMC with 30 neurons at the firmware's 16 ms takes most of the period; a GAIN frame that comes
    with each STATE is checked against the whole gain range table in what is left, and every step still
    starts on its tick (the check once read the table from flash for each of the 40 gains: some 7 ms, and
    the next step started that much late)."""
    from controller.gains import gains_from_dict
    from controller.kernel_abi import G_C1

    period_us = 16_000
    p_cyc = period_us * F_CPU // 1_000_000
    gains = tuple(float(g) for g in gains_from_dict("abhsmc", None).to_array("corrected"))
    cfg = L.Config(kind=1, variant=1, n_neurons=30, period_us=period_us, gains=gains, b1=0.19 / (0.07 * 3.818),
                   b2=1 / (0.07 * 10), width0=1.0, timeout_periods=5)
    with SimulatedMega(mega_build.elf, mega_build.runner, F_CPU) as chip:
        chip.send(cfg, 0)
        assert query_status(chip, 1).configured
        for _ in range(3):
            if any(isinstance(m, L.Output) for _, m in chip.run_frames(1, F_CPU).messages()):
                break
        outs = []
        for k, st in enumerate(states(12)):
            chip.write(L.encode(L.Gain(G_C1, 50.0 + (k % 2))))  # c1 50, 51, 50, ...
            chip.send(st, k & 0xFF)
            ev = chip.run_frames(1, 3 * p_cyc)
            outs += [m for _, m in ev.messages() if isinstance(m, L.Output)]
        assert len(outs) == 12
        status = query_status(chip, 2)
    assert status.gains_applied == 12 and status.overruns == 0, status
    assert all(not (o.status & (L.ST_OVERRUN | L.ST_BRAKE)) and o.age_periods == 0 for o in outs), outs
    assert max(o.step_cycles for o in outs) > p_cyc // 2  # the step does take most of the period
    r0 = chip.pulses[-12][0]
    for n, (rise, _fall) in enumerate(chip.pulses[-12:]):
        assert abs(rise - (r0 + n * p_cyc)) < p_cyc // 20, (n, rise - (r0 + n * p_cyc))


def test_a_braked_step_sends_its_status_alone_not_a_zero_state(mega_build):
    """While the link is lost the chip brakes and has no measured state: its telemetry is the status frame
    alone (braking, link lost), which the ESP32 does not post as a sample, instead of motion and error
    frames of zeros (a spike to v = 0 and e = -reference on the page at every link loss)."""
    import dataclasses

    from firmware.common import i2c_frame as F

    cfg = dataclasses.replace(bhsmc_config(), telemetry_every=1)
    with SimulatedMega(mega_build.elf, mega_build.runner, F_CPU) as chip:
        drive(chip, states(8), cfg=cfg)
        frames = []
        for _ in range(12):  # no STATE: the link times out after 5 periods and the chip brakes
            ev = chip.run_frames(1, 3 * P_CYC)
            frames += [F.decode(b) for b in ev.i2c]
    by_seq: dict[int, list] = {}
    for f in frames:
        by_seq.setdefault(f.seq, []).append(f)
    braked = {s: fs for s, fs in by_seq.items() if any(f.flags & F.FLAG_BRAKING for f in fs)}
    live = {s: fs for s, fs in by_seq.items() if s not in braked}
    assert len(braked) >= 5 and live, (len(braked), len(live))
    assert all([f.kind for f in fs] == [F.KIND_STATUS] and fs[0].flags & F.FLAG_LINK_LOST for fs in braked.values())
    assert all(sorted(f.kind for f in fs) == sorted((F.KIND_MOTION, F.KIND_ERRORS, F.KIND_STATUS))
               for fs in live.values())


@pytest.mark.parametrize("controller_id", ["rbfn_sosmc", "abhsmc"])
def test_after_a_link_loss_the_law_starts_afresh(mega_build, controller_id):
    """A link lost long enough to brake is a new start, as a fault is for the navigator on the computer:
    the super-twisting integrators, the state predictor and the network restart from their initial values,
    so the first steps after the link returns are those of a chip just configured (bit for bit), not a
    kick from the integrators wound up before the loss."""
    from controller.controllers import KIND_OF
    from controller.gains import gains_from_dict

    g = gains_from_dict(controller_id, None)
    period_us = 16_000  # 30 neurons: the firmware's period (docs/firmware.md)
    p_cyc = period_us * F_CPU // 1_000_000
    cfg = L.Config(kind=KIND_OF[controller_id], variant=1, n_neurons=int(g.n_neurons), period_us=period_us,
                   gains=tuple(float(v) for v in g.to_array("corrected")), b1=0.19 / (0.07 * 3.818),
                   b2=1 / (0.07 * 10), width0=float(g.width0), timeout_periods=5)
    sts = states(30)

    def run(chip, seq0):
        outs = []
        for k, st in enumerate(sts[:10]):
            chip.send(st, (seq0 + k) & 0xFF)
            ev = chip.run_frames(1, 3 * p_cyc)
            outs += [m for _, m in ev.messages() if isinstance(m, L.Output)]
        return outs

    with SimulatedMega(mega_build.elf, mega_build.runner, F_CPU) as fresh:
        start(fresh, cfg)
        first = run(fresh, 0)
    with SimulatedMega(mega_build.elf, mega_build.runner, F_CPU) as chip:
        start(chip, cfg)
        for k, st in enumerate(sts[10:]):  # 20 periods of control: the integrators and the network move
            chip.send(st, k)
            chip.run_frames(1, 3 * p_cyc)
        lost = []
        for _ in range(8):  # no STATE: the link times out after 5 periods and the chip brakes
            lost += [m for _, m in chip.run_frames(1, 3 * p_cyc).messages() if isinstance(m, L.Output)]
        assert any(o.status & L.ST_TIMEOUT for o in lost), lost
        again = run(chip, 100)
        assert query_status(chip, 2).timeouts == 1
    assert all(o.age_periods == 0 and not o.status & L.ST_BRAKE for o in first + again)
    assert [o.torque_nm for o in again] == [o.torque_nm for o in first]


def test_wheel_speeds_are_measured_over_the_time_between_reads(chip):
    """The encoders turn at a steady rate; every other step starts late (a GAIN frame is being checked
    when its tick comes). The speeds the chip reports are right for the late steps and for the steps after
    them, not the counts of a longer or shorter span divided by one nominal period."""
    from controller.gains import gains_from_dict
    from controller.kernel_abi import G_C1

    right, left = 40.0, -25.0  # [rad/s]
    cfg = bhsmc_config()
    c1 = float(gains_from_dict("bhsmc", None).to_array("corrected")[G_C1])
    gain_wire = len(L.encode(L.Gain(G_C1, c1)))
    chip.set_wheels(right, left, cfg.counts_per_rev)
    start(chip, cfg)
    outs, late = [], []
    for k, st in enumerate(states(16)):
        chip.send(st, k)
        ev = chip.run_frames(1, 3 * P_CYC)
        outs += [m for _, m in ev.messages() if isinstance(m, L.Output)]
        rise = chip.pulses[-1][0]
        if k % 2 == 0:  # the GAIN's last byte comes 0.1 ms before the next tick: its check holds the step
            lead = int((gain_wire * 11e-6 + 1e-4) * F_CPU)
            chip.run_cycles(rise + P_CYC - lead - ev.cycle)
            chip.write(L.encode(L.Gain(G_C1, c1)))
            late.append(rise + P_CYC)
    delays = [r - t for (r, _f) in chip.pulses for t in late if 0 <= r - t < P_CYC // 2]
    assert len(delays) >= 7 and min(delays) > F_CPU * 3e-4, delays  # the steps did start late (> 0.3 ms)
    quantum = 2 * math.pi / cfg.counts_per_rev / (PERIOD_US * 1e-6)  # one count in one period [rad/s]
    for o in outs[1:]:
        assert abs(o.wheel_rad_s[0] - right) < 1.5 * quantum and abs(o.wheel_rad_s[1] - left) < 1.5 * quantum, o


def test_the_first_wheel_speeds_after_a_config_are_timed_in_the_new_period(chip):
    """A CONFIG that comes 15 ms into a 20 ms period (the period before any CONFIG) and sets 10 ms: the
    first step after it reports the wheels' speeds, not the counts since the last read of the old period
    divided by one new period (110 rad/s for 40 once)."""
    right, left = 40.0, -25.0  # [rad/s]
    cfg = bhsmc_config()
    chip.set_wheels(right, left, cfg.counts_per_rev)
    ev = chip.run_frames(1, F_CPU)  # a step of the 20 ms period before any CONFIG
    assert any(isinstance(m, L.Output) for _, m in ev.messages()), ev.result
    rise = chip.pulses[-1][0]
    chip.run_cycles(rise + int(0.015 * F_CPU) - ev.cycle)
    chip.send(cfg, 0)
    outs = []
    for _ in range(4):
        outs += [m for _, m in chip.run_frames(1, 3 * P_CYC).messages() if isinstance(m, L.Output)]
    assert len(outs) == 4 and all(o.status & L.ST_CONFIGURED for o in outs), outs
    quantum = 2 * math.pi / cfg.counts_per_rev / (PERIOD_US * 1e-6)  # one count in one period [rad/s]
    for o in outs:
        assert abs(o.wheel_rad_s[0] - right) < 1.5 * quantum and abs(o.wheel_rad_s[1] - left) < 1.5 * quantum, o

