"""CLI argument handling of paper/run/montecarlo: user errors exit 2 with a readable message."""

from abhsmc import cli


def _err(capsys, argv):
    code = cli.main(argv)
    return code, capsys.readouterr().err


def test_paper_rejects_bad_duration_and_file_as_out(capsys, tmp_path):
    code, err = _err(capsys, ["paper", "--duration-s", "-1", "--out", str(tmp_path)])
    assert code == 2 and "--duration-s must be in (0, 3600]" in err
    f = tmp_path / "file"
    f.write_text("x")
    code, err = _err(capsys, ["paper", "--out", str(f)])
    assert code == 2 and "is not a directory" in err


def test_run_reports_missing_and_invalid_files(capsys, tmp_path):
    code, err = _err(capsys, ["run", str(tmp_path / "nope.yaml")])
    assert code == 2 and "no such file" in err and "Traceback" not in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  id: abhsmc\n  varient: literal\n")
    code, err = _err(capsys, ["run", str(bad)])
    assert code == 2
    assert "controller.varient: unknown key; did you mean 'variant'" in err


def test_run_reports_unknown_gain_and_plant_param(capsys, tmp_path):
    bad = tmp_path / "gain.yaml"
    bad.write_text("controller:\n  id: bhsmc\n  gains: {c11: 3.0}\nsimulation: {duration_s: 0.01}\n")
    code, err = _err(capsys, ["run", str(bad)])
    assert code == 2 and "controller.gains" in err and "c11" in err and "did you mean" in err
    bad.write_text("controller:\n  id: bhsmc\n  gains: {k2: -1.0}\n")
    code, err = _err(capsys, ["run", str(bad)])
    assert code == 2 and "k2" in err and "> 0" in err
    bad.write_text("plant:\n  true_params: {mass_kgg: 12}\n")
    code, err = _err(capsys, ["run", str(bad)])
    assert code == 2 and "plant.true_params.mass_kgg" in err and "did you mean 'mass_kg'" in err


def test_montecarlo_rejects_bad_counts(capsys):
    code, err = _err(capsys, ["montecarlo", "--runs", "0"])
    assert code == 2 and "--runs must be at least 1" in err
    code, err = _err(capsys, ["montecarlo", "--runs", "3", "--duration-s", "nan"])
    assert code == 2 and "--duration-s" in err


def test_unwritable_output_paths_fail_before_any_simulation(capsys, tmp_path):
    """An --out under a regular file cannot be created: a readable error at once, never a traceback."""
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    bad = blocker / "sub"
    scen = tmp_path / "s.yaml"
    scen.write_text("simulation: {duration_s: 0.01}\n")
    for argv, needle in (
        (["paper", "--out", str(bad), "--quiet"], f"--out {bad}: cannot create the directory"),
        (["montecarlo", "--runs", "1", "--quiet", "--out", str(bad)], f"--out {bad}: cannot create the directory"),
        (["run", str(scen), "--quiet", "--out", str(bad / "m.json")], "--out " + str(bad / "m.json")),
        (["run", str(scen), "--quiet", "--trace", str(bad / "t.csv")], "--trace " + str(bad / "t.csv")),
    ):
        code = cli.main(argv)
        out, err = capsys.readouterr()
        assert code == 2, (argv, err)
        assert needle in err and "Traceback" not in err
        assert out == ""  # nothing was simulated (the study/run would print its summary)


def test_bad_scenario_inputs_seen_in_use_exit_2_with_their_message(capsys, tmp_path):
    """Each bad input once accepted or answered with a traceback: exit 2, one message, nothing simulated."""
    cases = {
        "empty.yaml": ("", "the scenario file is empty (or only comments)"),
        "comments.yaml": ("# a comment\n# and another\n", "the scenario file is empty (or only comments)"),
        "seed_realistic.yaml": ("plant: {mode: realistic}\nsimulation: {seed: -1, duration_s: 0.1}\n",
                                "simulation.seed: must be a whole number >= 0"),
        "seed_disturbance.yaml": ("disturbance: {enabled: true}\nsimulation: {seed: -1, duration_s: 0.1}\n",
                                  "simulation.seed: must be a whole number >= 0"),
        "nan_duration.yaml": ("simulation: {duration_s: .nan}\n", "simulation.duration_s: must be finite, got nan"),
        "nan_waypoint.yaml": ("trajectory: {kind: waypoints, waypoints_m: [[0, 0], [.nan, 1]], speed_mps: 0.3}\n",
                              "trajectory.waypoints_m[1][0]: must be finite, got nan"),
        "big_step.yaml": ("simulation: {plant_dt_s: 0.1}\n", "at most 0.0256 s"),
        "big_steps_realistic.yaml": ("plant: {mode: realistic}\nsimulation: {plant_dt_s: 0.1, control_dt_s: 0.1}\n",
                                     "beyond the RK4 stability bound 0.0669 s"),
    }
    for name, (text, needle) in cases.items():
        f = tmp_path / name
        f.write_text(text)
        code = cli.main(["run", str(f), "--quiet", "--out", str(tmp_path / "m.json")])
        out, err = capsys.readouterr()
        assert code == 2, (name, err)
        assert needle in err and "Traceback" not in err and out == "", (name, err)
        assert not (tmp_path / "m.json").exists()


def test_a_gain_written_5e1_is_the_number_50(capsys, tmp_path):
    import json

    f = tmp_path / "g.yaml"
    f.write_text("controller: {id: bhsmc, gains: {c1: 5e1, k2: 2.5e+1}}\nsimulation: {duration_s: 0.1}\n")
    assert cli.main(["run", str(f), "--quiet", "--out", str(tmp_path / "m.json")]) == 0
    assert json.loads((tmp_path / "m.json").read_text())["config"]["controller"]["gains"] == {"c1": 50.0, "k2": 25.0}


def test_run_summary_names_the_divergence_time(tmp_path, capsys):
    """A literal law started at its singular heading diverges: the summary line says when."""
    import json
    import math

    f = tmp_path / "s.yaml"
    heading = math.atan2(0.5, 5.5) + math.pi / 2  # lambda1 cos + beta1 sin = 0
    f.write_text("controller: {id: bhsmc, variant: literal}\n"
                 f"initial_state: {{x_m: 0.0, y_m: 0.0, theta_rad: {heading!r}}}\n"
                 f"trajectory: {{kind: line, heading_rad: {heading!r}}}\nsimulation: {{duration_s: 2}}\n")
    assert cli.main(["run", str(f), "--quiet", "--out", str(tmp_path / "m.json")]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    rec = json.loads((tmp_path / "m.json").read_text())
    assert rec["diverged"] is True and rec["diverged_at_s"] is not None
    assert f"diverged=True, diverged_at_s={rec['diverged_at_s']:.4g}" in line


def test_paper_refuses_a_seed_count_below_one(tmp_path, capsys):
    assert cli.main(["paper", "--out", str(tmp_path / "p"), "--seeds", "0", "--quiet"]) != 0
    assert "--seeds must be a whole number in [1, 1000], got 0" in capsys.readouterr().err
