"""The package rule (docs/architecture.md) and the house rules that keep the code base one house.

The import rule is enforced with import-linter's contracts in ``pyproject.toml``
(``[tool.importlinter]``); one test shows each contract breaks when a copy of the tree breaks it.
"""

from __future__ import annotations

import ast
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO_ROOT

PACKAGES = ("abhsmc", "common", "controller", "planner", "sim", "nav", "study", "robot", "protocol", "interop", "backend",
            "zenohsec", "pil")
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def _lint(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT_IMPORTS), "--config", str(root / "pyproject.toml"), "--no-cache"],
                          cwd=root, env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=300)


def test_every_import_contract_is_kept():
    res = _lint(REPO_ROOT)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    assert "0 broken" in res.stdout


@pytest.fixture(scope="module")
def tree_copy(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("tree")
    for pkg in PACKAGES:
        shutil.copytree(REPO_ROOT / pkg, root / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO_ROOT / "pyproject.toml", root / "pyproject.toml")
    return root


# (file to edit, the import added, the contract that must break)
VIOLATIONS = [
    ("controller/__init__.py", "import sim.dynamics", "controller imports nothing of ours but common"),
    ("planner/__init__.py", "import controller", "planner imports nothing of ours but common"),
    ("planner/__init__.py", "import fastapi", "algorithm code imports no I/O package"),
    ("controller/gains.py", "import sqlite3", "algorithm code imports no I/O package"),
    ("protocol/__init__.py", "import planner", "protocol imports no project package"),
    ("protocol/keys.py", "import zenohsec.config", "protocol imports no project package"),
    ("zenohsec/__init__.py", "import backend", "zenoh security imports only the wire contract"),
    ("sim/__init__.py", "import nav", "sim imports neither nav nor robot"),
    ("backend/__init__.py", "import controller", "the service never loads the simulator or the control law"),
    ("backend/core/hub.py", "import backend.adapters.foxglove", "the service core imports no adapter"),
    ("backend/adapters/ros2/decode.py", "import backend.adapters.firebase.tree",
     "the service adapters are independent of each other"),
    ("backend/adapters/foxglove/live.py", "import backend.app", "the service adapters never import the app that wires them"),
    ("study/__init__.py", "import abhsmc.errors", "only the CLI imports the CLI"),
    ("common/__init__.py", "import planner", "common imports nothing of ours"),
    ("sim/dynamics.py", "import plotly", "algorithm code imports no I/O package"),
    ("interop/__init__.py", "import sim", "interop imports only the wire contract"),
    ("nav/__init__.py", "import zenoh", "only the robot process talks zenoh on the robot side"),
    ("pil/__init__.py", "import robot", "the loop with the simulated chip is neither robot nor service"),
]


@pytest.mark.parametrize(("path", "line", "contract"), VIOLATIONS, ids=[v[0] + ":" + v[1] for v in VIOLATIONS])
def test_a_violation_breaks_its_contract(tree_copy: Path, path: str, line: str, contract: str):
    target = tree_copy / path
    original = target.read_text()
    target.write_text(original + f"\n{line}  # violation under test\n")
    try:
        res = _lint(tree_copy)
    finally:
        target.write_text(original)
    assert res.returncode == 1, res.stdout[-3000:] + res.stderr[-2000:]
    broken = res.stdout.split("Broken contracts", 1)[-1]
    assert contract in broken, res.stdout[-3000:]


# the package graph (grimp, import-linter's graph builder): which package imports which, and its cycles
GRAPH_SCRIPT = """
import itertools, json, sys
import grimp
pkgs = sys.argv[1:]
g = grimp.build_graph(*pkgs, cache_dir=None)
edges = {a: sorted(b for b in pkgs if b != a and g.direct_import_exists(importer=a, imported=b, as_packages=True))
         for a in pkgs}
def reach(start):
    seen, todo = set(), [start]
    while todo:
        for b in edges[todo.pop()]:
            if b not in seen:
                seen.add(b)
                todo.append(b)
    return seen
print(json.dumps({"edges": edges, "in_a_cycle": [p for p in pkgs if p in reach(p)]}))
"""


def _package_graph(root: Path) -> dict:
    res = subprocess.run([sys.executable, "-c", GRAPH_SCRIPT, *PACKAGES], cwd=root, capture_output=True, text=True,
                         env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"}, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_no_two_packages_import_each_other():
    """The package graph has no cycle (the contracts above forbid single directions; this is the whole rule)."""
    graph = _package_graph(REPO_ROOT)
    assert graph["in_a_cycle"] == [], graph["edges"]
    assert "sim" in graph["edges"]["nav"] and "controller" in graph["edges"]["sim"]  # the graph was read


def test_a_cycle_between_two_packages_is_found(tree_copy: Path):
    target = tree_copy / "sim" / "__init__.py"
    original = target.read_text()
    target.write_text(original + "\nimport nav  # violation under test\n")  # nav imports sim already
    try:
        graph = _package_graph(tree_copy)
    finally:
        target.write_text(original)
    assert set(graph["in_a_cycle"]) == {"nav", "sim"}, graph


def _python_files():
    for pkg in (*PACKAGES, "tests", "bench", "scripts", "examples"):
        yield from sorted((REPO_ROOT / pkg).rglob("*.py"))


def _imports_of(node: ast.AST) -> set[str]:
    out = set()
    for sub in ast.walk(node):
        if isinstance(sub, ast.Import):
            out |= {a.name.split(".")[0] for a in sub.names}
        elif isinstance(sub, ast.ImportFrom) and sub.module and sub.level == 0:
            out.add(sub.module.split(".")[0])
    return out


def test_no_import_guard_around_our_own_packages():
    """``try: import planner ... except ImportError`` hides a broken install; our packages are always there."""
    found = []
    for path in _python_files():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            if not isinstance(node, ast.Try):
                continue
            caught = set()
            for h in node.handlers:
                names = h.type.elts if isinstance(h.type, ast.Tuple) else [h.type] if h.type else []
                caught |= {n.id for n in names if isinstance(n, ast.Name)}
            if caught & {"ImportError", "ModuleNotFoundError"} and _imports_of(ast.Module(node.body, [])) & set(PACKAGES):
                found.append(f"{path.relative_to(REPO_ROOT)}:{node.lineno}")
    assert not found, f"import guards around the project's own packages: {found}"


TEXT_SUFFIXES = {".py", ".md", ".js", ".html", ".css", ".yml", ".yaml", ".toml", ".sh", ".ino", ".txt"}
# references to a tracker's items instead of to the product
FORBIDDEN = re.compile(r"\b[Ii]ssue #?\d+\b|\b[Tt]he issue\b")
# a relative path to a Markdown file, or a relative path that starts by climbing ("../dir/file", "../a.md"):
# it must name a file of this repository
PATH_REF = re.compile(r"(?<![\w./:-])((?:\.\./)+[\w.-]+(?:/[\w.-]+)+|(?:\.\./)+[\w-]+\.\w+|(?:[\w-]+/)+[\w.-]+\.md)\b")
# paths that name files of other projects, with the project (file -> the path it mentions)
OTHER_PROJECTS = {("interop/rmw_zenoh.py", "docs/design.md")}  # of the ros2/rmw_zenoh repository


def _text_files():
    # not the product's text: tools' directories and what a build writes (pip wheel ., pip install .)
    skip = {".git", ".venv", "node_modules", "__pycache__", "build", "dist", "abhsmc.egg-info"}
    for path in sorted(REPO_ROOT.rglob("*")):
        if path.is_file() and not (skip & set(path.relative_to(REPO_ROOT).parts)) and (
                path.suffix in TEXT_SUFFIXES or path.name in ("Dockerfile", "run")):
            yield path


def _missing_paths(path: Path, line: str) -> list[str]:
    """The paths ``line`` (of the file ``path``) mentions that are no file or directory of the repository,
    read from the repository root or from the file's directory."""
    missing = []
    for ref in PATH_REF.findall(line):
        if (str(path.relative_to(REPO_ROOT)), ref) in OTHER_PROJECTS:
            continue
        found = [c.resolve() for c in (REPO_ROOT / ref, path.parent / ref) if c.exists()]
        if not any(c.is_relative_to(REPO_ROOT) for c in found):
            missing.append(ref)
    return missing


@pytest.mark.parametrize(("line", "caught"), [
    ("added for issue #42", True),
    ("selection hysteresis 0.9 as the issue asks", True),
    ("an HTTP 429 after the <h2> heading", False),
    ("exact round trips; issue a goal", False),
])
def test_the_word_check_knows_what_it_refuses(line: str, caught: bool):
    assert bool(FORBIDDEN.search(line)) is caught


@pytest.mark.parametrize(("line", "missing"), [
    ("the design is in docs/design-notes.md", ["docs/design-notes.md"]),
    ("the keys are listed in wire/KEYS.md", ["wire/KEYS.md"]),
    ("the maps are read from ../data/maps", ["../data/maps"]),  # beside the repository, not in it
    ("the package rule is in docs/architecture.md; the maps in tests/data/maps", []),
    ("see [the service](../docs/service.md) and ../README.md", []),  # from docs/: files of the repository
    ("bench/*.py print ratios; 1/2 of 0.05/0.10 m", []),
    ('a robot id "../x" is refused', []),  # an input, not a path
])
def test_the_path_check_knows_what_it_refuses(line: str, missing: list[str]):
    assert _missing_paths(REPO_ROOT / "docs" / "page.md", line) == missing


def test_the_product_speaks_only_of_itself():
    """No tracker references, and every path the text mentions is a file of the repository (nothing
    beside it or elsewhere)."""
    me = Path(__file__).resolve()
    hits = []
    for path in _text_files():
        if path.resolve() == me:
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            bad = FORBIDDEN.search(line) or _missing_paths(path, line)
            if bad:
                hits.append(f"{path.relative_to(REPO_ROOT)}:{n}: {line.strip()[:100]}")
    assert not hits, "\n".join(hits)


LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_every_relative_link_in_the_docs_exists():
    missing = []
    for md in [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "docs").rglob("*.md"))]:
        for target in LINK.findall(md.read_text(encoding="utf-8")):
            if "://" in target or target.startswith("mailto:"):
                continue
            if not (md.parent / target).exists():
                missing.append(f"{md.relative_to(REPO_ROOT)} -> {target}")
    assert not missing, missing
