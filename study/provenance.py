"""Where a result came from: the source commit (and whether the tree had uncommitted changes), the package
versions, the full gain set of every controller and variant used, and the seeds.

Every result file of the studies carries it under ``"provenance"`` (``metrics.json`` of ``abhsmc paper``
and ``abhsmc run``, ``study.json``, ``sweep.json``, ``montecarlo.json``), so a number can be traced to
the code and settings that produced it.
"""

from __future__ import annotations

import functools
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

#: distributions whose versions are recorded (absent ones are recorded as None)
PACKAGES = ("numpy", "numba", "scipy", "pydantic", "plotly", "control")

_ROOT = Path(__file__).resolve().parent.parent


@functools.lru_cache(maxsize=1)
def source_state() -> dict[str, Any]:
    """``{"commit": sha or None, "dirty": bool or None}`` of the source tree (None outside a git checkout)."""
    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(_ROOT), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit.strip() if commit else None, "dirty": None if status is None else bool(status.strip())}


@functools.lru_cache(maxsize=1)
def package_versions() -> dict[str, str | None]:
    """Versions of Python and of :data:`PACKAGES`."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def gain_set(controller_id: str, gains: Any = None, variant: str = "corrected") -> dict[str, Any]:
    """Every gain of ``controller_id`` (defaults filled in) as a plain dict, plus the settings ``auto``
    resolves to for ``variant`` (``resolved``)."""
    from controller.gains import gains_from_dict, gains_type

    if gains is None:
        g = gains_type(controller_id)()
    elif isinstance(gains, dict):
        g = gains_from_dict(controller_id, gains)
    else:
        g = gains
    out: dict[str, Any] = {"controller": controller_id, "variant": variant, "gains": g.model_dump(mode="json")}
    if hasattr(g, "resolved_inputs"):
        out["resolved"] = {"rbf_inputs": g.resolved_inputs(variant), "rbf_layer": g.resolved_rbf_layer(variant),
                           "projection": g.resolved_projection(variant)}
    return out


def provenance(gain_sets: list[dict[str, Any]] | None = None, seeds: list[int] | None = None,
               **extra: Any) -> dict[str, Any]:
    """The provenance block of a result file.

    Parameters
    ----------
    gain_sets : list of dict, optional
        :func:`gain_set` of every (controller, gains, variant) the result used (duplicates removed).
    seeds : list of int, optional
        Every seed the result used.
    **extra
        Further settings to record (e.g. ``base_seed``).
    """
    uniq: list[dict[str, Any]] = []
    for gs in gain_sets or []:
        if gs not in uniq:
            uniq.append(gs)
    return {**source_state(), "packages": package_versions(), "gain_sets": uniq,
            "seeds": sorted(set(int(s) for s in (seeds or []))), **extra}
