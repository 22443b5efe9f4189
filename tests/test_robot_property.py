"""A live robot process under random commands never exits and never publishes a non-finite number.

One ``python -m abhsmc.cli robot`` process (the paper's world on the ideal, unlimited actuator, so that
extreme gains really make the law diverge), sped up, behind a real zenoh session; this test is the service
side: it records every message the robot publishes and sends it commands through the command queryables.
Hypothesis draws sequences of gain sets (extreme but type-valid values), goals, controller switches and
cancels. Every message is parsed as strict JSON and each of its numbers must be finite; the process must
still run after every sequence, and every command gets exactly one reply.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time

import pytest

zenoh = pytest.importorskip("zenoh")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from support import free_port, local_zenoh, wait_for  # noqa: E402

from controller.specs import gain_specs  # noqa: E402
from protocol import keys  # noqa: E402
from protocol.messages import CommandReply, Gains, Status  # noqa: E402
from zenohsec.config import make_config  # noqa: E402

RID = "proptest"
SPEED = 5.0
CONTROLLERS = ("abhsmc", "bhsmc", "rbfn_sosmc")
#: how long the robot runs after each command [s wall] (x SPEED of robot time)
SETTLE_S = 0.15


def _refuse_constant(name: str):
    raise ValueError(f"non-JSON constant {name} in a payload")


def non_finite_numbers(obj, where: str = "$") -> list[str]:
    """Paths of the numbers in ``obj`` that are not finite (``inf`` from an overflowing literal too)."""
    if isinstance(obj, float):
        return [] if math.isfinite(obj) else [where]
    if isinstance(obj, dict):
        return [p for k, v in obj.items() for p in non_finite_numbers(v, f"{where}.{k}")]
    if isinstance(obj, list):
        return [p for i, v in enumerate(obj) for p in non_finite_numbers(v, f"{where}[{i}]")]
    return []


class Watcher:
    """Service-side zenoh session: checks each message of the robot on arrival, keeps counts, the
    problems found and the last status and gains (bounded memory)."""

    def __init__(self, endpoint: str, security=None):
        self.session = zenoh.open(make_config("peer", listen=[endpoint], security=security))
        self.lock = threading.Lock()
        self.counts: dict[str, int] = {}
        self.problems: list[str] = []
        self.fault_events: list[dict] = []
        self.last_status: Status | None = None
        self.last_gains: Gains | None = None
        self.sub = self.session.declare_subscriber(f"robots/{RID}/**", self._on)

    def _on(self, sample) -> None:
        topic = str(sample.key_expr).split("/", 2)[-1]
        raw = bytes(sample.payload.to_bytes())
        problems = []
        try:
            data = json.loads(raw, parse_constant=_refuse_constant)
        except ValueError as exc:
            problems.append(f"{topic}: not strict JSON ({exc})")
            data = None
        if data is not None:
            problems += [f"{topic}: non-finite number at {p}" for p in non_finite_numbers(data)]
        with self.lock:
            self.counts[topic] = self.counts.get(topic, 0) + 1
            self.problems += problems[:5]
            if topic == keys.STATUS and data is not None:
                self.last_status = Status.model_validate(data)
                self.fault_events += [e for e in data.get("events", []) if e.get("kind") == "fault"]
            elif topic == keys.GAINS and data is not None:
                self.last_gains = Gains.model_validate(data)

    def count(self, topic: str) -> int:
        with self.lock:
            return self.counts.get(topic, 0)

    def command(self, topic: str, body) -> CommandReply:
        replies = list(self.session.get(keys.key(RID, topic), payload=json.dumps(body).encode(), timeout=15.0))
        assert len(replies) == 1, f"expected exactly one reply on {topic}, got {len(replies)}"
        assert replies[0].ok is not None, f"error reply on {topic}: {replies[0].err}"
        return CommandReply.from_bytes(replies[0].ok.payload.to_bytes())

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


@pytest.fixture(scope="module")
def live(repo_root, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("robot_property")
    src = (repo_root / "examples/worlds/paper_experiment.yaml").read_text()
    world = tmp / "ideal_actuator.yaml"
    map_path = repo_root / "examples/worlds/maps/linorobot_lab.yaml"
    world.write_text(src.replace("map: maps/linorobot_lab.yaml", f"map: {map_path}\nplant: {{saturate_torque: false}}"))
    ep = f"tcp/127.0.0.1:{free_port()}"
    # the robot on loopback uses the installation's credentials; the watching "service" holds the users file
    security, zenoh_env = local_zenoh(tmp / "zenoh-local", [RID])
    watcher = Watcher(ep, security=security)
    log = open(tmp / "robot.log", "wb")  # a file, not a pipe nobody reads (it could fill and block the robot)
    proc = subprocess.Popen(
        [sys.executable, "-m", "abhsmc.cli", "robot", "--world", str(world), "--id", RID, "--speed", f"{SPEED:g}",
         "--zenoh-connect", ep],
        cwd=repo_root, stdout=log, stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1", **zenoh_env},
    )
    try:
        wait_for(lambda: watcher.count(keys.TELEMETRY) > 0 or proc.poll() is not None, 180, "first telemetry")
        assert proc.poll() is None, (tmp / "robot.log").read_text()
        yield watcher, proc, tmp / "robot.log"
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.close()
        watcher.close()


def _alive(proc, log_path) -> None:
    assert proc.poll() is None, f"the robot process exited ({proc.returncode}):\n{log_path.read_text()[-3000:]}"


def test_divergent_gains_fault_the_live_robot_which_brakes_rolls_back_and_takes_the_next_goal(live):
    watcher, proc, log_path = live
    reply = watcher.command(keys.CMD_GOAL, {"x_m": 1.115, "y_m": 4.975, "theta_rad": 0.0})
    assert reply.accepted, reply.reason
    wait_for(lambda: watcher.last_status and watcher.last_status.nav_state == "following", 20, "following")
    reply = watcher.command(keys.CMD_GAINS, {"values": {"k2": 300.0}})  # past the sampled law's bound
    assert not reply.accepted and "safe range (0, 146.8)" in reply.reason
    # valid on the ideal actuator (no torque limit to bound it by), but the torques run away
    reply = watcher.command(keys.CMD_CONTROLLER, {"controller_id": "rbfn_sosmc"})
    assert reply.accepted, reply.reason
    wait_for(lambda: watcher.last_gains and "lipschitz_pos" in watcher.last_gains.values, 10, "SOSMC gains")
    default = watcher.last_gains.values["lipschitz_pos"]
    before = len(watcher.fault_events)
    reply = watcher.command(keys.CMD_GAINS, {"values": {"lipschitz_pos": 1e6}})
    assert reply.accepted, reply.reason
    wait_for(lambda: len(watcher.fault_events) > before, 20, "a fault event")
    fault = watcher.fault_events[before]["detail"]
    assert fault["gains_rolled_back"] is True and fault["faulty_gains"] == {"lipschitz_pos": 1e6}
    assert watcher.last_status.nav_state == "fault"
    # the gains topic carries the rolled-back set
    wait_for(lambda: watcher.last_gains and watcher.last_gains.values["lipschitz_pos"] == default, 10,
             "rolled-back gains")
    _alive(proc, log_path)
    # the next goal is accepted and leaves the fault
    reply = watcher.command(keys.CMD_GOAL, {"x_m": 1.115, "y_m": 4.975, "theta_rad": 0.0})
    assert reply.accepted, reply.reason
    wait_for(lambda: watcher.last_status.nav_state in ("planning", "following"), 10, "leaving the fault")
    assert watcher.problems == []


_EXTREMES = [1e-300, 1e-12, 1e-6, 0.5, 300.0, 1e4, 1e8, 1e15, 1e300]
_number = st.one_of(st.sampled_from(_EXTREMES), st.floats(min_value=1e-6, max_value=1e6))


#: gains of the laws' reaching and surface terms, shared by all three controllers or by two of them: large
#: values of these pass validation but make the law diverge on the ideal actuator
_STIFF = ["a1", "a2", "c1", "c2", "k2", "eta2", "lam1"]


def _gain_sets():
    names = sorted({n for c in CONTROLLERS for n, s in gain_specs(c).items() if s["type"] == "number"})
    anything = st.dictionaries(st.sampled_from(names), _number, min_size=1, max_size=3)
    stiff = st.dictionaries(st.sampled_from(_STIFF), st.sampled_from([300.0, 1e3, 1e4, 1e6, 1e9, 1e300]),
                            min_size=1, max_size=2)
    return (anything | stiff | stiff).map(lambda v: ("gains", v)) | \
        st.integers(1, 64).map(lambda n: ("gains", {"n_neurons": n}))


_action = st.one_of(
    _gain_sets(),
    st.tuples(st.floats(-6.5, 4.5), st.floats(-0.5, 10.5), st.none() | st.floats(-math.pi, math.pi))
    .map(lambda g: ("goal", {"x_m": g[0], "y_m": g[1], "theta_rad": g[2]})),
    st.sampled_from(CONTROLLERS).map(lambda c: ("controller", {"controller_id": c})),
    st.just(("cancel", {})),
)
_TOPIC = {"gains": keys.CMD_GAINS, "goal": keys.CMD_GOAL, "controller": keys.CMD_CONTROLLER, "cancel": keys.CMD_CANCEL}


#: free poses of the world the robot drives between, so that most sequences run the law on a moving robot
_DRIVE_GOALS = [{"x_m": 1.115, "y_m": 4.975, "theta_rad": 0.0}, {"x_m": -3.275, "y_m": 4.975, "theta_rad": None},
                {"x_m": -1.0, "y_m": 6.0, "theta_rad": 1.5}]


@settings(max_examples=18, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(first=st.sampled_from(_DRIVE_GOALS), actions=st.lists(_action, min_size=1, max_size=4))
def test_random_commands_never_kill_the_robot_nor_make_it_publish_a_non_finite_number(live, first, actions):
    watcher, proc, log_path = live
    for kind, body in [("goal", first), *actions]:
        if kind == "gains":
            body = {"values": body}
        reply = watcher.command(_TOPIC[kind], body)
        assert reply.accepted or reply.reason, reply  # a refusal says why
        time.sleep(SETTLE_S)
        _alive(proc, log_path)
    seen = watcher.count(keys.TELEMETRY)
    wait_for(lambda: watcher.count(keys.TELEMETRY) > seen, 5, "telemetry after the commands")
    assert watcher.problems == [], watcher.problems[:5]
    _alive(proc, log_path)



def test_a_step_that_raises_puts_the_node_into_fault_and_the_loop_goes_on(repo_root):
    """The step loop's guard, in this process: a control step that raises (here the lidar, twice) is
    logged, turns into a ``step_error`` fault, and the node keeps stepping and publishing."""
    from nav.navsim import NavSimulation
    from robot.node import RobotNode

    sim = NavSimulation.from_file(repo_root / "examples/worlds/paper_experiment.yaml", record=False)
    session = zenoh.open(make_config("peer", listen=[f"tcp/127.0.0.1:{free_port()}"]))
    logs: list[str] = []
    node = RobotNode(sim, "guardtest", session, speed=math.inf, log=logs.append)
    real_scan, calls = sim.lidar.scan, []

    def flaky_scan(*args, **kwargs):
        calls.append(1)
        if len(calls) in (2, 3):
            raise RuntimeError("lidar driver hiccup")
        return real_scan(*args, **kwargs)

    sim.lidar.scan = flaky_scan
    events = []
    real_drain = sim.drain_events

    def drain():
        ev = real_drain()
        events.extend(ev)
        return ev

    sim.drain_events = drain
    try:
        node.run(duration_s=1.0)
    finally:
        node.close()
        session.close()
    assert node.step_failures == 2 and sim.t_s >= 1.0 - 1e-9
    faults = [e for e in events if e["kind"] == "fault"]
    assert len(faults) == 2 and faults[0]["detail"]["reason"] == "step_error"
    assert faults[0]["detail"]["error"] == "RuntimeError" and "lidar driver hiccup" in faults[0]["detail"]["message"]
    assert sim.status()["nav_state"] == "fault"
    assert sum("step failed" in m for m in logs) == 2
