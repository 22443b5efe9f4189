"""The simulated Arduino Mega 2560: a driver of the simavr runner (``firmware/simavr/runner.c``).

The runner runs the firmware's ELF on libsimavr's ATmega2560 and speaks a line protocol on its
standard input and output (documented in ``runner.c``).  :class:`SimulatedMega` starts it, writes
bytes to the chip's UART0, sets the wheel speeds its encoder inputs see, runs it for a number of
cycles or until it has sent a number of frames, and returns what happened: the frames it sent, the
I2C transactions to the ESP32's address, and the control steps timed on the step pin.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from firmware import link as L


class ChipError(RuntimeError):
    """The simulated chip or its runner failed (crashed, stopped, or did not answer in time)."""


@dataclass
class Events:
    """What a run of the chip produced.

    Attributes
    ----------
    blocks : list of bytes
        UART0 blocks (COBS, between 0x00 delimiters) in the order sent.
    i2c : list of bytes
        I2C write transactions to the ESP32's address.
    pulses : list of (int, int)
        Control steps: cycles at which the step pin rose and fell.
    cycle : int
        The chip's cycle counter at the end.
    result : str
        ``ok``, ``timeout`` (the frames did not come within the cycles), ``crashed`` or ``done``.
    bytes_in : int
        Bytes delivered to the chip's receiver so far; ``queued``: bytes still waiting for its XON.
    """

    blocks: list[bytes] = field(default_factory=list)
    i2c: list[bytes] = field(default_factory=list)
    pulses: list[tuple[int, int]] = field(default_factory=list)
    cycle: int = 0
    result: str = "ok"
    bytes_in: int = 0
    queued: int = 0

    def messages(self, errors: list[int] | None = None) -> list:
        """The decoded ``(seq, message)`` of the blocks; bad ones are left out (their codes in ``errors``)."""
        out = []
        for b in self.blocks:
            try:
                out.append(L.decode(b))
            except L.LinkError as exc:
                if errors is not None:
                    errors.append(exc.code)
        return out


class SimulatedMega:
    """One simulated ATmega2560 running the firmware ``elf`` at ``f_cpu_hz``.

    Parameters
    ----------
    elf : path
        The firmware (``firmware/mega2560/build/abhsmc_mega2560.elf``).
    runner : path
        The runner executable (``firmware/simavr/build/abhsmc_simavr``).
    f_cpu_hz : int
        Clock of the simulated chip [Hz].
    own_group : bool
        Start the runner in a process group of its own, so a Ctrl-C or SIGTERM meant for the program that
        drives it leaves it running until that program closes it (at the end of its input it exits).
    """

    def __init__(self, elf: Path, runner: Path, f_cpu_hz: int = 16_000_000, own_group: bool = False):
        self.f_cpu_hz = int(f_cpu_hz)
        for what, p in (("firmware", elf), ("simavr runner", runner)):
            if not Path(p).is_file():
                raise ChipError(f"the {what} {p} does not exist; build it with `abhsmc firmware build`")
        #: every control step seen on the step pin since the start: (rise, fall) cycles
        self.pulses: list[tuple[int, int]] = []
        #: the cycles at which the step pin rose (a step started), since the start
        self.rises: list[int] = []
        #: the encoder counts (right, left) the inputs were last told to reach (:meth:`encoders_to`)
        self.encoder_target: tuple[float, float] = (0.0, 0.0)
        self._p = subprocess.Popen([str(runner), str(elf), str(self.f_cpu_hz)], stdin=subprocess.PIPE,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1,
                                   start_new_session=own_group)

    def __enter__(self) -> SimulatedMega:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._p.poll() is None:
            try:
                self._p.stdin.write("Q\n")
                self._p.stdin.flush()
                self._p.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self._p.kill()
                self._p.wait()
        for s in (self._p.stdin, self._p.stdout, self._p.stderr):
            if s is not None:
                try:
                    s.close()
                except OSError:  # a runner that died leaves unsent bytes in a broken pipe
                    pass

    def _send(self, line: str) -> None:
        try:
            self._p.stdin.write(line + "\n")
            self._p.stdin.flush()
        except OSError:
            raise ChipError(f"the simavr runner stopped: {self._p.stderr.read()[-2000:]}") from None

    def write(self, data: bytes) -> None:
        """Queue bytes for the chip's UART0 receiver (delivered at the baud rate as XON allows)."""
        if data:
            self._send("W " + data.hex())

    def write_broken(self, data: bytes) -> None:
        """Queue bytes the receiver gets with a framing error each (a broken stop bit: line noise, or a line
        held low, which the receiver reads as 0x00)."""
        if data:
            self._send("B " + data.hex())

    def send(self, msg, seq: int = 0) -> None:
        """Queue one link frame (:mod:`firmware.link`)."""
        self.write(L.encode(msg, seq))

    def set_wheels(self, right_rad_s: float, left_rad_s: float, counts_per_rev: int) -> None:
        """Wheel speeds [rad/s] the encoder inputs follow (x4 quadrature, ``counts_per_rev`` per turn)."""
        self._send(f"E {float(right_rad_s)!r} {float(left_rad_s)!r} {int(counts_per_rev)}")

    def encoders_to(self, cycle: int, right_counts: float, left_counts: float) -> None:
        """Move the encoder inputs at a steady rate so they read these counts at chip cycle ``cycle``."""
        self._send(f"A {int(cycle)} {float(right_counts)!r} {float(left_counts)!r}")
        self.encoder_target = (float(right_counts), float(left_counts))

    def _events(self) -> Events:
        ev = Events()
        while True:
            line = self._p.stdout.readline()
            if not line:
                raise ChipError(f"the simavr runner stopped: {self._p.stderr.read()[-2000:]}")
            tag, _, rest = line.rstrip("\n").partition(" ")
            if tag == "U":
                ev.blocks.append(bytes.fromhex(rest))
            elif tag == "I":
                ev.i2c.append(bytes.fromhex(rest))
            elif tag == "R":
                self.rises.append(int(rest))
            elif tag == "P":
                a, b = rest.split()
                ev.pulses.append((int(a), int(b)))
            elif tag == "D":
                cyc, res, nin, nq = rest.split()
                ev.cycle, ev.result, ev.bytes_in, ev.queued = int(cyc), res, int(nin), int(nq)
                self.pulses.extend(ev.pulses)
                if res in ("crashed", "done"):
                    raise ChipError(f"the simulated chip {'crashed' if res == 'crashed' else 'stopped'} at "
                                    f"cycle {cyc}")
                return ev

    def run_cycles(self, cycles: int) -> Events:
        """Run the chip for ``cycles`` clock cycles."""
        self._send(f"C {int(cycles)}")
        return self._events()

    def run_frames(self, frames: int, max_cycles: int) -> Events:
        """Run until the chip has sent ``frames`` UART blocks, or ``max_cycles`` passed (``result`` timeout)."""
        self._send(f"F {int(frames)} {int(max_cycles)}")
        return self._events()

    def run_flood(self, frames: int, bytes_per_s: float, seed: int, max_cycles: int) -> Events:
        """As :meth:`run_frames` while random bytes pour into the receiver at ``bytes_per_s``."""
        self._send(f"R {int(frames)} {float(bytes_per_s)!r} {int(seed)} {int(max_cycles)}")
        return self._events()

    def seconds(self, cycles: int) -> float:
        return cycles / self.f_cpu_hz
