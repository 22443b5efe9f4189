"""Rooms of one job each: no product class over 400 lines, no product file over 700 lines.

A file or class that outgrows the limit is split by job (see docs/architecture.md). The only ones
allowed over it are named in :data:`EXCEPTIONS` with the reason; an entry that no longer exceeds the
limit must leave the list, so the list only shrinks.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.conftest import REPO_ROOT

PACKAGES = ("abhsmc", "common", "controller", "planner", "sim", "nav", "study", "robot", "protocol", "interop", "backend")
MAX_FILE_LINES = 700
MAX_CLASS_LINES = 400

#: ``path`` (a file over MAX_FILE_LINES) or ``path::Class`` (a class over MAX_CLASS_LINES) -> why it may be
EXCEPTIONS: dict[str, str] = {
    "protocol/messages.py": "the wire contract's models, one after the other, each field with its range and "
                            "unit (table-like)",
    "controller/_kernels.py": "the compiled law: the step of the paper's adaptation kept as it is (the studies "
                              "stay bit-identical) beside the step with the lumped adaptation; their shared "
                              "parts are to move into modules of their own under the numba cache rule",
    "interop/ros2msg.py": "one encoder/decoder pair per ROS 2 message type the product speaks (table-like)",
}


def measure(root: Path = REPO_ROOT) -> dict[str, int]:
    """Line counts of every product file over :data:`MAX_FILE_LINES` (``path``) and every product class
    over :data:`MAX_CLASS_LINES` (``path::Class``, nested classes too)."""
    over: dict[str, int] = {}
    for pkg in PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            rel = f.relative_to(root).as_posix()
            text = f.read_text(encoding="utf-8")
            n = len(text.splitlines())
            if n > MAX_FILE_LINES:
                over[rel] = n
            for node in ast.walk(ast.parse(text, filename=rel)):
                if isinstance(node, ast.ClassDef):
                    length = node.end_lineno - node.lineno + 1
                    if length > MAX_CLASS_LINES:
                        over[f"{rel}::{node.name}"] = length
    return over


def test_no_product_file_or_class_outgrows_its_room():
    over = measure()
    unexpected = {k: n for k, n in over.items() if k not in EXCEPTIONS}
    assert not unexpected, (
        f"over the limit ({MAX_FILE_LINES} lines a file, {MAX_CLASS_LINES} a class): {unexpected}; split it by "
        "job, or name it in EXCEPTIONS with the reason if it is generated or table-like")


def test_every_exception_is_still_needed():
    over = measure()
    stale = sorted(k for k in EXCEPTIONS if k not in over)
    assert not stale, f"within the limit now, remove from EXCEPTIONS: {stale}"


def test_the_measure_sees_an_oversized_file_and_class(tmp_path):
    pkg = tmp_path / "nav"
    pkg.mkdir()
    big_class = "class Big:\n" + "    x = 1\n" * MAX_CLASS_LINES  # MAX + 1 lines
    (pkg / "rooms.py").write_text(big_class + "y = 2\n" * (MAX_FILE_LINES - MAX_CLASS_LINES), encoding="utf-8")
    (pkg / "small.py").write_text("class Small:\n    pass\n", encoding="utf-8")
    for other in PACKAGES:
        (tmp_path / other).mkdir(exist_ok=True)
    assert measure(tmp_path) == {"nav/rooms.py": MAX_FILE_LINES + 1, "nav/rooms.py::Big": MAX_CLASS_LINES + 1}


@pytest.mark.parametrize("key", sorted(EXCEPTIONS))
def test_an_exception_names_a_real_file(key):
    assert (REPO_ROOT / key.split("::")[0]).is_file(), f"{key} names no file of the product"
