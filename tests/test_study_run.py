"""`abhsmc run` on the shipped examples and on known-answer scenarios; `abhsmc paper` end to end."""

import json

import pytest

from abhsmc import cli
from study import paper
from study.runspec import run_scenario, scenario_spec
from study.scenario import load_scenario, parse_scenario

EXPECTED_KEYS = {"trajectory", "case", "mode", "controller", "variant", "settling_time_s", "iae_position_m_s",
                 "rms_position_after_settling_m", "max_abs_error_x_m", "max_abs_error_y_m",
                 "max_abs_error_theta_rad", "control_effort", "peak_torque_nm", "diverged"}


def _examples(repo_root):
    files = sorted((repo_root / "examples" / "scenarios").glob("*.yaml"))
    assert len(files) >= 4
    return files


def test_every_example_parses_and_builds_a_spec(repo_root):
    for f in _examples(repo_root):
        cfg = load_scenario(f)
        spec = scenario_spec(cfg)
        assert spec.controller_id == cfg.controller.id and spec.duration_s == cfg.simulation.duration_s


def test_every_example_runs_through_the_cli(repo_root, tmp_path, capsys):
    for f in _examples(repo_root):
        out = tmp_path / f"{f.stem}.json"
        assert cli.main(["run", str(f), "--duration-s", "0.3", "--quiet", "--out", str(out)]) == 0
        rec = json.loads(out.read_text())
        assert rec["scenario"] == load_scenario(f).name
        assert rec["config"]["simulation"]["duration_s"] == 0.3
        assert isinstance(rec["diverged"], bool) and rec["iae_position_m_s"] is not None
        assert EXPECTED_KEYS <= set(rec), EXPECTED_KEYS - set(rec)  # the same record keys as `abhsmc paper`
        cfg = load_scenario(f)
        assert (rec["trajectory"], rec["mode"], rec["controller"], rec["variant"]) == (
            cfg.trajectory.kind, cfg.plant.mode, cfg.controller.id, cfg.controller.variant)
        if f.stem == "sine_mass25_disturbance_bhsmc":
            assert rec["case"] == "mass25_disturbance"


def test_run_case_label_matches_the_paper_cases():
    from study.runspec import scenario_case

    def case(**sections):
        return scenario_case(parse_scenario(sections))

    assert case() == "nominal"
    assert case(disturbance={"enabled": True}) == "disturbance"
    assert case(plant={"true_params": {"mass_kg": 15.0}}) == "mass15"
    assert case(plant={"true_params": {"mass_kg": 25.0}}, disturbance={"enabled": True}) == "mass25_disturbance"
    assert case(plant={"true_params": {"mass_kg": 12.5}}) == "mass12.5"
    assert {"mass15", "mass25_disturbance"} <= set(paper.CASES)


def test_trace_csv_round_trips(tmp_path, repo_root, capsys):
    import numpy as np

    f = repo_root / "examples" / "scenarios" / "line_nominal_abhsmc.yaml"
    trace = tmp_path / "t.csv"
    assert cli.main(["run", str(f), "--duration-s", "1", "--quiet", "--trace", str(trace)]) == 0
    from study.runspec import TRACE_COLUMNS

    lines = trace.read_text().splitlines()
    header = lines[0].split(",")
    assert header == list(TRACE_COLUMNS) and header[:4] == ["t_s", "x_m", "y_m", "theta_rad"]
    data = np.loadtxt(trace, delimiter=",", skiprows=1)
    assert data.shape == (101, len(TRACE_COLUMNS))  # 1 s recorded at 100 Hz, both ends
    assert [ln.split(",")[0] for ln in lines[1:5]] == ["0.0", "0.01", "0.02", "0.03"]  # shortest round trip
    assert lines[1 + 29].split(",")[0] == "0.29"  # 29 * 0.01 = 0.29000000000000004 before snapping
    col = {n: data[:, i] for i, n in enumerate(header)}
    np.testing.assert_array_equal(col["u1_nm"], col["torque_right_nm"] - col["torque_left_nm"])
    np.testing.assert_array_equal(col["u2_nm"], col["torque_right_nm"] + col["torque_left_nm"])
    lam1, beta1 = 5.5, 0.5  # Table 2 (eq. 20)
    np.testing.assert_allclose(col["S2_mps"], lam1 * col["S1_mps"] + beta1 * col["s2_mps"], atol=1e-12)
    # corrected law at t = 0: the offset (-0.2, 0.2) is purely cross-track (E1a = 0), the robot at rest while
    # the reference moves at 0.25 sqrt(2) m/s along the path: S1 = c1 E1a + E2a = -0.25 sqrt(2), s2 = c2 E1l
    assert abs(col["S1_mps"][0] + 0.25 * 2 ** 0.5) < 1e-12
    assert abs(col["s2_mps"][0] - 25.0 * 0.2 * 2 ** 0.5) < 1e-12
    assert np.all(col["rbf_width_min"] <= col["rbf_width_max"]) and np.all(np.isfinite(col["rbf_centre_max_abs"]))
    assert data[0, 1:4].tolist() == [-0.2, 0.2, 0.0]
    np.testing.assert_allclose(data[:, 6], 0.25 * data[:, 0], atol=1e-9)  # x_r of q_r1


