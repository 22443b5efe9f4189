"""numba's on-disk cache stays honest across files (common.jitcache).

The batch loop (``sim/_kernels.py``) inlines the control law (``controller/_kernels.py``).  numba stamps
a cached function with its own file only, so without the rule an edit of the law leaves the batch
loop's cache entry fresh and the old law keeps running.  Here the packages are copied into a temporary
directory with the numba cache beside them, a subprocess simulates through the batch kernel of the copy,
and the copy's ``sat`` is edited between runs.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

# a 0.3 m cross-track offset: |S2| = beta1 c2 e_lat >> 1, so sat(S2) is at its bound from the first step
SCRIPT = """
import json
import numpy as np
from sim import _kernels as SK
from sim.engine import RunSpec, simulate
from sim.trajectories import LineTrajectory

spec = RunSpec("bhsmc", "corrected", x0=np.array([0.0, 0.3, np.pi / 4, 0.0, 0.0]), trajectory=LineTrajectory(),
               duration_s=0.05)
(res,) = simulate([spec])
stats = SK.run_batch.stats
print(json.dumps({"torque": res.torque.tolist(), "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values())}))
"""

SAT_BOUNDS = "        return 1.0\n    if s < -1.0:\n        return -1.0\n"
SAT_HALVED = "        return 0.5\n    if s < -1.0:\n        return -0.5\n"


def _copy_packages(tree: Path) -> None:
    """The packages the batch loop is built from, with the numba cache files the project's own runs left in
    their ``__pycache__`` (the test command compiles the kernels before the tests start). The copies keep
    their files' times, and a cache entry is stamped with those times and sizes, so the entries stay valid
    for the copies and only what the test changes is compiled again."""
    for pkg in ("common", "controller", "sim"):
        shutil.copytree(ROOT / pkg, tree / pkg, ignore=shutil.ignore_patterns("*.pyc", "*.lock"))


def _run(tree: Path) -> dict:
    # numba's cache of the copy: its own __pycache__ folders (a NUMBA_CACHE_DIR would put it elsewhere)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, "-c", SCRIPT], cwd=tree, env=env, capture_output=True, text=True,
                         timeout=540, check=False)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_editing_an_inlined_function_of_the_law_recompiles_the_batch_loop(tmp_path):
    _copy_packages(tmp_path)
    before = _run(tmp_path)
    if before["misses"]:
        # the project's cache did not hold the batch loop (kernels never run in this checkout, or a
        # NUMBA_CACHE_DIR elsewhere): compiled now, then found by the next process
        assert before["misses"] == 1 and before["hits"] == 0
        again = _run(tmp_path)
        assert again["hits"] == 1 and again["misses"] == 0
        # (numba's freshly linked code and the code it loads from its cache agree to rounding, not bit for bit)
        assert np.allclose(again["torque"], before["torque"], rtol=1e-12, atol=1e-12)
        before = again
    assert before["hits"] == 1 and before["misses"] == 0  # nothing changed: loaded from the cache

    law = tmp_path / "controller" / "_kernels.py"
    text = law.read_text()
    start = text.index("def sat(s):")
    assert text.count(SAT_BOUNDS, start, start + 400) == 1
    law.write_text(text[:start] + text[start:].replace(SAT_BOUNDS, SAT_HALVED, 1))
    edited = _run(tmp_path)
    assert edited["misses"] == 1 and edited["hits"] == 0  # the caller's cache entry is stale: recompiled
    # and the caller runs the edited sat: u2 loses eta2 sat / 2 / den, T1 = (u1 + u2) / 2 about 0.1 N m
    assert abs(edited["torque"][0][0] - before["torque"][0][0]) > 1e-2


def test_the_stamp_of_the_batch_loop_covers_the_law_its_layout_and_the_plant_constants():
    from common.jitcache import covered_files
    from controller import kernel_abi
    from sim import _kernels as SK
    from sim import dynamics

    law = kernel_abi.compiled_law()
    files = [Path(f) for f in covered_files(SK.__file__)]
    assert files == [Path(p).resolve() for p in (SK.__file__, law.__file__, dynamics.__file__, kernel_abi.__file__)]
    # the law reads the layout's constants (G_*, OUT_*, KIND_*), frozen in when it is compiled
    assert [Path(f) for f in covered_files(law.__file__)] == [Path(p).resolve() for p in (law.__file__,
                                                                                         kernel_abi.__file__)]


CACHED_KERNEL_PACKAGES = ("controller", "planner", "sim", "common")


def _cached_kernel_modules():
    root = Path(__file__).resolve().parents[1]
    for pkg in CACHED_KERNEL_PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            if "cache=True" in path.read_text(encoding="utf-8"):
                rel = path.relative_to(root).with_suffix("")
                yield ".".join(p for p in rel.parts if p != "__init__")


def test_every_module_whose_kernels_call_another_files_kernels_declares_it():
    """The rule of common.jitcache, checked for every module with cached kernels: a compiled function it
    can call from another file (a numba dispatcher among its globals) must be in its stamp."""
    import importlib

    from numba.core.registry import CPUDispatcher

    from common.jitcache import covered_files

    modules = list(_cached_kernel_modules())
    assert "planner.teb.fused" in modules and "sim._kernels" in modules
    missing = []
    for name in modules:
        mod = importlib.import_module(name)
        own = Path(mod.__file__).resolve()
        stamp = {Path(f) for f in covered_files(mod.__file__)}
        for attr, value in vars(mod).items():
            if isinstance(value, CPUDispatcher):
                src = Path(value.py_func.__code__.co_filename).resolve()
                if src != own and src not in stamp:
                    missing.append(f"{name}.{attr} is compiled in {src.name}, which {name} does not declare")
    assert not missing, "\n".join(missing)


# a cached function in a file of its own; the processes below share its cache directory
KERNEL = """
import common.jitcache  # the project's numba cache rules
from numba import njit


@njit(cache=True)
def affine(x):
    return 2 * x + 1
"""

CALL = """
import json, sys
import numpy as np
import kernel
out = [float(kernel.affine(getattr(np, t)(3))) for t in sys.argv[1:]]
stats = kernel.affine.stats
print(json.dumps({"out": out, "hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values())}))
"""


def _blocked_on_flock(pid: int) -> bool:
    """True if process ``pid`` waits for an flock (a ``->`` line of /proc/locks)."""
    with open("/proc/locks") as f:
        return any("->" in line and "FLOCK" in line and line.split()[5] == str(pid) for line in f)


def test_processes_sharing_a_cache_save_one_at_a_time(tmp_path):
    """A process that saves a compiled function waits while another holds the cache index's lock, then
    saves; both signatures are then loaded from the cache."""
    import fcntl

    from support import wait_for

    (tmp_path / "kernel.py").write_text(KERNEL)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]), NUMBA_CACHE_DIR=str(tmp_path / "cache"))

    def call(*types):
        return subprocess.Popen([sys.executable, "-c", CALL, *types], cwd=tmp_path, env=env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)

    first = call("int64")
    out, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    (index,) = (tmp_path / "cache").rglob("kernel.affine-*.nbi")
    entries = index.read_bytes()
    with open(str(index) + ".lock", "ab") as held:
        fcntl.flock(held, fcntl.LOCK_EX)  # as another process in the middle of its save
        second = call("float64")
        try:
            wait_for(lambda: _blocked_on_flock(second.pid) or second.poll() is not None, 300,
                     "the second process to wait for the index")
            assert second.poll() is None, second.communicate()
            assert index.read_bytes() == entries  # it has not written the index meanwhile
        finally:
            fcntl.flock(held, fcntl.LOCK_UN)
    out, err = second.communicate(timeout=300)
    assert second.returncode == 0, err
    assert json.loads(out) == {"out": [7.0], "hits": 0, "misses": 1}
    third = call("int64", "float64")
    out, err = third.communicate(timeout=300)
    assert third.returncode == 0, err
    assert json.loads(out) == {"out": [7.0, 7.0], "hits": 2, "misses": 0}  # both entries kept
