"""`abhsmc plan`: optimal grid length on a Moving AI map saved as a ROS map; typed failures without traceback."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from abhsmc.cli import main
from planner.maps import OccupancyMap, load_movingai_map, load_movingai_scen, save_map


@pytest.fixture(scope="module")
def arena(shared_data, tmp_path_factory):
    grid = load_movingai_map(shared_data / "movingai" / "arena.map")
    occ = np.where(grid, 0, 100).astype(np.int8)[::-1]
    m = OccupancyMap(occ, 0.05, (-1.0, -2.0, 0.0))
    path = tmp_path_factory.mktemp("arena") / "arena.yaml"
    save_map(m, path)
    return m, path, load_movingai_scen(shared_data / "movingai" / "arena.map.scen")


def _world(m, x, y_file):
    cx, cy = m.cell_to_world(x, m.height - 1 - y_file)
    return float(cx), float(cy)


def test_plan_raw_grid_optimal_length(arena, tmp_path, capsys):
    m, yaml_path, problems = arena
    for _, _, _, _, sx, sy, gx, gy, optimal in problems[::13]:
        out = tmp_path / "p.json"
        s, g = _world(m, sx, sy), _world(m, gx, gy)
        rc = main(["plan", str(yaml_path), "--start", *map(str, s), "--goal", *map(str, g), "0.3",
                   "--robot-radius", "0", "--alpha", "0", "--out", str(out)])
        assert rc == 0
        doc = json.loads(out.read_text())
        assert doc["cost"] == pytest.approx(optimal * 0.05, abs=1e-6 * 0.05)
        poses = np.array(doc["poses"])
        assert poses.shape[1] == 3 and poses[-1, 2] == 0.3
        np.testing.assert_allclose(poses[0, :2], s)
        np.testing.assert_allclose(poses[-1, :2], g)
        length = float(np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T)))
        assert doc["length_m"] == pytest.approx(length)
        assert doc["length_m"] <= doc["cost"] + 1e-9
        assert doc["expanded_nodes"] > 0 and doc["time_ms"] >= 0
    assert "poses, length" in capsys.readouterr().out


def test_plan_failures_typed_messages(arena, tmp_path, capsys):
    m, yaml_path, _ = arena
    out = tmp_path / "p.json"
    occ_iy, occ_ix = np.argwhere(m.grid == 100)[0]
    ox, oy = (float(v) for v in m.cell_to_world(occ_ix, occ_iy))
    free_iy, free_ix = np.argwhere(m.grid == 0)[0]
    fx, fy = (float(v) for v in m.cell_to_world(free_ix, free_iy))
    cases = [
        (["--start", str(ox), str(oy), "--goal", str(fx), str(fy)], 3, "start_occupied: start ("),
        (["--start", str(fx), str(fy), "--goal", "500", "0"], 3, "goal_outside_map: goal (500.000 m, 0.000 m)"),
        (["--start", str(fx), str(fy), "--goal", str(fx), str(fy), "--robot-radius", "-1"], 2, "robot_radius_m"),
        (["--start", "1", "--goal", str(fx), str(fy)], 2, "--start takes X Y [THETA]"),
    ]
    for extra, code, needle in cases:
        rc = main(["plan", str(yaml_path), *extra, "--out", str(out)])
        err = capsys.readouterr().err
        assert rc == code, err
        assert needle in err
    rc = main(["plan", str(tmp_path / "missing.yaml"), "--start", "0", "0", "--goal", "1", "1", "--out", str(out)])
    assert rc == 2 and "cannot read map file" in capsys.readouterr().err
    # the map's image given instead of its YAML (binary, not text): said so, no traceback
    pgm = tmp_path / "image.pgm"
    pgm.write_bytes(b"P5\n2 2\n255\n\xcd\xff\x00\x80")
    rc = main(["plan", str(pgm), "--start", "0", "0", "--goal", "1", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "is not a ROS map YAML" in err and "pass the map's YAML file" in err, err


def test_plan_subprocess_no_traceback(arena, tmp_path):
    _, yaml_path, _ = arena
    proc = subprocess.run(
        [sys.executable, "-m", "abhsmc.cli", "plan", str(yaml_path), "--start", "-100", "0", "--goal", "0", "0",
         "--out", str(tmp_path / "x.json")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 3
    assert "start_outside_map" in proc.stderr and "Traceback" not in proc.stderr
