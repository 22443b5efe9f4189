"""The robot process against a real zenoh session: topics, rates, map, and every command's answer.

The node runs the real :class:`nav.navsim.NavSimulation` on the paper's world, sped up, in a thread of
this process (so the tests can look at the simulation it drives); a last test runs ``abhsmc robot``
as a real subprocess through a service restart and a SIGTERM.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from support import free_port, free_ports, local_zenoh, wait_for  # noqa: E402

from protocol import keys  # noqa: E402
from protocol.messages import (  # noqa: E402
    CommandReply,
    Gains,
    LaserScan,
    OccupancyGrid,
    Path,
    Status,
    Telemetry,
)
from zenohsec.config import make_config  # noqa: E402

WORLD = "examples/worlds/paper_experiment.yaml"
SPEED = 4.0
RID = "nodetest"
#: how long the service stays away in the restart scenario, and the robot runs alone before SIGINT [s wall]
ALONE_S = 1.5


class Recorder:
    """Service-side zenoh session that records everything a robot publishes."""

    def __init__(self, endpoint: str, listen: bool = True, security=None):
        cfg = (make_config("peer", listen=[endpoint], security=security) if listen
               else make_config("peer", connect=[endpoint], security=security))
        self.session = zenoh.open(cfg)
        self.lock = threading.Lock()
        self.msgs: list[tuple[float, str, bytes]] = []
        self.sub = self.session.declare_subscriber("robots/**", self._on)

    def _on(self, sample) -> None:
        with self.lock:
            self.msgs.append((time.monotonic(), str(sample.key_expr), bytes(sample.payload.to_bytes())))

    def of(self, topic: str, robot_id: str = RID, since: float = 0.0) -> list[bytes]:
        key = f"robots/{robot_id}/{topic}"
        with self.lock:
            return [p for t, k, p in self.msgs if k == key and t >= since]

    def wait_for(self, topic: str, pred=lambda payload: True, timeout: float = 20.0, since: float = 0.0,
                 robot_id: str = RID):
        """The first message on ``topic`` (since ``since``) that satisfies ``pred``."""
        return self.wait_count(topic, 1, pred, timeout, since, robot_id)[0]

    def wait_count(self, topic: str, n: int, pred=lambda payload: True, timeout: float = 20.0,
                   since: float = 0.0, robot_id: str = RID) -> list[bytes]:
        """The first ``n`` messages on ``topic`` (since ``since``) that satisfy ``pred``, once they arrived."""
        def enough():
            hits = [p for p in self.of(topic, robot_id, since) if pred(p)]
            return hits[:n] if len(hits) >= n else None

        return wait_for(enough, timeout, f"{n} matching message(s) on {topic}")

    def query(self, key: str, body=None, timeout: float = 10.0) -> CommandReply:
        payload = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
        replies = list(self.session.get(key, payload=payload, timeout=timeout))
        assert len(replies) == 1, f"expected exactly one reply on {key}, got {len(replies)}"
        assert replies[0].ok is not None, f"error reply on {key}: {replies[0].err}"
        return replies[0].ok.payload.to_bytes()

    def command(self, topic: str, body=None) -> CommandReply:
        return CommandReply.from_bytes(self.query(keys.key(RID, topic), body))

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


@contextlib.contextmanager
def running_node(world: Path, robot_id: str, route=None, **node_options):
    """A robot node on its own thread, linked to a :class:`Recorder` standing for the service; yields
    ``(recorder, node, sim)`` once the first telemetry arrived, and stops and closes everything after.
    ``route`` (waypoints of the world's mapping drive) is driven as auto-goals."""
    from nav.navsim import NavSimulation
    from robot.node import RobotNode

    svc_port, robot_port = free_ports(2)
    svc_ep, robot_ep = f"tcp/127.0.0.1:{svc_port}", f"tcp/127.0.0.1:{robot_port}"
    rec = Recorder(svc_ep)
    sim = NavSimulation.from_file(world, record=False)
    if route is not None:
        node_options["auto_goals"] = route(sim)
    session = zenoh.open(make_config("peer", listen=[robot_ep], connect=[svc_ep]))
    node = RobotNode(sim, robot_id, session, speed=SPEED, log=lambda m: None, **node_options)
    thread = threading.Thread(target=node.run, daemon=True)
    thread.start()
    # the first step may compile numba kernels (fresh machine)
    rec.wait_for(keys.TELEMETRY, timeout=180, robot_id=robot_id)
    yield rec, node, sim
    node.stop()
    thread.join(10)
    node.close()
    session.close()
    rec.close()
    assert not thread.is_alive()


@pytest.fixture(scope="module")
def robot(repo_root):
    with running_node(repo_root / WORLD, RID, latch_period_s=2.0) as r:
        yield r


def test_telemetry_at_50_hz_robot_time_with_contract_fields(robot):
    rec, node, sim = robot
    t0 = time.monotonic()
    # 300 samples (about 1.5 s of wall time at this speed): enough for the pacing to average out catch-up steps
    samples = [Telemetry.from_bytes(p) for p in rec.wait_count(keys.TELEMETRY, 300, since=t0)]
    seqs = [s.seq for s in samples]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "no sample lost or reordered on loopback"
    dt = np.diff([s.t_robot_s for s in samples])
    assert np.allclose(dt, 0.02, atol=1e-6), "one sample every 0.02 s of robot time (50 Hz)"
    # wall-clock pacing: never faster than 50 Hz * SPEED but for catching up a lag of at most MAX_LAG_S
    # (beyond it the loop re-anchors instead of racing), so the window takes at least its robot time over
    # SPEED less that lag; slower only if the machine cannot keep up, so the lower bound is a loose check
    from robot.node import MAX_LAG_S

    wall = samples[-1].t_wall_s - samples[0].t_wall_s
    rate = (len(samples) - 1) / wall
    fastest_wall = (len(samples) - 1) * 0.02 / SPEED - MAX_LAG_S
    assert 0.2 * 50 * SPEED < rate and wall >= fastest_wall - 0.02, (rate, wall, fastest_wall)
    # one run id for this start of the process: the UTC start time and a random suffix
    assert {s.run_id for s in samples} == {node.run_id}
    assert re.fullmatch(r"\d{8}T\d{6}Z-[0-9a-f]{6}", node.run_id), node.run_id
    for s in samples:
        assert s.robot_id == RID and s.controller_id == "abhsmc"
        assert s.e_x_m == pytest.approx(s.x_m - s.x_r_m, abs=1e-9)
        assert s.e_y_m == pytest.approx(s.y_m - s.y_r_m, abs=1e-9)
        assert s.e_v_mps == pytest.approx(s.v_mps - s.v_r_mps, abs=1e-9)
        assert s.e_omega_radps == pytest.approx(s.omega_radps - s.omega_r_radps, abs=1e-9)
        assert abs(s.e_theta_rad) <= math.pi + 1e-12


def test_scan_plans_status_and_gains_are_published(robot):
    rec, node, sim = robot
    t0 = time.monotonic()
    scans = [LaserScan.from_bytes(p) for p in rec.wait_count(keys.SCAN, 4, since=t0)]
    rate_hz = sim.world.lidar.rate_hz
    stamps = [s.stamp_s for s in scans]
    assert np.allclose(np.diff(stamps), 1.0 / rate_hz, atol=0.011), "one scan per lidar period"
    assert scans[-1].pose is not None and len(scans[-1].ranges) > 100
    locals_ = [Path.from_bytes(p) for p in rec.of(keys.PLAN_LOCAL, since=t0)]
    if locals_:
        assert all(p.kind == "local" and p.times_s is not None for p in locals_)
        # the first local plan goes out on the very first control step, then every 0.1 s of robot time
        stamps = [p.stamp_s for p in locals_ if p.stamp_s > 0.02]
        assert np.allclose(np.diff(stamps), 0.1, atol=0.011), "10 Hz of robot time"
    glob = Path.from_bytes(rec.wait_for(keys.PLAN_GLOBAL))
    assert glob.kind == "global" and len(glob.poses) >= 2
    statuses = [Status.from_bytes(p) for p in rec.of(keys.STATUS)]
    assert statuses and all(s.kind == "sim" for s in statuses)
    with rec.lock:
        # from the first control step on: a status sent at start may precede a long first compilation
        first_step = min(t for t, k, _ in rec.msgs if k == keys.telemetry(RID))
    rec.wait_count(keys.STATUS, 3, since=first_step)  # a loaded machine may not have sent them all yet
    with rec.lock:
        times = [t for t, k, _ in rec.msgs if k == keys.status(RID) and t >= first_step]
    assert len(times) >= 2 and max(np.diff(times)) < 1.5, "a status at least every second (a change or the heartbeat)"
    gains = Gains.from_bytes(rec.wait_for(keys.GAINS))
    assert gains.controller_id == "abhsmc" and gains.values == {
        k: v for k, v in sim.current_gains().items() if isinstance(v, (int, float, str, bool))
    }
    # the controller's gain specification comes with the values: one spec per gain, its default the law's
    assert gains.specs is not None and list(gains.specs) == list(gains.values)
    c1 = gains.specs["c1"]
    assert (c1.minimum, c1.exclusive_minimum, c1.default, c1.unit) == (0.0, True, 50.0, "1/s")


def test_map_queryable_round_trips_the_static_map(robot):
    rec, node, sim = robot
    grid = OccupancyGrid.from_bytes(rec.query(keys.map(RID)))
    assert np.array_equal(grid.cells(), sim.occupancy_map.grid)
    assert grid.info.resolution == sim.occupancy_map.resolution_m
    assert (grid.info.origin.x, grid.info.origin.y) == sim.occupancy_map.origin[:2]
    # the page shades the inflation the robot's costmap actually uses
    assert grid.robot_radius_m == sim.costmap.robot_radius_m == sim.world.navigator.robot_radius_m
    assert grid.inflation_radius_m == sim.costmap.inflation_radius_m
    # a static map has no revision, and the status announces none
    assert grid.revision is None
    assert all(Status.from_bytes(p).map_revision is None for p in rec.of(keys.STATUS))
    # in ground-truth mode the telemetry pose is the true one and no separate truth is sent
    sample = Telemetry.from_bytes(rec.wait_for(keys.TELEMETRY, since=time.monotonic()))
    assert (sample.x_true_m, sample.y_true_m, sample.theta_true_rad) == (None, None, None)


MAPPING_WORLD = "examples/worlds/paper_experiment_mapping.yaml"
MAPPING_RID = "mapper"


@pytest.fixture(scope="module")
def mapping_robot(repo_root):
    """The robot process driving the mapping world's route on its own (as the demo does), sped up."""
    def route(sim):
        return [(float(x), float(y), None) for x, y in sim.world.mapping.route]

    with running_node(repo_root / MAPPING_WORLD, MAPPING_RID, route=route, auto_goal_pause_s=0.5) as r:
        yield r


def _revision_at_least(n: int):
    return lambda p: (Status.from_bytes(p).map_revision or 0) >= n


def test_mapping_robot_serves_the_map_built_so_far_and_announces_each_revision(mapping_robot):
    from planner.maps import OccupancyMap
    from planner.slam.metrics import map_agreement

    rec, node, sim = mapping_robot
    key = keys.map(MAPPING_RID)
    first = OccupancyGrid.from_bytes(rec.query(key))
    assert first.revision is not None and first.robot_id == MAPPING_RID
    # the built map's extent is the world's (cropped) map, at the mapping resolution
    assert first.info.resolution == sim.world.mapping.resolution_m
    assert (first.info.width, first.info.height) == sim.built_map.grid.shape[::-1]
    n_first = int((first.cells() >= 65).sum())
    # the status announces the revision the queryable serves; wait for three more
    rec.wait_for(keys.STATUS, _revision_at_least(first.revision + 3), timeout=120, robot_id=MAPPING_RID)
    later = OccupancyGrid.from_bytes(rec.query(key))
    assert later.revision >= first.revision + 3
    assert later.stamp_s > first.stamp_s
    n_later = int((later.cells() >= 65).sum())
    assert n_later > n_first, (n_first, n_later)  # the map grows while the robot drives
    assert int((later.cells() >= 0).sum()) > int((first.cells() >= 0).sum())
    # what is built agrees with the simulated world where both are known (walls within a cell)
    built = OccupancyMap(later.cells(), later.info.resolution, (later.info.origin.x, later.info.origin.y, 0.0))
    agreement, n_cells = map_agreement(built, sim.occupancy_map, tolerance_cells=1)
    assert n_cells > 1000 and agreement > 0.9, (agreement, n_cells)
    # revisions announced by the status never go back within one run
    revs = [Status.from_bytes(p).map_revision for p in rec.of(keys.STATUS, robot_id=MAPPING_RID)]
    assert None not in revs and revs == sorted(revs)


def test_mapping_robot_sends_its_estimate_and_the_truth(mapping_robot):
    rec, node, sim = mapping_robot
    samples = [Telemetry.from_bytes(p) for p in
               rec.wait_count(keys.TELEMETRY, 100, since=time.monotonic(), robot_id=MAPPING_RID)]
    gaps = []
    for s in samples:
        assert None not in (s.x_true_m, s.y_true_m, s.theta_true_rad, s.x_m, s.y_m, s.theta_rad)
        # the errors are those of the pose the sample carries: the estimate the controller tracks
        assert s.e_x_m == pytest.approx(s.x_m - s.x_r_m, abs=1e-9)
        assert s.e_y_m == pytest.approx(s.y_m - s.y_r_m, abs=1e-9)
        e = s.theta_rad - s.theta_r_rad
        assert s.e_theta_rad == pytest.approx(math.atan2(math.sin(e), math.cos(e)), abs=1e-9)
        gaps.append(math.hypot(s.x_m - s.x_true_m, s.y_m - s.y_true_m))
    # scan matching keeps the estimate near the truth, but odometry errors keep it from being the truth
    assert max(gaps) < 0.3, max(gaps)
    assert max(gaps) > 1e-4, "the estimate is not simply the true pose"


def test_invalid_gains_refused_with_reason_and_nothing_changes(robot):
    rec, node, sim = robot
    before = sim.current_gains()
    reply = rec.command(keys.CMD_GAINS, {"values": {"k2": 30.0, "a1": -1.0}})
    assert not reply.accepted
    assert "a1" in reply.reason and "> 0" in reply.reason
    assert sim.current_gains() == before, "refused as a whole: k2 not applied either"
    reply = rec.command(keys.CMD_GAINS, {"values": {"no_such_gain": 1.0}})
    assert not reply.accepted and "no_such_gain" in reply.reason
    reply = rec.command(keys.CMD_GAINS, {"controller_id": "bhsmc", "values": {"k2": 3.0}})
    assert not reply.accepted and "active controller" in reply.reason
    reply = rec.command(keys.CMD_GAINS, b"{not json")
    assert not reply.accepted and reply.reason


def test_valid_gains_applied_and_published(robot):
    rec, node, sim = robot
    t0 = time.monotonic()
    reply = rec.command(keys.CMD_GAINS, {"values": {"k2": 31.5}})
    assert reply.accepted, reply.reason
    assert reply.detail["values"]["k2"] == 31.5
    assert sim.current_gains()["k2"] == 31.5
    g = Gains.from_bytes(rec.wait_for(keys.GAINS, lambda p: Gains.from_bytes(p).values.get("k2") == 31.5, since=t0))
    assert g.controller_id == "abhsmc"


def test_goal_commands(robot):
    rec, node, sim = robot
    occ = sim.occupancy_map
    iy, ix = np.argwhere(occ.grid >= 65)[0]
    ox, oy = occ.cell_to_world(ix, iy)
    reply = rec.command(keys.CMD_GOAL, {"x_m": float(ox), "y_m": float(oy)})
    assert not reply.accepted and reply.reason, "a goal inside a wall is refused with the planner's reason"
    reply = rec.command(keys.CMD_GOAL, {"x_m": 1e6, "y_m": 0.0})
    assert not reply.accepted and reply.reason
    reply = rec.command(keys.CMD_GOAL, {"x_m": 1.0})
    assert not reply.accepted and "y_m" in reply.reason
    # the robot has been driving since the module started and may already stand on the world's goal,
    # where a new goal there is reached at once: send it to whichever of start and goal is farther away
    x_now, y_now = sim.state_vector[:2]
    candidates = [tuple(sim.world.goal[:2]), tuple(sim.world.robot.start[:2])]
    gx, gy = max(candidates, key=lambda g: math.hypot(g[0] - x_now, g[1] - y_now))
    assert math.hypot(gx - x_now, gy - y_now) > 1.0, "one of start and goal is more than 1 m from the robot"
    reply = rec.command(keys.CMD_GOAL, {"x_m": gx, "y_m": gy, "theta_rad": 0.0})
    assert reply.accepted, reply.reason
    # the robot publishes the status of an applied command before its reply; a status that left before the
    # command arrived (a heartbeat, the old goal's transitions) may still come in after the request went out,
    # so the statuses after the reply are the ones that must all carry the new goal
    t_reply = time.monotonic()
    st = Status.from_bytes(rec.wait_for(keys.STATUS, lambda p: Status.from_bytes(p).goal is not None, since=t_reply))
    assert (st.goal.x_m, st.goal.y_m, st.goal.theta_rad) == (gx, gy, 0.0)
    assert st.nav_state in ("planning", "following", "replanning", "blocked")


def test_obstacle_add_move_remove(robot):
    rec, node, sim = robot
    reply = rec.command(keys.CMD_OBSTACLE, {"action": "add", "shape": "circle", "x_m": 0.0, "y_m": 3.0,
                                            "radius_m": 0.2})
    assert reply.accepted, reply.reason
    oid = reply.detail["obstacle_id"]
    assert any(o["id"] == oid for o in sim.obstacles())
    reply = rec.command(keys.CMD_OBSTACLE, {"action": "move", "obstacle_id": oid, "x_m": 0.5, "y_m": 3.2})
    assert reply.accepted, reply.reason
    (o,) = [o for o in sim.obstacles() if o["id"] == oid]
    assert (o["x_m"], o["y_m"]) == (0.5, 3.2)
    # the status lists every current obstacle of the world, the moved one where it now is
    t_moved = time.monotonic()

    def lists_moved(payload):
        obs = Status.from_bytes(payload).obstacles or []
        return any(ob.id == oid and (ob.x_m, ob.y_m) == (0.5, 3.2) for ob in obs)

    st = Status.from_bytes(rec.wait_for(keys.STATUS, lists_moved, timeout=10, since=t_moved))
    (mine,) = [ob for ob in st.obstacles if ob.id == oid]
    assert mine.shape == "circle" and mine.radius_m == 0.2
    assert sorted(ob.id for ob in st.obstacles) == sorted(str(d["id"]) for d in sim.obstacles())
    reply = rec.command(keys.CMD_OBSTACLE, {"action": "remove", "obstacle_id": oid})
    assert reply.accepted and all(o["id"] != oid for o in sim.obstacles())
    reply = rec.command(keys.CMD_OBSTACLE, {"action": "remove", "obstacle_id": oid})
    assert not reply.accepted and oid in reply.reason
    reply = rec.command(keys.CMD_OBSTACLE, {"action": "add", "shape": "circle", "x_m": 0.0, "y_m": 0.0})
    assert not reply.accepted and "radius_m" in reply.reason


def test_controller_switch_and_cancel(robot):
    rec, node, sim = robot
    reply = rec.command(keys.CMD_CONTROLLER, {"controller_id": "no_such"})
    assert not reply.accepted and "no_such" in reply.reason
    t0 = time.monotonic()
    reply = rec.command(keys.CMD_CONTROLLER, {"controller_id": "bhsmc"})
    assert reply.accepted, reply.reason
    g = Gains.from_bytes(rec.wait_for(keys.GAINS, lambda p: Gains.from_bytes(p).controller_id == "bhsmc", since=t0))
    assert "gamma1" not in g.values  # BHSMC has no adaptation gains
    assert g.specs is not None and set(g.specs) == set(g.values), "the spec follows the controller"
    tel = rec.wait_for(keys.TELEMETRY, lambda p: Telemetry.from_bytes(p).controller_id == "bhsmc", since=t0)
    assert tel
    reply = rec.command(keys.CMD_CONTROLLER, {"controller_id": "abhsmc"})
    assert reply.accepted
    t0 = time.monotonic()
    reply = rec.command(keys.CMD_CANCEL, {})
    assert reply.accepted, reply.reason
    st = rec.wait_for(keys.STATUS, lambda p: Status.from_bytes(p).goal is None, since=t0)
    assert Status.from_bytes(st).nav_state == "idle"
    # idle: nothing changes, so the 1 Hz (wall clock) heartbeat is all that comes
    t1 = time.monotonic()
    rec.wait_count(keys.STATUS, 3, lambda p: Status.from_bytes(p).heartbeat, timeout=10, since=t1)
    with rec.lock:
        arrived = [(t, Status.from_bytes(p)) for t, k, p in rec.msgs if k == keys.status(RID) and t >= t1]
    beats = [(t, b) for t, b in arrived if b.heartbeat]
    assert all(b.nav_state == "idle" and not b.events for _, b in beats), beats
    gaps = np.diff([t for t, _ in beats])
    # one heartbeat a second (wall clock); a loaded machine may delay one, never skip or double them
    assert np.all((gaps > 0.5) & (gaps < 2.0)) and 0.8 < gaps.mean() < 1.3, f"heartbeat gaps {gaps} s"


@pytest.mark.slow
def test_robot_process_survives_service_restart_and_stops_on_sigterm(repo_root, tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    # the robot on loopback uses the installation's credentials; the recording "service" holds the users file
    security, zenoh_env = local_zenoh(tmp_path / "zenoh-local", [RID])
    proc = subprocess.Popen(
        [sys.executable, "-m", "abhsmc.cli", "robot", "--world", str(repo_root / WORLD), "--id", RID,
         "--speed", "2", "--zenoh-connect", ep],
        cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1", **zenoh_env},
    )
    try:
        rec = Recorder(ep, security=security)  # the "service" comes up after the robot
        first = Telemetry.from_bytes(rec.wait_for(keys.TELEMETRY, timeout=180))
        # the run's start reaches the service whenever it linked: held until a status subscriber matched
        started = rec.wait_for(keys.STATUS, lambda p: any(e.kind == "run_started" for e in Status.from_bytes(p).events),
                               timeout=30)
        ev = next(e for e in Status.from_bytes(started).events if e.kind == "run_started")
        assert ev.detail["run_id"] == first.run_id
        rec.close()  # service down for ALONE_S: the scenario itself, not a wait for something
        time.sleep(ALONE_S)
        assert proc.poll() is None, "the robot keeps running without the service"
        rec = Recorder(ep, security=security)  # service back on the same endpoint
        again = Telemetry.from_bytes(rec.wait_for(keys.TELEMETRY, timeout=30))
        assert again.seq > first.seq and again.t_robot_s > first.t_robot_s
        reply = rec.command(keys.CMD_CANCEL, {})
        assert reply.accepted
        rec.close()
        proc.send_signal(signal.SIGTERM)
        try:
            out, _ = proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
            raise AssertionError("the robot did not stop within 15 s of SIGTERM; its output:\n"
                                 + out.decode(errors="replace")) from None
        assert proc.returncode == 0, out.decode(errors="replace")
        assert b"stopped at t =" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--world", "no/such/world.yaml"], "not found"),
        (["--world", WORLD, "--id", "bad id"], "invalid robot id"),
        (["--world", WORLD, "--zenoh-connect", "nonsense"], "invalid zenoh endpoint"),
        (["--world", WORLD, "--zenoh-mode", "client"], "router endpoint"),
        (["--world", WORLD, "--zenoh-mode", "client", "--zenoh-connect", "tcp/127.0.0.1:1"],
         "is the zenoh router running"),
    ],
)
def test_robot_command_refuses_bad_options(argv, message, repo_root, capsys, monkeypatch):
    from abhsmc import cli

    monkeypatch.chdir(repo_root)
    assert cli.main(["robot", *argv]) == 2
    assert message in capsys.readouterr().err


