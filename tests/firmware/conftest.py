"""The firmware and the simavr runner, built once per test run (the Debian packages of
``pil.build.APT_PACKAGES`` must be installed; the README's test command installs them)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def mega_build(tmp_path_factory):
    from pil.build import build, missing_tools

    missing = missing_tools()
    if missing:
        pytest.skip("; ".join(missing))
    return build(tmp_path_factory.mktemp("firmware-build"))
