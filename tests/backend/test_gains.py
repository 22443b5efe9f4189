"""Gains: the robot's announced specification, checked by the service without the control law.

* ``controller.specs.gain_specs`` agrees with what ``controller.gains`` refuses and accepts;
* the service refuses an out-of-range gain with 422 whose ``loc`` names it, forwards a valid one and
  serves the specification with the gains;
* in a fresh process running the service app, a gains request loads neither numba nor the
  simulator, controller, navigation or study packages.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from service_support import abhsmc_gains

from controller.gains import GainError, gains_from_dict
from controller.specs import gain_specs
from protocol.messages import Gains, GainsCommand, GainSpec

REPO = Path(__file__).resolve().parents[2]
CONTROLLERS = ("abhsmc", "bhsmc", "rbfn_sosmc")


@pytest.mark.parametrize("cid", CONTROLLERS)
def test_specs_cover_every_gain_with_its_default(cid):
    specs = gain_specs(cid)
    defaults = gains_from_dict(cid).to_dict()
    assert list(specs) == list(defaults)
    for name, spec in specs.items():
        model = GainSpec.model_validate(spec)  # the wire model accepts what the robot builds
        assert model.default == defaults[name]
        assert model.problem(defaults[name]) is None, name


@pytest.mark.parametrize("cid", CONTROLLERS)
def test_every_bound_is_the_one_the_gain_class_enforces(cid):
    """At each announced bound the gain class refuses the value exactly as the spec says (exclusive:
    refused at the bound; inclusive: accepted at it, refused one step beyond)."""
    for name, spec in gain_specs(cid).items():
        for bound, exclusive, outward in ((spec.get("minimum"), spec.get("exclusive_minimum"), -math.inf),
                                          (spec.get("maximum"), spec.get("exclusive_maximum"), math.inf)):
            if bound is None:
                continue
            at = int(bound) if spec["type"] == "integer" else bound
            beyond = at + (1 if outward > 0 else -1) if spec["type"] == "integer" else math.nextafter(bound, outward)
            if exclusive:
                with pytest.raises(GainError, match=name):
                    gains_from_dict(cid, {name: at})
            else:
                gains_from_dict(cid, {name: at})
            with pytest.raises(GainError, match=name):
                gains_from_dict(cid, {name: beyond})


def test_known_figures_of_the_abhsmc_spec():
    s = gain_specs("abhsmc")
    assert s["c1"]["unit"] == "1/s" and s["c1"]["default"] == 50.0
    assert (s["c1"]["minimum"], s["c1"]["exclusive_minimum"], s["c1"]["maximum"]) == (0.0, True, None)
    assert s["steer_max_rad"]["maximum"] == pytest.approx(math.radians(84.0)) and s["steer_max_rad"]["exclusive_maximum"]
    assert (s["den_floor"]["maximum"], s["den_floor"]["exclusive_maximum"]) == (0.5, True)
    assert s["n_neurons"]["type"] == "integer" and s["n_neurons"]["minimum"] == 1.0
    assert s["rbf_inputs"]["type"] == "string" and "paper" in s["rbf_inputs"]["choices"]
    assert s["c1"]["description"] == "slope of the sliding surface S₁ = c₁e₁ + e₂ (eq. 18)"


def test_gain_spec_problem_messages():
    spec = GainSpec(name="c1", type="number", unit="1/s", default=50.0, minimum=0.0, exclusive_minimum=True)
    assert spec.problem(0.0) == "gain c1 = 0.0 must be > 0 1/s (safe range (0, inf) 1/s)"
    assert spec.problem(1e-300) is None
    assert spec.problem(True).startswith("gain c1 must be a number")
    n = GainSpec(name="n", type="integer", default=30, minimum=1, maximum=64)
    assert n.problem(64) is None and n.problem(65) == "gain n = 65 must be <= 64 (safe range [1, 64])"
    assert n.problem(3.0).startswith("gain n must be an integer")
    with pytest.raises(ValueError, match="the key must be its name"):
        Gains(controller_id="abhsmc", values={"c1": 1.0}, specs={"c2": spec})


def test_service_checks_gains_against_the_announced_spec(live, robot_factory):
    robot = robot_factory("spec1")
    h = live.control()
    n = len(robot.requests)
    for values, name, words in [({"c1": 0.0}, "c1", "must be > 0"),
                                ({"steer_max_rad": 1.5}, "steer_max_rad", "must be < 1.46608"),
                                ({"n_neurons": 30.5}, "n_neurons", "must be an integer"),
                                ({"rbf_inputs": "papr"}, "rbf_inputs", "must be one of"),
                                ({"c11": 1.0}, "c11", "did you mean 'c1'")]:
        r = live.http.post("/api/robots/spec1/gains", json={"values": values}, headers=h)
        assert r.status_code == 422, r.text
        err = r.json()["detail"][0]
        assert err["loc"] == ["body", "values", name] and words in err["msg"], err
    r = live.http.post("/api/robots/spec1/gains", json={"controller_id": "bhsmc", "values": {"c1": 1.0}},
                       headers=h)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "controller_id"]
    assert "runs controller 'abhsmc'" in r.json()["detail"][0]["msg"]
    assert len(robot.requests) == n, "nothing refused was forwarded"
    r = live.http.post("/api/robots/spec1/gains", json={"values": {"c1": 1e-3, "n_neurons": 64}}, headers=h)
    assert r.status_code == 200
    assert GainsCommand.from_bytes(robot.requests[-1][1]).values == {"c1": 1e-3, "n_neurons": 64}


def test_gains_are_served_with_their_spec(live, robot_factory):
    robot_factory("spec2")
    r = live.http.get("/api/robots/spec2/gains")
    assert r.status_code == 200
    body = r.json()
    assert body["controller_id"] == "abhsmc" and body["values"]["c1"] == 50.0
    assert body["specs"]["c1"] == {**gain_specs("abhsmc")["c1"], "choices": None}
    assert "specs" not in live.http.get("/api/robots/spec2").json()["gains"]  # the page's shape is unchanged
    assert live.http.get("/api/robots/nobody/gains").status_code == 404


def test_a_robot_without_spec_gets_its_gain_names_checked(live, robot_factory):
    robot = robot_factory("spec3")
    robot.put("gains", Gains(controller_id="abhsmc", values={"c1": 50.0, "k2": 25.0}))
    from support import wait_for

    wait_for(lambda: live.parts.latest.get("spec3", "gains").specs is None, 10, "the spec-less gains")
    r = live.http.post("/api/robots/spec3/gains", json={"values": {"k3": 1.0}}, headers=live.control())
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "values", "k3"]
    r = live.http.post("/api/robots/spec3/gains", json={"values": {"k2": -1.0}}, headers=live.control())
    assert r.status_code == 200  # no spec: the robot is the judge (this fake one accepts everything)


def test_a_gains_request_loads_no_law_in_the_service(tmp_path):
    """A fresh interpreter runs the service app (zenoh off), receives a robot's status and gains with
    their spec, and answers gains requests: 422 for an invalid one, 503 (no zenoh) for a valid one. After
    that, nothing of numba, sim, controller, nav or study is loaded."""
    gains = abhsmc_gains().model_dump_json()
    code = f"""
import json, sys, tempfile
from fastapi.testclient import TestClient
from backend.app import create_app
from backend.core.settings import Settings

app = create_app(Settings(data_dir=tempfile.mkdtemp(), zenoh_enabled=False, retention_days=0))
with TestClient(app, base_url="http://localhost") as c:
    app.state.ingest.handle_batch([("robots/r1/status", b'{{"nav_state": "idle", "controller_id": "abhsmc"}}'),
                                   ("robots/r1/gains", {gains!r}.encode())])
    bad = c.post("/api/robots/r1/gains", json={{"values": {{"c1": -1.0}}}})
    good = c.post("/api/robots/r1/gains", json={{"values": {{"c1": 40.0}}}})
    spec = c.get("/api/robots/r1/gains").json()["specs"]["c1"]
loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("numba", "sim", "controller", "nav", "study"))
print(json.dumps({{"bad": [bad.status_code, bad.json()["detail"][0]["loc"]], "good": good.status_code,
                  "spec_min": spec["minimum"], "loaded": loaded}}))
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120,
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO)})
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res == {"bad": [422, ["body", "values", "c1"]], "good": 503, "spec_min": 0.0, "loaded": []}
