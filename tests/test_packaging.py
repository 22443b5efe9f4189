"""What ``pip install abhsmc`` installs: the algorithm core, with the service, the robot process, ROS 2
interop and the Dask cluster as extras (``pyproject.toml``). The slow test builds the wheel and installs
it with the core alone into a new virtual environment."""

from __future__ import annotations

import email.parser
import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from abhsmc.errors import EXTRA_OF_MODULE, user_error
from tests.conftest import REPO_ROOT

PYPROJECT = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text(encoding="utf-8"))
EXTRAS = PYPROJECT["project"]["optional-dependencies"]
#: the packages the core must import without any extra (all modules of each)
CORE_PACKAGES = ("common", "controller", "planner", "sim", "nav", "study", "protocol", "robot", "abhsmc")


def _name(requirement: str) -> str:
    """The normalised distribution name of a requirement (``"Foo_Bar[x]>=1"`` -> ``"foo-bar"``)."""
    return re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9._-]+", requirement).group(0)).lower()


def _extra_names(extra: str) -> set[str]:
    return {_name(r) for r in EXTRAS[extra]}


def test_each_optional_module_comes_with_the_extra_the_error_names():
    dists = importlib.metadata.packages_distributions()
    for module, extras in EXTRA_OF_MODULE.items():
        provided_by = {_name(d) for d in dists[module]}
        for extra in extras:
            assert provided_by & _extra_names(extra), f"{module} ({provided_by}) is not in the extra {extra}"
        assert not provided_by & {_name(r) for r in PYPROJECT["project"]["dependencies"]}, f"{module} is core"


def test_all_is_every_product_extra_and_dev_and_bench_build_on_it():
    product = set(EXTRAS) - {"all", "dev", "bench"}
    order = ["service", "robot", "ros", "cluster", "research"]
    assert product == set(order)
    assert EXTRAS["all"] == [f"abhsmc[{','.join(sorted(product, key=order.index))}]"]
    assert "abhsmc[all]" in EXTRAS["dev"] and "abhsmc[all]" in EXTRAS["bench"]


def test_a_missing_extra_is_an_error_that_says_what_to_install():
    err = user_error(ModuleNotFoundError("No module named 'fastapi'", name="fastapi"))
    assert err is not None and err.exit_code == 2
    assert str(err) == ("the package 'fastapi' is not installed: it comes with pip install 'abhsmc[service]' "
                        "('abhsmc[all]' installs every part)")
    assert "pip install 'abhsmc[robot]' or pip install 'abhsmc[service]'" in str(
        user_error(ModuleNotFoundError("No module named 'zenoh.ext'", name="zenoh.ext")))
    assert "pip install 'abhsmc[research]'" in str(user_error(ModuleNotFoundError("No module named 'control'",
                                                                                  name="control")))
    # one of our own modules missing is a broken install, not a missing extra: shown as it is
    assert user_error(ModuleNotFoundError("No module named 'controller'", name="controller")) is None


IMPORT_ALL = """
import importlib, importlib.util, json, pkgutil, sys
optional = json.loads(sys.argv[1])
present = [m for m in optional if importlib.util.find_spec(m) is not None]
imported, failed = [], {}
for top in json.loads(sys.argv[2]):
    pkg = importlib.import_module(top)
    for info in pkgutil.walk_packages(pkg.__path__, top + "."):
        if info.name.endswith(".__main__"):
            continue
        try:
            importlib.import_module(info.name)
            imported.append(info.name)
        except Exception as exc:
            failed[info.name] = f"{type(exc).__name__}: {exc}"
print(json.dumps({"present": present, "imported": imported, "failed": failed,
                  "origin": importlib.import_module("controller").__file__}))
"""


def _requirement_closure(wheel: Path) -> list[importlib.metadata.Distribution]:
    """The installed distributions that the wheel's requirements without an extra name, and theirs in turn."""
    import zipfile

    from packaging.requirements import Requirement

    with zipfile.ZipFile(wheel) as zf:
        (meta,) = [n for n in zf.namelist() if n.endswith(".dist-info/METADATA")]
        todo = [v for k, v in email.parser.Parser().parsestr(zf.read(meta).decode()).items() if k == "Requires-Dist"]
    seen: dict[str, importlib.metadata.Distribution] = {}
    while todo:
        req = Requirement(todo.pop())
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        name = _name(req.name)
        if name in seen:
            continue
        dist = importlib.metadata.distribution(name)
        assert req.specifier.contains(dist.version, prereleases=True), (str(req), dist.version)
        seen[name] = dist
        todo.extend(dist.requires or ())
    return list(seen.values())


def _link_distributions(dists, site: Path) -> None:
    """Symlink every file the distributions installed into ``site`` (what pip's RECORD lists there)."""
    for dist in dists:
        root = Path(dist.locate_file(""))
        for f in dist.files or ():
            if f.parts[0] == "..":  # scripts and data outside site-packages: not needed to import
                continue
            target = site / f
            target.parent.mkdir(parents=True, exist_ok=True)
            if not target.exists():
                target.symlink_to(root / f)


@pytest.mark.slow
def test_the_wheel_with_the_core_alone_imports_the_algorithms(tmp_path):
    # build from a copy of the sources, so the build leaves nothing in the checkout
    src = tmp_path / "src"
    for pkg in PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"]:
        pkg = pkg.rstrip("*")
        shutil.copytree(REPO_ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO_ROOT / name, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"

    def run(cmd, **kw):
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900, **kw)
        assert res.returncode == 0, f"{cmd}:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
        return res

    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path / "dist"), str(src)])
    (wheel,) = (tmp_path / "dist").glob("abhsmc-*.whl")
    venv = tmp_path / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", str(venv)])  # this pip installs into it (--python)
    py = venv / "bin" / "python"
    pip = [sys.executable, "-m", "pip", "--python", str(py)]
    # the core's dependencies, as the wheel declares them (and theirs), are the distributions of this test
    # environment (installed from constraints.txt), linked file by file instead of downloaded again; the wheel
    # itself is installed by pip, which then checks that every requirement it declares is met
    site = Path(run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip())
    _link_distributions(_requirement_closure(wheel), site)
    run([*pip, "install", "-q", "--no-index", "--no-deps", str(wheel)])
    run([*pip, "check"])

    res = run([str(py), "-c", IMPORT_ALL, json.dumps(sorted(EXTRA_OF_MODULE)), json.dumps(CORE_PACKAGES)],
              cwd=tmp_path)
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert got["origin"].startswith(str(venv))  # the installed wheel, not the checkout
    assert got["present"] == [], "the core alone installed optional packages"
    assert got["failed"] == {}
    for pkg in ("controller", "planner", "sim", "common"):
        assert any(m.startswith(pkg + ".") for m in got["imported"]), pkg
    assert {"controller.controllers", "planner.astar", "sim.engine"} <= set(got["imported"])

    # a command of an optional part says which extra to install, in one line, without a traceback
    serve = subprocess.run([str(venv / "bin" / "abhsmc"), "serve", "--port", "0", "--data-dir", str(tmp_path / "d")],
                           env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert serve.returncode == 2, serve.stderr
    assert serve.stderr.startswith("abhsmc serve: error: the package ") and serve.stderr.count("\n") == 1
    assert "pip install 'abhsmc[service]'" in serve.stderr and "Traceback" not in serve.stderr