def test_auto_goals_need_a_goal_or_a_mapping_route(repo_root, tmp_path, capsys):
    from abhsmc import cli

    world = tmp_path / "no_goal.yaml"
    world.write_text(f"map: {repo_root / 'examples/worlds/maps/linorobot_lab.yaml'}\n"
                     "map_crop: [-6.0, 0.0, 4.0, 10.0]\nrobot:\n  start: [-3.275, 4.975, 0.0]\n")
    assert cli.main(["robot", "--world", str(world), "--auto-goals"]) == 2
    err = capsys.readouterr().err
    assert "has no 'goal:' to drive to (nor a mapping.route)" in err and "drop --auto-goals" in err


def test_a_world_whose_goal_cannot_be_planned_is_refused_before_any_zenoh_user_is_made(repo_root, tmp_path, capsys,
                                                                                       monkeypatch):
    from abhsmc import cli

    local = tmp_path / "zenoh-local"
    monkeypatch.setenv("ABHSMC_ZENOH_LOCAL_DIR", str(local))
    world = tmp_path / "far_goal.yaml"
    world.write_text(f"map: {repo_root / 'examples/worlds/maps/linorobot_lab.yaml'}\n"
                     "map_crop: [-6.0, 0.0, 4.0, 10.0]\nrobot:\n  start: [-3.275, 4.975, 0.0]\n"
                     "goal: [500.0, 500.0, 0.0]\n")
    assert cli.main(["robot", "--world", str(world), "--id", "unplannable",
                     "--zenoh-connect", "tcp/127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert f"{world}: cannot plan: goal (500.000 m, 500.000 m)" in err and "Traceback" not in err, err
    assert not (local / "users.txt").exists() or "unplannable" not in (local / "users.txt").read_text()


def test_a_world_that_is_not_yaml_is_named_once(repo_root, tmp_path, capsys):
    from abhsmc import cli

    world = tmp_path / "tab.yaml"
    world.write_text("name: x\n\tmap: y\n")
    assert cli.main(["robot", "--world", str(world)]) == 2
    err = capsys.readouterr().err
    assert f"error: {world}: not valid YAML at line 2, column 1" in err and err.count(str(world)) == 1, err
    # an error found after the file was read (its crop off the map) names it too
    crop = tmp_path / "crop.yaml"
    crop.write_text(f"map: {repo_root / 'examples/worlds/maps/linorobot_lab.yaml'}\nmap_crop: [100.0, 100.0, 104.0, 104.0]\nrobot:\n  start: [0.0, 0.0, 0.0]\n")
    assert cli.main(["robot", "--world", str(crop)]) == 2
    err = capsys.readouterr().err
    assert f"error: {crop}: world.map_crop (100.0, 100.0, 104.0, 104.0) does not overlap the map" in err, err


def test_speed_must_be_positive(capsys):
    from abhsmc import cli

    with pytest.raises(SystemExit) as exc:
        cli.main(["robot", "--world", WORLD, "--speed", "0"])
    assert exc.value.code == 2 and "> 0" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "connect"),
    [
        ([], ["tcp/127.0.0.1:7447"]),  # where `abhsmc serve` listens by default (multicast scouting is off)
        (["--zenoh-connect", "tcp/127.0.0.1:7500"], ["tcp/127.0.0.1:7500"]),
        # a router on loopback (one elsewhere needs tls/ and credentials: tests/test_zenoh_security.py)
        (["--zenoh-mode", "client", "--zenoh-connect", "tcp/127.0.0.1:7500"], ["tcp/127.0.0.1:7500"]),
    ],
)
def test_robot_dials_the_service_default_endpoint_unless_told_otherwise(argv, connect, repo_root, monkeypatch):
    """`abhsmc serve` and `abhsmc robot --world W --id ID`, both with defaults, find each other."""
    import zenohsec.config as zc
    from abhsmc import cli
    from backend.core.settings import Settings

    seen = {}

    class Stop(Exception):
        pass

    def fake_make_config(mode, listen=None, connect=None, multicast_scouting=False, security=None):
        seen.update(zc.make_config_dict(mode, listen, connect, multicast_scouting, security))
        raise Stop

    monkeypatch.chdir(repo_root)
    monkeypatch.setattr(zc, "make_config", fake_make_config)
    with pytest.raises(Stop):
        cli.main(["robot", "--world", WORLD, *argv])
    assert seen["connect/endpoints"] == connect
    assert seen["scouting/multicast/enabled"] is False
    if not argv:
        assert connect == Settings.model_fields["zenoh_listen"].default_factory()


@pytest.mark.slow
def test_robot_process_stops_cleanly_on_sigint(repo_root, tmp_path):
    """Ctrl-C (SIGINT) stops the robot like SIGTERM does: exit 0, its summary line, no traceback."""
    port = free_port()  # nothing listens there: the robot runs on its own meanwhile
    _, zenoh_env = local_zenoh(tmp_path / "zenoh-local", [RID])
    proc = subprocess.Popen(
        [sys.executable, "-m", "abhsmc.cli", "robot", "--world", str(repo_root / WORLD), "--id", RID,
         "--speed", "2", "--zenoh-connect", f"tcp/127.0.0.1:{port}"],
        cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1", **zenoh_env},
    )
    try:
        first = proc.stdout.readline()
        assert first.startswith(f"robot {RID}: world".encode()), first
        time.sleep(ALONE_S)  # the scenario: the robot runs alone for a while
        assert proc.poll() is None, "the robot runs without a service"
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=15)
        assert proc.returncode == 0, out.decode(errors="replace")
        assert b"stopped at t =" in out and b"Traceback" not in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
