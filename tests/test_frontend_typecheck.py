"""Every module of the page (frontend/js) is type-checked: ``tsc --noEmit --checkJs`` over the JSDoc
types (no implicit any), with the pinned typescript of tools/typecheck (``bash scripts/dev.sh test``
installs it)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

NODE = shutil.which("node")


def _page_glob(tool: Path, repo_root: Path) -> str:
    """The page's modules as tools/typecheck/tsconfig.json names them: relative to that folder."""
    return Path(os.path.relpath(repo_root / "frontend" / "js", tool)).as_posix() + "/**/*.js"


def test_the_check_covers_the_page_and_wants_types(repo_root: Path):
    """Every parameter typed (no implicit any), over every module of frontend/js."""
    config = json.loads((repo_root / "tools" / "typecheck" / "tsconfig.json").read_text())
    options = config["compilerOptions"]
    assert options["checkJs"] and options["noEmit"] and options["noImplicitAny"], options
    assert _page_glob(repo_root / "tools" / "typecheck", repo_root) in config["include"], config["include"]


def test_every_page_module_asks_for_the_check(repo_root: Path):
    modules = sorted((repo_root / "frontend" / "js").glob("*.js"))
    assert len(modules) >= 10, modules
    unchecked = [m.name for m in modules if m.read_text().splitlines()[0].strip() != "// @ts-check"]
    assert unchecked == [], f"modules without '// @ts-check' on their first line: {unchecked}"


@pytest.mark.skipif(NODE is None, reason="needs node to run the type checker (bash scripts/dev.sh test installs it)")
def test_tsc_finds_no_type_error_in_the_page(repo_root: Path):
    tool = repo_root / "tools" / "typecheck"
    tsc = tool / "node_modules" / "typescript" / "bin" / "tsc"
    assert tsc.is_file(), (f"typescript is not installed in {tool}: run `npm ci --prefix tools/typecheck` "
                           "(bash scripts/dev.sh test does it)")
    run = subprocess.run([NODE, str(tsc), "--noEmit", "--checkJs", "-p", str(tool / "tsconfig.json")],
                         capture_output=True, text=True, timeout=300, cwd=tool)
    assert run.returncode == 0, "tsc found type errors in frontend/js:\n" + run.stdout + run.stderr


@pytest.mark.skipif(NODE is None, reason="needs node to run the type checker (bash scripts/dev.sh test installs it)")
def test_tsc_would_catch_a_type_error(repo_root: Path, tmp_path: Path):
    """The check is not vacuous: the same configuration refuses a module with a wrong call."""
    tool = repo_root / "tools" / "typecheck"
    tsc = tool / "node_modules" / "typescript" / "bin" / "tsc"
    if not tsc.is_file():
        pytest.skip("typescript not installed (the test above says how)")
    bad = tmp_path / "bad.js"
    bad.write_text('// @ts-check\nimport { fmtNum } from "./format.js";\n/** @type {number} */\nconst n = fmtNum(1);\n')
    shutil.copy(repo_root / "frontend" / "js" / "format.js", tmp_path / "format.js")
    config = tmp_path / "tsconfig.json"
    config.write_text((tool / "tsconfig.json").read_text()
                      .replace(f'"{_page_glob(tool, repo_root)}"', f'"{tmp_path.as_posix()}/*.js"')
                      .replace('"globals.d.ts"', f'"{(tool / "globals.d.ts").as_posix()}"'))
    run = subprocess.run([NODE, str(tsc), "--noEmit", "--checkJs", "-p", str(config)],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode != 0 and "bad.js" in run.stdout and "TS2322" in run.stdout, run.stdout + run.stderr
