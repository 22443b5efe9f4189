"""Common test fixtures: repository paths and the public test data in tests/data."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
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


# --- parallel runs (pytest-xdist, ``-n 2 --dist loadgroup``) -----------------------------------------
# Each test module runs on one worker, so its module-scoped servers start once and its tests keep their
# order; the browser package (one demo and one Chromium for all its modules) is one group too. A test
# may name a group of its own with ``@pytest.mark.xdist_group("name")``; ``@pytest.mark.serial`` puts it
# in the group "serial", whose tests run one after another on one worker.


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("serial") is not None:
            item.add_marker(pytest.mark.xdist_group("serial"))
        if item.get_closest_marker("xdist_group") is not None:
            continue
        rel = Path(str(item.path)).resolve().relative_to(REPO_ROOT).as_posix()
        item.add_marker(pytest.mark.xdist_group("tests/browser" if rel.startswith("tests/browser/") else rel))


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
