"""Build the control law for the ATmega2560 and count its cycles per step under simavr.

Used by ``bench/bench_firmware.py`` and the firmware tests. :func:`measure` writes a table of cases
(gains, measured state, reference, controller state) as ``cases.h``, builds ``firmware/law/avr/law_cycles.c``
with the law for the chip (avr-gcc, float32, avr-libc's libm), runs it under simavr with
``law_cycles_runner`` (built against libsimavr) and returns per case the cycles of the step's two halves
as the board runs them (``law_output``, the torques, then ``law_update``) and the outputs the chip computed, plus the law's flash and SRAM (avr-size of a minimal program around the law,
and the stack peak the harness measured by painting the free SRAM).

Toolchain (Debian): ``apt-get install gcc-avr avr-libc binutils-avr simavr libsimavr-dev libelf-dev gcc``.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
LAW_DIR = REPO / "firmware" / "law"
AVR_DIR = LAW_DIR / "avr"
F_CPU_HZ = 16_000_000
MCU = "atmega2560"
APT = "apt-get install gcc-avr avr-libc binutils-avr simavr libsimavr-dev gcc"
#: compiler flags of the chip's builds
AVR_CFLAGS = ("-std=gnu99", "-O2", f"-mmcu={MCU}", f"-DF_CPU={F_CPU_HZ}UL", "-DLAW_FLOAT32", "-Wall", "-Wextra")
KINDS = {"bhsmc": 0, "abhsmc": 1, "rbfn_sosmc": 2}
VARIANTS = {"literal": 0, "corrected": 1}


class ToolchainMissing(RuntimeError):
    """A program of the AVR toolchain or simavr is not installed."""


def _tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise ToolchainMissing(f"{name} not found: install the AVR toolchain and simavr with `{APT}`")
    return path


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:3])} ... failed:\n{r.stdout}\n{r.stderr}")
    return r


def build_runner(out_dir: Path) -> Path:
    """Compile the simavr runner (host gcc against libsimavr)."""
    exe = out_dir / "law_cycles_runner"
    if not Path("/usr/include/simavr/sim_avr.h").exists():
        raise ToolchainMissing(f"simavr headers not found: `{APT}`")
    _run([_tool("gcc"), "-O2", "-Wall", "-o", str(exe), str(AVR_DIR / "law_cycles_runner.c"),
          "-lsimavr"])
    return exe


@dataclasses.dataclass
class Case:
    """One input of law_step (float64 values; the chip gets them rounded to float32)."""

    xm: np.ndarray
    ref: np.ndarray
    W: np.ndarray  # (2, m)
    C: np.ndarray  # (D_MAX, m)
    B: np.ndarray  # (m,)
    st: np.ndarray  # (N_ST,) controller state, slots ST_* of controller/kernel_abi.py


def make_cases(cid: str, variant: str, m: int, n: int, seed: int, wide_fraction: float = 0.25,
               lumped: bool = False) -> list[Case]:
    """Random cases: operating states (small errors, moderate weights) and a fraction of wide ones
    (heading errors up to 180 deg, weights beyond the projection ball, centres and widths at their
    bounds) that take the law's longer branches (gate, projection rescaling, clips).  ``lumped``: the
    controller state of the lumped adaptation too (a started predictor near the measurement, an adapted b2;
    the first case not started)."""
    from controller import kernel_abi as K

    rng = np.random.default_rng(seed)
    cases = []
    mm = max(m, 1)
    for k in range(n):
        wide = k < round(wide_fraction * n)
        x, y = rng.uniform(-3, 3, 2)
        th = rng.uniform(-math.pi, math.pi)
        perr, herr = (0.5, math.pi) if wide else (0.05, 0.5)
        if variant == "literal" and not wide:
            # keep the literal law away from its singular headings (flaw 1: den = 0 at -84.8, 95.2 deg)
            th = math.radians(5.2) + rng.uniform(-1.2, 1.2) + (math.pi if rng.random() < 0.5 else 0.0)
        xm = np.array([x, y, th, rng.uniform(-1, 1), rng.uniform(-2, 2)])
        ref = np.array([x + rng.normal(0, perr), y + rng.normal(0, perr), th + rng.uniform(-herr, herr),
                        *rng.uniform(-0.5, 0.5, 2), rng.normal(0, 1), *rng.normal(0, 1, 3)])
        W = rng.normal(0, 8.0 if wide else 0.5, (2, mm))
        C = rng.uniform(-1.5, 1.5, (6, mm))
        B = rng.uniform(0.3, 3.0, mm)
        if wide:
            hot = rng.random(mm) < 0.3
            C[:, hot] = np.sign(C[:, hot]) * 9.99
            B[rng.random(mm) < 0.2] = 9.99
        if k == 0:
            # 1.5 m behind the reference on its heading: S2 ~ -400, so 1 + gamma_c S2 dt <= 0 at 50 Hz and
            # eq. 43 flips or zeroes every centre (the fast path's longest branch: its scales multiplied in)
            ref[2] = th
            ref[0], ref[1] = x + 1.5 * math.cos(th), y + 1.5 * math.sin(th)
            ref[3], ref[4], ref[5] = 0.25 * math.cos(th), 0.25 * math.sin(th), 0.0
        st = np.zeros(K.N_ST)
        st[[K.ST_V_POS, K.ST_V_HEAD]] = rng.normal(0, 2.0, 2)
        if lumped and k > 0:
            st[[K.ST_V_HAT, K.ST_W_HAT]] = xm[3:5] + rng.normal(0, 0.05, 2)
            st[K.ST_B2_HAT] = rng.uniform(0.5, 1.5)
            st[K.ST_STARTED] = 1.0
        cases.append(Case(xm, ref, W, C, B, st))
    return cases


def _f32(x: float) -> float:
    return float(np.float32(x))


def _cf(x: float) -> str:
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return f"{_f32(x)!r}f"


def _arr(a) -> str:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        return "{" + ", ".join(_cf(v) for v in a) + "}"
    return "{" + ", ".join(_arr(r) for r in a) + "}"


def cases_header(kind: int, variant: int, G: np.ndarray, b1: float, b2: float, dt: float,
                 cases: list[Case], m_cap: int) -> str:
    def pad(a, cols):
        out = np.zeros(a.shape[:-1] + (cols,))
        k = min(a.shape[-1], cols)
        out[..., :k] = a[..., :k]
        return out

    lines = ["/* cases of the cycle-count harness, written by scripts/avr_law.py */",
             "#include <math.h>", "#include <avr/pgmspace.h>", '#include "law.h"',
             f"#define N_CASES {len(cases)}", f"#define CASE_KIND {kind}", f"#define CASE_VARIANT {variant}",
             f"#define CASE_B1 {_cf(b1)}", f"#define CASE_B2 {_cf(b2)}", f"#define CASE_DT {_cf(dt)}",
             f"static const law_real CASE_G[LAW_NG] PROGMEM = {_arr(G)};",
             "typedef struct { law_real xm[5]; law_real ref[9]; law_real W[2][LAW_M_CAP];",
             "    law_real C[LAW_D_MAX][LAW_M_CAP]; law_real B[LAW_M_CAP]; law_real st[LAW_N_ST]; } law_case;",
             "static const law_case CASES[N_CASES] PROGMEM = {"]
    for c in cases:
        Bp = np.ones(m_cap)
        Bp[: min(len(c.B), m_cap)] = c.B[:m_cap]
        lines.append("  {" + ", ".join([_arr(c.xm), _arr(c.ref), _arr(pad(c.W, m_cap)), _arr(pad(c.C, m_cap)),
                                        _arr(Bp), _arr(c.st)]) + "},")
    lines.append("};")
    return "\n".join(lines) + "\n"


@dataclasses.dataclass
class Measured:
    """What one build measured on the simulated chip."""

    cycles: list[int]  # per case, the whole step (law_output + law_update), marker cost removed
    output_cycles: list[int]  # per case, law_output alone: the tick-to-torques part
    outputs: np.ndarray  # (cases, N_OUT) float32 values as float64
    codes: list[int]
    stack_bytes: int
    flash_bytes: int  # the law in a minimal program, minus that program without the law
    static_sram_bytes: int  # .data + .bss of the minimal program with one law_state
    f_cpu_hz: int

    @property
    def sram_bytes(self) -> int:
        return self.static_sram_bytes + self.stack_bytes


def _size(elf: Path) -> dict[str, int]:
    out = _run([_tool("avr-size"), "-A", str(elf)]).stdout
    sizes = {}
    for ln in out.splitlines():
        parts = ln.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


_MINIMAL = """#include "law.h"
#include <string.h>
law_state st;
volatile law_real sink;
int main(void) {
    static law_real G[LAW_NG], xm[5], ref[9], out[LAW_N_OUT];
    volatile int k = 1, v = 1;
#ifdef WITH_LAW
    law_init(&st, k, G, 1.0f);
    law_step(k, v, G, 1.0f, 1.0f, xm, ref, 0.01f, &st, out);
#endif
    sink = out[0] + G[0] + xm[0] + ref[0];
    return 0;
}
"""


def _footprint(out_dir: Path, defines: list[str]) -> tuple[int, int]:
    """(flash, static SRAM) of the law: a minimal program with it minus the same without it (flash);
    .data + .bss with it (static SRAM, which includes the one law_state)."""
    src = out_dir / "minimal.c"
    src.write_text(_MINIMAL)
    sizes = []
    for with_law in (False, True):
        elf = out_dir / f"minimal{int(with_law)}.elf"
        extra = ["-DWITH_LAW", str(LAW_DIR / "law.c")] if with_law else []
        _run([_tool("avr-gcc"), *AVR_CFLAGS, *defines, f"-I{LAW_DIR}", "-o", str(elf), str(src), *extra, "-lm"])
        sizes.append(_size(elf))
    flash = lambda s: s.get(".text", 0) + s.get(".data", 0)  # noqa: E731
    return flash(sizes[1]) - flash(sizes[0]), sizes[1].get(".data", 0) + sizes[1].get(".bss", 0)


def measure(out_dir: Path, cid: str, variant: str, G: np.ndarray, b1: float, b2: float, dt: float,
            cases: list[Case], defines: tuple[str, ...] = (), runner: Path | None = None) -> Measured:
    """Build the harness with ``defines`` (e.g. ``LAW_STRAIGHT``) and run ``cases`` on the simulated chip."""
    from controller import kernel_abi as K

    out_dir.mkdir(parents=True, exist_ok=True)
    m = int(G[K.G_N_NEURONS]) if cid != "bhsmc" else 1
    m_cap = max(m, 1)
    defs = [f"-D{d}" for d in defines] + [f"-DLAW_M_CAP={m_cap}"]
    (out_dir / "cases.h").write_text(cases_header(KINDS[cid], VARIANTS[variant], G, b1, b2, dt, cases, m_cap))
    elf = out_dir / "law_cycles.elf"
    # simavr 1.6 loads .data wrongly unless the .mmcu section (AVR_MCU) sits at 0x910000
    _run([_tool("avr-gcc"), *AVR_CFLAGS, *defs, f"-I{LAW_DIR}", f"-I{out_dir}", "-I/usr/include/simavr/avr",
          "-Wl,--section-start=.mmcu=0x910000", "-o", str(elf), str(AVR_DIR / "law_cycles.c"), str(LAW_DIR / "law.c"), "-lm"])
    runner = runner or build_runner(out_dir)
    text = _run([str(runner), str(elf)], timeout=120).stdout
    cyc, outs, codes, stack, f_cpu = [], [], [], 0, F_CPU_HZ
    for ln in text.splitlines():
        if ln.startswith("C "):
            cyc.append(int(ln[2:]))
        elif ln.startswith("R"):
            parts = ln[1:].split()
            codes.append(int(parts[0], 16))
            outs.append([struct.unpack("<f", struct.pack("<I", int(h, 16)))[0] for h in parts[1:]])
        elif ln.startswith("S"):
            stack = int(ln[1:], 16)
        elif ln.startswith("F "):
            f_cpu = int(ln[2:])
    if len(cyc) != 2 * len(cases) + 1 or len(outs) != len(cases):
        raise RuntimeError(f"the harness reported {len(cyc)} markers and {len(outs)} results for "
                           f"{len(cases)} cases:\n{text[-2000:]}")
    overhead = cyc[0]
    flash, static = _footprint(out_dir, defs)
    fwd = [c - overhead for c in cyc[1::2]]
    upd = [c - overhead for c in cyc[2::2]]
    return Measured([a + b for a, b in zip(fwd, upd, strict=True)], fwd, np.array(outs, dtype=float), codes, stack, flash,
                    static, f_cpu)


def reference_outputs(cid: str, variant: str, G: np.ndarray, b1: float, b2: float, dt: float,
                      cases: list[Case]) -> np.ndarray:
    """The Python kernel's outputs on the float32-rounded cases (what the chip was given), in float64."""
    from controller import kernel_abi as K

    r = lambda a: np.asarray(a, dtype=np.float32).astype(float)  # noqa: E731
    outs = []
    for c in cases:
        out = np.zeros(K.N_OUT)
        K.compiled_law().control_step(KINDS[cid], VARIANTS[variant], r(G), _f32(b1), _f32(b2), r(c.xm), r(c.ref), _f32(dt),
                       r(c.W), r(c.C), r(c.B), r(c.st), np.zeros(2 * K.M_MAX), np.zeros(K.D_MAX), out)
        outs.append(out)
    return np.array(outs)
