"""Scenario YAML parsing: typed config, unknown keys refused with did-you-mean hints."""

import numpy as np
import pytest

from common.config import ConfigError
from study import scenario as sc


def test_empty_file_gives_defaults():
    cfg = sc.parse_scenario(None)
    assert cfg.trajectory.kind == "line"
    assert cfg.controller.id == "abhsmc"
    assert cfg.simulation.duration_s == 20.0


def test_scenario_errors_are_the_librarys_config_errors():
    """The library raises its own error (a ValueError); only the CLI turns it into an exit code."""
    from abhsmc.errors import user_error

    assert issubclass(sc.ScenarioError, ConfigError) and issubclass(sc.ScenarioError, ValueError)
    err = user_error(sc.ScenarioError("s.yaml: invalid scenario:\n  name: expected text, got 1"))
    assert err is not None and err.exit_code == 2 and str(err).startswith("s.yaml: invalid scenario")
    assert user_error(RuntimeError("a bug")) is None


def test_unknown_top_level_key_has_hint():
    with pytest.raises(ConfigError) as exc:
        sc.parse_scenario({"trajectroy": {"kind": "line"}})
    msg = str(exc.value)
    assert "trajectroy: unknown key" in msg
    assert "did you mean 'trajectory'" in msg


def test_unknown_nested_key_has_location_and_hint():
    with pytest.raises(sc.ScenarioError) as exc:
        sc.parse_scenario({"simulation": {"duraton_s": 5}, "controller": {"idd": "bhsmc"}})
    msg = str(exc.value)
    assert "simulation.duraton_s: unknown key; did you mean 'duration_s'" in msg
    assert "controller.idd: unknown key; did you mean 'id'" in msg


def test_bad_values_name_the_field():
    with pytest.raises(sc.ScenarioError) as exc:
        sc.parse_scenario({"controller": {"id": "pid"}, "simulation": {"duration_s": -1}})
    msg = str(exc.value)
    assert "controller.id" in msg and "abhsmc" in msg
    assert "simulation.duration_s" in msg


def test_waypoints_need_points_and_others_refuse_them():
    with pytest.raises(sc.ScenarioError, match="at least 2"):
        sc.parse_scenario({"trajectory": {"kind": "waypoints", "waypoints_m": [[0, 0]]}})
    with pytest.raises(sc.ScenarioError, match=r"do not apply to kind 'line' \(they belong to waypoints\)"):
        sc.parse_scenario({"trajectory": {"kind": "line", "speed_mps": 0.3}})
    cfg = sc.parse_scenario({"trajectory": {"kind": "waypoints", "waypoints_m": [[0, 0], [1, 1]],
                                             "speed_mps": 0.3}})
    assert cfg.trajectory.waypoints_m == [(0.0, 0.0), (1.0, 1.0)]


def test_control_period_must_be_multiple_of_plant_step():
    with pytest.raises(sc.ScenarioError, match="whole multiple"):
        sc.parse_scenario({"simulation": {"plant_dt_s": 0.001, "control_dt_s": 0.0025}})
    cfg = sc.parse_scenario({"simulation": {"plant_dt_s": 0.001, "control_dt_s": 0.01}})
    assert cfg.simulation.control_dt_s == 0.01


def test_non_mapping_and_bad_yaml_files(tmp_path):
    with pytest.raises(sc.ScenarioError, match="mapping"):
        sc.parse_scenario([1, 2])
    p = tmp_path / "bad.yaml"
    p.write_text("trajectory: {kind: line\n")
    with pytest.raises(sc.ScenarioError, match="not valid YAML at line"):
        sc.load_scenario(p)
    with pytest.raises(sc.ScenarioError, match="no such file"):
        sc.load_scenario(tmp_path / "missing.yaml")


def test_disturbance_params_need_enabled():
    with pytest.raises(sc.ScenarioError, match="enabled is false"):
        sc.parse_scenario({"disturbance": {"params": {"scale": 2.0}}})
    cfg = sc.parse_scenario({"disturbance": {"enabled": True, "params": {"scale": 2.0,
                                                                          "tone_freqs_hz": [1.0, 3.0]}}})
    assert cfg.disturbance.params["tone_freqs_hz"] == [1.0, 3.0]


def test_spec_level_problems_name_the_field():
    from study.runspec import scenario_spec

    with pytest.raises(sc.ScenarioError, match=r"disturbance.params.scal: unknown name; did you mean 'scale'"):
        scenario_spec(sc.parse_scenario({"disturbance": {"enabled": True, "params": {"scal": 2.0}}}))
    # the spline holds its end pose after the last waypoint (sim.trajectories), so longer runs are fine
    spec = scenario_spec(sc.parse_scenario({"trajectory": {"kind": "waypoints", "waypoints_m": [[0, 0], [1, 0]],
                                                           "speed_mps": 0.5}, "simulation": {"duration_s": 3.0}}))
    q, dq, _ = spec.trajectory.sample(__import__("numpy").array([2.5, 3.0]))
    assert q[:, 0].tolist() == [1.0, 1.0] and abs(dq[:, 0]).max() == 0.0
    spec = scenario_spec(sc.parse_scenario({"plant": {"true_params": {"mass_kg": 25.0}}}))
    # the paper's mass change: J scales with m (b1 and b2 both shrink by 10/25)
    assert spec.true_params.mass_kg == 25.0 and spec.true_params.inertia_kg_m2 == pytest.approx(3.818 * 2.5)
    assert spec.nominal_params.mass_kg == 10.0