def test_on_track_start_tracks_to_sub_millimetre():
    cfg = parse_scenario({"initial_state": {"relative_to": "reference"},
                          "controller": {"id": "bhsmc", "variant": "literal"},
                          "simulation": {"duration_s": 5.0}})
    rec = run_scenario(cfg)
    assert rec["settling_time_s"] == 0.0  # never leaves the 5 mm band
    assert rec["final_position_error_m"] < 1e-3


def test_relative_start_adds_reference_pose_and_speed():
    cfg = parse_scenario({"trajectory": {"kind": "sine"},
                          "initial_state": {"relative_to": "reference", "y_m": 0.1, "v_mps": -0.05}})
    x0 = scenario_spec(cfg).x0
    # q_r2(0) = [1, 1, atan(0.25 pi)], speed sqrt(0.2^2 + (0.05 pi)^2)
    assert x0[0] == pytest.approx(1.0) and x0[1] == pytest.approx(1.1)
    assert x0[2] == pytest.approx(0.66577, abs=1e-5)
    assert x0[3] == pytest.approx((0.2**2 + (0.05 * 3.141592653589793) ** 2) ** 0.5 - 0.05)


@pytest.mark.slow
def test_paper_study_end_to_end(tmp_path, capsys):
    out = tmp_path / "paper"
    assert cli.main(["paper", "--out", str(out), "--duration-s", "8", "--quiet"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    recs = doc["records"]
    assert len(recs) == len(paper.study_grid())
    prov = doc["provenance"]
    assert len(prov["commit"]) == 40 and isinstance(prov["dirty"], bool) and prov["packages"]["numpy"]
    assert {(g["controller"], g["variant"]) for g in prov["gain_sets"]} == {
        (c, v) for c in paper.CONTROLLERS for v in paper.VARIANTS}
    assert prov["seeds"] == sorted({r["seed"] for r in recs})
    assert all(EXPECTED_KEYS <= set(r) for r in recs)
    md = (out / "metrics.md").read_text()
    assert md.count("\n| nominal | abhsmc |") == 8
    figs = sorted(p.name for p in (out / "figures").glob("*.html"))
    assert "fig08_line_nominal.html" in figs and "fig13-14_sine_mass25_disturbance.html" in figs
    assert "fig11-12_line_mass15_disturbance.html" in figs and "fig10_disturbance.html" in figs
    assert len(figs) == 2 * 7 * 2 + 1 and (out / "figures" / "plotly.min.js").is_file()
    index = (out / "index.html").read_text()
    assert index.count("<li><a href=") == len(figs) and 'href="figures/fig08_line_nominal.html"' in index
    assert index.count("<tr>") == len(recs) + 1

    def get(**kw):
        (r,) = [r for r in recs if all(r[k] == v for k, v in kw.items())]
        return r

    for c in paper.CONTROLLERS:
        # flaw 2 of the literal law: the cross-track part of the start offset is never removed
        lit = get(trajectory="line", case="nominal", mode="paper", controller=c, variant="literal")
        assert lit["settling_time_s"] is None and lit["iae_position_m_s"] > 8 * 0.05
        cor = get(trajectory="line", case="nominal", mode="paper", controller=c, variant="corrected")
        assert cor["settling_time_s"] is not None and cor["settling_time_s"] < 8
        assert cor["rms_position_after_settling_m"] < 5e-3
        # started on the path (no cross-track offset) the literal law settles as well
        lit_path = get(trajectory="line", case=paper.PATH_START_CASE, mode="paper", controller=c, variant="literal")
        assert lit_path["settling_time_s"] is not None and lit_path["settling_time_s"] < 8


def test_montecarlo_cli_small(tmp_path, capsys):
    out = tmp_path / "mc"
    assert cli.main(["montecarlo", "--runs", "4", "--duration-s", "3", "--seed", "1", "--out", str(out),
                     "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "| abhsmc | 4 |" in printed and "success = not diverged" in printed
    assert "rbfn_sosmc = RBFN-SOSMC, our reconstruction" in printed  # labelled wherever it appears
    doc = json.loads((out / "montecarlo.json").read_text())
    assert len(doc["runs"]) == 12 and set(doc["summary"]) == set(paper.CONTROLLERS)
    by_sample = {}
    for r in doc["runs"]:
        by_sample.setdefault(r["sample"], set()).add((r["mass_kg"], r["dx_m"], r["seed"]))
        assert r["success"] == (not r["diverged"] and r["final_window_max_error_m"] < 0.01)
    assert all(len(v) == 1 for v in by_sample.values())  # paired: same draw for all three controllers
    rates = [s["success_rate"] for s in doc["summary"].values()]
    assert all(0.0 <= x <= 1.0 for x in rates)
