"""The Python API: abhsmc.simulate / abhsmc.sweep give what the command line gives."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import abhsmc

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "examples" / "scenarios" / "line_nominal_abhsmc.yaml"


def test_simulate_path_equals_run_and_trace_files(tmp_path):
    from scipy.io import loadmat

    from abhsmc.cli import main

    out = tmp_path / "m.json"
    assert main(["run", str(SCEN), "--out", str(out), "--mat", str(tmp_path / "t.mat"),
                 "--figure", str(tmp_path / "f.html"), "--quiet"]) == 0
    rec = json.loads(out.read_text())
    r = abhsmc.simulate(SCEN)
    for k in rec:
        if k != "source":
            assert r.metrics[k] == rec[k], k
    df = r.to_dataframe()
    assert list(df.columns)[:3] == ["t_s", "x_m", "y_m"] and len(df) == len(r.t_s)
    mat = loadmat(tmp_path / "t.mat")
    assert np.array_equal(mat["x_m"].ravel(), r.state[:, 0]) and mat["reference"].shape == r.reference.shape
    assert (tmp_path / "f.html").stat().st_size > 10_000 and (tmp_path / "plotly.min.js").exists()
    fig = r.figure()
    assert {tr.name for tr in fig.data} >= {"reference", "robot", "T right", "v_r"}


def test_simulate_dict_and_sweep():
    d = {"trajectory": {"kind": "spin", "omega_rad_s": 0.4}, "initial_state": {"relative_to": "reference",
                                                                              "theta_rad": 0.1},
         "controller": {"id": "bhsmc"}, "simulation": {"duration_s": 3.0}}
    r = abhsmc.simulate(d)
    assert abs(r.error[-1, 2]) < 1e-2 and np.hypot(*r.error[-1, :2]) < 1e-3  # turned on the spot
    (ref,) = [tr for tr in r.figure().data if tr.name == "reference"]
    assert ref.mode == "markers"  # the reference is a point, drawn as one
    assert abhsmc.simulate({"simulation": {"duration_s": 0.1}}).figure().data[0].mode == "lines"
    recs = abhsmc.sweep(d, {"controller.gains.k2": [10, 25]})
    assert [x["params"] for x in recs] == [{"controller.gains.k2": 10}, {"controller.gains.k2": 25}]


def test_bad_scenario_is_a_clear_error():
    from study.scenario import ScenarioError

    with pytest.raises(ScenarioError, match=r"trajectory.kind"):
        abhsmc.simulate({"trajectory": {"kind": "spiral"}})


def test_to_dataframe_without_pandas_says_what_to_do(monkeypatch):
    import sys

    r = abhsmc.simulate({"simulation": {"duration_s": 0.05}})
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if pandas were not installed
    with pytest.raises(ImportError, match=r"needs pandas .*trace\(\) gives the same columns"):
        r.to_dataframe()
    cols = r.trace()
    assert list(cols)[:3] == ["t_s", "x_m", "y_m"] and np.array_equal(cols["x_m"], r.state[:, 0])