def test_module_docstring_example_is_a_valid_scenario():
    import yaml

    text = sc.__doc__.split("::", 1)[1].split("\n\n", 2)[1]
    cfg = sc.parse_scenario(yaml.safe_load(text))
    assert cfg.plant.true_params == {"mass_kg": 15.0} and cfg.disturbance.enabled
    assert cfg.controller.gains == {"a1": 1.0, "c1": 50.0}


def test_record_every_longer_than_the_run_is_refused():
    """Otherwise only t = 0 is recorded and every metric comes out null without saying why."""
    from study.runspec import scenario_spec

    with pytest.raises(sc.ScenarioError, match=r"simulation.record_every: 100000 control steps .* use at most 1000"):
        scenario_spec(sc.parse_scenario({"simulation": {"duration_s": 1.0, "record_every": 100000}}))
    spec = scenario_spec(sc.parse_scenario({"simulation": {"duration_s": 1.0, "record_every": 1000}}))
    assert spec.record_every == 1000


# ---------------------------------------------------------------- bad input seen in use

def test_empty_or_comment_only_file_is_refused(tmp_path):
    p = tmp_path / "empty.yaml"
    p.write_text("# only a comment\n")
    with pytest.raises(sc.ScenarioError, match="empty"):
        sc.load_scenario(p)


def test_negative_seed_refused_and_yaml12_numbers_accepted():
    with pytest.raises(sc.ScenarioError, match=r"simulation.seed: .*>= 0"):
        sc.parse_scenario({"simulation": {"seed": -1}})
    cfg = sc.parse_scenario({"controller": {"gains": {"c1": "5e1"}}, "simulation": {"duration_s": "1e1"},
                             "name": "1e3"})
    assert cfg.controller.gains["c1"] == 50.0 and cfg.simulation.duration_s == 10.0 and cfg.name == "1e3"


def test_nan_values_say_what_is_wrong():
    with pytest.raises(sc.ScenarioError, match=r"duration_s: must be finite"):
        sc.parse_scenario({"simulation": {"duration_s": float("nan")}})
    with pytest.raises(sc.ScenarioError, match=r"waypoints_m\[1\]\[0\]: must be finite"):
        sc.parse_scenario({"trajectory": {"kind": "waypoints", "waypoints_m": [[0, 0], [float("nan"), 1]]}})


def test_steps_beyond_the_stability_bounds_are_refused():
    from study.runspec import scenario_spec

    cfg = sc.parse_scenario({"simulation": {"plant_dt_s": 0.1, "control_dt_s": 0.1}})
    # Table 2: 2 / (c1 + k2 + eta2/boundary_layer) = 2 / 78.15 = 0.0256 s
    with pytest.raises(sc.ScenarioError, match=r"stability bound 0.0256 s .*\(c1 \+ k2 \+ eta2/boundary_layer\) dt < 2"):
        scenario_spec(cfg)
    cfg = sc.parse_scenario({"plant": {"mode": "realistic"}, "simulation": {"plant_dt_s": 0.1, "control_dt_s": 0.1}})
    with pytest.raises(sc.ScenarioError, match=r"RK4 stability bound 0.0669 s"):
        scenario_spec(cfg)
    scenario_spec(sc.parse_scenario({"simulation": {"plant_dt_s": 0.02, "control_dt_s": 0.02}}))


def test_timed_waypoints_csv_rows(tmp_path):
    from study.runspec import scenario_spec

    (tmp_path / "pts.csv").write_text("t,x,y\n0,0,0\n2,1,0\n2,2,0\n")
    (tmp_path / "s.yaml").write_text("trajectory: {kind: timed_waypoints, csv: pts.csv}\n")
    with pytest.raises(sc.ScenarioError, match=r"row 3 has t = 2 s, not after row 2"):
        scenario_spec(sc.load_scenario(tmp_path / "s.yaml"))
    (tmp_path / "pts.csv").write_text("t,x,y,theta\n0,0,0,0\n2,0,0,1.5\n4,1,0,1.5\n")
    (tmp_path / "s.yaml").write_text("trajectory: {kind: timed_waypoints, csv: pts.csv}\nsimulation: {duration_s: 4}\n")
    spec = scenario_spec(sc.load_scenario(tmp_path / "s.yaml"))  # turn on the spot, then on: theta given
    q, _, _ = spec.trajectory.sample(np.array([0.0, 2.0, 4.0]))
    assert np.allclose(q, [[0, 0, 0], [0, 0, 1.5], [1, 0, 1.5]], atol=1e-12)


