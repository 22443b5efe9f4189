"""The robots of one ``abhsmc demo`` share one simulated world through a small memory-mapped file.

Each robot process maps the same file (:func:`create_fleet_file` makes it, one row per robot) as a
:class:`nav.simworld.FleetTable`: the robot writes its true pose there after each control step and its
simulator draws the others as moving obstacles of their footprint. The file is the simulated world's
ground truth, not a message between robots: a lidar sees where another robot truly is, not where that
robot believes it is, and no robot needs the right to read another one's zenoh keys.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nav.simworld import FLEET_COLUMNS, FleetTable

_ROW_BYTES = 8 * len(FLEET_COLUMNS)


def create_fleet_file(path: str | Path, n: int) -> Path:
    """Write an empty table of ``n`` robots to ``path`` (replacing any file there); returns the path."""
    if n < 1:
        raise ValueError(f"a fleet has at least one robot, got {n}")
    path = Path(path)
    path.write_bytes(bytes(_ROW_BYTES * int(n)))
    return path


def open_fleet_file(path: str | Path) -> FleetTable:
    """Map the table in ``path`` (made by :func:`create_fleet_file`) shared with the other processes.

    Raises
    ------
    ValueError
        No such file, or its size is not a whole number of rows.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"fleet file {path} not found (abhsmc demo makes it for its robots)")
    size = path.stat().st_size
    if size == 0 or size % _ROW_BYTES:
        raise ValueError(f"fleet file {path} holds {size} bytes, not a whole number of {_ROW_BYTES}-byte rows")
    rows = np.memmap(path, dtype=np.float64, mode="r+", shape=(size // _ROW_BYTES, len(FLEET_COLUMNS)))
    return FleetTable(rows)


__all__ = ["create_fleet_file", "open_fleet_file"]
