"""The Foxglove WebSocket server of the service, seen by a plain websocket client speaking the protocol.

A real service (uvicorn on a free port, SQLite file, zenoh peer on a free loopback endpoint) receives a
robot's status, telemetry, plans, scan and map over zenoh; a ``websockets`` client connects with the
``foxglove.sdk.v1`` subprotocol, reads the advertised channels, subscribes to all of them and
decodes the binary ``messageData`` frames (opcode 0x01, subscription id u32 LE, timestamp u64 LE,
payload). Every value is checked against what the robot sent. The example layout is checked against
what the server advertises.
"""

from __future__ import annotations

import asyncio
import base64
import json
import math
import struct
from pathlib import Path

import httpx
import pytest
from support import AppServer, free_port, wait_for, wait_for_async

from backend.adapters.foxglove.live import ROBOT_CHANNELS, TF_TOPIC, robot_topic
from protocol import keys
from protocol.messages import Event, LaserScan, OccupancyGrid, Pose2D, Status, Telemetry
from protocol.messages import Path as PathMsg

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / "examples" / "foxglove" / "abhsmc-layout.json"
ROBOT = "robot1"  # the layout's robot (the demo's first robot)
INGEST = "ingest-fox"


class Service:
    """The whole service under uvicorn on free loopback ports (HTTP, zenoh, Foxglove)."""

    def __init__(self, tmp: Path, **overrides):
        from backend.app import create_app
        from backend.core.settings import Settings

        self.zenoh_endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.foxglove_port = free_port()
        values = dict(data_dir=tmp, ingest_token=INGEST, control_token="control-fox",
                      zenoh_listen=[self.zenoh_endpoint], retention_days=0, foxglove_port=self.foxglove_port)
        values.update(overrides)
        self.app = create_app(Settings(**values))
        self.server = AppServer(self.app).start()
        self.port = self.server.port
        self.http = httpx.Client(base_url=self.server.url, timeout=10.0)

    @property
    def foxglove(self):
        return self.app.state.foxglove

    def stop(self) -> None:
        self.http.close()
        self.server.stop()


class Robot:
    """A zenoh peer publishing like a robot process."""

    def __init__(self, endpoint: str, robot_id: str = ROBOT):
        import zenoh

        from zenohsec.config import make_config

        self.robot_id = robot_id
        self.session = zenoh.open(make_config("peer", connect=[endpoint]))

    def put(self, topic: str, msg) -> None:
        self.session.put(keys.key(self.robot_id, topic), msg.to_bytes())

    def close(self) -> None:
        self.session.close()


def telemetry_sample(i: int) -> Telemetry:
    th = 0.3 + 0.01 * i
    return Telemetry(seq=i, t_robot_s=0.02 * i, t_wall_s=1.8e9 + 0.02 * i, x_m=0.1 * i, y_m=-0.2, theta_rad=th,
                     v_mps=0.25, omega_radps=0.05, v_r_mps=0.26, omega_r_radps=0.04, e_x_m=0.001 * i,
                     e_y_m=-0.002, e_theta_rad=0.003, e_v_mps=-0.01, e_omega_radps=0.01, nav_state="following",
                     controller_id="abhsmc")


GRID = OccupancyGrid.from_cells([[0, 0, 100], [-1, 0, 100]], 0.5, Pose2D(x=-1.0, y=-0.5, theta=0.0))
GLOBAL = PathMsg(kind="global", poses=[Pose2D(x=0, y=0), Pose2D(x=1, y=0.5, theta=0.4), Pose2D(x=2, y=1, theta=0.8)])
LOCAL = PathMsg(kind="local", poses=[Pose2D(x=0, y=0), Pose2D(x=0.3, y=0.1, theta=0.2)], times_s=[0.0, 0.5])
SCAN = LaserScan(angle_min=-0.5, angle_max=0.5, angle_increment=0.5, range_min=0.1, range_max=8.0,
                 ranges=[1.0, None, 2.5], pose=Pose2D(x=0.5, y=0.25, theta=0.1))


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    s = Service(tmp_path_factory.mktemp("fox"))
    yield s
    s.stop()


