"""The navigator's ``fault`` state on the navigation simulation (no process): what puts the robot into it,
how it brakes, which gains it rolls back to, and what takes it out again.

Failures are either real (gains that pass validation but make the law diverge on the ideal actuator) or
injected (a controller, reference or plant that returns non-finite numbers), so every reason is seen.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from controller.errors import GainError
from nav.config import NavigatorConfig
from nav.faults import Brake, check_reference, check_state, check_torque
from nav.navigator import NavState
from nav.navsim import NavSimulation
from planner.errors import GoalOutsideMap
from protocol.messages import Event, Status
from sim.dynamics import RobotParams
from sim.world import PlantConfig

WORLD = "examples/worlds/paper_experiment.yaml"
CFG = NavigatorConfig()


@pytest.fixture()
def sim(repo_root):
    return NavSimulation.from_file(repo_root / WORLD, record=False)


@pytest.fixture()
def ideal(sim):
    """The paper world on the ideal, unlimited actuator (``saturate_torque: false``)."""
    return NavSimulation(replace(sim.world, plant=PlantConfig(saturate_torque=False)), record=False)


def _faults(events):
    return [e for e in events if e["kind"] == "fault"]


def _strict_json(obj) -> str:
    return json.dumps(obj, allow_nan=False)  # raises on NaN / inf


def _drive(sim, n):
    events = []
    for _ in range(n):
        sim.step()
        events += sim.drain_events()
    return events


# ------------------------------------------------------------------ envelope checks and brake law

def test_torque_state_and_reference_checks_name_the_offending_values():
    assert check_torque(CFG, [1.0, -4.9]) is None
    f = check_torque(CFG, [math.nan, 2.0])
    assert f.reason == "torque_non_finite"
    assert f.detail["values"] == {"torque_right_nm": None, "torque_left_nm": 2.0}
    f = check_torque(CFG, [60.0, 0.0])
    assert f.reason == "torque_out_of_envelope" and f.detail["limit"] == {"fault_max_torque_nm": 50.0}

    bounds = (-6.0, 0.0, 4.0, 10.0)
    assert check_state(CFG, [0.0, 5.0, 0.0, 0.4, 0.5], bounds) is None
    f = check_state(CFG, [0.0, 5.0, math.inf, 0.4, 0.5], bounds)
    assert f.reason == "state_non_finite" and f.detail["values"]["theta_rad"] is None
    assert f.detail["message"] == "state has non-finite components theta_rad"
    assert check_state(CFG, [0.0, 5.0, 0.0, -2.5, 0.0], bounds).detail["limit"] == {"fault_max_speed_mps": 2.0}
    assert check_state(CFG, [0.0, 5.0, 0.0, 0.0, 7.0], bounds).reason == "state_out_of_envelope"
    # 1 m outside the map is tolerated, 1.5 m is not
    assert check_state(CFG, [4.9, 5.0, 0.0, 0.0, 0.0], bounds) is None
    f = check_state(CFG, [5.5, 5.0, 0.0, 0.0, 0.0], bounds, what="plant_state")
    assert f.reason == "plant_state_out_of_envelope" and f.detail["limit"] == {"fault_map_margin_m": 1.0}
    # speeds=False checks finiteness and position only (the plant check of the simulation)
    assert check_state(CFG, [0.0, 5.0, 0.0, 30.0, 0.0], bounds, speeds=False) is None

    z = np.zeros(3)
    assert check_reference(CFG, (np.array([0.0, 5.0, 0.0]), z, z), bounds) is None
    f = check_reference(CFG, (np.array([0.0, 5.0, 0.0]), np.array([0.0, math.nan, 0.0]), z), bounds)
    assert f.reason == "reference_non_finite" and f.detail["values"]["dy_r_mps"] is None
    assert f.detail["message"] == "reference has non-finite components dy_r_mps"
    f = check_reference(CFG, (np.array([0.0, 5.0, 0.0]), np.array([3.0, 0.0, 0.0]), z), bounds)
    assert f.reason == "reference_out_of_envelope"
    for fault in (f, check_torque(CFG, [math.nan, math.inf])):
        _strict_json(fault.detail)


def test_brake_law_decays_the_speeds_and_stays_within_the_limit():
    p = RobotParams()
    brake = Brake.for_robot(p, 4.0)
    # v' = b2 (T1 + T2) = -4 v, omega' = b1 (T1 - T2) = -4 omega
    t = brake([0.0, 0.0, 0.0, 0.4, 0.1])
    assert p.b2 * (t[0] + t[1]) == pytest.approx(-1.6) and p.b1 * (t[0] - t[1]) == pytest.approx(-0.4)
    assert np.allclose(t, [-0.56 - 0.2 / p.b1, -0.56 + 0.2 / p.b1])
    # far beyond the limit: scaled down together, the direction kept
    big = brake([0.0, 0.0, 0.0, 30.0, 3.0])
    assert float(np.max(np.abs(big))) == pytest.approx(5.0)
    unscaled = np.array([-0.5 * 4.0 * (30.0 / p.b2 + 3.0 / p.b1), -0.5 * 4.0 * (30.0 / p.b2 - 3.0 / p.b1)])
    assert np.allclose(big / np.linalg.norm(big), unscaled / np.linalg.norm(unscaled))
    assert np.array_equal(brake([0.0, 0.0, 0.0, math.nan, 0.0]), np.zeros(2))
    with pytest.raises(ValueError, match="rate_per_s must be a finite number > 0"):
        Brake.for_robot(p, 0.0)


# ------------------------------------------------------------------ saturation of the demo's plant

def test_every_shipped_world_saturates_at_the_robots_limit(repo_root):
    from nav.world import load_world

    worlds = sorted((repo_root / "examples/worlds").glob("*.yaml"))
    assert len(worlds) >= 5
    for path in worlds:
        assert load_world(path).plant.torque_limit == 5.0, path.name
    assert PlantConfig(saturate_torque=False).torque_limit is None
    with pytest.raises(ValueError, match="realistic plant always clips"):
        PlantConfig(mode="realistic", saturate_torque=False)


def test_fault_thresholds_are_validated():
    with pytest.raises(ValueError, match="must be > 0"):
        NavigatorConfig(fault_max_speed_mps=0.0)
    assert NavigatorConfig(fault_map_margin_m=0.0).fault_map_margin_m == 0.0


# ------------------------------------------------------------------ faults on the simulation

def test_k2_300_is_refused_on_the_saturating_plant_before_it_can_diverge(sim):
    with pytest.raises(GainError, match=r"gain k2 = 300.0 is outside its safe range \(0, 146.8\)"):
        sim.set_gains({"k2": 300.0})
    assert sim.current_gains()["k2"] == 25.0


def test_gains_that_pass_validation_but_diverge_fault_brake_and_roll_back(ideal):
    # On the ideal actuator the robot knows no torque limit, so the RBFN-SOSMC's torque-envelope
    # condition on its Lipschitz bounds cannot apply: a bound of 1e6 is accepted, and its super-twisting
    # integrators then demand torques far beyond any motor's
    ideal.set_controller("rbfn_sosmc")
    _drive(ideal, 100)
    assert ideal.status()["nav_state"] == "following"
    default = ideal.current_gains()["lipschitz_pos"]
    ideal.set_gains({"lipschitz_pos": 1e6})
    events = _drive(ideal, 60)
    (fault,) = _faults(events)
    d = fault["detail"]
    assert d["reason"] in ("torque_out_of_envelope", "state_out_of_envelope")
    assert d["gains_rolled_back"] is True and d["faulty_gains"] == {"lipschitz_pos": 1e6}
    assert d["gains"]["lipschitz_pos"] == default
    assert d["controller_reset"] is True and d["controller_id"] == "rbfn_sosmc"
    assert ideal.current_gains()["lipschitz_pos"] == default
    st = ideal.status()
    assert st["nav_state"] == "fault" and st["failure_reason"] == f"fault: {d['reason']}"
    Event.model_validate(fault)
    Status(nav_state=st["nav_state"], events=[fault])
    _strict_json(fault)
    # it brakes to rest, every torque within the robot's 5 N m, and stays where it stopped
    peak = 0.0
    for _ in range(150):
        ideal.step()
        peak = max(peak, float(np.max(np.abs(ideal.telemetry()["torque_right_nm"]))),
                   float(np.max(np.abs(ideal.telemetry()["torque_left_nm"]))))
    assert peak <= 5.0
    tel = ideal.telemetry()
    assert abs(tel["v_mps"]) < 0.02 and abs(tel["omega_radps"]) < 0.05 and tel["nav_state"] == "fault"
    assert all(math.isfinite(v) for v in tel.values() if isinstance(v, float))
    # a new goal leaves the fault, under the rolled-back gains
    ideal.set_goal(1.115, 4.975, 0.0)
    events = _drive(ideal, 50)
    assert ideal.status()["nav_state"] == "following" and not _faults(events)
    assert ideal.status()["failure_reason"] is None


def test_rollback_goes_to_the_last_set_that_drove_without_fault(sim):
    _drive(sim, 10)
    sim.set_gains({"k2": 30.0})
    _drive(sim, int(CFG.fault_gains_trust_s / sim.control_dt_s) + 5)  # 3 s of driving: trusted
    assert sim.good_gains["k2"] == 30.0
    sim.set_gains({"k2": 31.0})
    _drive(sim, 100)  # 1 s: not trusted yet
    assert sim.good_gains["k2"] == 30.0
    orig = sim._controller.step
    sim._controller.step = lambda x, ref: np.array([math.nan, 1.0])
    events = _drive(sim, 1)
    sim._controller.step = orig
    (fault,) = _faults(events)
    assert fault["detail"]["reason"] == "torque_non_finite"
    assert fault["detail"]["values"] == {"torque_right_nm": None, "torque_left_nm": 1.0}
    assert fault["detail"]["faulty_gains"] == {"k2": 31.0} and sim.current_gains()["k2"] == 30.0
    # the brake torques went to the plant, not the NaN
    assert np.all(np.isfinite(sim.state_vector)) and abs(sim.telemetry()["torque_right_nm"]) <= 5.0


def test_a_fault_under_the_trusted_set_keeps_it_and_says_so(sim):
    sim._controller.step = lambda x, ref: np.array([80.0, 0.0])
    (fault,) = _faults(_drive(sim, 1))
    assert fault["detail"]["reason"] == "torque_out_of_envelope"
    assert fault["detail"]["gains_rolled_back"] is False and fault["detail"]["faulty_gains"] == {}


def test_non_finite_reference_faults_and_the_telemetry_stays_finite(sim):
    _drive(sim, 20)

    class Broken:
        kind = "broken"

        def sample(self, t_s):
            return np.array([math.nan, 5.0, 0.0]), np.zeros(3), np.zeros(3)

    sim.navigator.reference = Broken()
    sim.navigator._next_local_t = math.inf  # no re-plan replaces it before the control step
    (fault,) = _faults(_drive(sim, 1))
    assert fault["detail"]["reason"] == "reference_non_finite"
    assert fault["detail"]["values"]["x_r_m"] is None
    tel = sim.telemetry()
    assert all(math.isfinite(v) for v in tel.values() if isinstance(v, float))
    # the reference now holds the pose where the fault happened
    assert tel["x_r_m"] == pytest.approx(tel["x_m"], abs=0.01)


def test_non_finite_plant_state_is_reset_to_the_last_good_pose_at_rest(sim):
    _drive(sim, 30)
    good = sim.state_vector
    orig = sim._loop.advance
    sim._loop.advance = lambda x, torque, t_s: np.full(5, np.nan)
    events = _drive(sim, 1)
    sim._loop.advance = orig
    (fault,) = _faults(events)
    d = fault["detail"]
    assert d["reason"] == "plant_state_non_finite" and d["plant_reset"] is True
    assert d["values"] == dict.fromkeys(("x_m", "y_m", "theta_rad", "v_mps", "omega_radps"), None)
    assert d["reset_to"] == pytest.approx([*good[:3], 0.0, 0.0])
    assert np.array_equal(sim.state_vector, np.array([*good[:3], 0.0, 0.0]))
    _strict_json(fault)
    _drive(sim, 20)  # and the simulation carries on, braked
    assert np.all(np.isfinite(sim.state_vector)) and sim.status()["nav_state"] == "fault"


def test_measured_state_off_the_map_faults(sim):
    sim._xm = np.array([50.0, 5.0, 0.0, 0.3, 0.0])
    (fault,) = _faults(_drive(sim, 1))
    assert fault["detail"]["reason"] == "state_out_of_envelope"
    assert fault["detail"]["limit"] == {"fault_map_margin_m": 1.0}


@pytest.mark.parametrize("leave", ["cancel", "gains", "controller", "goal"])
def test_cancel_new_gains_new_controller_or_a_new_goal_leave_the_fault(sim, leave):
    sim._controller.step = lambda x, ref: np.array([math.inf, 0.0])
    _drive(sim, 1)
    assert sim.status()["nav_state"] == "fault"
    # refused commands change nothing
    with pytest.raises(ValueError):
        sim.set_gains({"c1": -1.0})
    with pytest.raises(GoalOutsideMap):
        sim.set_goal(100.0, 100.0)
    assert sim.status()["nav_state"] == "fault"
    if leave == "cancel":
        sim.cancel()
        want = "idle"
    elif leave == "gains":
        sim.set_gains({"k2": 20.0})
        want = "idle"
    elif leave == "controller":
        sim.set_controller("bhsmc")
        want = "idle"
    else:
        del sim._controller.step  # back to the class's law
        sim.set_goal(1.115, 4.975, 0.0)
        want = "planning"
    st = sim.status()
    assert st["nav_state"] == want and st["failure_reason"] is None
    if want == "idle":
        assert st["goal"] is None
    if leave == "gains":
        # the faulty law was the patched one: new gains, and the robot stands still without a new fault
        del sim._controller.step
    if leave == "cancel":
        del sim._controller.step
    assert not _faults(_drive(sim, 50))
    assert sim.status()["nav_state"] in ("idle", "following")


def test_run_until_done_stops_on_a_fault(ideal):
    ideal.set_controller("rbfn_sosmc")
    ideal.set_gains({"lipschitz_pos": 1e6})
    ideal.run_until_done(10.0)
    assert ideal.navigator.state is NavState.FAULT and ideal.t_s < 5.0


def test_a_state_of_the_wrong_shape_is_a_fault_not_a_crash():
    f = check_state(CFG, [1.0, 2.0, 3.0])
    assert f.reason == "state_non_finite" and f.detail["values"] == {"state": [1.0, 2.0, 3.0]}
    assert "must have the 5 components" in f.detail["message"]
