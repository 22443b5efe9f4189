"""The firmware's C law built for the host as a shared library, and its ctypes binding.

:func:`build` compiles ``firmware/law/law.c`` with gcc (float64 by default, ``float32=True`` for the
chip's float type) into a directory; :class:`CLaw` calls ``law_step`` / ``law_init`` / ``law_sync`` on
numpy arrays laid out as the Python kernel's (``W (2, m)``, ``C (D_MAX, m)``, ``B (m,)``, ``st (N_ST,)``).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

from controller.kernel_abi import D_MAX, N_OUT, N_ST, OUT_WNORM

REPO = Path(__file__).resolve().parents[2]
LAW_DIR = REPO / "firmware" / "law"
M_CAP = 64  # the host builds keep the default capacity LAW_M_MAX


def build(out_dir: Path, float32: bool = False, defines: tuple[str, ...] = ()) -> Path:
    """Compile the law into ``out_dir`` and return the shared library's path."""
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc not found: install it with `apt-get install gcc`")
    flags = ["-DLAW_FLOAT32"] if float32 else []
    flags += [f"-D{d}" for d in defines]
    name = "law" + ("32" if float32 else "64") + "".join("_" + d.lower() for d in defines) + ".so"
    lib = out_dir / name
    subprocess.run([gcc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC", "-shared",
                    "-ffp-contract=off", *flags, "-o", str(lib), str(LAW_DIR / "law.c"), "-lm"],
                   check=True, capture_output=True, text=True)
    return lib


class CLaw:
    """ctypes binding of one build of the law (see :func:`build`)."""

    def __init__(self, path: Path, float32: bool = False):
        self.float32 = float32
        real = ctypes.c_float if float32 else ctypes.c_double
        self.dtype = np.float32 if float32 else np.float64

        class State(ctypes.Structure):
            _fields_ = [("W", real * M_CAP * 2), ("C", real * M_CAP * D_MAX), ("B", real * M_CAP),
                        ("st", real * N_ST), ("q", real * M_CAP), ("h", real * M_CAP), ("sc", real), ("sb", real),
                        ("cabs", real), ("bmin_s", real), ("bmax_s", real), ("q_next", ctypes.c_int),
                        ("up", real * 6), ("up_nd", ctypes.c_int), ("up_m", ctypes.c_int), ("up_lumped", ctypes.c_int),
                        ("gate_key", real * 3), ("gate_val", real * 2), ("gate_ok", ctypes.c_int),
                        ("cfx", ctypes.c_int32 * M_CAP * D_MAX), ("cfx_scale", real), ("cfx_e", ctypes.c_int),
                        ("cfx_ok", ctypes.c_int), ("zmax", real)]

        self.State = State
        self.lib = ctypes.CDLL(str(path))
        p = ctypes.POINTER(real)
        self.lib.law_step.argtypes = [ctypes.c_int, ctypes.c_int, p, real, real, p, p, real,
                                      ctypes.POINTER(State), p]
        self.lib.law_step.restype = ctypes.c_int
        self.lib.law_output.argtypes = self.lib.law_step.argtypes
        self.lib.law_output.restype = ctypes.c_int
        self.lib.law_update.argtypes = [ctypes.POINTER(State), p]
        self.lib.law_update.restype = real
        self.lib.law_init.argtypes = [ctypes.POINTER(State), ctypes.c_int, p, real]
        self.lib.law_init.restype = ctypes.c_int
        self.lib.law_sync.argtypes = [ctypes.POINTER(State), ctypes.c_int]
        self.lib.law_flush.argtypes = [ctypes.POINTER(State), ctypes.c_int, ctypes.c_int]
        self.lib.law_exp_nonpos.argtypes = [real]
        self.lib.law_exp_nonpos.restype = real
        self._real = real

    def _ptr(self, a: np.ndarray):
        return a.ctypes.data_as(ctypes.POINTER(self._real))

    def _arr(self, field) -> np.ndarray:
        return np.ctypeslib.as_array(field)

    def new_state(self, W=None, C=None, B=None, st=None):
        """A state struct holding the given arrays (first m columns), with its derived part synced."""
        s = self.State()
        if W is not None:
            m = W.shape[1]
            self._arr(s.W)[:, :m] = W
            self._arr(s.C)[:, :m] = C
            self._arr(s.B)[:m] = B
            self._arr(s.B)[m:] = 1.0
            self.lib.law_sync(ctypes.byref(s), M_CAP)
        if st is not None:
            self._arr(s.st)[:] = st
        return s

    def read_state(self, s, m: int, nd: int = D_MAX) -> dict[str, np.ndarray]:
        """W, C, B, st of the first m neurons (the scales of the fast path multiplied in, inputs < nd)."""
        self.lib.law_flush(ctypes.byref(s), m, nd)
        return {"W": self._arr(s.W)[:, :m].astype(float), "C": self._arr(s.C)[:, :m].astype(float),
                "B": self._arr(s.B)[:m].astype(float), "st": self._arr(s.st).astype(float)}

    def step(self, kind, variant, G, b1n, b2n, xm, ref, dt, s) -> tuple[int, np.ndarray]:
        """``law_step``; returns (return code, out vector as float64)."""
        Gc = np.ascontiguousarray(G, dtype=self.dtype)
        xc = np.ascontiguousarray(xm, dtype=self.dtype)
        rc_ = np.ascontiguousarray(ref, dtype=self.dtype)
        out = np.zeros(N_OUT, dtype=self.dtype)
        rc = self.lib.law_step(kind, variant, self._ptr(Gc), b1n, b2n, self._ptr(xc), self._ptr(rc_), dt,
                               ctypes.byref(s), self._ptr(out))
        return rc, out.astype(float)

    def step_split(self, kind, variant, G, b1n, b2n, xm, ref, dt, s) -> tuple[int, np.ndarray, np.ndarray]:
        """``law_output`` then ``law_update``; returns (return code, out of law_output, out with |W|_F of
        law_update), both as float64."""
        Gc = np.ascontiguousarray(G, dtype=self.dtype)
        xc = np.ascontiguousarray(xm, dtype=self.dtype)
        rc_ = np.ascontiguousarray(ref, dtype=self.dtype)
        out = np.zeros(N_OUT, dtype=self.dtype)
        rc = self.lib.law_output(kind, variant, self._ptr(Gc), b1n, b2n, self._ptr(xc), self._ptr(rc_), dt,
                                 ctypes.byref(s), self._ptr(out))
        first = out.astype(float)
        if rc == 0:
            out[OUT_WNORM] = self.lib.law_update(ctypes.byref(s), self._ptr(Gc))
        return rc, first, out.astype(float)

    def init(self, kind, G, width0):
        s = self.State()
        Gc = np.ascontiguousarray(G, dtype=self.dtype)
        rc = self.lib.law_init(ctypes.byref(s), kind, self._ptr(Gc), width0)
        return rc, s

    def exp_nonpos(self, x: float) -> float:
        return float(self.lib.law_exp_nonpos(x))
