"""Wire contract: models, key expressions and zenoh configuration (real zenoh sessions)."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
from pydantic import ValidationError
from support import free_port

from protocol import keys
from protocol.examples import examples
from protocol.messages import (
    NAV_STATES,
    TELEMETRY_FIELDS,
    TOPIC_MODELS,
    CommandReply,
    Gains,
    GainsCommand,
    GoalCommand,
    LaserScan,
    ObstacleCommand,
    OccupancyGrid,
    Path,
    Pose2D,
    Status,
    Telemetry,
    decode,
    expand_telemetry_aliases,
)
from zenohsec.config import make_config, make_config_dict, parse_endpoints

CONTRACT_FIELDS = (
    "schema_version robot_id seq t_robot_s t_wall_s x_m y_m theta_rad v_mps omega_radps "
    "x_r_m y_r_m theta_r_rad v_r_mps omega_r_radps e_x_m e_y_m e_theta_rad e_v_mps e_omega_radps "
    "torque_right_nm torque_left_nm distance_to_goal_m distance_from_start_m controller_id nav_state run_id "
    "x_true_m y_true_m theta_true_rad"
).split()


def _loc(exc: ValidationError) -> list[tuple]:
    return [tuple(e["loc"]) for e in exc.errors()]


def test_telemetry_fields_are_exactly_the_contract():
    assert list(TELEMETRY_FIELDS) == CONTRACT_FIELDS
    assert NAV_STATES == ("idle", "planning", "following", "blocked", "replanning", "recovery",
                          "goal_reached", "failed", "fault")


def test_telemetry_only_time_required():
    t = Telemetry(t_robot_s=0.0)
    assert t.schema_version == 1 and t.x_m is None
    with pytest.raises(ValidationError) as ei:
        Telemetry()
    assert ("t_robot_s",) in _loc(ei.value)


@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_rejected_naming_field(bad):
    with pytest.raises(ValidationError) as ei:
        Telemetry.from_bytes('{"t_robot_s": 1.0, "v_r_mps": ' + bad + '}')
    assert _loc(ei.value) == [("v_r_mps",)]
    with pytest.raises(ValidationError) as ei:
        GainsCommand(values={"c1": float(bad.replace("Infinity", "inf"))})
    assert _loc(ei.value) == [("values", "c1")]
    with pytest.raises(ValidationError) as ei:
        Path(poses=[[0.0, 0.0], [1.0, float("nan")]])
    assert _loc(ei.value) == [("poses", 1, "y")]


def test_wrong_types_ranges_unknown_fields_and_versions():
    with pytest.raises(ValidationError) as ei:
        Telemetry.from_bytes(b'{"t_robot_s": "soon"}')
    assert _loc(ei.value) == [("t_robot_s",)]
    with pytest.raises(ValidationError) as ei:
        Telemetry(t_robot_s=1.0, distance_to_goal_m=-0.1)
    assert _loc(ei.value) == [("distance_to_goal_m",)]
    with pytest.raises(ValidationError) as ei:
        Telemetry(t_robot_s=1.0, nav_state="dancing")
    assert _loc(ei.value) == [("nav_state",)]
    with pytest.raises(ValidationError) as ei:
        Telemetry(t_robot_s=1.0, vx=3)
    assert _loc(ei.value) == [("vx",)]
    with pytest.raises(ValidationError) as ei:
        Telemetry(t_robot_s=1.0, schema_version=2)
    assert _loc(ei.value) == [("schema_version",)]
    with pytest.raises(ValidationError):
        Telemetry(t_robot_s=1.0, robot_id="a/b")


@pytest.mark.parametrize("name", list(examples()))
def test_examples_round_trip(name):
    msg = examples()[name]
    again = type(msg).from_bytes(msg.to_bytes())
    assert again == msg
    # the topic table decodes the same payload to the same model
    if type(msg).TOPIC:
        assert decode(type(msg).TOPIC, msg.to_bytes()) == msg


def test_topic_models_cover_every_topic():
    assert set(TOPIC_MODELS) == set(keys.ALL_TOPICS)


def test_aliases():
    assert expand_telemetry_aliases({"t": 1.0, "v": 0.2, "vr": 0.3, "dist": 4.0}) == {
        "t_robot_s": 1.0, "v_mps": 0.2, "v_r_mps": 0.3, "distance_to_goal_m": 4.0}
    with pytest.raises(ValueError, match="given twice"):
        expand_telemetry_aliases({"v": 1.0, "v_mps": 1.0})


def test_pose_and_path_shapes():
    p = Path.from_array(np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.5]]), times_s=[0.0, 0.5], kind="local")
    assert p.poses[1] == Pose2D(x=1.0, y=2.0, theta=0.5)
    with pytest.raises(ValidationError, match="times_s has 1 entries"):
        Path(poses=[[0, 0], [1, 1]], times_s=[0.0])
    with pytest.raises(ValidationError, match="must not decrease"):
        Path(poses=[[0, 0], [1, 1]], times_s=[1.0, 0.5])


def test_occupancy_grid_row_order_and_compression():
    # 2 rows x 3 columns; row 0 is the lowest y, as in ROS map_server
    cells = np.array([[0, 100, -1], [50, 0, 0]], dtype=np.int8)
    plain = OccupancyGrid.from_cells(cells, 0.1, [1.0, 2.0, 0.0], compress=False)
    assert plain.data == [0, 100, -1, 50, 0, 0]
    comp = OccupancyGrid.from_cells(cells, 0.1, [1.0, 2.0, 0.0])
    assert comp.data is None and comp.data_zlib_b64
    np.testing.assert_array_equal(comp.cells(), cells)
    np.testing.assert_array_equal(OccupancyGrid.from_bytes(comp.to_bytes()).cells(), cells)
    np.testing.assert_array_equal(plain.compressed().cells(), cells)
    # the costmap radii (for the page's inflation shading) survive compression and the wire
    radii = OccupancyGrid.from_cells(cells, 0.1, [1.0, 2.0], compress=False, robot_radius_m=0.22,
                                     inflation_radius_m=0.55)
    back = OccupancyGrid.from_bytes(radii.compressed().to_bytes())
    assert (back.robot_radius_m, back.inflation_radius_m) == (0.22, 0.55)
    with pytest.raises(ValidationError, match="inflation_radius_m"):
        OccupancyGrid.from_cells(cells, 0.1, [0, 0], inflation_radius_m=-1.0)
    # a real-sized map compresses a lot
    big = np.zeros((400, 500), dtype=np.int8)
    big[100:120, :] = 100
    b = OccupancyGrid.from_cells(big, 0.05, [0, 0, 0])
    assert len(b.to_bytes()) * 50 < big.size
    with pytest.raises(ValidationError, match="data has 5 cells"):
        OccupancyGrid(info={"resolution": 0.1, "width": 3, "height": 2, "origin": [0, 0]}, data=[0] * 5)
    with pytest.raises(ValidationError, match="-1 \\(unknown\\) or 0..100"):
        OccupancyGrid(info={"resolution": 0.1, "width": 1, "height": 1, "origin": [0, 0]}, data=[101])
    with pytest.raises(ValidationError, match="exactly one"):
        OccupancyGrid(info={"resolution": 0.1, "width": 1, "height": 1, "origin": [0, 0]})
    with pytest.raises(ValidationError, match="not valid"):
        OccupancyGrid(info={"resolution": 0.1, "width": 1, "height": 1, "origin": [0, 0]}, data_zlib_b64="!!")


def test_laser_scan_consistency():
    ok = dict(angle_min=-1.0, angle_max=1.0, angle_increment=0.5, range_min=0.1, range_max=10.0)
    s = LaserScan(ranges=[1.0, None, 2.0, 3.0, 4.0], **ok)
    assert s.ranges[1] is None
    with pytest.raises(ValidationError, match="ranges has 9 rays"):
        LaserScan(ranges=[1.0] * 9, **ok)
    with pytest.raises(ValidationError, match="intensities"):
        LaserScan(ranges=[1.0] * 5, intensities=[1.0], **ok)
    with pytest.raises(ValidationError) as ei:
        LaserScan(ranges=[1.0, -2.0, 1.0, 1.0, 1.0], **ok)
    assert _loc(ei.value)[0][:2] == ("ranges", 1)


def test_status_accepts_simulator_goal_tuple():
    st = Status(nav_state="following", goal=[1.0, 2.0, None])
    assert st.goal.x_m == 1.0 and st.goal.theta_rad is None
    with pytest.raises(ValidationError, match="NaN and infinity"):
        Status(nav_state="idle", events=[{"t_s": 0.0, "kind": "x", "detail": {"a": [1.0, float("nan")]}}])


def test_status_obstacles_validated_and_bounded():
    from protocol.messages import MAX_OBSTACLES

    box = {"id": "sudden_box", "shape": "box", "x_m": 1.0, "y_m": 2.0, "width_m": 0.4, "height_m": 0.3,
           "yaw_rad": 0.5}
    st = Status(nav_state="idle", obstacles=[box, {"id": "c", "shape": "circle", "x_m": 0, "y_m": 0,
                                                   "radius_m": 0.2}])
    assert [o.id for o in st.obstacles] == ["sudden_box", "c"] and st.obstacles[0].width_m == 0.4
    assert Status.from_bytes(st.to_bytes()) == st
    assert Status(nav_state="idle").obstacles is None  # older robots send none
    with pytest.raises(ValidationError, match="needs radius_m"):
        Status(nav_state="idle", obstacles=[{"id": "c", "shape": "circle", "x_m": 0, "y_m": 0}])
    with pytest.raises(ValidationError, match="needs width_m and height_m"):
        Status(nav_state="idle", obstacles=[{"id": "b", "shape": "box", "x_m": 0, "y_m": 0, "width_m": 1}])
    with pytest.raises(ValidationError, match="greater than 0"):
        Status(nav_state="idle", obstacles=[{**box, "width_m": -1}])
    with pytest.raises(ValidationError, match="Extra inputs"):
        Status(nav_state="idle", obstacles=[{**box, "colour": "red"}])
    with pytest.raises(ValidationError, match="String should match pattern"):
        Status(nav_state="idle", obstacles=[{**box, "id": "a b"}])
    with pytest.raises(ValidationError, match=f"at most {MAX_OBSTACLES} items"):
        Status(nav_state="idle", obstacles=[box] * (MAX_OBSTACLES + 1))
    with pytest.raises(ValidationError):
        Status.model_validate_json('{"nav_state": "idle", "obstacles": [{"id": "b", "shape": "box", '
                                   '"x_m": NaN, "y_m": 0, "width_m": 1, "height_m": 1}]}')


def test_commands():
    assert GoalCommand(x_m=1, y_m=2).theta_rad is None
    with pytest.raises(ValidationError, match="needs radius_m"):
        ObstacleCommand(action="add", shape="circle", x_m=1, y_m=1)
    with pytest.raises(ValidationError, match="needs obstacle_id"):
        ObstacleCommand(action="remove")
    with pytest.raises(ValidationError, match="needs width_m, height_m"):
        ObstacleCommand(action="add", shape="box", x_m=1, y_m=1)
    box = ObstacleCommand(action="add", shape="box", x_m=1, y_m=2, width_m=0.5, height_m=0.2)
    assert box.spec() == {"shape": "box", "x_m": 1.0, "y_m": 2.0, "width_m": 0.5, "height_m": 0.2,
                          "yaw_rad": 0.0}
    with pytest.raises(ValidationError, match="needs a reason"):
        CommandReply(accepted=False)
    assert CommandReply.refuse("no").reason == "no"
    with pytest.raises(ValidationError):
        GainsCommand(values={})
    assert Gains(controller_id="abhsmc", values={"k1": 1.0}).values == {"k1": 1.0}


def test_keys():
    assert keys.telemetry("robot1") == "robots/robot1/telemetry"
    assert keys.cmd_goal("r-2") == "robots/r-2/cmd/goal"
    assert keys.plan_local("r") == "robots/r/plan/local"
    assert keys.ALL_TELEMETRY == "robots/*/telemetry"
    assert keys.parse("robots/robot_7/plan/global") == ("robot_7", "plan/global")
    # "robot1\n": a pattern ending in $ also matches before a final newline unless the whole text is matched
    for bad in ["", "a/b", "*", "a*", "$x", "-lead", "x" * 65, "a b", "é", "robot1\n", "robot1\n\n"]:
        with pytest.raises(keys.InvalidRobotId):
            keys.telemetry(bad)
        assert not keys.is_valid_robot_id(bad)
    with pytest.raises(ValueError, match="unknown topic"):
        keys.parse("robots/r1/nope")
    with pytest.raises(ValueError, match="not of the form"):
        keys.parse("other/r1/telemetry")


def test_zenoh_config_validation():
    d = make_config_dict()
    assert d["mode"] == "peer" and d["scouting/multicast/enabled"] is False
    assert d["listen/endpoints"] == ["tcp/127.0.0.1:0"]
    assert parse_endpoints("tcp/127.0.0.1:1, tcp/127.0.0.1:2") == ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"]
    with pytest.raises(ValueError, match="client mode needs"):
        make_config_dict("client")
    with pytest.raises(ValueError, match="not supported"):
        make_config_dict("router")
    with pytest.raises(ValueError, match="invalid zenoh endpoint"):
        make_config_dict(connect=["127.0.0.1:7447"])
    cfg = json.loads(make_config("client", connect=["tcp/127.0.0.1:7447"]).get_json("mode"))
    assert cfg == "client"


def test_real_zenoh_peers_put_and_query():
    """Two real peer sessions on an explicit loopback endpoint: telemetry put, command query/reply."""
    import zenoh

    ep = f"tcp/127.0.0.1:{free_port()}"
    service = zenoh.open(make_config("peer", listen=[ep]))
    robot = zenoh.open(make_config("peer", connect=[ep]))
    try:
        got: list[Telemetry] = []
        done = threading.Event()

        def on_sample(sample):
            rid, topic = keys.parse(str(sample.key_expr))
            got.append(decode(topic, sample.payload.to_bytes()).model_copy(update={"robot_id": rid}))
            done.set()

        def on_goal(query):
            try:
                cmd = GoalCommand.from_bytes(query.payload.to_bytes())
            except ValidationError as exc:
                query.reply(query.key_expr, CommandReply.refuse(str(exc)).to_bytes())
                return
            if cmd.x_m > 5:
                query.reply(query.key_expr, CommandReply.refuse(f"goal x={cmd.x_m} outside the map").to_bytes())
            else:
                query.reply(query.key_expr, CommandReply.ok().to_bytes())

        sub = service.declare_subscriber(keys.ALL_TELEMETRY, on_sample)
        qbl = robot.declare_queryable(keys.cmd_goal("r1"), on_goal)
        deadline = time.time() + 5
        while not done.is_set() and time.time() < deadline:
            robot.put(keys.telemetry("r1"), Telemetry(t_robot_s=1.5, v_mps=0.25).to_bytes())
            done.wait(0.1)
        assert got and got[0].robot_id == "r1" and got[0].v_mps == 0.25

        def ask(payload: bytes) -> CommandReply:
            replies = list(service.get(keys.cmd_goal("r1"), payload=payload, timeout=5.0))
            assert len(replies) == 1 and replies[0].ok is not None
            return CommandReply.from_bytes(replies[0].ok.payload.to_bytes())

        assert ask(GoalCommand(x_m=1, y_m=1).to_bytes()).accepted
        r = ask(GoalCommand(x_m=9, y_m=1).to_bytes())
        assert not r.accepted and "outside" in r.reason
        r = ask(b'{"x_m": 1}')
        assert not r.accepted and "y_m" in r.reason
        sub.undeclare()
        qbl.undeclare()
    finally:
        robot.close()
        service.close()


def test_the_contract_imports_neither_side(repo_root):
    """protocol/ is imported by the robot (sim) and by the service (backend) and imports neither."""
    import subprocess
    import sys

    code = ("import sys, protocol, protocol.keys, protocol.messages, protocol.examples, zenohsec.config; "
            "zenohsec.config.make_config('peer'); "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('backend', 'sim', 'controller', 'planner', 'abhsmc')); "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=repo_root, timeout=60)


def test_websocket_messages_have_the_shapes_the_page_reads():
    """protocol.live serialises to the JSON the dashboard has always read (known texts)."""
    import json

    from protocol.live import (
        Dropped,
        EventRecord,
        EventUpdate,
        GainsUpdate,
        PlanUpdate,
        Pong,
        Subscribed,
        dumps,
        telemetry_text,
    )
    from protocol.messages import Gains, GainSpec, Path, Pose2D

    assert telemetry_text("r1", "http", {"robot_id": "r1", "t_robot_s": 1.5, "v_mps": 0.25}) == (
        '{"type":"telemetry","robot_id":"r1","source":"http","sample":{"robot_id":"r1","t_robot_s":1.5,"v_mps":0.25}}')
    assert dumps(PlanUpdate(robot_id="r1", kind="global", path=Path(poses=[Pose2D(x=1, y=2)]))) == (
        '{"type":"plan","robot_id":"r1","kind":"global","path":{"schema_version":1,"frame_id":"map",'
        '"poses":[{"x":1.0,"y":2.0,"theta":0.0}]}}')
    spec = GainSpec(name="c1", type="number", default=50.0, minimum=0.0, exclusive_minimum=True)
    gains = json.loads(dumps(GainsUpdate(robot_id="r1", gains=Gains(controller_id="abhsmc", values={"c1": 40.0},
                                                                       specs={"c1": spec}))))
    assert gains == {"type": "gains", "robot_id": "r1",
                     "gains": {"schema_version": 1, "controller_id": "abhsmc", "values": {"c1": 40.0}}}
    event = EventRecord(t_wall_s=2.0, t_robot_s=None, kind="command", detail={"accepted": True}, source="service")
    assert json.loads(dumps(EventUpdate(robot_id="r1", event=event))) == {
        "type": "event", "robot_id": "r1",
        "event": {"t_wall_s": 2.0, "t_robot_s": None, "kind": "command", "detail": {"accepted": True},
                  "source": "service"}}
    assert dumps(Subscribed(robots=["r1"]), exclude_none=True) == '{"type":"subscribed","robots":["r1"]}'
    assert dumps(Pong(server_time_s=3.0, id=7)) == '{"type":"pong","server_time_s":3.0,"id":7}'
    assert dumps(Dropped(telemetry_dropped=4)) == '{"type":"dropped","telemetry_dropped":4}'
    assert telemetry_text("r1", "zenoh", {"t_robot_s": float("nan")}).endswith('"sample":{"t_robot_s":null}}')


def test_run_id_optional_validated_and_generated():
    import re

    from protocol.messages import new_run_id

    assert Telemetry(t_robot_s=0.0).run_id is None  # older firmware
    assert Telemetry(t_robot_s=0.0, run_id="20261216T193542Z-3fa9c1").run_id == "20261216T193542Z-3fa9c1"
    for bad in ("", "a b", "x" * 65, "run/1"):
        with pytest.raises(ValidationError):
            Telemetry(t_robot_s=0.0, run_id=bad)
    rid = new_run_id(1765540000.0)
    assert re.fullmatch(r"20251212T114640Z-[0-9a-f]{6}", rid), rid
    assert new_run_id(1765540000.0) != rid  # the random suffix tells two starts in one second apart
    assert Telemetry(t_robot_s=0.0, run_id=rid).run_id == rid


def test_estimated_and_true_pose_round_trip_and_stay_optional():
    """A simulated robot that estimates its pose sends the estimate in x_m/y_m/theta_rad and the truth
    beside it; a sample without the truth (older robots, ESP32 firmware) still validates."""
    old = b'{"t_robot_s": 2.0, "x_m": 1.0, "y_m": 2.0, "theta_rad": 0.5}'
    t = Telemetry.from_bytes(old)
    assert (t.x_true_m, t.y_true_m, t.theta_true_rad) == (None, None, None)
    assert b"true" not in t.to_bytes()  # None fields stay off the wire
    s = Telemetry(t_robot_s=2.0, x_m=1.0, y_m=2.0, theta_rad=0.5, x_true_m=1.03, y_true_m=1.96,
                  theta_true_rad=0.52)
    back = Telemetry.from_bytes(s.to_bytes())
    assert back == s and (back.x_true_m, back.y_true_m, back.theta_true_rad) == (1.03, 1.96, 0.52)
    assert json.loads(s.to_bytes())["x_true_m"] == 1.03
    with pytest.raises(ValidationError) as ei:
        Telemetry.from_bytes(b'{"t_robot_s": 2.0, "y_true_m": Infinity}')
    assert _loc(ei.value) == [("y_true_m",)]
    with pytest.raises(ValidationError) as ei:
        Telemetry.from_bytes(b'{"t_robot_s": 2.0, "theta_true_rad": "north"}')
    assert _loc(ei.value) == [("theta_true_rad",)]


def test_map_revision_round_trips_in_the_grid_and_the_status():
    cells = np.array([[-1, -1, 0], [0, 100, -1]], dtype=np.int8)
    g = OccupancyGrid.from_cells(cells, 0.05, Pose2D(x=-1.0, y=2.0), robot_id="r1", stamp_s=12.5, revision=7)
    back = OccupancyGrid.from_bytes(g.to_bytes())
    assert back.revision == 7 and back.stamp_s == 12.5 and np.array_equal(back.cells(), cells)
    plain = OccupancyGrid.from_cells(cells, 0.05, Pose2D(x=-1.0, y=2.0), compress=False, revision=3)
    assert plain.compressed().revision == 3  # the service's compressed copy keeps the revision
    assert OccupancyGrid.from_cells(cells, 0.05, (0.0, 0.0)).revision is None  # a static map has none
    st = Status.from_bytes(Status(nav_state="following", map_revision=7).to_bytes())
    assert st.map_revision == 7
    assert Status.from_bytes(b'{"nav_state": "idle"}').map_revision is None  # older robots
    for bad in (-1, 2**63, 1.5, "seven"):
        with pytest.raises(ValidationError) as ei:
            Status.model_validate_json(json.dumps({"nav_state": "idle", "map_revision": bad}))
        assert _loc(ei.value) == [("map_revision",)]
        with pytest.raises(ValidationError) as ei:
            OccupancyGrid.model_validate_json(json.dumps({**json.loads(g.to_bytes()), "revision": bad}))
        assert _loc(ei.value) == [("revision",)]


def test_a_robot_id_ending_in_a_newline_is_refused_by_the_service_too():
    from backend.core.samples import SampleValidationError, validate_robot_id

    validate_robot_id("robot1")
    with pytest.raises(SampleValidationError, match="must match"):
        validate_robot_id("robot1\n")
