"""Building the Mega 2560 firmware (avr-gcc) and the simavr runner (gcc + libsimavr).

Both are plain Makefiles (``firmware/mega2560/Makefile``, ``firmware/simavr/Makefile``); this module
checks the toolchain first, so a missing one is named with the ``apt-get install`` line that brings it,
and runs them into one build directory.
"""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import firmware

#: the source tree of the boards
FIRMWARE_DIR = Path(firmware.__file__).resolve().parent
#: where ``abhsmc firmware build`` puts its products unless told otherwise
DEFAULT_BUILD_DIR = FIRMWARE_DIR / "build"
#: RBF neurons the firmware has room for unless told otherwise (the paper's 30)
DEFAULT_NEURONS = 30
#: Debian packages of the two builds (the test command installs them too)
APT_PACKAGES = ("make", "gcc", "gcc-avr", "avr-libc", "binutils-avr", "simavr", "libsimavr-dev")

# (what, how it is found, the packages that bring it)
_TOOLS = (
    ("make", ("exe", "make"), "make"),
    ("the AVR C compiler avr-gcc", ("exe", "avr-gcc"), "gcc-avr avr-libc binutils-avr"),
    ("avr-objcopy and avr-size", ("exe", "avr-objcopy"), "binutils-avr"),
    ("the AVR C library (avr-libc)", ("file", "/usr/lib/avr/include/avr/io.h"), "avr-libc"),
    ("a host C compiler", ("exe", "cc"), "gcc"),
    ("the simavr headers", ("file", "/usr/include/simavr/sim_avr.h"), "libsimavr-dev"),
)


class BuildError(RuntimeError):
    """A tool is missing or a build failed; the message says which and what to do."""


@dataclass(frozen=True)
class Products:
    """The built files."""

    elf: Path
    hex: Path
    runner: Path
    neurons: int


def missing_tools() -> list[str]:
    """One line per missing tool, each with the command that installs it."""
    out = []
    for what, (how, name), pkgs in _TOOLS:
        ok = shutil.which(name) is not None if how == "exe" else Path(name).is_file()
        if not ok:
            out.append(f"{what} is missing: sudo apt-get install {pkgs}")
    if not any(Path(d, "libsimavr.so").exists() for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu",
                                                            "/usr/lib", "/usr/local/lib")):
        out.append("the simavr library is missing: sudo apt-get install simavr libsimavr-dev")
    return out


def products(build_dir: Path = DEFAULT_BUILD_DIR, neurons: int = DEFAULT_NEURONS) -> Products:
    """Where :func:`build` puts its files for ``neurons`` (whether they exist or not)."""
    fw = Path(build_dir) / ("mega2560" if neurons == DEFAULT_NEURONS else f"mega2560-n{neurons}")
    return Products(elf=fw / "abhsmc_mega2560.elf", hex=fw / "abhsmc_mega2560.hex",
                    runner=Path(build_dir) / "simavr" / "abhsmc_simavr", neurons=neurons)


def _make(src: Path, build: Path, extra: list[str]) -> None:
    try:
        res = subprocess.run(["make", "-C", str(src), f"BUILD={build}", *extra], capture_output=True, text=True,
                             timeout=600)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise BuildError(f"make in {src} could not run: {exc}") from None
    if res.returncode != 0:
        tail = "\n".join((res.stdout + res.stderr).strip().splitlines()[-15:])
        raise BuildError(f"the build in {src} failed:\n{tail}")


def build(build_dir: Path = DEFAULT_BUILD_DIR, neurons: int = DEFAULT_NEURONS,
          progress: Callable[[str], None] | None = None) -> Products:
    """Build the firmware (for ``neurons`` RBF neurons) and the simavr runner into ``build_dir``."""
    missing = missing_tools()
    if missing:
        raise BuildError("cannot build the firmware:\n  " + "\n  ".join(missing))
    if not (isinstance(neurons, int) and 1 <= neurons <= 64):
        raise BuildError(f"neurons must be an integer in [1, 64], got {neurons!r}")
    p = products(Path(build_dir).resolve(), neurons)
    say = progress or (lambda _msg: None)
    say(f"[1/2] firmware for the ATmega2560 ({neurons} neurons, avr-gcc) -> {p.elf}")
    _make(FIRMWARE_DIR / "mega2560", p.elf.parent, [f"NEURONS={neurons}"])
    say(f"[2/2] simavr runner (gcc, libsimavr) -> {p.runner}")
    _make(FIRMWARE_DIR / "simavr", p.runner.parent, [])
    return p


def ensure_built(build_dir: Path = DEFAULT_BUILD_DIR, neurons: int = DEFAULT_NEURONS,
                 progress: Callable[[str], None] | None = None) -> Products:
    """:func:`build` (make rebuilds only what changed)."""
    return build(build_dir, neurons, progress)