@pytest.fixture(scope="module")
def robot(service):
    r = Robot(service.zenoh_endpoint)

    def seen():
        r.put("status", Status(nav_state="idle", kind="sim", heartbeat=True))
        return service.app.state.registry.known(ROBOT) and ROBOT in service.foxglove._robots

    wait_for(seen, 15, "the service and its Foxglove server to know the robot", interval_s=0.1)
    for topic, m in (("map", GRID), ("plan/global", GLOBAL), ("plan/local", LOCAL)):
        r.put(topic, m)
    wait_for(lambda: service.app.state.latest.get(ROBOT, "plan/local") is not None, 10, "the plans to be stored")
    yield r
    r.close()


async def _connect_and_collect(svc: Service, subprotocol: str, until, send_more, timeout_s: float = 20.0,
                               robot: str = ROBOT):
    """Connect to the Foxglove server of ``svc``, collect advertisements, subscribe to every channel, call
    ``send_more()`` once the server holds every subscription and collect messageData frames until
    ``until(messages)``; returns (serverInfo, channels by id, frames)."""
    import websockets

    async with websockets.connect(f"ws://127.0.0.1:{svc.foxglove_port}", subprotocols=[subprotocol],
                                  max_size=64 * 1024 * 1024) as ws:
        assert ws.subprotocol == subprotocol
        info = json.loads(await asyncio.wait_for(ws.recv(), 10))
        channels: dict[int, dict] = {}
        want = {robot_topic(robot, s) for s in ROBOT_CHANNELS} | {TF_TOPIC}
        while not want <= {c["topic"] for c in channels.values()}:
            m = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if m.get("op") == "advertise":
                channels.update({c["id"]: c for c in m["channels"]})
        subs = {100 + i: cid for i, cid in enumerate(sorted(channels))}
        await ws.send(json.dumps({"op": "subscribe",
                                  "subscriptions": [{"id": sid, "channelId": cid} for sid, cid in subs.items()]}))
        topics = [channels[cid]["topic"] for cid in subs.values()]

        def subscribed() -> bool:
            chs = svc.foxglove._channels
            return all(chs.get(t) is not None and chs[t].has_sinks() for t in topics)

        await wait_for_async(subscribed, 10, "the Foxglove server to hold every subscription")
        send_more()
        frames: dict[str, list[tuple[int, bytes]]] = {}
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not until(frames):
            left = deadline - loop.time()
            assert left > 0, f"timed out; got messages on {sorted(frames)}"
            m = await asyncio.wait_for(ws.recv(), left)
            if isinstance(m, str):
                continue
            assert m[0] == 0x01, f"unexpected binary opcode {m[0]}"
            sid, ts = struct.unpack_from("<IQ", m, 1)
            topic = channels[subs[sid]]["topic"]
            frames.setdefault(topic, []).append((ts, bytes(m[13:])))
        return info, channels, frames


def _yaw(q: dict) -> float:
    return math.atan2(2.0 * (q["w"] * q["z"] + q["x"] * q["y"]), 1.0 - 2.0 * (q["y"] ** 2 + q["z"] ** 2))


#: the subprotocol the SDK's server speaks (the current Foxglove app offers it)
SUBPROTOCOL = "foxglove.sdk.v1"


