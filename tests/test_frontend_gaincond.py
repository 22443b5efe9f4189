"""frontend/js/gaincond.js under Node against controller.gains: the page's range of a gain with the other
gains as edited, recovered from nothing but the ranges the robot announces at its current gains, never
shows a value as safe that the law's sampled conditions refuse, and finds the same bound where the
condition binds."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from controller import gains as G
from controller.specs import gain_specs

NODE = shutil.which("node")
DT_S = 0.01
ENVELOPE = {"b1": 30.0, "b2": 12.0, "torque_limit_nm": 2.0, "max_speed_m_s": 1.0}

SCRIPT = r"""
const m = await import(process.argv[1]);
const cases = JSON.parse(process.argv[2]);
const out = cases.map(({ current, ranges, edited, name }) => {
  const cal = m.calibrate(current, ranges);
  return { range: m.rangeWith(cal, edited, name), broken: (m.broken(cal, edited) || {}).name || null,
           conditions: cal.map((c) => c.cond.name) };
});
console.log(JSON.stringify(out));
"""


def _announced(cid: str, current: dict) -> dict:
    specs = gain_specs(cid, control_period_s=DT_S, current=current, **ENVELOPE)
    return {n: {"min": s.get("minimum"), "max": s.get("maximum")} for n, s in specs.items() if s["type"] != "string"}


def _run(repo_root, tmp_path, cases):
    if NODE is None:
        pytest.skip("needs node to run the page's ES modules")
    mod = tmp_path / "gaincond.mjs"
    mod.write_text((repo_root / "frontend" / "js" / "gaincond.js").read_text())
    run = subprocess.run([NODE, "--input-type=module", "-e", SCRIPT, str(mod), json.dumps(cases)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def _case(cid: str, edits: dict, name: str, base: dict | None = None) -> tuple[dict, dict]:
    current = G.gains_from_dict(cid, base).model_dump()
    edited = {**current, **edits}
    return {"current": current, "ranges": _announced(cid, current), "edited": edited, "name": name}, edited


@pytest.mark.parametrize(("cid", "edits", "name", "base"), [
    ("bhsmc", {"k2": 60.0}, "c1", None),
    ("abhsmc", {"k2": 60.0}, "c1", None),
    ("abhsmc", {"c1": 80.0}, "k2", None),
    ("abhsmc", {"lam1": 4.0}, "gamma1", None),
    ("abhsmc", {"boundary_layer": 0.5}, "c2", None),
    ("abhsmc", {"a2": 20.0}, "a1", None),
    ("rbfn_sosmc", {"lam1": 0.5}, "lipschitz_pos", None),
    ("abhsmc", {"predictor_rate_per_s": 40.0}, "gamma_dv", {"adaptation": "lumped"}),
])
def test_the_range_with_the_others_as_edited_is_the_laws(repo_root, tmp_path, cid, edits, name, base):
    case, edited = _case(cid, edits, name, base)
    (got,) = _run(repo_root, tmp_path, [case])
    trial = G.gains_from_dict(cid, edited)
    assert all(c.holds for c in G.sampled_conditions(trial, DT_S, **ENVELOPE)), "the edit itself must be safe"
    lo, hi = G.sampled_range(trial, name, DT_S, **ENVELOPE)
    js_hi = got["range"].get("max")
    assert hi is not None and js_hi is not None, got
    # never wider than the law's, and the same bound to the announced 4 significant digits
    assert js_hi <= hi * (1 + 1e-12), (js_hi, hi)
    assert js_hi == pytest.approx(hi, rel=2e-3), (js_hi, hi)
    # the bound the page shows is accepted by the law together with the edit, one step past it is not
    assert all(c.holds for c in G.sampled_conditions(trial.replace(**{name: js_hi}), DT_S, **ENVELOPE))
    past = trial.replace(**{name: hi * 1.01})
    assert not all(c.holds for c in G.sampled_conditions(past, DT_S, **ENVELOPE))


def test_two_values_each_inside_the_announced_range_are_caught_together(repo_root, tmp_path):
    current = G.gains_from_dict("abhsmc").model_dump()
    ranges = _announced("abhsmc", current)
    # each at 95 % of the way to its announced maximum: safe alone, refused together
    c1 = current["c1"] + 0.95 * (ranges["c1"]["max"] - current["c1"])
    k2 = current["k2"] + 0.95 * (ranges["k2"]["max"] - current["k2"])
    edited = {**current, "c1": c1, "k2": k2}
    with pytest.raises(G.GainError):
        G.check_sampled(G.gains_from_dict("abhsmc", edited), DT_S, **ENVELOPE)
    for alone in ({**current, "c1": c1}, {**current, "k2": k2}):
        G.check_sampled(G.gains_from_dict("abhsmc", alone), DT_S, **ENVELOPE)
    got = _run(repo_root, tmp_path, [{"current": current, "ranges": ranges, "edited": edited, "name": "c1"},
                                     {"current": current, "ranges": ranges, "edited": {**current, "c1": c1},
                                      "name": "k2"}])
    assert got[0]["broken"] == "position_along"
    assert got[0]["range"]["max"] < c1, "with k2 as edited, c1 is shown outside its range"
    assert got[1]["broken"] is None
    assert "position_along" in got[0]["conditions"] and "adaptation_gamma1" in got[0]["conditions"]
