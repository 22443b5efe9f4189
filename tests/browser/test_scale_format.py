"""frontend/js/scale.js and format.js under Node (no browser): the panels' guard against absurd values,
the shared zero of two-axis panels, and how numbers are printed."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

NODE = shutil.which("node")

SCRIPT = r"""
const scale = await import(process.argv[1]);
const fmt = await import(process.argv[2]);
const many = (n, f) => Array.from({ length: n }, (_, i) => f(i));
const out = {
  spike: scale.robustRange([0.259, 0.26, 1e80]),
  three_normal: scale.robustRange([0.2, 0.25, 0.3]),
  rare_start: scale.robustRange([...many(990, () => 0), ...many(10, () => 0.3)]),
  blowup: scale.robustRange([...many(990, (i) => 0.01 * Math.sin(i)), ...many(10, () => -1e108)]),
  two: scale.robustRange([0.3, 1e80]),
  align: scale.alignZeros([-0.02, 0.03], [-1, 2]),
  align_positive: scale.alignZeros([0.1, 0.5], [-1, 2]),
  align_both_positive: scale.alignZeros([0, 0.5], [0, 2]),
  ticks: scale.niceTicks(-0.013, 0.027, 4),
  num: [fmt.fmtNum(-0.00001, 3, 1e-4), fmt.fmtNum(-0.0000, 3), fmt.fmtNum(-1.0136027675344082e80),
        fmt.fmtNum(0.5815497386311914), fmt.fmtNum(-0.004236), fmt.fmtNum(NaN), fmt.fmtNum(null),
        fmt.fmtNum(12.345), fmt.fmtNum(-0.04, 3)],
  unit: [fmt.fmtWithUnit(0.12345, "m/s"), fmt.fmtWithUnit(2, "–"), fmt.fmtWithUnit(NaN, "m")],
  gain: [fmt.fmtGain(1.0471975511965976), fmt.fmtGain(50), fmt.fmtGain(3.15), fmt.fmtGain(25.000000000000004),
         fmt.fmtGain(1e-7), fmt.fmtGain("auto")],
  tick: [fmt.fmtTick(-0.01, 0.01), fmt.fmtTick(0.025, 0.005), fmt.fmtTick(1e108, 5e107), fmt.fmtTick(1e-17, 0.01)],
  tick25: [fmt.fmtTick(0.0025, 0.0025), fmt.fmtTick(0.25, 0.25), fmt.fmtTick(0.2075, 0.0025), fmt.fmtTick(12.5, 2.5),
           fmt.fmtTick(7.5e-6, 2.5e-6), fmt.fmtTick(0.30000000000000004, 0.1), fmt.fmtTick(-0.005, 0.0025)],
  ticks25: (() => { const t = scale.niceTicks(0.2, 0.21, 4); return t.ticks.map((v) => fmt.fmtTick(v, t.step)); })(),
  detail: [fmt.fmtDetail({ distance_m: 0.5815497386311914 }), fmt.fmtDetail([1, 2, 3, 4, 5, 6])],
};
console.log(JSON.stringify(out));
"""


@pytest.fixture(scope="module")
def out(repo_root, tmp_path_factory):
    if NODE is None:
        pytest.skip("needs node to run the page's ES modules")
    d = tmp_path_factory.mktemp("js")
    paths = []
    for name in ("scale.js", "format.js"):
        p = d / name.replace(".js", ".mjs")
        p.write_text((repo_root / "frontend" / "js" / name).read_text())
        paths.append(str(p))
    run = subprocess.run([NODE, "--input-type=module", "-e", SCRIPT, *paths], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def test_one_absurd_value_is_clipped_and_genuine_excursions_are_not(out):
    assert out["spike"]["clipped"] == 1 and out["spike"]["extreme"] == 1e80
    assert out["spike"]["hi"] == 0.26
    assert out["three_normal"]["clipped"] == 0
    # a robot that starts to drive at the end of a window of standstill: 1 % of the samples, kept
    assert out["rare_start"]["clipped"] == 0 and out["rare_start"]["hi"] == 0.3
    assert out["blowup"]["clipped"] == 10 and out["blowup"]["lo"] > -0.011
    assert out["two"]["clipped"] == 0, "two values cannot tell which is wrong"


def test_two_axes_share_their_zero_and_keep_their_data(out):
    for key in ("align", "align_positive", "align_both_positive"):
        (lo0, hi0), (lo1, hi1) = out[key]
        assert -lo0 / (hi0 - lo0) == pytest.approx(-lo1 / (hi1 - lo1), abs=1e-12), key
    (lo0, hi0), (lo1, hi1) = out["align"]
    assert lo0 <= -0.02 and hi0 >= 0.03 and lo1 <= -1 and hi1 >= 2
    (lo0, hi0), (lo1, hi1) = out["align_positive"]
    assert lo1 <= -1 and hi1 >= 2 and hi0 >= 0.5, "no data cut off"
    assert out["align_both_positive"] == [[0, 0.5], [0, 2]]
    assert 0 in out["ticks"]["ticks"]


def test_numbers_are_printed_rounded_with_units(out):
    assert out["num"] == ["0", "0", "-1.01e80", "0.582", "-0.00424", "–", "–", "12.3", "-0.0400"]
    assert out["unit"] == ["0.123 m/s", "2.00", "–"]
    assert out["gain"] == ["1.0472", "50", "3.15", "25", "1e-7", "auto"]
    assert out["tick"] == ["-0.01", "0.025", "1.0e108", "0"]


def test_ticks_of_a_quarter_step_keep_their_last_digit(out):
    assert out["tick25"] == ["0.0025", "0.25", "0.2075", "12.5", "7.5e-6", "0.3", "-0.0050"]
    # every label of a 2.5-step axis is the tick's exact value (no two read the same)
    assert out["ticks25"] == ["0.2000", "0.2025", "0.2050", "0.2075", "0.2100"]
    assert out["detail"] == ["distance_m 0.582", "[1, 2, 3, 4, … 2 more]"]
