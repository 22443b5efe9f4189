"""Whole-text patterns refuse a trailing newline.

Python's ``$`` also matches just before a final newline, so ``re.match(r"^x$", "x\\n")`` succeeds: a
name, key or id checked that way lets ``"robot1\\n"`` through. Patterns that check a whole text end in
``\\Z`` (or are applied with ``fullmatch``); patterns handed to pydantic keep ``$``, which pydantic's
regex engine reads as the end of the text.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ["abhsmc", "backend", "common", "controller", "interop", "nav", "planner", "protocol", "robot",
            "sim", "study"]


@pytest.mark.parametrize(("module", "name", "good"), [
    ("backend.adapters.firebase.tree", "_ARRAY_INDEX_RE", "12"),
    ("backend.adapters.firebase.tree", "_INT_KEY_RE", "-3"),
    ("backend.core.hosts", "_NAME_RE", "robot.local"),
    ("zenohsec.config", "_ENDPOINT_RE", "tcp/127.0.0.1:7447"),
    ("zenohsec.config", "_USER_RE", "robot1"),
    ("interop.rmw_zenoh", "_ROS_TYPE_RE", "nav_msgs/msg/Odometry"),
    ("interop.rmw_zenoh", "_NAME_TOKEN_RE", "cmd_vel"),
    ("abhsmc.commands.export", "_RUN_ID", "20261216T232600Z-ab12"),
    ("common.yamlio", "YAML12_FLOAT", "5e1"),
])
def test_a_trailing_newline_does_not_pass(module, name, good):
    import importlib

    pattern = getattr(importlib.import_module(module), name)
    assert pattern.match(good)
    assert not pattern.match(good + "\n")


def test_no_compiled_whole_text_pattern_ends_in_a_bare_dollar():
    found = []
    for pkg in PACKAGES:
        for path in (REPO / pkg).rglob("*.py"):
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                m = re.search(r"re\.compile\(r?([\"'])\^.*\$\1\)", line)
                if m:
                    found.append(f"{path.relative_to(REPO)}:{n}")
    assert not found, f"end these patterns in \\Z (or use fullmatch): {found}"