def test_every_channel_streams_decodable_messages(service, robot):
    samples = [telemetry_sample(i) for i in range(5)]
    want = {robot_topic(ROBOT, s) for s in ROBOT_CHANNELS} | {TF_TOPIC}

    def send_more():
        for s in samples:
            robot.put("telemetry", s)
        robot.put("scan", SCAN)
        robot.put("status", Status(nav_state="following", kind="sim",
                                   events=[Event(t_s=1.5, kind="goal", detail={"x_m": 2.0, "y_m": 1.0})]))

    last_x = samples[-1].x_m

    def has(frames, topic, pred):
        return any(pred(json.loads(p)) for _, p in frames.get(topic, []))

    def until(frames):  # every channel, and the last sample's pose and transform, and the goal event
        return (want <= set(frames) and len(frames[robot_topic(ROBOT, "telemetry")]) >= len(samples)
                and has(frames, robot_topic(ROBOT, "pose"), lambda d: d["pose"]["position"]["x"] == last_x)
                and has(frames, TF_TOPIC, lambda d: d["translation"]["x"] == last_x)
                and has(frames, robot_topic(ROBOT, "events"), lambda d: d["message"].startswith("goal")))

    info, channels, frames = asyncio.run(_connect_and_collect(service, SUBPROTOCOL, until, send_more))
    assert info["op"] == "serverInfo"
    # nothing a client could send to the robot: no publish, services or parameters
    assert not set(info["capabilities"]) & {"clientPublish", "services", "parameters", "parametersSubscribe"}
    by_topic = {c["topic"]: c for c in channels.values()}
    for topic in want:
        c = by_topic[topic]
        assert c["encoding"] == "json" and c["schemaEncoding"] == "jsonschema", c
        assert json.loads(c["schema"])["title"] == c["schemaName"]
    assert by_topic[robot_topic(ROBOT, "pose")]["schemaName"] == "foxglove.PoseInFrame"
    assert by_topic[robot_topic(ROBOT, "map")]["schemaName"] == "foxglove.Grid"
    assert by_topic[robot_topic(ROBOT, "scan")]["schemaName"] == "foxglove.LaserScan"
    assert by_topic[robot_topic(ROBOT, "plan/global")]["schemaName"] == "foxglove.PosesInFrame"
    assert by_topic[robot_topic(ROBOT, "events")]["schemaName"] == "foxglove.Log"
    assert by_topic[TF_TOPIC]["schemaName"] == "foxglove.FrameTransform"

    decoded = {t: [(ts, json.loads(p)) for ts, p in lst] for t, lst in frames.items()}
    # telemetry: the samples as sent, stamped with their wall time
    tel = [(ts, d) for ts, d in decoded[robot_topic(ROBOT, "telemetry")] if d.get("seq") is not None]
    got = {d["seq"]: (ts, d) for ts, d in tel}
    for s in samples:
        ts, d = got[s.seq]
        assert ts == round(s.t_wall_s * 1e9)
        for k, v in s.model_dump(exclude_none=True, exclude={"schema_version"}).items():
            assert d[k] == v, k
    # pose and transform of the last sample
    last = samples[-1]
    poses = [d for _, d in decoded[robot_topic(ROBOT, "pose")]]
    p = next(d for d in poses if d["pose"]["position"]["x"] == last.x_m)
    assert p["frame_id"] == "map" and p["pose"]["position"]["y"] == last.y_m
    assert _yaw(p["pose"]["orientation"]) == pytest.approx(last.theta_rad, abs=1e-12)
    tfs = [d for _, d in decoded[TF_TOPIC] if d["translation"]["x"] == last.x_m]
    assert tfs and tfs[0]["parent_frame_id"] == "map" and tfs[0]["child_frame_id"] == f"{ROBOT}/base_link"
    assert _yaw(tfs[0]["rotation"]) == pytest.approx(last.theta_rad, abs=1e-12)
    # map: the cells, row by row from the origin, as INT8
    g = decoded[robot_topic(ROBOT, "map")][-1][1]
    assert g["column_count"] == 3 and g["row_stride"] == 3 and g["cell_stride"] == 1
    assert g["cell_size"] == {"x": 0.5, "y": 0.5} and g["pose"]["position"]["x"] == -1.0
    assert g["fields"] == [{"name": "occupancy", "offset": 0, "type": 2}]
    assert list(struct.unpack("6b", base64.b64decode(g["data"]))) == [0, 0, 100, -1, 0, 100]
    # plans: every pose, with its heading
    for topic, plan in (("plan/global", GLOBAL), ("plan/local", LOCAL)):
        d = decoded[robot_topic(ROBOT, topic)][-1][1]
        assert [(q["position"]["x"], q["position"]["y"]) for q in d["poses"]] == [(q.x, q.y) for q in plan.poses]
        assert [_yaw(q["orientation"]) for q in d["poses"]] == pytest.approx([q.theta for q in plan.poses])
    # scan: at the sensor pose; a ray without a return lies beyond range_max
    sc = decoded[robot_topic(ROBOT, "scan")][-1][1]
    assert sc["frame_id"] == "map" and sc["pose"]["position"]["x"] == 0.5
    assert _yaw(sc["pose"]["orientation"]) == pytest.approx(0.1)
    assert sc["start_angle"] == -0.5 and sc["end_angle"] == 0.5
    assert sc["ranges"][0] == 1.0 and sc["ranges"][2] == 2.5 and sc["ranges"][1] > SCAN.range_max
    # the event as a Log line
    logs = [d for _, d in decoded[robot_topic(ROBOT, "events")] if d["message"].startswith("goal")]
    assert logs and logs[0]["level"] == 2 and logs[0]["name"] == f"{ROBOT}/robot"
    assert json.loads(logs[0]["message"].split(": ", 1)[1]) == {"x_m": 2.0, "y_m": 1.0}


