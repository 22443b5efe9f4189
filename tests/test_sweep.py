"""Sweeps: the grid, a sweep of one value equals `abhsmc run`, bad paths named, Dask equals in-process."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from study import sweep as sw
from study.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"name": "short", "trajectory": {"kind": "line"}, "initial_state": {"x_m": -0.2, "y_m": 0.2},
         "controller": {"id": "bhsmc"}, "simulation": {"duration_s": 2.0, "record_every": 10}}


def test_parse_set_and_grid_order():
    assert sw.parse_set_option("controller.gains.k2=10, 2.5e1,50") == ("controller.gains.k2", [10, 25.0, 50])
    g = sw.grid({"a": [1, 2], "b": ["x", "y", "z"]})
    assert [tuple(p.values()) for p in g] == [(1, "x"), (1, "y"), (1, "z"), (2, "x"), (2, "y"), (2, "z")]
    with pytest.raises(ScenarioError, match="PATH=v1,v2"):
        sw.parse_set_option("controller.gains.k2")


def test_sweep_of_one_value_equals_run(tmp_path):
    from abhsmc.cli import main

    src = ROOT / "examples" / "scenarios" / "line_nominal_abhsmc.yaml"
    assert main(["run", str(src), "--duration-s", "3", "--out", str(tmp_path / "run.json"), "--quiet"]) == 0
    assert main(["sweep", str(src), "--set", "simulation.duration_s=3", "--out", str(tmp_path / "sw"),
                 "--quiet"]) == 0
    run = json.loads((tmp_path / "run.json").read_text())
    (rec,) = json.loads((tmp_path / "sw" / "sweep.json").read_text())["records"]
    assert rec["params"] == {"simulation.duration_s": 3}
    for k, v in run.items():
        if k not in ("config", "source"):
            assert rec[k] == v, k
    assert (tmp_path / "sw" / "sweep.csv").read_text().count("\n") == 2
    assert (tmp_path / "sw" / "sweep.html").exists()


def test_sweep_values_reach_the_runs_and_bad_paths_are_named():
    recs = sw.run_sweep(SHORT, {"plant.true_params.mass_kg": [10, 20], "controller.gains.k2": [10, 40]})
    assert [r["case"] for r in recs] == ["nominal", "nominal", "mass20", "mass20"]
    assert recs[0]["iae_position_m_s"] != recs[1]["iae_position_m_s"]  # k2 changed the run
    with pytest.raises(ScenarioError, match=r"controller.gians: unknown key; did you mean 'gains'"):
        sw.run_sweep(SHORT, {"controller.gians.k2": [10]})
    with pytest.raises(ScenarioError, match=r"combination controller.gains.k2=-1"):
        sw.run_sweep(SHORT, {"controller.gains.k2": [-1]})


def in_a_new_process(fn, *args):
    """``fn(*args)`` in a new interpreter (spawned), as a Dask worker process runs it.

    numba's freshly compiled kernels and the ones it loads from its cache agree to rounding, not bit for
    bit (docs/controllers.md). A worker process loads the kernels from the cache; the test process may
    hold kernels it compiled itself (a cold cache). Run first in this process (which saves the kernels to
    the cache if it compiled them), the reference in a new process is served the same machine code as the
    workers, so the comparison can be exact."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(fn, *args).result()


