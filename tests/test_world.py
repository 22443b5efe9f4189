"""World files: typed parsing, refusals with hints, and run-time dynamic obstacles."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nav.world import load_world, parse_world
from sim.world import DynamicObstacles, WorldConfigError, box_signed_distance, circle_signed_distance

MAP_YAML = "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


@pytest.fixture()
def world_dir(tmp_path: Path) -> Path:
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "m.yaml").write_text(MAP_YAML)
    (tmp_path / "maps" / "m.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes([254] * 16))
    return tmp_path


def _base() -> dict:
    return {"map": "maps/m.yaml", "robot": {"start": [1, 2, 0.5], "initial_velocity": [0.25, 0.0]},
            "goal": [3, 4]}


def test_parse_resolves_map_relative_to_file_and_reads_fields(world_dir):
    f = world_dir / "w.yaml"
    f.write_text("map: maps/m.yaml\nrobot: {start: [1, 2, 0.5], initial_velocity: [0.25, 0]}\n"
                 "goal: [3, 4, 1.0]\ncontroller: bhsmc\nlidar: {rate_hz: 5.5}\n"
                 "obstacles:\n  - {id: a, shape: circle, x_m: 1, y_m: 1, radius_m: 0.2,"
                 " appear: {when_goal_distance_m: 3.08}}\n")
    w = load_world(f)
    assert w.map_path == (world_dir / "maps" / "m.yaml").resolve()
    assert w.robot.start == (1.0, 2.0, 0.5)
    assert w.robot.initial_velocity == (0.25, 0.0)
    assert w.goal == (3.0, 4.0, 1.0)
    assert w.controller == "bhsmc"
    assert w.lidar.rate_hz == 5.5 and w.lidar.range_max_m == 12.0
    assert w.obstacles[0].appear.when_goal_distance_m == 3.08
    assert w.name == "w"


def test_goal_without_heading(world_dir):
    w = parse_world(_base(), world_dir)
    assert w.goal == (3.0, 4.0, None)


def test_teb_overrides_are_kept(world_dir):
    w = parse_world(_base() | {"teb": {"weight_obstacle": 80.0, "max_number_classes": 2}}, world_dir)
    assert dict(w.teb) == {"weight_obstacle": 80.0, "max_number_classes": 2}


@pytest.mark.parametrize(
    ("patch", "needle"),
    [
        ({"robto": {}}, "did you mean 'robot'"),
        ({"robot": {"strat": [0, 0, 0]}}, "did you mean 'start'"),
        ({"lidar": {"rate_hx": 10}}, "did you mean 'rate_hz'"),
        ({"navigator": {"xy_goal_tolerance": 0.1}}, "did you mean 'xy_goal_tolerance_m'"),
        ({"obstacles": [{"shape": "circle", "x_m": 0, "y_m": 0, "radius": 0.2}]}, "did you mean 'radius_m'"),
        ({"obstacles": [{"shape": "circel", "x_m": 0, "y_m": 0, "radius_m": 0.2}]}, "did you mean 'circle'"),
        ({"controller": "abhsm"}, "did you mean 'abhsmc'"),
        ({"teb": {"max_vel_x": 0.3}}, "did you mean 'max_vel_x_mps'"),
        ({"tebb": {}}, "did you mean 'teb'"),
        ({"obstacles": [{"shape": "box", "x_m": 0, "y_m": 0, "width_m": 1}]}, "needs 'width_m' and 'height_m'"),
        ({"obstacles": [{"shape": "circle", "x_m": 0, "y_m": 0, "radius_m": -1}]}, "must be > 0"),
        ({"robot": {"start": [0, "a", 0]}}, "robot.start[1]: expected a number"),
        ({"map": "maps/nope.yaml"}, "map file not found"),
        ({"navigator": {"control_period_s": 0.0105}}, "whole multiple of plant_dt_s"),
        ({"obstacles": [{"id": "a", "shape": "circle", "x_m": 0, "y_m": 0, "radius_m": 1},
                        {"id": "a", "shape": "circle", "x_m": 1, "y_m": 0, "radius_m": 1}]}, "duplicate"),
        ({"obstacles": [{"shape": "circle", "x_m": 0, "y_m": 0, "radius_m": 1,
                         "motion": {"velocity_mps": [1, 0], "waypoints": [[0, 0], [1, 1]]}}]}, "exactly one of"),
    ],
)
def test_bad_world_refused_with_reason(world_dir, patch, needle):
    data = _base() | patch
    with pytest.raises(WorldConfigError) as exc:
        parse_world(data, world_dir)
    assert needle in str(exc.value)


def test_signed_distances_known_answers():
    assert circle_signed_distance(3.0, 4.0, 0.0, 0.0, 1.0) == pytest.approx(4.0)
    # axis-aligned 2x1 box at the origin: outside along x, inside, outside at a corner
    assert box_signed_distance(2.0, 0.0, 0, 0, 2.0, 1.0, 0.0) == pytest.approx(1.0)
    assert box_signed_distance(0.0, 0.0, 0, 0, 2.0, 1.0, 0.0) == pytest.approx(-0.5)
    assert box_signed_distance(4.0, 4.5, 0, 0, 2.0, 1.0, 0.0) == pytest.approx(5.0)
    # rotated by 90 degrees the long side lies along y
    assert box_signed_distance(0.0, 2.0, 0, 0, 2.0, 1.0, math.pi / 2) == pytest.approx(1.0)


def test_dynamic_obstacles_add_move_remove_and_refusals():
    obs = DynamicObstacles()
    oid = obs.add({"shape": "circle", "x_m": 1.0, "y_m": 0.0, "radius_m": 0.5})
    bid = obs.add({"shape": "box", "x_m": -2.0, "y_m": 0.0, "width_m": 1.0, "height_m": 1.0, "yaw_rad": 0.0})
    assert oid != bid and len(obs) == 2
    assert obs.signed_distance(np.array([0.0]), np.array([0.0]))[0] == pytest.approx(0.5)
    obs.move(oid, 5.0, 0.0)
    assert obs.signed_distance(np.array([0.0]), np.array([0.0]))[0] == pytest.approx(1.5)
    obs.remove(bid)
    assert bid not in obs
    with pytest.raises(ValueError, match="unknown obstacle id"):
        obs.remove(bid)
    with pytest.raises(ValueError, match="did you mean 'radius_m'"):
        obs.add({"shape": "circle", "x_m": 0, "y_m": 0, "radiu_m": 1})
    with pytest.raises(ValueError, match="already in use"):
        obs.add({"id": oid, "shape": "circle", "x_m": 0, "y_m": 0, "radius_m": 1})
    assert len(obs) == 1  # refusals lose nothing already accepted


def test_appear_triggers_and_motion():
    obs = DynamicObstacles()
    a = obs.add({"shape": "circle", "x_m": 0, "y_m": 0, "radius_m": 0.1, "appear": {"when_goal_distance_m": 3.08}})
    b = obs.add({"shape": "circle", "x_m": 0, "y_m": 0, "radius_m": 0.1, "appear": {"at_time_s": 2.0},
                 "motion": {"velocity_mps": [0.5, 0.0]}})
    c = obs.add({"shape": "circle", "x_m": 0, "y_m": 0, "radius_m": 0.1,
                 "motion": {"waypoints": [[0, 0], [2, 0]], "speed_mps": 1.0, "mode": "pingpong"}})
    assert [o["id"] for o in obs.as_dicts()] == [c]
    assert obs.update(1.0, robot_xy=(0.0, 0.0), goal_xy=(4.0, 0.0)) == []
    assert obs.update(1.5, robot_xy=(1.0, 0.0), goal_xy=(4.0, 0.0)) == [a]
    assert obs.update(2.0, robot_xy=(1.0, 0.0), goal_xy=(4.0, 0.0)) == [b]
    obs.update(4.0)
    d = {o["id"]: o for o in obs.as_dicts()}
    assert d[b]["x_m"] == pytest.approx(1.0)  # 0.5 m/s for 2 s after appearing
    assert d[c]["x_m"] == pytest.approx(0.0)  # out 2 m and back 2 m in 4 s
    obs.update(3.0)
    assert {o["id"]: o for o in obs.as_dicts()}[c]["x_m"] == pytest.approx(1.0)


def test_map_crop_keeps_cells_and_world_coordinates(repo_root):
    from nav.world import load_world_map
    from planner.maps import load_map

    w = load_world(repo_root / "examples/worlds/paper_experiment.yaml")
    full = load_map(w.map_path)
    crop = load_world_map(w)
    assert w.map_crop == (-6.0, 0.0, 4.0, 10.0)
    assert crop.width == 200 and crop.height == 200 and crop.resolution_m == full.resolution_m
    rng = np.random.default_rng(1)
    xs = rng.uniform(-5.9, 3.9, 200)
    ys = rng.uniform(0.1, 9.9, 200)
    assert [crop.value_at(x, y) for x, y in zip(xs, ys, strict=True)] == \
        [full.value_at(x, y) for x, y in zip(xs, ys, strict=True)]


def test_plant_mode_defaults_to_the_ideal_paper_plant(world_dir):
    from sim.dynamics import RobotParams

    w = parse_world(_base(), world_dir)
    assert w.plant.mode == "paper" and not w.plant.realistic
    assert w.plant.true_params() == RobotParams()  # as before: Table 1, nothing else
    heavy = parse_world(_base() | {"plant": {"mass_kg": 25}}, world_dir)
    assert heavy.plant.mode == "paper" and heavy.plant.true_params() == RobotParams().with_mass(25.0)


def test_realistic_plant_takes_the_studys_realistic_defaults_and_overrides(world_dir):
    from sim.dynamics import RobotParams
    from sim.engine import MODES
    from sim.world import PLANT_MODES

    assert PLANT_MODES == MODES  # the same two modes as the study
    w = parse_world(_base() | {"plant": {"mode": "realistic"}}, world_dir)
    p, d = w.plant.true_params(), RobotParams()
    assert w.plant.realistic
    assert (p.torque_limit_nm, p.viscous_nm_s_rad, p.coulomb_nm, p.noise_std) == \
        (d.torque_limit_nm, d.viscous_nm_s_rad, d.coulomb_nm, d.noise_std) == (5.0, 0.02, 0.05, (0.002, 0.002, 0.005, 0.01, 0.02))
    w = parse_world(_base() | {"plant": {"mode": "realistic", "mass_kg": 15, "torque_limit_nm": 3,
                                         "viscous_nm_s_rad": 0, "coulomb_nm": 0.1,
                                         "noise_std": [0.001, 0.001, 0.002, 0.0, 0.0]}}, world_dir)
    p = w.plant.true_params()
    assert p.mass_kg == 15.0 and p.inertia_kg_m2 == pytest.approx(3.818 * 1.5)
    assert (p.torque_limit_nm, p.viscous_nm_s_rad, p.coulomb_nm) == (3.0, 0.0, 0.1)
    assert p.noise_std == (0.001, 0.001, 0.002, 0.0, 0.0)


@pytest.mark.parametrize(
    ("plant", "needle"),
    [
        ({"mdoe": "realistic"}, "plant.mdoe: unknown key; did you mean 'mode'?"),
        ({"mode": "realistic", "torque_limit": 4}, "did you mean 'torque_limit_nm'?"),
        ({"mode": "realistc"}, "plant.mode: unknown mode 'realistc' — did you mean 'realistic'?"),
        ({"mode": 1}, "plant.mode: unknown mode 1"),
        ({"torque_limit_nm": 4}, "plant.torque_limit_nm: only used with 'mode: realistic'"),
        ({"mode": "paper", "noise_std": [0, 0, 0, 0, 0]}, "plant.noise_std: only used with 'mode: realistic'"),
        ({"mode": "realistic", "torque_limit_nm": 0}, "plant.torque_limit_nm: must be > 0"),
        ({"mode": "realistic", "torque_limit_nm": math.inf}, "plant.torque_limit_nm: must be finite"),
        ({"mode": "realistic", "coulomb_nm": -0.1}, "plant.coulomb_nm: must be >= 0"),
        ({"mode": "realistic", "viscous_nm_s_rad": "x"}, "plant.viscous_nm_s_rad: expected a number"),
        ({"mode": "realistic", "noise_std": [0.1, 0.1]}, "plant.noise_std: expected 5 numbers"),
        ({"mode": "realistic", "noise_std": [0, 0, -1, 0, 0]}, "plant.noise_std[2]: must be >= 0"),
        ({"mass_kg": 0}, "plant.mass_kg: must be > 0"),
        ({"mass_kg": True}, "plant.mass_kg: expected a number"),
    ],
)
def test_bad_plant_refused_naming_the_field(world_dir, plant, needle):
    with pytest.raises(WorldConfigError) as exc:
        parse_world(_base() | {"plant": plant}, world_dir)
    assert needle in str(exc.value)


def test_realistic_world_file_is_the_paper_experiment_with_the_realistic_plant(repo_root):
    from dataclasses import replace

    paper = load_world(repo_root / "examples/worlds/paper_experiment.yaml")
    real = load_world(repo_root / "examples/worlds/paper_experiment_realistic.yaml")
    assert real.plant.mode == "realistic" and paper.plant.mode == "paper"
    same = ("map_path", "map_crop", "robot", "goal", "controller", "lidar", "navigator", "obstacles", "teb",
            "max_time_s")
    assert replace(real, plant=paper.plant, name=paper.name, description=paper.description,
                   source_path=paper.source_path) == paper, [k for k in same if getattr(real, k) != getattr(paper, k)]


def test_every_problem_of_a_file_is_reported_at_once_one_line_each(world_dir):
    f = world_dir / "w.yaml"
    f.write_text("map: maps/m.yaml\nrobto: {}\ngoal: [1, .nan]\nlidar: {rate_hz: true}\nmax_time_s: '40'\n"
                 "navigator: {lookahead_m: 0, max_recoveries: 2.5}\n"
                 "obstacles:\n  - {shape: circle, x_m: 0, y_m: 0, radius_m: 0.1, width_m: 1}\n")
    with pytest.raises(WorldConfigError) as exc:
        load_world(f)
    assert str(exc.value).splitlines() == [
        f"{f}: invalid world file:",
        "  robto: unknown key; did you mean 'robot'? allowed keys: controller, description, goal, lidar, localization, map, "
        "map_crop, mapping, max_time_s, name, navigator, obstacles, plant, robot, teb",
        "  goal[1]: must be finite, got nan",
        "  lidar.rate_hz: expected a number, got True",
        "  navigator.lookahead_m: must be > 0, got 0.0",
        "  navigator.max_recoveries: expected a whole number, got 2.5",
        "  obstacles[0]: 'width_m' is for boxes; a circle takes 'radius_m'",
        "  max_time_s: expected a number, got '40'",
    ]


@pytest.mark.parametrize("text, needle", [
    ("", "map: missing"),
    ("- a\n- b\n", "expected a mapping of keys at the top level, got list"),
    ("map: maps/m.yaml\nlidar: [1]\n", "lidar: expected a mapping of keys, got [1]"),
    ("map: maps/m.yaml\nobstacles: {a: 1}\n", "obstacles: expected a list of obstacles"),
    ("map: maps/m.yaml\nmap: maps/m.yaml\n", "not valid YAML at line 2, column 1: duplicate key 'map'"),
    ("map: [maps/m.yaml\n", "not valid YAML at line 2"),
    ("map: maps/m.yaml\nteb: {max_vel_x_mps: .inf, weight_obstacel: 1}\n", "teb.weight_obstacel: unknown key"),
    # a navigation run of 1e300 s of robot time once started, its progress bar counting to 1e302 steps
    ("map: maps/m.yaml\nmax_time_s: 1e300\n", "max_time_s: must be <= 86400, got 1e+300"),
])
def test_hostile_world_files_give_one_readable_line_per_problem(world_dir, text, needle):
    f = world_dir / "w.yaml"
    f.write_text(text)
    with pytest.raises(WorldConfigError) as exc:
        load_world(f)
    assert needle in str(exc.value)
    assert "Traceback" not in str(exc.value) and "pydantic" not in str(exc.value)


def test_every_navigator_setting_is_checked(world_dir):
    """Settings added to NavigatorConfig are validated without code of their own: finite numbers >= 0."""
    import dataclasses

    from nav.config import NavigatorConfig

    for f in dataclasses.fields(NavigatorConfig):
        for bad in (-1, float("nan"), "1", True):
            with pytest.raises(WorldConfigError) as exc:
                parse_world(_base() | {"navigator": {f.name: bad}}, world_dir)
            assert f"navigator.{f.name}: " in str(exc.value), (f.name, bad)
    w = parse_world(_base() | {"navigator": {"max_recoveries": 5, "astar_alpha": 1}}, world_dir)
    assert (w.navigator.max_recoveries, w.navigator.astar_alpha) == (5, 1.0)
    assert dataclasses.replace(w.navigator, control_period_s=0.02).control_period_s == 0.02
    with pytest.raises(ValueError, match="whole multiple"):  # a copy is validated too
        dataclasses.replace(w.navigator, control_period_s=0.0105)