def test_telemetry_schema_lists_every_numeric_field(service, robot):
    from interop.foxglove_json import telemetry_schema
    from protocol.messages import TELEMETRY_NUMERIC_FIELDS

    schema = telemetry_schema()
    for f in TELEMETRY_NUMERIC_FIELDS:
        assert schema["properties"][f]["type"] in ("number", "integer"), f
    assert schema["properties"]["e_omega_radps"]["description"] == "omega - omega_r [rad/s]; within [-2000, 2000]"
    assert "schema_version" not in schema["properties"]
    assert schema["properties"]["nav_state"]["enum"][0] == "idle"


def _layout_references(layout: dict) -> tuple[set[str], list[tuple[str, str]]]:
    """Topics and (topic, field path) pairs a layout names."""
    topics: set[str] = set()
    paths: list[tuple[str, str]] = []
    for panel_id, cfg in layout["configById"].items():
        kind = panel_id.split("!")[0]
        if kind == "3D":
            topics.update(cfg["topics"])
            if cfg.get("followTf"):
                topics.add(f"frame:{cfg['followTf']}")
        elif kind == "Plot":
            for series in cfg["paths"]:
                topic, _, field = series["value"].partition(".")
                paths.append((topic, field))
        elif kind == "RosOut":
            topics.add(cfg["topicToRender"])
        else:
            raise AssertionError(f"the test does not know panel {panel_id}")
    return topics, paths


def test_layout_names_only_advertised_topics_and_fields(service, robot):
    layout = json.loads(LAYOUT.read_text())
    ids = set(layout["configById"])

    def leaves(node):
        return {node} if isinstance(node, str) else leaves(node["first"]) | leaves(node["second"])

    assert leaves(layout["layout"]) == ids  # every configured panel is placed, and only those
    topics, paths = _layout_references(layout)
    _, channels, _ = asyncio.run(_connect_and_collect(service, SUBPROTOCOL, lambda f: True,
                                          lambda: None))
    by_topic = {c["topic"]: c for c in channels.values()}
    assert "frame:map" in topics  # the 3D panel follows the map frame, the frame every channel is in
    for t in topics - {"frame:map"}:
        assert t in by_topic, f"layout names {t}, which the server does not advertise"
    schema = json.loads(by_topic[robot_topic(ROBOT, "telemetry")]["schema"])
    plotted = set()
    for topic, field in paths:
        assert topic in by_topic, topic
        assert field in json.loads(by_topic[topic]["schema"])["properties"], f"{topic}.{field}"
        assert schema["properties"][field]["type"] == "number"
        plotted.add(field)
    # the paper's error plots: e_x, e_y, e_theta; v vs v_r; omega vs omega_r
    assert plotted == {"e_x_m", "e_y_m", "e_theta_rad", "v_mps", "v_r_mps", "omega_radps", "omega_r_radps"}
    grid = json.loads(by_topic[robot_topic(ROBOT, "map")]["schema"])
    assert layout["configById"]["3D!abhsmc"]["topics"][robot_topic(ROBOT, "map")]["colorField"] == "occupancy"
    assert "fields" in grid["properties"]


def test_late_client_gets_the_map_and_plans_at_once(service, robot):
    """Nothing new is sent: the map and plans arrive because they are resent on subscription."""
    latched = {robot_topic(ROBOT, t) for t in ("map", "plan/global", "plan/local")}
    _, _, frames = asyncio.run(_connect_and_collect(service, SUBPROTOCOL,
                                        lambda f: latched <= set(f), lambda: None, timeout_s=10))
    g = json.loads(frames[robot_topic(ROBOT, "map")][-1][1])
    assert list(struct.unpack("6b", base64.b64decode(g["data"]))) == [0, 0, 100, -1, 0, 100]


