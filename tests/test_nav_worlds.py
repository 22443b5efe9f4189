"""Closed-loop integration: every shipped world reaches its goal without collision (headless, faster than
real time). The paper experiment also meets its required outcome: within 5 cm and 0.1 rad of the
goal, no overshoot, in at most 26 s, with the tracking errors reported."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from common.angles import wrap_angle
from nav.navsim import run_navigation

pytestmark = pytest.mark.slow

WORLDS = ["paper_experiment", "willow_office", "narrow_corridor", "moving_obstacles", "paper_experiment_mass25"]


def _check_reached(m):
    assert m["reached_goal"], m["failure_reason"]
    assert m["failure_reason"] is None
    assert m["collisions"] == 0 and m["min_clearance_m"] > 0.0
    assert m["final_goal_distance_m"] <= 0.05
    if m["final_heading_error_rad"] is not None:
        assert abs(m["final_heading_error_rad"]) <= 0.1
    assert abs(m["final_speed_mps"]) < 0.02
    for k in ("max_tracking_error_x_m", "max_tracking_error_y_m", "max_tracking_error_theta_rad"):
        assert m[k] is not None and math.isfinite(m[k])


def test_paper_experiment_outcome_through_the_nav_command(repo_root, tmp_path):
    from abhsmc import cli
    from nav.world import load_world

    world_file = repo_root / "examples/worlds/paper_experiment.yaml"
    assert cli.main(["nav", str(world_file), "--out", str(tmp_path), "--quiet"]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("reached_goal", "time_to_goal_s", "final_goal_distance_m", "final_heading_error_rad",
                "min_clearance_m", "collisions", "path_length_m", "max_tracking_error_x_m",
                "max_tracking_error_y_m", "max_tracking_error_theta_rad", "replans", "failure_reason"):
        assert key in m
    assert m["controller_id"] == "abhsmc"
    _check_reached(m)
    assert m["time_to_goal_s"] <= 26.0
    assert m["overshoot_m"] is not None and m["overshoot_m"] <= 0.05  # the paper's robot stopped 0.26 m past
    assert m["obstacles_appeared"] == 1
    assert m["path_blocked_events"] >= 1  # the sudden obstacle was seen and the path replanned around it
    # the paper's start conditions: 4.39 m to the goal, already moving at 0.25 m/s, obstacle at 3.08 m
    w = load_world(world_file)
    assert math.hypot(w.goal[0] - w.robot.start[0], w.goal[1] - w.robot.start[1]) == pytest.approx(4.39, abs=1e-9)
    assert w.robot.initial_velocity[0] == 0.25
    assert w.obstacles[0].appear.when_goal_distance_m == 3.08
    html = (tmp_path / "navigation.html").read_text()
    assert "cdn.plot.ly" not in html and 'src="plotly.min.js"' in html
    for trace in ("costmap", "lidar hits", "global path", "local plans (over time)", "robot trajectory",
                  "obstacle sudden_box", "e_x [cm]", "v_r [m", "nav_state"):
        assert f'"name":"{trace}' in html  # (plotly escapes "/" in the JSON)
    assert (tmp_path / "plotly.min.js").stat().st_size > 1_000_000


@pytest.mark.parametrize("world", WORLDS[1:])
def test_world_reaches_goal_without_collision(repo_root, world):
    res = run_navigation(repo_root / f"examples/worlds/{world}.yaml")
    _check_reached(res.metrics)
    assert res.metrics["path_length_m"] >= math.hypot(res.world.goal[0] - res.world.robot.start[0],
                                                      res.world.goal[1] - res.world.robot.start[1]) - 0.05


def test_paper_experiment_start_and_sudden_obstacle_as_in_the_paper(repo_root):
    """What the run did, not only what the file says: moving at 0.25 m/s from 4.39 m out, and the box
    appearing on the current global path when the robot is 3.08 m from the goal."""
    res = run_navigation(repo_root / "examples/worlds/paper_experiment.yaml")
    a, goal = res.arrays(), res.world.goal
    assert a["state"][0, 3] == pytest.approx(0.25, abs=0.01)  # first record (10 ms in): already moving
    d_goal = np.hypot(a["state"][:, 0] - goal[0], a["state"][:, 1] - goal[1])
    assert d_goal[0] == pytest.approx(4.39, abs=0.01)
    (ev,) = [e for e in res.record.events if e["kind"] == "obstacle_appeared"]
    k = int(np.argmin(np.abs(a["t_s"] - ev["t_s"])))
    assert d_goal[k] == pytest.approx(3.08, abs=0.01)  # one control step moves the robot < 5 mm
    t_path, path = [(t, np.asarray(p)) for t, p in res.record.global_paths if t <= ev["t_s"]][-1]
    box = res.world.obstacles[0]
    on_box = (np.abs(path[:, 0] - box.x_m) <= box.width_m / 2) & (np.abs(path[:, 1] - box.y_m) <= box.height_m / 2)
    assert on_box.any(), "the sudden obstacle must block the path the robot was following"
    assert res.metrics["reached_goal"] and res.metrics["collisions"] == 0


@pytest.mark.parametrize("goal_theta_rad", [0.0, 1.5708, -1.5708])
def test_return_trip_with_a_final_heading_needs_one_approach(goal_theta_rad):
    """Drive back from the paper world's goal to its start and stop there facing 0 (a 180 deg turn on the
    spot after arriving heading about pi) or +-90 deg. The robot arrives along a curving TEB path; the
    final approach must start from its heading (no step in theta_r while moving), end at rest on the goal
    and turn in place, within 5 cm and 0.1 rad, in ONE approach. (With a straight-line approach from a
    0.7 rad heading error the robot ended 7 cm off, crept during the turn, and needed several
    re-approaches: 41 s instead of 24 s.)"""
    from dataclasses import replace

    from nav.world import load_world

    w = load_world("examples/worlds/paper_experiment.yaml")
    g, s = w.goal, w.robot.start
    back = replace(w, robot=replace(w.robot, start=(g[0], g[1], 0.0), initial_velocity=(0.0, 0.0)), obstacles=())
    res = run_navigation(back, goal=(s[0], s[1], goal_theta_rad), max_time_s=60)
    m = res.metrics
    _check_reached(m)
    assert m["final_heading_error_rad"] is not None
    assert sum(e["kind"] == "approach" for e in res.record.events) == 1, "no re-approach needed"
    assert m["time_to_goal_s"] <= 30.0


def test_paper_experiment_on_the_realistic_plant(repo_root):
    """The paper experiment on the study's realistic robot (5 N m per-wheel torque limit, viscous + Coulomb
    wheel friction, measurement noise on the state the navigator and controller get): the same outcome as
    on the ideal plant, measured on the TRUE state: goal reached, no collision, within 5 cm and 0.1 rad, at
    rest, in at most 26 s, no overshoot beyond 5 cm, the sudden obstacle seen and avoided.

    "At rest" twice. (1) The true speed when goal_reached is declared is below 0.02 m/s, as for the ideal
    worlds; the margin is small: over seeds 0-9 ABHSMC ends at 0.004-0.019 m/s (BHSMC 0.005-0.017), and
    our RBFN-SOSMC reconstruction fails it in 3 of 10 seeds (up to 0.045 m/s), so this run's seed-0 value
    is a sample, not a bound. (2) While it holds the goal for 2 s the robot stays within the tolerances
    and its true speed averaged over 0.5 s stays below 0.02 m/s: the 0.01 m/s white speed noise fed to the
    sliding-mode law makes the held robot vibrate (true v RMS 0.03 m/s, peaks 0.09 m/s; the study engine's
    realistic mode shows the same v - v_r spread) while it moves a few mm. The navigator's own check is on
    the MEASURED state (|v| < 0.02 m/s, |omega| < 0.05 rad/s)."""
    res = run_navigation(repo_root / "examples/worlds/paper_experiment_realistic.yaml")
    m, sim = res.metrics, res.sim
    assert m["plant_mode"] == "realistic" and sim.realistic
    assert m["reached_goal"], m["failure_reason"]
    assert m["failure_reason"] is None
    assert m["collisions"] == 0 and m["min_clearance_m"] > 0.0
    assert m["final_goal_distance_m"] <= 0.05
    assert abs(m["final_heading_error_rad"]) <= 0.1
    assert abs(m["final_speed_mps"]) < 0.02  # measured 0.006 m/s (seed 0)
    assert m["time_to_goal_s"] <= 26.0
    assert m["overshoot_m"] is not None and m["overshoot_m"] <= 0.05
    assert m["obstacles_appeared"] == 1 and m["path_blocked_events"] >= 1
    for k in ("max_tracking_error_x_m", "max_tracking_error_y_m", "max_tracking_error_theta_rad"):
        assert m[k] is not None and math.isfinite(m[k])
    # the controller allocated within the known actuator limit: no commanded torque beyond 5 N m
    assert np.abs(np.asarray(res.record.torque)).max() <= sim.true_params.torque_limit_nm + 1e-9
    # the recorded state is the true one; the navigator saw it with noise
    assert not np.array_equal(np.asarray(res.record.measured), np.asarray(res.record.state))
    goal, cfg = sim.navigator.goal, sim.cfg
    held = []
    for _ in range(200):  # hold the goal for 2 s
        sim.step()
        held.append(sim.state_vector)
    held = np.asarray(held)
    assert sim.status()["nav_state"] == "goal_reached"
    assert np.hypot(held[:, 0] - goal[0], held[:, 1] - goal[1]).max() <= cfg.xy_goal_tolerance_m
    assert np.abs(wrap_angle(held[:, 2] - goal[2])).max() <= cfg.yaw_goal_tolerance_rad
    window = np.ones(50) / 50  # 0.5 s
    assert np.abs(np.convolve(held[:, 3], window, mode="valid")).max() < cfg.stopped_speed_mps
    assert np.abs(np.convolve(held[:, 4], window, mode="valid")).max() < cfg.stopped_yaw_rate_radps
    assert np.sqrt(np.mean(held[:, 3] ** 2)) <= 0.05  # the noise-driven vibration (measured 0.029 m/s RMS)
