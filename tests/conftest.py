"""Common test fixtures: repository paths and the public test data in tests/data."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
# the services the tests start (in process and as `abhsmc serve`/`demo`) take any free port for their
# Foxglove server instead of the fixed default 8765, which two workers, or the tests of another checkout
# on the machine, would compete for
os.environ.setdefault("ABHSMC_FOXGLOVE_PORT", "0")
# the zenoh credentials that `abhsmc serve` and `abhsmc robot` generate on a closed loopback go into a
# folder of this test run (one per worker), not into the user's own installation
if "ABHSMC_ZENOH_LOCAL_DIR" not in os.environ:
    os.environ["ABHSMC_ZENOH_LOCAL_DIR"] = tempfile.mkdtemp(prefix="abhsmc-test-zenoh-local-")
# every compiled function the workers of a parallel run save to the shared numba cache is saved under the
# cache index's lock (common.jitcache), also those of modules that do not import it themselves
import common.jitcache  # noqa: E402, F401

TEST_DATA = REPO_ROOT / "tests" / "data"
# the documentation tools (scripts/docgen.py, scripts/snapshots.py) are plain scripts, not a package
sys.path.insert(0, str(REPO_ROOT / "scripts"))


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``tests/data`` (public ROS maps, the Moving AI benchmark); sources and licences in its SOURCES.md."""
    return TEST_DATA


# --- parallel runs (pytest-xdist, ``-n auto --dist loadfile``) ------------------------------------------
# Each test module runs on one worker, so its module-scoped servers start once and its tests keep their
# order; the browser package (one demo and one Chromium for all its modules) goes to one worker as a whole.
# (pytest-xdist 3.8's ``xdist_group`` marks have no effect under pytest 9, which is why the grouping is a
# scheduler here and not a mark.)

BROWSER_PACKAGE = "tests/browser/"


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    if config.getvalue("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class ModuleScheduling(LoadScopeScheduling):
        """``--dist loadfile``, with every module of the browser package in one unit."""

        def _split_scope(self, nodeid: str) -> str:
            module = nodeid.split("::", 1)[0]
            return BROWSER_PACKAGE if module.startswith(BROWSER_PACKAGE) else module

    return ModuleScheduling(config, log)


# The modules that take longest (15 s to 90 s of one worker each, measured with --durations=0) are handed
# out first, so that a parallel run does not end with one worker finishing a long module alone while the
# others wait. An ordering hint only: a module missing from the list runs after these, in the usual order.
LONGEST_FIRST = (
    "tests/test_jit_cache.py", "tests/firmware/test_firmware_law.py", "tests/test_ros2_bridge.py",
    "tests/test_nav_worlds.py", "tests/test_astar_movingai.py", "tests/backend/test_http_guards.py",
    "tests/firmware/test_esp32_link.py", "tests/backend/test_hostile_inputs.py", "tests/test_sweep.py",
    "tests/test_demo_restart.py", "tests/backend/test_service_fuzz.py", "tests/test_literal_transcription.py",
    "tests/firmware/test_pil.py", "tests/test_map_cli.py", "tests/backend/test_service_ws.py",
    "tests/backend/test_map_refresh.py", "tests/test_packaging.py", "tests/test_robot_node.py",
)


def pytest_collection_modifyitems(config, items):
    if config.getvalue("dist") != "loadfile":
        return
    rank = {m: i for i, m in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda it: rank.get(it.nodeid.split("::", 1)[0], len(rank)))  # stable: keeps the rest


# --- leaked zenoh callback threads ------------------------------------------------------------
# zenoh-python runs every callback (subscriber, queryable) on a non-daemon thread that lives until
# the subscriber or its session is closed. A test that forgets to close one makes the interpreter
# wait for ever at exit, after pytest has printed its summary: CI would hang, not fail. So every
# test is checked for such threads, and the one that leaks fails with its name.

_ZENOH_THREAD = "pyo3-closure"


def _zenoh_threads() -> set:
    import threading

    return {t for t in threading.enumerate() if _ZENOH_THREAD in t.name and t.is_alive() and not t.daemon}


@pytest.fixture(autouse=True)
def _no_leaked_zenoh_threads():
    import time

    before = _zenoh_threads()
    yield
    deadline = time.monotonic() + 2.0
    leaked = _zenoh_threads() - before
    while leaked and time.monotonic() < deadline:
        time.sleep(0.05)
        leaked = _zenoh_threads() - before
    if leaked:
        pytest.fail(f"this test left {len(leaked)} zenoh callback thread(s) running "
                    f"({sorted(t.name for t in leaked)}): close the zenoh session/subscriber it opened")


def pytest_unconfigure(config):
    """Exit instead of hanging if zenoh threads are still alive (a failure above names the test)."""
    import os
    import sys

    leaked = _zenoh_threads()
    if leaked:
        sys.stdout.flush()
        sys.stderr.write(f"\n{len(leaked)} zenoh callback thread(s) still running at exit; "
                         "exiting without waiting for them\n")
        sys.stderr.flush()
        os._exit(int(getattr(config, "_abhsmc_exitstatus", 1)) or 1)


def pytest_sessionfinish(session, exitstatus):
    session.config._abhsmc_exitstatus = int(exitstatus)