def test_info_route_gives_the_url(service):
    r = service.http.get("/api/foxglove")
    assert r.status_code == 200
    body = r.json()
    assert body["running"] is True and body["url"] == f"ws://127.0.0.1:{service.foxglove_port}"
    assert body["error"] is None


def test_busy_port_keeps_the_service_up_and_says_why(tmp_path, service):
    other = Service(tmp_path, foxglove_port=service.foxglove_port)
    try:
        body = other.http.get("/api/foxglove").json()
        assert body["running"] is False
        assert f"127.0.0.1:{service.foxglove_port}" in body["error"] and "ABHSMC_FOXGLOVE_PORT" in body["error"]
        assert other.http.get("/api/health").json()["status"] == "ok"
    finally:
        other.stop()


def test_viewer_token_keeps_it_off_unless_allowed(tmp_path):
    s = Service(tmp_path / "a", viewer_token="view-secret", zenoh_enabled=False)
    try:
        body = s.http.get("/api/foxglove", headers={"Authorization": "Bearer view-secret"}).json()
        assert body["running"] is False and "ABHSMC_FOXGLOVE_ALLOW_UNAUTHENTICATED" in body["error"]
        assert s.http.get("/api/foxglove").status_code == 401
    finally:
        s.stop()
    s = Service(tmp_path / "b", viewer_token="view-secret", zenoh_enabled=False,
                foxglove_allow_unauthenticated=True)
    try:
        body = s.http.get("/api/foxglove", headers={"Authorization": "Bearer view-secret"}).json()
        assert body["running"] is True
    finally:
        s.stop()


def test_non_loopback_host_needs_the_explicit_setting():
    from pydantic import ValidationError

    from backend.core.settings import Settings

    with pytest.raises(ValidationError, match="ABHSMC_FOXGLOVE_ALLOW_UNAUTHENTICATED"):
        Settings(foxglove_host="0.0.0.0")
    assert Settings(foxglove_host="0.0.0.0", foxglove_allow_unauthenticated=True).foxglove_host == "0.0.0.0"
    assert Settings(foxglove_host="::1").foxglove_host == "::1"
    assert Settings(foxglove_host="192.168.1.5", foxglove_enabled=False).foxglove_enabled is False


def test_a_failing_listener_never_reaches_the_producer():
    from backend.core.hub import Hub
    from backend.core.settings import Settings

    class Broken:
        def on_telemetry(self, items):
            raise RuntimeError("boom")

        def on_latest(self, robot_id, topic, message):
            raise RuntimeError("boom")

        def on_publish(self, message):
            raise RuntimeError("boom")

    class Counting:
        def __init__(self):
            self.telemetry, self.latest = [], []

        def on_telemetry(self, items):
            self.telemetry.extend(items)

        def on_latest(self, robot_id, topic, message):
            self.latest.append((robot_id, topic))

        def on_publish(self, message):
            pass

    hub = Hub(Settings(zenoh_enabled=False))
    good = Counting()
    hub.add_listener(Broken())
    hub.add_listener(good)
    hub.publish_telemetry("r1", {"t_robot_s": 1.0, "t_wall_s": 1.8e9})
    hub.publish_telemetry_many([("r1", {"t_robot_s": 2.0, "t_wall_s": 1.8e9 + 1}),
                                ("r2", {"t_robot_s": 0.5, "t_wall_s": 1.8e9 + 1})])
    hub.set_latest("r1", "plan/global", GLOBAL)
    assert [(r, d["t_robot_s"]) for r, d in good.telemetry] == [("r1", 1.0), ("r1", 2.0), ("r2", 0.5)]
    assert good.latest == [("r1", "plan/global")]
    assert len(hub.recent_telemetry("r1", 0.0)[0]) == 2
    hub.remove_listener(good)
    hub.publish_telemetry("r1", {"t_robot_s": 3.0, "t_wall_s": 1.8e9 + 2})
    assert len(good.telemetry) == 3


