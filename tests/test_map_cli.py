"""``abhsmc map``: a short mapping drive writes a loadable ROS map, the metrics and the figure; bad input
is refused with what is wrong (exit 2)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from abhsmc.cli import main
from nav.mapping import parse_route
from planner.maps import load_map

WORLDS = Path(__file__).resolve().parents[1] / "examples" / "worlds"
MAPPING = WORLDS / "paper_experiment_mapping.yaml"


def test_a_short_drive_writes_map_metrics_and_figure(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["map", str(MAPPING), "--out", str(out), "--route=-1.5,4.975", "--quiet"])
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    for key in ("ate_rms_m", "ate_max_m", "odometry_ate_rms_m", "map_agreement", "map_occupied_iou", "scans",
                "scan_match_hz", "reached"):
        assert key in m
    assert m["reached"] is True and m["collisions"] == 0 and m["waypoints_reached"] == 1
    assert m["ate_rms_m"] < 0.03
    assert m["map_agreement"] > 0.9
    assert m["scans"] >= 10 and m["scan_match_hz"] > 40
    built = load_map(out / "map.yaml")  # ROS map_server format
    assert built.resolution_m == pytest.approx(0.05)
    assert built.occupied_mask.sum() == m["map_cells_occupied"]
    assert (out / "map.pgm").is_file() and (out / "mapping.html").is_file()
    assert "reached=True" in capsys.readouterr().out


@pytest.mark.parametrize("route, message", [
    ("-2.0,4.975;1.1,2.5", "route waypoint 2 (1.1, 2.5) is in or next to a wall"),
    ("-2.0,4.975;50,50", "route waypoint 2 (50, 50) lies outside the world's map"),
    ("-2.0,4.975;abc", "route waypoint 2 'abc': expected 'x_m,y_m'"),
])
def test_bad_routes_are_refused(tmp_path, capsys, route, message):
    rc = main(["map", str(MAPPING), "--out", str(tmp_path / "o"), f"--route={route}", "--quiet"])
    assert rc == 2
    assert message in capsys.readouterr().err


def test_a_route_behind_a_wall_is_refused(tmp_path, capsys):
    # two rooms 2 m x 2 m, a closed wall between them: the second room is free but unreachable
    import numpy as np

    img = np.full((40, 80), 254, dtype=np.uint8)
    img[:, 38:42] = 0
    img[0:2, :] = img[-2:, :] = 0
    img[:, 0:2] = img[:, -2:] = 0
    (tmp_path / "m.pgm").write_bytes(b"P5\n80 40\n255\n" + img.tobytes())
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                                     "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (tmp_path / "w.yaml").write_text("map: m.yaml\nrobot: {start: [1.0, 1.0, 0.0]}\n"
                                     "localization: {mode: scan_matching}\nmapping: {route: [[3.0, 1.0]]}\n")
    rc = main(["map", str(tmp_path / "w.yaml"), "--out", str(tmp_path / "o"), "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "route waypoint 1 (3, 1): no way from the start (1, 1) in the true map, the route crosses a wall" in err


def test_a_world_without_mapping_is_refused(tmp_path, capsys):
    rc = main(["map", str(WORLDS / "paper_experiment.yaml"), "--out", str(tmp_path / "o"), "--quiet"])
    assert rc == 2
    assert "has no 'mapping:' section" in capsys.readouterr().err


def test_parse_route_reads_semicolon_separated_pairs():
    assert parse_route("1,2; 3.5,-4;") == ((1.0, 2.0), (3.5, -4.0))


@pytest.mark.slow
def test_the_paper_experiment_on_its_built_map_and_the_scan_matched_pose(tmp_path):
    """Map the paper room, then run the paper experiment (goal 4.39 m ahead, the sudden box) on the built
    map with the pose from scan matching: the goal is reached within 5 cm, without a collision."""
    import yaml

    out = tmp_path / "map"
    assert main(["map", str(MAPPING), "--out", str(out), "--quiet", "--no-figure"]) == 0
    mapping = json.loads((out / "metrics.json").read_text())
    assert mapping["map_agreement"] >= 0.95
    world = yaml.safe_load((WORLDS / "paper_experiment_scan_matching.yaml").read_text())
    world["map"] = str(out / "map.yaml")
    del world["map_crop"]
    # correct matches on a built map reach a mean squared residual of 0.38 with the box in view
    world["localization"]["max_mean_residual"] = 0.45
    (tmp_path / "w.yaml").write_text(yaml.safe_dump(world))
    assert main(["nav", str(tmp_path / "w.yaml"), "--out", str(tmp_path / "nav"), "--quiet", "--no-figure"]) == 0
    m = json.loads((tmp_path / "nav" / "metrics.json").read_text())
    assert m["reached_goal"] and m["collisions"] == 0 and m["obstacles_appeared"] == 1
    assert m["final_goal_distance_m"] <= 0.05
    assert m["ate_rms_m"] <= 0.02


def test_the_built_map_grows_and_its_revision_counts_the_costmap_refreshes():
    from nav.navsim import NavSimulation
    from nav.world import load_world

    sim = NavSimulation(load_world(MAPPING), record=False)
    assert sim.map_revision == 0 and sim.built_map.occupied_mask.sum() == 0
    sim.set_goal(-1.5, 4.975)
    counts = []
    for _ in range(3):
        for _ in range(110):  # 1.1 s: at least one refresh (costmap_period_s 1 s) while the robot moves
            sim.step()
        counts.append(int(sim.built_map.occupied_mask.sum()))
    assert sim.map_revision >= 3
    assert counts[0] > 100 and counts[-1] >= counts[0]
    assert (sim.costmap.map.grid == sim.built_map.grid).mean() > 0.9
    np.testing.assert_allclose(sim.estimated_pose[:2], sim.state_vector[:2], atol=0.03)
