"""Monte Carlo: the spec file, the draws, the phase-independent success window, intervals, Dask."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study import montecarlo as mc


def test_default_draws_are_the_documented_ones():
    s = mc.draw_samples(3, 7)[2]
    rng = np.random.default_rng([7, 2])
    assert s.mass_kg == rng.uniform(8, 30) and s.disturbance_scale == rng.uniform(0, 2)
    dx, dy = rng.uniform(-0.3, 0.3, size=2)
    assert (s.dx_m, s.dy_m, s.dtheta_rad) == (dx, dy, rng.uniform(-math.pi / 6, math.pi / 6))
    assert s.noise_scale == 1.0


def test_spec_file_parsing_and_errors(tmp_path):
    p = tmp_path / "mc.yaml"
    p.write_text("runs: 5\ncontrollers: [abhsmc, {id: bhsmc, gains: {k2: 5e1}, label: b50}]\n"
                 "distributions: {mass_kg: {normal: [12, 1], truncated: [8, 16]}, dx_m: {value: 0.1}}\n")
    spec = mc.load_spec(p)
    assert [c.name for c in spec.controller_list()] == ["abhsmc", "b50"]
    assert spec.controller_list()[1].gains == {"k2": 50.0}
    s = mc.draw_samples(2, 0, spec.distributions)
    assert all(x.dx_m == 0.1 for x in s)
    p.write_text("runs: 5\ndistributions: {mass_kg: {uniform: [30, 8]}}\ncontrolers: [abhsmc]\n")
    with pytest.raises(mc.MonteCarloSpecError) as exc:
        mc.load_spec(p)
    msg = str(exc.value)
    assert "lo <= hi" in msg and "did you mean 'controllers'" in msg


def test_spec_errors_speak_the_files_keys_and_refuse_an_inadmissible_support():
    with pytest.raises(mc.MonteCarloSpecError) as exc:
        mc.parse_spec({"trajectories": [{"kind": "lin"}, "sin"], "runs": -1,
                       "distributions": {"mass_kg": {"normal": [10, 20]}}}, "mc.yaml")
    msg = str(exc.value)
    assert "literal[" not in msg and "function-after" not in msg
    assert "trajectories[0].kind: unknown kind 'lin' — did you mean 'line'?" in msg
    assert "trajectories[1]: unknown reference 'sin' — did you mean 'sine'?" in msg
    assert "(choose one of line, sine, lemniscate)" in msg  # every bare name the spec accepts
    assert [label for label, _ in mc.parse_spec({"trajectories": ["lemniscate"]}).trajectory_list()] == ["lemniscate"]
    assert "runs: must be >= 0" in msg
    assert "distributions.mass_kg: a normal distribution draws any value, but mass_kg must be > 0" in msg
    with pytest.raises(mc.MonteCarloSpecError, match=r"distributions.disturbance_scale: draws down to -0.5, "
                                                     r"outside the admissible range disturbance_scale >= 0"):
        mc.parse_spec({"distributions": {"disturbance_scale": {"uniform": [-0.5, 1]}}})
    d = mc.parse_spec({"distributions": {"mass_kg": {"normal": [10, 20], "truncated": [5, 30]}}}).distributions
    draws = [d.mass_kg.draw(np.random.default_rng(i)) for i in range(200)]
    assert min(draws) >= 5 and max(draws) <= 30


def test_success_window_covers_a_period_so_the_end_phase_does_not_matter():
    # a steady residual 0.8 cm + 0.4 cm sin(2 pi t / 5): peak 1.2 cm, so never a success, whatever the phase
    outcomes = set()
    for t_end in np.linspace(20.0, 25.0, 11):
        t = np.arange(0.0, t_end + 1e-9, 0.01)
        e = 0.008 + 0.004 * np.sin(2 * np.pi * t / 5.0)
        state = np.zeros((t.size, 5))
        state[:, 0] = e
        fe = mc.final_window_error_m(t, state, np.zeros((t.size, 9)), mc.SUCCESS_WINDOW_S)
        outcomes.add(mc.is_success(False, fe))
        assert fe == pytest.approx(0.012, abs=1e-5)
    assert outcomes == {False}


def test_wilson_interval_known_answer():
    lo, hi = mc.wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert mc.wilson_interval(0, 0) == (None, None)


def test_summary_counts_per_bin_and_percentile():
    spec = mc.MonteCarloSpec(runs=3, duration_s=4.0, controllers=["bhsmc"])
    recs = mc.run_montecarlo_spec(spec)
    s = mc.summarize(recs)["bhsmc"]
    assert s["runs"] == 3 and sum(v["n"] for v in s["success_by_mass_kg"].values()) == 3
    assert s["iae_position_m_s"]["n"] == 3
    header = mc.summary_table({"bhsmc": s}).splitlines()[0]
    assert header.count("| n |") == 3  # each percentile group says how many runs it is over


@pytest.mark.slow
def test_dask_local_cluster_equals_in_process():
    spec = mc.MonteCarloSpec(runs=4, duration_s=3.0, controllers=["bhsmc", "abhsmc"])
    assert mc.run_montecarlo_spec(spec, workers=2, chunk_samples=1) == mc.run_montecarlo_spec(spec)


def test_example_spec_parses(repo_root):
    spec = mc.load_spec(repo_root / "examples" / "montecarlo" / "heavy_robots.yaml")
    assert [c.name for c in spec.controller_list()] == ["abhsmc", "bhsmc_k2_25", "bhsmc_k2_50"]
    assert [label for label, _ in spec.trajectory_list()] == ["line", "sine"]


def test_spec_noise_scale_and_a_reference_of_ones_own_reach_the_runs():
    """With every draw fixed and neither noise nor disturbance, samples differ only in their seed and give the
    same run; the sensor noise of the spec makes them differ. The reference is a spec's trajectory section."""
    fixed = {"mass_kg": {"value": 12.0}, "disturbance_scale": {"value": 0.0}, "dx_m": {"value": 0.1},
             "dy_m": {"value": 0.0}, "dtheta_rad": {"value": 0.0}}

    def iae(noise_scale):
        spec = mc.parse_spec({"runs": 3, "duration_s": 2.0, "mode": "realistic", "controllers": ["bhsmc"],
                              "trajectories": [{"kind": "lemniscate", "size_m": 1.0, "period_s": 20.0}],
                              "distributions": {**fixed, "noise_scale": {"value": noise_scale}}})
        recs = mc.run_montecarlo_spec(spec)
        assert [r["trajectory"] for r in recs] == ["lemniscate"] * 3 and len({r["seed"] for r in recs}) == 3
        return [r["iae_position_m_s"] for r in recs]

    quiet = iae(0.0)
    assert quiet[0] == quiet[1] == quiet[2]
    noisy = iae(1.0)
    assert len(set(noisy)) == 3 and all(v != quiet[0] for v in noisy)