def test_a_stalled_worker_costs_bounded_memory_and_counts_what_it_drops():
    """With no worker draining (the server not started), the listener holds at most MAX_PENDING_SAMPLES
    samples and counts the rest as dropped, instead of queueing without end."""
    from backend.adapters.foxglove.live import MAX_PENDING_SAMPLES, FoxgloveLive
    from backend.core.hub import Hub
    from backend.core.settings import Settings

    class Listened:  # a channel a client subscribed to
        def has_sinks(self) -> bool:
            return True

    settings = Settings(zenoh_enabled=False)
    fg = FoxgloveLive(settings, Hub(settings), latest=None, registry=None)
    fg._robots.add("r1")
    fg._channels[robot_topic("r1", "telemetry")] = Listened()
    batch = [("r1", {"t_robot_s": 0.0})] * 1000
    for _ in range(MAX_PENDING_SAMPLES // 1000):
        fg.on_telemetry(batch)
    assert fg.dropped == 0 and fg._pending == MAX_PENDING_SAMPLES
    fg.on_telemetry(batch)
    fg.on_telemetry([("r1", {"t_robot_s": 0.0})])
    assert fg.dropped == 1001 and fg._pending == MAX_PENDING_SAMPLES
    assert fg._queue.qsize() == MAX_PENDING_SAMPLES // 1000


def test_samples_no_client_listens_to_stay_on_the_ingest_thread(service):
    """With no Foxglove client, a robot's samples are not handed to the worker at all (the ingest path pays
    one check per robot and batch); a robot not seen before still gets its channels, once."""
    fg = service.foxglove
    batch = [("quiet", {"t_robot_s": 0.01 * i, "x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}) for i in range(100)]
    fg.on_telemetry(batch)
    assert fg._pending == 0
    wait_for(lambda: "quiet" in fg._robots, 10, "the new robot's channels")
    assert robot_topic("quiet", "telemetry") in fg._channels
    offered = fg._queue.qsize()
    logged = fg.logged
    for _ in range(50):
        fg.on_telemetry(batch)
    assert fg._pending == 0 and fg._queue.qsize() <= offered and fg.logged == logged


def test_a_stored_robot_has_its_channels_and_stored_map_at_start(tmp_path):
    """A robot only in the database (the service restarted): its channels exist from the start and a
    subscriber gets its stored map and plan, read back from the database."""
    from backend.core.storage import SqliteStorage, WriteBatch

    st = SqliteStorage(tmp_path / "abhsmc.sqlite3")
    b = WriteBatch()
    b.touch("stored1", "sim", "zenoh", 1.8e9)
    b.latest.append(("stored1", "map", 1.8e9, GRID.to_json()))
    b.latest.append(("stored1", "plan/global", 1.8e9, GLOBAL.to_json()))
    st.write_batch(b)
    st.close()
    s = Service(tmp_path, zenoh_enabled=False)
    try:
        want = {robot_topic("stored1", t) for t in ("map", "plan/global")}
        _, _, frames = asyncio.run(_connect_and_collect(s, SUBPROTOCOL, lambda f: want <= set(f),
                                                        lambda: None, timeout_s=10, robot="stored1"))
        g = json.loads(frames[robot_topic("stored1", "map")][-1][1])
        assert list(struct.unpack("6b", base64.b64decode(g["data"]))) == [0, 0, 100, -1, 0, 100]
        p = json.loads(frames[robot_topic("stored1", "plan/global")][-1][1])
        assert [q["position"]["x"] for q in p["poses"]] == [0, 1, 2]
    finally:
        s.stop()


def test_a_client_offering_only_the_older_subprotocol_is_refused_at_the_handshake(service):
    """docs/ecosystem.md: the server accepts ``foxglove.sdk.v1`` only; ``foxglove.websocket.v1`` alone gets 400."""
    import websockets
    from websockets.exceptions import InvalidStatus

    async def attempt(subprotocols):
        async with websockets.connect(f"ws://127.0.0.1:{service.foxglove_port}", subprotocols=subprotocols,
                                      open_timeout=10) as ws:
            return ws.subprotocol

    with pytest.raises(InvalidStatus) as info:
        asyncio.run(attempt(["foxglove.websocket.v1"]))
    assert info.value.response.status_code == 400
    assert asyncio.run(attempt(["foxglove.websocket.v1", SUBPROTOCOL])) == SUBPROTOCOL  # offering both works