def _records_close(a, b):
    assert [r["params"] for r in a] == [r["params"] for r in b]
    for ra, rb in zip(a, b, strict=True):
        for k, v in ra.items():
            if isinstance(v, float):
                assert rb[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
            else:
                assert rb[k] == v, k


@pytest.mark.slow
def test_dask_local_cluster_equals_in_process():
    sets = {"controller.gains.k2": [10, 25, 40], "plant.true_params.mass_kg": [10, 15]}
    warm = sw.run_sweep(SHORT, sets)
    here = in_a_new_process(sw.run_sweep, SHORT, sets)
    _records_close(warm, here)  # this process's kernels: the same to rounding
    there = sw.run_sweep(SHORT, sets, workers=2, chunk_runs=2)
    assert there == here


def test_cli_errors_are_messages(tmp_path, capsys):
    from abhsmc.cli import main

    src = str(ROOT / "examples" / "scenarios" / "line_nominal_abhsmc.yaml")
    out = str(tmp_path / "o")
    cases = [
        ([src, "--out", out], "at least one --set"),
        ([src, "--set", "controller.gains.k2=1", "--workers", "2", "--scheduler", "tcp://x:1", "--out", out],
         "not both"),
        ([src, "--set", "controller.gains.kk=10", "--out", out], "did you mean 'k2'"),
        ([src, "--set", "simulation.seed=-1", "--out", out], "simulation.seed: must be a whole number >= 0"),
        ([src, "--set", "plant.mass_kg=10,20", "--out", out], "goes under true_params (plant.true_params.mass_kg)"),
        ([src, "--set", "controller.gains.k2=1", "--workers", "99999", "--out", out],
         f"--workers must be 1 to {8 * (os.cpu_count() or 1)} (8 per CPU of this machine), got 99999"),
        ([src, "--set", "controller.gains.k2=1", "--workers", "0", "--out", out], "--workers must be 1 to"),
    ]
    for argv, needle in cases:
        assert main(["sweep", *argv]) == 2
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # nothing written before the grid is valid


@pytest.mark.slow
def test_scheduler_of_a_running_cluster_gives_the_in_process_files(tmp_path, capsys):
    """`--scheduler tcp://...` of `abhsmc sweep` and `abhsmc montecarlo` against a Dask LocalCluster on loopback
    (worker processes, chunks sent over TCP): the same records as one process."""
    from distributed import LocalCluster

    from abhsmc.cli import main

    scen = tmp_path / "s.yaml"
    scen.write_text(json.dumps(SHORT))
    spec = tmp_path / "mc.yaml"
    spec.write_text("runs: 3\nseed: 4\nduration_s: 3.0\ncontrollers: [bhsmc, {id: abhsmc, gains: {k2: 40}}]\n"
                    "distributions: {dx_m: {normal: [0, 0.1]}, noise_scale: {value: 1.0}}\n")
    sweep = ["sweep", str(scen), "--set", "controller.gains.k2=10,25,40", "--set", "plant.true_params.mass_kg=10,15",
             "--quiet", "--out"]
    mc = ["montecarlo", "--spec", str(spec), "--quiet", "--out"]
    assert main([*sweep, str(tmp_path / "sw_warm")]) == 0  # the kernels in numba's cache
    assert main([*mc, str(tmp_path / "mc_warm")]) == 0
    assert in_a_new_process(main, [*sweep, str(tmp_path / "sw_here")]) == 0  # served from it, as the workers are
    assert in_a_new_process(main, [*mc, str(tmp_path / "mc_here")]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address="127.0.0.1:0",
                      processes=True) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        assert main([*sweep, str(tmp_path / "sw_there"), "--scheduler", address]) == 0
        assert main([*mc, str(tmp_path / "mc_there"), "--scheduler", address]) == 0
    printed = capsys.readouterr().out
    assert f"sweep: 6 runs on {address}" in printed

    def load(d, name):
        return json.loads((tmp_path / d / name).read_text())

    here, there = load("sw_here", "sweep.json"), load("sw_there", "sweep.json")
    assert len(here["records"]) == 6 and there["records"] == here["records"]
    assert (tmp_path / "sw_there" / "sweep.csv").read_text() == (tmp_path / "sw_here" / "sweep.csv").read_text()
    here, there = load("mc_here", "montecarlo.json"), load("mc_there", "montecarlo.json")
    assert len(here["runs"]) == 6 and there["runs"] == here["runs"] and there["summary"] == here["summary"]


def test_a_grid_is_one_engine_batch(monkeypatch):
    import sim.engine

    calls = []
    real = sim.engine.simulate

    def counting(specs, **kw):
        calls.append(len(specs))
        return real(specs, **kw)

    monkeypatch.setattr(sim.engine, "simulate", counting)
    recs = sw.run_sweep(SHORT, {"controller.gains.k2": [10, 25], "plant.true_params.mass_kg": [10, 15, 20]})
    assert calls == [6] and len(recs) == 6