def test_timed_waypoints_shorter_than_the_run_are_refused_unless_held(tmp_path):
    from study.runspec import scenario_spec

    (tmp_path / "pts.csv").write_text("t,x,y\n0,0,0\n2,0.5,0\n4,1,0\n")
    (tmp_path / "s.yaml").write_text("trajectory: {kind: timed_waypoints, csv: pts.csv}\nsimulation: {duration_s: 6}\n")
    with pytest.raises(sc.ScenarioError, match=r"the run lasts 6 s but the file's last point is at t = 4 s.*"
                                               r"after_end: hold"):
        scenario_spec(sc.load_scenario(tmp_path / "s.yaml"))
    (tmp_path / "s.yaml").write_text("trajectory: {kind: timed_waypoints, csv: pts.csv, after_end: hold}\n"
                                     "simulation: {duration_s: 6}\n")
    spec = scenario_spec(sc.load_scenario(tmp_path / "s.yaml"))
    q, dq, _ = spec.trajectory.sample(np.array([5.0, 6.0]))
    assert np.allclose(q[:, :2], [[1, 0], [1, 0]]) and np.allclose(dq[:, :2], 0.0)
    with pytest.raises(sc.ScenarioError, match="after_end"):
        sc.parse_scenario({"trajectory": {"kind": "line", "after_end": "hold"}})


def test_plant_step_longer_than_the_default_control_period_names_the_bound():
    """`plant_dt_s: 0.1` alone (the control period left to the mode's default) is refused with the bound."""
    from study.runspec import scenario_spec

    with pytest.raises(sc.ScenarioError, match=r"simulation.plant_dt_s: 0.1 s is longer than the paper mode's "
                                               r"default control period 0.001 s.* at most 0.0256 s"):
        scenario_spec(sc.parse_scenario({"simulation": {"plant_dt_s": 0.1}}))
    with pytest.raises(sc.ScenarioError, match=r"0.0003 s does not divide the paper mode's default control period"):
        scenario_spec(sc.parse_scenario({"simulation": {"plant_dt_s": 0.0003}}))
    assert scenario_spec(sc.parse_scenario({"simulation": {"plant_dt_s": 0.0005}})).control_dt_s == 0.001


def test_a_robot_parameter_directly_under_plant_says_where_it_goes():
    with pytest.raises(sc.ScenarioError) as exc:
        sc.parse_scenario({"plant": {"mass_kg": 20.0, "mdoe": "paper"}})
    msg = str(exc.value)
    assert ("plant.mass_kg: unknown key; a parameter of the simulated robot goes under true_params "
            "(plant.true_params.mass_kg)") in msg
    assert "plant.mdoe: unknown key; did you mean 'mode'?" in msg  # other keys keep their hint


def test_every_scenario_problem_is_reported_at_once():
    """A bad controller id does not hide a bad expression, nor a bad x a bad y."""
    with pytest.raises(sc.ScenarioError) as exc:
        sc.parse_scenario({"controller": {"id": "abhsm"},
                           "trajectory": {"kind": "expression", "x": "foo(t)", "y": "sin(("}})
    lines = str(exc.value).splitlines()[1:]
    assert [ln.strip().split(":")[0] for ln in lines] == ["controller.id", "trajectory.x", "trajectory.y"]
    assert "did you mean 'abhsmc'" in lines[0] and "calling 'foo'" in lines[1] and "never closed" in lines[2]
    with pytest.raises(sc.ScenarioError) as exc:
        sc.parse_scenario({"trajectory": {"kind": "expression", "x": "0.1*t", "y": "sin(("}})
    assert [ln.strip().split(":")[0] for ln in str(exc.value).splitlines()[1:]] == ["trajectory.y"]


def test_a_run_of_more_than_1e8_plant_steps_is_refused_with_the_step_that_fits(tmp_path, capsys):
    """plant_dt_s has no useful lower bound of its own: 1e-300 overflowed the batch loop's step counter (a
    numba traceback), 1e-12 ran for hours. duration_s / plant_dt_s is bounded instead, also for
    ``--duration-s``."""
    from abhsmc import cli

    with pytest.raises(sc.ScenarioError, match=r"1e\+300 plant steps, more than 100,000,000.*plant_dt_s >= 1e-08 s"):
        sc.parse_scenario({"simulation": {"duration_s": 1.0, "plant_dt_s": 1e-300}})
    assert sc.parse_scenario({"simulation": {"duration_s": 100.0, "plant_dt_s": 1e-6}}).simulation.plant_dt_s == 1e-6
    p = tmp_path / "fine.yaml"
    p.write_text("trajectory:\n  kind: line\nsimulation: {duration_s: 1.0, plant_dt_s: 1.0e-5}\n")
    assert cli.main(["run", str(p), "--quiet", "--duration-s", "3600", "--out", str(tmp_path / "o.json")]) == 2
    err = capsys.readouterr().err
    assert "--duration-s 3600: duration_s / plant_dt_s is 3.6e+08 plant steps" in err and "Traceback" not in err