def test_paired_ratio_and_the_uncertain_spec():
    """The paired ratio is the median of per-sample ratios (not the ratio of medians), over the samples both
    controllers have a value for; the uncertain-robot spec parses with its drawn friction and wheel radius."""
    from pathlib import Path

    from study import montecarlo as mc

    recs = []
    for s, (a, b) in enumerate([(1.0, 2.0), (3.0, 3.0), (1.0, 10.0), (None, 1.0), (2.0, 8.0)]):
        recs += [{"sample": s, "controller": "x", "trajectory": "line", "final_window_rms_m": a},
                 {"sample": s, "controller": "base", "trajectory": "line", "final_window_rms_m": b}]
    r = mc.paired_ratio(recs, "x", "base", "final_window_rms_m", "line")
    assert r["n"] == 4 and r["ratio"] == pytest.approx(0.375)  # median of 0.5, 1, 0.1, 0.25
    assert r["ci95"][0] <= r["ratio"] <= r["ci95"][1]
    spec = mc.load_spec(Path(__file__).resolve().parent.parent / "examples/montecarlo/uncertain.yaml")
    assert spec.runs >= 200 and spec.mode == "realistic" and spec.paired_baseline == "bhsmc"
    s = mc.draw_samples(50, spec.seed, spec.distributions)
    assert all(0 <= x.viscous_scale <= 10 and 0 <= x.coulomb_scale <= 10 and 0.95 <= x.wheel_radius_scale <= 1.05
               for x in s)
    assert {"abhsmc_lumped", "rbfn_sosmc", "bhsmc"} <= {c.name for c in spec.controller_list()}
    # the new quantities at their default (fixed) draw nothing: a sample is what the documented order of
    # draws gives, so an older spec's samples are unchanged
    rng = np.random.default_rng([0, 2])
    want = (rng.uniform(8, 30), rng.uniform(0, 2), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3),
            rng.uniform(-math.pi / 6, math.pi / 6), int(rng.integers(0, 2**31 - 1)))
    got = mc.draw_samples(3, 0)[2]
    assert (got.mass_kg, got.disturbance_scale, got.dx_m, got.dy_m, got.dtheta_rad, got.seed) == want
    assert (got.viscous_scale, got.coulomb_scale, got.wheel_radius_scale) == (1.0, 1.0, 1.0)
    with pytest.raises(mc.MonteCarloSpecError, match="paired_baseline 'nobody'"):
        mc.parse_spec({"controllers": ["bhsmc"], "paired_baseline": "nobody"})
