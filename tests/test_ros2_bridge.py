"""The ROS 2 bridge end to end, without ROS: a zenoh session that behaves as an rmw_zenoh node does
(documented keys, CDR from rosbags, attachments, liveliness tokens) drives a robot in namespace /tb3_0;
the real service (uvicorn, SQLite file, zenoh peer) shows it and sends goals back to it."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from support import wait_for

from interop import rmw_zenoh as rz
from interop import ros2msg as rm
from protocol.messages import LaserScan, OccupancyGrid
from protocol.messages import Path as PlanPath

_spec = importlib.util.spec_from_file_location("service_support", Path(__file__).parent / "backend" / "service_support.py")
_servers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_servers)
LiveServer = _servers.LiveServer

DOMAIN = 0
NS = "/tb3_0"


#: topics the fake node publishes: name relative to its namespace, type, transient local
FAKE_TOPICS = [("odom", rm.ODOMETRY, False), ("cmd_vel", rm.TWIST, False), ("scan", rm.LASER_SCAN, False),
               ("map", rm.OCCUPANCY_GRID, False), ("plan", rm.PATH, False), ("local_plan", rm.PATH, False),
               ("tf", rm.TF_MESSAGE, False), ("tf_static", rm.TF_MESSAGE, True),
               ("navigate_to_pose/_action/status", rm.GOAL_STATUS_ARRAY, True),
               ("navigate_to_pose/_action/feedback", rm.NAV_TO_POSE_FEEDBACK, False),
               ("navigate_through_poses/_action/status", rm.GOAL_STATUS_ARRAY, True),
               ("navigate_through_poses/_action/feedback", rm.NAV_THROUGH_POSES_FEEDBACK, False)]


class FakeRmwNode:
    """A ROS 2 node as rmw_zenoh puts it on zenoh: a node token, one publisher token per topic, samples on
    ``<domain>/<topic>/<type>/<hash>`` with the 33-byte attachment, and a ``goal_pose`` subscriber.
    Transient-local topics (``tf_static``, the action status) are advanced publishers with a cache of one
    sample, as rmw_zenoh declares them."""

    def __init__(self, endpoint: str, namespace: str = NS, node: str = "fake_nav2"):
        import zenoh
        import zenoh.ext as zext

        from zenohsec.config import make_config

        self.ns = namespace
        conf = make_config("peer", connect=[endpoint])
        conf.insert_json5("timestamping/enabled", "true")  # as rmw_zenoh's session configuration has it
        self.session = zenoh.open(conf)
        self.zid = str(self.session.info.zid())
        self.tokens = [self.session.liveliness().declare_token(rz.node_token(DOMAIN, self.zid, 0, namespace, node))]
        self.pubs: dict[str, tuple] = {}
        self.gid = os.urandom(16)
        self.seq = 0
        self.goals: list[tuple[str, bytes, bytes | None]] = []
        self._lock = threading.Lock()
        goal_key = rz.topic_key(DOMAIN, rz.join_name(namespace, "goal_pose"), rm.POSE_STAMPED,
                                rm.type_hash(rm.POSE_STAMPED))
        self.goal_key = goal_key
        self.goal_sub = self.session.declare_subscriber(goal_key, self._on_goal)
        self.tokens.append(self.session.liveliness().declare_token(rz.endpoint_token(
            DOMAIN, self.zid, 0, 99, "MS", namespace, node, rz.join_name(namespace, "goal_pose"), rm.POSE_STAMPED,
            rm.type_hash(rm.POSE_STAMPED))))
        for i, (name, typ, latched) in enumerate(FAKE_TOPICS, start=1):
            topic = rz.join_name(namespace, name)
            thash = rm.type_hash(typ) if typ in rm.TYPES else f"RIHS01_{'6' * 64}"
            key = rz.topic_key(DOMAIN, topic, typ, thash)
            pub = (zext.declare_advanced_publisher(self.session, key, cache=zext.CacheConfig(max_samples=1),
                                                   publisher_detection=True)
                   if latched else self.session.declare_publisher(key))
            self.pubs[name] = (pub, typ, key)
            self.tokens.append(self.session.liveliness().declare_token(rz.endpoint_token(
                DOMAIN, self.zid, 0, i, "MP", namespace, node, topic, typ, thash,
                rz.QOS_LATCHED if latched else rz.Qos())))

    def _on_goal(self, sample) -> None:
        att = sample.attachment
        with self._lock:
            self.goals.append((str(sample.key_expr), sample.payload.to_bytes(), None if att is None else att.to_bytes()))

    def attachment(self) -> bytes:
        self.seq += 1
        return rz.encode_attachment(rz.Attachment(self.seq, time.time_ns(), self.gid))

    def publish(self, name: str, msg) -> None:
        pub, typ, _ = self.pubs[name]
        pub.put(rm.encode(msg, typ), attachment=self.attachment())

    def put_raw(self, key: str, payload: bytes, attachment: bytes | None) -> None:
        if attachment is None:
            self.session.put(key, payload)
        else:
            self.session.put(key, payload, attachment=attachment)

    def serve_cancel(self, return_code: int, goal_ids: list[bytes]) -> list:
        """Answer ``<ns>/navigate_to_pose/_action/cancel_goal`` like Nav2's action server; returns the requests."""
        service = rz.join_name(self.ns, "navigate_to_pose/_action/cancel_goal")
        key = f"{DOMAIN}/{service[1:]}/{rz.dds_type_name(rm.CANCEL_GOAL)}/RIHS01_{'5' * 64}"
        requests: list = []

        def on_query(query):
            att = query.attachment
            requests.append((query.payload.to_bytes(), None if att is None else att.to_bytes()))
            body = rm.encode(rm.cancel_goal_response(return_code, goal_ids), rm.CANCEL_GOAL_RESPONSE)
            query.reply(query.key_expr, body, attachment=self.attachment())

        self.queryable = self.session.declare_queryable(key, on_query)
        return requests

    def serve_action_service(self, action: str, service: str, ros_type: str, answer, type_hash: str) -> list:
        """Answer ``<ns>/<action>/_action/<service>`` with ``answer(request_bytes) -> reply_bytes`` on a key with
        ``type_hash`` (Jazzy's ``RIHS01_...``, Humble's ``TypeHashNotSupported``); returns the requests."""
        name = rz.join_name(self.ns, f"{action}/_action/{service}")
        key = f"{DOMAIN}/{name[1:]}/{rz.dds_type_name(ros_type)}/{type_hash}"
        requests: list = []

        def on_query(query):
            att = query.attachment
            body = query.payload.to_bytes()
            requests.append((body, None if att is None else att.to_bytes()))
            query.reply(query.key_expr, answer(body), attachment=self.attachment())

        self.queryables = getattr(self, "queryables", [])
        self.queryables.append(self.session.declare_queryable(key, on_query))
        return requests

    def close(self) -> None:
        for q in getattr(self, "queryables", []):
            q.undeclare()
        for t in self.tokens:
            t.undeclare()
        for pub, _, _ in self.pubs.values():
            pub.undeclare()
        self.session.close()


@pytest.fixture()
def served(tmp_path):
    server = LiveServer(tmp_path, ros2_enabled=True, ros2_telemetry_hz=0.0, ros2_scan_hz=0.0, ros2_plan_hz=0.0,
                        ros2_map_hz=50.0)
    node = FakeRmwNode(server.zenoh_endpoint)
    try:
        yield server, node
    finally:
        node.close()
        server.stop()


def _get(server, path, **params):
    r = server.http.get(path, params=params)
    assert r.status_code == 200, r.text
    return r.json()


def _drive(node, n=10, t0=100.0):
    """map->odom = (1, 0.5, 90 deg); the robot drives along odom x at 0.2 m/s, commanded 0.25 m/s."""
    node.publish("tf", rm.tf_message([rm.Transform2D("map", "odom", 1.0, 0.5, math.pi / 2, t0)]))
    time.sleep(0.05)
    for i in range(n):
        node.publish("cmd_vel", rm.twist(0.25, 0.1))
        node.publish("odom", rm.odometry(0.1 * i, 0.0, 0.0, 0.2, 0.05, t0 + 0.1 * i))
        time.sleep(0.01)


def test_a_ros2_robot_is_shown_stored_and_takes_goals(served):
    server, node = served
    # rmw_zenoh nodes may start before the service has matched them: repeat until the robot appears
    wait_for(lambda: (_drive(node, 2) or True) and server.http.get("/api/robots/tb3_0").status_code == 200,
             20, "the ROS 2 robot to appear")
    _drive(node, 10)
    cells = np.zeros((4, 5), dtype=np.int8)
    cells[2, 3] = 100
    cells[0, 0] = -1
    grid = OccupancyGrid.from_cells(cells, 0.05, (-1.0, -2.0, 0.0), stamp_s=100.0)
    node.publish("map", rm.occupancy_grid(grid))
    node.publish("scan", rm.laser_scan(LaserScan(angle_min=-0.5, angle_max=0.5, angle_increment=0.25,
                                                 range_min=0.1, range_max=5.0, ranges=[1.0, 2.0, None, 3.0, 4.5],
                                                 frame_id="base_scan", stamp_s=101.0)))
    node.publish("plan", rm.path(PlanPath.from_array([[1.0, 0.5, 0.0], [2.0, 1.5, 0.5], [3.0, 3.0, 1.0]],
                                                     frame_id="map", stamp_s=101.0)))
    node.publish("local_plan", rm.path(PlanPath.from_array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
                                                           frame_id="odom", stamp_s=101.0)))

    # the robot: real, over ros2
    robots = wait_for(lambda: [r for r in _get(server, "/api/robots")["robots"] if r["robot_id"] == "tb3_0"], 10)
    assert robots[0]["kind"] == "real" and robots[0]["source"] == "ros2"

    # its pose in the map frame (map->odom applied) and the velocity errors against cmd_vel
    def history():
        s = _get(server, "/api/robots/tb3_0/telemetry", last_s=600,
                 fields="x_m,y_m,theta_rad,v_mps,v_r_mps,e_v_mps,e_omega_radps")["series"]
        return s if s["x_m"]["n"] >= 10 else None

    s = wait_for(history, 10, "telemetry rows")
    # the last 10 rows are the drive after the robot appeared; the warm-up drives before may have been
    # taken before the bridge had the map->odom transform (then they are in the odom frame)
    s = {k: {"v": v["v"][-10:]} for k, v in s.items()}
    xs, ys = np.array(s["x_m"]["v"]), np.array(s["y_m"]["v"])
    # odom x = 0.1 i is, after a 90 degree turn and the (1, 0.5) shift, map (1, 0.5 + 0.1 i)
    assert np.allclose(xs, 1.0, atol=1e-9)
    assert np.isclose(ys.max(), 0.5 + 0.9) and np.isclose(ys.min(), 0.5)
    assert np.allclose(s["theta_rad"]["v"], math.pi / 2)
    assert np.allclose(s["v_r_mps"]["v"], 0.25) and np.allclose(s["e_v_mps"]["v"], 0.2 - 0.25)
    assert np.allclose(s["e_omega_radps"]["v"], 0.05 - 0.1)

    # the map, cell for cell
    m = wait_for(lambda: server.http.get("/api/robots/tb3_0/map").json()
                 if server.http.get("/api/robots/tb3_0/map").status_code == 200 else None, 10, "the map")
    assert np.array_equal(np.array(m["data"]).reshape(4, 5), cells)
    assert m["info"]["origin"]["x"] == -1.0 and m["info"]["width"] == 5

    # the scan (invalid return -> null, at the robot's map pose) and both plans (local one put in map)
    sc = wait_for(lambda: server.http.get("/api/robots/tb3_0/scan").json()
                  if server.http.get("/api/robots/tb3_0/scan").status_code == 200 else None, 10, "the scan")
    assert sc["ranges"] == [1.0, 2.0, None, 3.0, 4.5] and sc["frame_id"] == "base_scan"
    assert math.isclose(sc["pose"]["x"], 1.0) and math.isclose(sc["pose"]["y"], 1.4)
    plans = wait_for(lambda: (p := _get(server, "/api/robots/tb3_0/plans"))["global"] and p["local"] and p, 10)
    assert [(q["x"], q["y"]) for q in plans["global"]["poses"]] == [(1.0, 0.5), (2.0, 1.5), (3.0, 3.0)]
    assert plans["local"]["frame_id"] == "map"
    assert np.allclose([(q["x"], q["y"]) for q in plans["local"]["poses"]], [(1.0, 0.5), (1.0, 1.5)])

    # a goal from the REST API reaches the node as a PoseStamped on <ns>/goal_pose
    r = server.http.post("/api/robots/tb3_0/goal", json={"x_m": 2.5, "y_m": -1.0, "theta_rad": 0.75},
                         headers=server.control())
    assert r.status_code == 200, r.text
    assert r.json()["detail"]["topic"] == "/tb3_0/goal_pose"
    key, payload, att = wait_for(lambda: node.goals and node.goals[-1], 10, "the goal at the node")
    assert key == node.goal_key
    assert key.startswith("0/tb3_0/goal_pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_")
    pose, frame, stamp = rm.pose2d_from_pose_stamped(rm.decode(payload, rm.POSE_STAMPED))
    assert (pose.x, pose.y, frame) == (2.5, -1.0, "map") and math.isclose(pose.theta, 0.75)
    assert abs(stamp - time.time()) < 30
    a = rz.decode_attachment(att)
    assert a.sequence_number == 1 and abs(a.source_timestamp_ns / 1e9 - time.time()) < 30

    # the service's goal publisher is visible in the ROS graph (liveliness, as rmw_zenoh declares it)
    replies = node.session.liveliness().get(rz.liveliness_selector(DOMAIN), timeout=5)
    ents = [rz.parse_token(str(rep.ok.key_expr)) for rep in replies if rep.ok is not None]
    pubs = [e for e in ents if e.kind == "MP" and e.topic == "/tb3_0/goal_pose"]
    assert pubs and pubs[0].ros_type == rm.POSE_STAMPED and pubs[0].node_name == "abhsmc_service"

    # without a heading the goal faces away from the robot (map pose (1, 1.4)) towards (1, 3.4): +90 degrees
    r = server.http.post("/api/robots/tb3_0/goal", json={"x_m": 1.0, "y_m": 3.4}, headers=server.control())
    assert r.status_code == 200, r.text
    wait_for(lambda: len(node.goals) >= 2, 10, "the second goal")
    pose, _, _ = rm.pose2d_from_pose_stamped(rm.decode(node.goals[-1][1], rm.POSE_STAMPED))
    assert math.isclose(pose.theta, math.pi / 2)
    assert rz.decode_attachment(node.goals[-1][2]).sequence_number == 2

    # cancel goes to Nav2's navigate_to_pose action: no action server -> 504 naming it
    r = server.http.post("/api/robots/tb3_0/cancel", headers=server.control())
    assert r.status_code == 504 and "navigate_to_pose" in r.text
    requests = node.serve_cancel(0, [b"\x07" * 16])
    r = wait_for(lambda: (x := server.http.post("/api/robots/tb3_0/cancel", headers=server.control())).status_code
                 == 200 and x, 10, "the cancel to be answered")
    assert r.json()["detail"] == {"service": "/tb3_0/navigate_to_pose/_action/cancel_goal", "goals_canceling": 1}
    req = rm.decode(requests[-1][0], rm.CANCEL_GOAL_REQUEST)
    assert bytes(req.goal_info.goal_id.uuid) == bytes(16) and req.goal_info.stamp.sec == 0  # every goal
    assert len(rz.decode_attachment(requests[-1][1]).source_gid) == 16
    node.queryable.undeclare()
    requests = node.serve_cancel(3, [])
    r = wait_for(lambda: (x := server.http.post("/api/robots/tb3_0/cancel", headers=server.control())).status_code
                 == 409 and x, 10, "the refused cancel")
    assert "return code 3 (goal already terminated)" in r.text
    node.queryable.undeclare()

    # gains and controller are refused with the reason; nothing is published
    n_goals = len(node.goals)
    r = server.http.post("/api/robots/tb3_0/gains", json={"values": {"k1": 1.0}}, headers=server.control())
    assert r.status_code == 409 and "ROS 2 robot" in r.text
    r = server.http.post("/api/robots/tb3_0/controller", json={"controller_id": "bhsmc"}, headers=server.control())
    assert r.status_code == 409 and "Nav2" in r.text
    assert len(node.goals) == n_goals


@pytest.mark.parametrize("type_hash", [f"RIHS01_{'4' * 64}", rz.NO_TYPE_HASH], ids=["jazzy", "humble"])
def test_a_mission_reaches_nav2_as_one_navigate_through_poses_goal(served, type_hash):
    server, node = served
    wait_for(lambda: (_drive(node, 2) or True) and server.http.get("/api/robots/tb3_0").status_code == 200,
             20, "the ROS 2 robot to appear")
    _drive(node, 10)  # the robot's map pose is (1, 1.4)
    wait_for(lambda: next(a for a in server.app.state.adapters if a.name == "ros2").bridge._by_id["tb3_0"].map_pose
             is not None, 10, "the robot's map pose")
    accept = [True]
    sent = node.serve_action_service(
        "navigate_through_poses", "send_goal", rm.NAV_THROUGH_POSES_SEND_GOAL,
        lambda body: rm.encode(rm.navigate_through_poses_response(accept[0], 5.0), rm.NAV_THROUGH_POSES_SEND_GOAL_RESPONSE),
        type_hash)
    mission = {"waypoints": [{"x_m": 2.0, "y_m": 1.0}, {"x_m": 3.0, "y_m": 1.0, "theta_rad": 0.5},
                             {"x_m": 3.0, "y_m": 2.0}]}
    r = wait_for(lambda: (x := server.http.post("/api/robots/tb3_0/mission", json=mission, headers=server.control()))
                 .status_code == 200 and x, 10, "the mission to be answered")
    detail = r.json()["detail"]
    assert detail["action"] == "/tb3_0/navigate_through_poses" and detail["count"] == 3
    body, att = sent[-1]
    req = rm.decode(body, rm.NAV_THROUGH_POSES_SEND_GOAL_REQUEST)
    goal_id, poses = rm.navigate_through_poses_from_request(req)
    assert goal_id.hex() == detail["goal_id"] and req.goal.behavior_tree == ""
    assert [(p.x, p.y, frame) for p, frame in poses] == [(2.0, 1.0, "map"), (3.0, 1.0, "map"), (3.0, 2.0, "map")]
    # no heading: along the leg that reaches the waypoint (the first from the robot at (1, 1.4))
    assert np.allclose([p.theta for p, _ in poses], [math.atan2(1.0 - 1.4, 2.0 - 1.0), 0.5, math.pi / 2])
    assert len(rz.decode_attachment(att).source_gid) == 16
    # the service's client is in the ROS graph
    replies = node.session.liveliness().get(rz.liveliness_selector(DOMAIN), timeout=5)
    ents = [rz.parse_token(str(rep.ok.key_expr)) for rep in replies if rep.ok is not None]
    assert any(e.kind == "SC" and e.topic == "/tb3_0/navigate_through_poses/_action/send_goal" for e in ents)

    # cancel stops the mission's action (navigate_to_pose, with nothing to cancel, is no refusal then)
    through = node.serve_action_service(
        "navigate_through_poses", "cancel_goal", rm.CANCEL_GOAL,
        lambda body: rm.encode(rm.cancel_goal_response(0, [goal_id]), rm.CANCEL_GOAL_RESPONSE), type_hash)
    single = node.serve_cancel(3, [])

    def cancel_once():
        # the two queryables were declared just now: on a loaded machine the first cancel may reach the
        # service before they do (a 504 that names the action server); each try counts its own requests
        before = (len(through), len(single))
        r = server.http.post("/api/robots/tb3_0/cancel", headers=server.control())
        return r.status_code == 200 and (r, before)

    r, (n_through, n_single) = wait_for(cancel_once, 20, "the cancel to be answered")
    assert r.json()["detail"]["goals_canceling"] == 1 and len(through) == n_through + 1 and len(single) == n_single + 1
    assert bytes(rm.decode(through[-1][0], rm.CANCEL_GOAL_REQUEST).goal_info.goal_id.uuid) == bytes(16)
    # without a mission in force, a cancel with nothing to cancel is refused as before
    r = server.http.post("/api/robots/tb3_0/cancel", headers=server.control())
    assert r.status_code == 409 and "return code 3" in r.text
    node.queryable.undeclare()

    # Nav2 rejecting the goal is a refusal
    accept[0] = False
    r = server.http.post("/api/robots/tb3_0/mission", json=mission, headers=server.control())
    assert r.status_code == 409 and "rejected the mission" in r.json()["reason"]


class FakeThroughPoses:
    """Nav2's ``navigate_through_poses`` action server as rmw_zenoh carries it: ``send_goal`` answered
    (accepting while :attr:`accept`), ``cancel_goal`` answered and recorded; the test drives each goal's
    state on the action's status (the whole array, transient local) and its feedback."""

    def __init__(self, node: FakeRmwNode, type_hash: str = f"RIHS01_{'4' * 64}"):
        self.node = node
        self.accept = True
        self.requests: list[tuple[bytes, list[tuple[float, float, float]], bool]] = []
        self.states: dict[bytes, int] = {}
        self.cancels: list[bytes] = []
        node.serve_action_service("navigate_through_poses", "send_goal", rm.NAV_THROUGH_POSES_SEND_GOAL,
                                  self._on_goal, type_hash)
        node.serve_action_service("navigate_through_poses", "cancel_goal", rm.CANCEL_GOAL, self._on_cancel, type_hash)
        #: the result get_result answers (Jazzy's error code and message; None: Humble's empty result)
        self.error: tuple[int, str] | None = None
        self.humble = type_hash == rz.NO_TYPE_HASH
        node.serve_action_service("navigate_through_poses", "get_result", rm.NAV_THROUGH_POSES_GET_RESULT,
                                  self._on_result, type_hash)

    def _on_result(self, body: bytes) -> bytes:
        gid = bytes(rm.decode(body, rm.NAV_THROUGH_POSES_GET_RESULT_REQUEST).goal_id.uuid)
        status = self.states.get(gid, 0)
        if self.humble:
            return rm.encode(rm.navigate_through_poses_result_response(status),
                             rm.NAV_THROUGH_POSES_GET_RESULT_RESPONSE_HUMBLE)
        code, text = self.error or (0, "")
        return rm.encode(rm.navigate_through_poses_result_response(status, code, text),
                         rm.NAV_THROUGH_POSES_GET_RESULT_RESPONSE)

    def _on_goal(self, body: bytes) -> bytes:
        gid, poses = rm.navigate_through_poses_from_request(rm.decode(body, rm.NAV_THROUGH_POSES_SEND_GOAL_REQUEST))
        self.requests.append((gid, [(p.x, p.y, p.theta) for p, _ in poses], self.accept))
        return rm.encode(rm.navigate_through_poses_response(self.accept, 5.0), rm.NAV_THROUGH_POSES_SEND_GOAL_RESPONSE)

    def _on_cancel(self, body: bytes) -> bytes:
        gid = bytes(rm.decode(body, rm.CANCEL_GOAL_REQUEST).goal_info.goal_id.uuid)
        self.cancels.append(gid)
        running = [g for g, st in self.states.items() if st in rm.GOAL_ACTIVE and gid in (bytes(16), g)]
        return rm.encode(rm.cancel_goal_response(0 if running else 3, running), rm.CANCEL_GOAL_RESPONSE)

    @property
    def goals(self) -> list[tuple[bytes, list[tuple[float, float, float]]]]:
        return [(g, poses) for g, poses, ok in self.requests if ok]

    def goal(self, n: int) -> tuple[bytes, list[tuple[float, float, float]]]:
        """The ``n``-th accepted goal (1-based), once it came."""
        return wait_for(lambda: len(self.goals) >= n and self.goals[n - 1], 10, f"goal {n} of the mission")

    def set(self, gid: bytes, status: int) -> None:
        self.states[gid] = status
        self.node.publish("navigate_through_poses/_action/status", rm.goal_status_array(
            [rm.GoalState(g, 10.0 + i, st) for i, (g, st) in enumerate(self.states.items())]))

    def feedback(self, gid: bytes, remaining: int, distance_m: float = 1.5) -> None:
        self.node.publish("navigate_through_poses/_action/feedback",
                          rm.navigate_through_poses_feedback(gid, 1.0, 1.4, 0.0, distance_m, remaining))


def _appear(server, node):
    wait_for(lambda: (_drive(node, 2) or True) and server.http.get("/api/robots/tb3_0").status_code == 200,
             20, "the ROS 2 robot to appear")
    _drive(node, 10)  # the robot's map pose is (1, 1.4)
    wait_for(lambda: next(a for a in server.app.state.adapters if a.name == "ros2").bridge._by_id["tb3_0"].map_pose
             is not None, 10, "the robot's map pose")


def _post_mission(server, mission):
    r = wait_for(lambda: (x := server.http.post("/api/robots/tb3_0/mission", json=mission, headers=server.control()))
                 .status_code in (200, 409) and x, 10, "the mission to be answered")
    assert r.status_code == 200, r.text
    return r.json()["detail"]


def _mission(server):
    return (_get(server, "/api/robots/tb3_0")["status"] or {}).get("mission") or {}


def _wait_mission(server, what, **want):
    return wait_for(lambda: (m := _mission(server)) and all(m.get(k) == v for k, v in want.items()) and m, 10, what)


def _mission_events(server, n):
    def got():
        evs = [e for e in _get(server, "/api/robots/tb3_0/events", limit=500)["events"]
               if e["kind"].startswith("mission_") or e["kind"] == "waypoint_reached"]
        return len(evs) >= n and evs
    return wait_for(got, 10, f"{n} mission events")


def _xy(poses):
    return [(x, y) for x, y, _ in poses]


@pytest.mark.parametrize("type_hash", [f"RIHS01_{'4' * 64}", rz.NO_TYPE_HASH], ids=["jazzy", "humble"])
def test_a_ros2_robots_waypoint_comes_from_nav2s_feedback(served, type_hash):
    server, node = served
    _appear(server, node)
    fake = FakeThroughPoses(node, type_hash)
    wps = [{"x_m": 2.0, "y_m": 1.0}, {"x_m": 3.0, "y_m": 1.0}, {"x_m": 3.0, "y_m": 2.0}]
    detail = _post_mission(server, {"mission_id": "tour", "waypoints": wps})
    assert detail["legs"] == [[0, 2]] and detail["mission_id"] == "tour" and detail["count"] == 3
    gid, poses = fake.goal(1)
    assert _xy(poses) == [(2.0, 1.0), (3.0, 1.0), (3.0, 2.0)]
    m = _wait_mission(server, "the mission in the status", phase="driving", index=0)
    assert (m["count"], m["loop"], m["lap"]) == (3, False, 0)
    fake.set(gid, 2)  # executing
    # number_of_poses_remaining 3, 2, 1 of the goal's 3 poses: waypoints 0, 1, 2
    for remaining, index in ((3, 0), (2, 1), (1, 2)):
        wait_for(lambda k=remaining, i=index: (fake.feedback(gid, k) or True) and _mission(server)["index"] == i, 10,
                 f"waypoint {index} from {remaining} poses remaining")
    st = _robot(server)["status"]
    assert st["nav_state"] == "following" and st["kind"] == "real"
    assert (st["goal"]["x_m"], st["goal"]["y_m"]) == (3.0, 2.0) and math.isclose(st["goal"]["theta_rad"], math.pi / 2)
    # feedback of another goal changes nothing; the leg's distance remaining is the telemetry's
    fake.feedback(bytes(16), 3)
    fake.feedback(gid, 1, 0.75)
    wait_for(lambda: (_drive(node, 1, t0=500.0) or True) and _robot(server)["telemetry"].get("distance_to_goal_m")
             == 0.75, 10, "the distance to the mission's goal")
    assert _mission(server)["index"] == 2
    fake.set(gid, 4)  # succeeded
    m = _wait_mission(server, "the mission completed", phase="completed")
    assert m["index"] == 2 and "reason" not in m
    assert _robot(server)["status"]["nav_state"] == "goal_reached"
    evs = _mission_events(server, 5)
    assert [(e["kind"], e["detail"].get("index")) for e in evs] == [
        ("mission_started", None), ("waypoint_reached", 0), ("waypoint_reached", 1), ("waypoint_reached", 2),
        ("mission_completed", 2)]
    assert evs[0]["detail"]["count"] == 3 and evs[0]["detail"]["mission_id"] == "tour"
    assert [(e["detail"]["x_m"], e["detail"]["y_m"]) for e in evs[1:4]] == [(2.0, 1.0), (3.0, 1.0), (3.0, 2.0)]
    assert len(fake.goals) == 1


def test_waits_and_a_loop_are_sequenced_as_legs_and_cancel_stops_a_wait(served):
    server, node = served
    _appear(server, node)
    fake = FakeThroughPoses(node)
    wps = [{"x_m": 2.0, "y_m": 1.0}, {"x_m": 3.0, "y_m": 1.0, "wait_s": 0.5}, {"x_m": 3.0, "y_m": 2.0},
           {"x_m": 2.0, "y_m": 2.0}]
    detail = _post_mission(server, {"mission_id": "patrol", "waypoints": wps, "loop": True})
    assert detail["legs"] == [[0, 1], [2, 3]]
    # leg 1: up to and including the waypoint with the wait
    g1, p1 = fake.goal(1)
    assert _xy(p1) == [(2.0, 1.0), (3.0, 1.0)]
    assert math.isclose(p1[0][2], math.atan2(1.0 - 1.4, 2.0 - 1.0))  # from the robot at (1, 1.4)
    fake.set(g1, 2)
    wait_for(lambda: (fake.feedback(g1, 1) or True) and _mission(server)["index"] == 1, 10, "waypoint 1")
    t_done = time.monotonic()
    fake.set(g1, 4)
    m = _wait_mission(server, "the wait at waypoint 1", phase="waiting")
    assert m["index"] == 1 and _robot(server)["status"]["nav_state"] == "goal_reached"
    # leg 2 once the wait is over: the rest of the waypoints
    g2, p2 = fake.goal(2)
    assert time.monotonic() - t_done >= 0.5
    assert _xy(p2) == [(3.0, 2.0), (2.0, 2.0)]
    _wait_mission(server, "driving to waypoint 2", phase="driving", index=2)
    fake.set(g2, 2)
    wait_for(lambda: (fake.feedback(g2, 1) or True) and _mission(server)["index"] == 3, 10, "waypoint 3")
    fake.set(g2, 4)
    # the loop: leg 1 again, its first waypoint now faced from the last one (2, 2)
    g3, p3 = fake.goal(3)
    assert _xy(p3) == [(2.0, 1.0), (3.0, 1.0)] and math.isclose(p3[0][2], -math.pi / 2)
    _wait_mission(server, "lap 1", phase="driving", index=0, lap=1)
    fake.set(g3, 2)
    fake.set(g3, 4)
    _wait_mission(server, "the wait of lap 1", phase="waiting", index=1, lap=1)
    # cancel during the wait: the mission ends there and no leg follows
    node.serve_cancel(3, [])  # navigate_to_pose has nothing to cancel
    r = server.http.post("/api/robots/tb3_0/cancel", headers=server.control())
    assert r.status_code == 200, r.text
    m = _wait_mission(server, "the mission cancelled", phase="cancelled")
    assert (m["index"], m["lap"], m["reason"]) == (1, 1, "cancelled")
    st = _robot(server)["status"]
    assert st["nav_state"] == "idle" and "goal" not in st
    assert fake.cancels == [bytes(16)]
    time.sleep(1.0)  # twice the wait
    assert len(fake.requests) == 3
    evs = _mission_events(server, 9)
    assert [(e["kind"], e["detail"].get("index"), e["detail"].get("lap")) for e in evs] == [
        ("mission_started", None, None), ("waypoint_reached", 0, 0), ("waypoint_reached", 1, 0),
        ("waypoint_reached", 2, 0), ("waypoint_reached", 3, 0), ("mission_lap", None, 1),
        ("waypoint_reached", 0, 1), ("waypoint_reached", 1, 1), ("mission_cancelled", 1, 1)]
    assert evs[2]["detail"]["wait_s"] == 0.5


@pytest.mark.parametrize("type_hash", [f"RIHS01_{'4' * 64}", rz.NO_TYPE_HASH], ids=["jazzy", "humble"])
def test_a_mission_ends_with_the_reason_when_nav2_rejects_or_aborts_a_leg(served, type_hash):
    server, node = served
    _appear(server, node)
    fake = FakeThroughPoses(node, type_hash)
    fake.error = (104, "no valid path found")
    wps = [{"x_m": 2.0, "y_m": 1.0, "wait_s": 0.2}, {"x_m": 3.0, "y_m": 1.0}]
    _post_mission(server, {"mission_id": "first", "waypoints": wps})
    g1, _ = fake.goal(1)
    fake.accept = False  # the second leg is rejected
    fake.set(g1, 4)
    m = _wait_mission(server, "the mission failed", phase="failed")
    assert m["index"] == 1 and m["reason"].startswith("waypoint 2 of 2: Nav2 rejected the mission")
    st = _robot(server)["status"]
    assert st["nav_state"] == "failed" and st["failure_reason"] == m["reason"]
    assert [ok for _, _, ok in fake.requests] == [True, False]
    fake.accept = True
    _post_mission(server, {"mission_id": "second", "waypoints": [{"x_m": 3.0, "y_m": 2.0}, {"x_m": 2.0, "y_m": 2.0}]})
    g2, _ = fake.goal(2)
    _wait_mission(server, "the second mission", mission_id="second", phase="driving")
    fake.set(g2, 2)
    fake.set(g2, 6)  # aborted
    m = _wait_mission(server, "the second mission failed", mission_id="second", phase="failed")
    # with Jazzy's error from the action's result; Humble's result is empty
    why = "" if fake.humble else " (error 104: no valid path found)"
    assert m["reason"] == f"waypoint 1 of 2: Nav2 aborted goal {g2.hex()} of navigate_through_poses{why}"
    evs = _mission_events(server, 5)
    assert [(e["kind"], e["detail"]["mission_id"]) for e in evs] == [
        ("mission_started", "first"), ("waypoint_reached", "first"), ("mission_failed", "first"),
        ("mission_started", "second"), ("mission_failed", "second")]
    assert evs[-1]["detail"]["reason"] == m["reason"]


def test_bad_samples_are_counted_and_the_bridge_carries_on(served):
    server, node = served
    wait_for(lambda: (_drive(node, 1) or True) and server.http.get("/api/robots/tb3_0").status_code == 200,
             20, "the ROS 2 robot to appear")
    odom_key = node.pubs["odom"][2]
    good = rm.encode(rm.odometry(5.0, 6.0, 0.0, 0.0, 0.0, 200.0, frame_id="map"), rm.ODOMETRY)
    # truncated CDR, a Twist published on odom, a garbage attachment, no attachment, a foreign key
    node.put_raw(odom_key, good[: len(good) // 2], node.attachment())
    node.put_raw(rz.topic_key(DOMAIN, "/tb3_0/odom", rm.TWIST, rm.type_hash(rm.TWIST)),
                 rm.encode(rm.twist(1.0, 0.0), rm.TWIST), node.attachment())
    node.put_raw(odom_key, good, b"\x01garbage")
    node.put_raw(odom_key, good, None)
    node.put_raw("0/tb3_0/odom/NotAType/TypeHashNotSupported", good, node.attachment())
    # a shared /tf without odometry in the root namespace makes no robot (automatic mode): unmapped
    node.put_raw(rz.topic_key(DOMAIN, "/tf", rm.TF_MESSAGE, rm.type_hash(rm.TF_MESSAGE)),
                 rm.encode(rm.tf_message([rm.Transform2D("map", "odom", 0, 0, 0, 1.0)]), rm.TF_MESSAGE),
                 node.attachment())
    # a CDR message whose values our shapes refuse (NaN pose)
    bad = rm.odometry(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, frame_id="map")
    bad.pose.pose.position.x = float("nan")
    node.put_raw(odom_key, rm.encode(bad, rm.ODOMETRY), node.attachment())

    def counts():
        c = _get(server, "/api/stats")["ros2"]["counts"]
        want = {"bad_cdr": 1, "wrong_type": 1, "bad_attachment": 2, "bad_key": 1, "invalid": 1, "unmapped": 1}
        return c if all(c[k] >= v for k, v in want.items()) else None

    c = wait_for(counts, 10, "the bad samples to be counted")
    assert c["bad_attachment"] == 2 and c["wrong_type"] == 1 and c["bad_cdr"] == 1
    stats = _get(server, "/api/stats")["ros2"]
    assert stats["running"] and stats["robots"] == {"tb3_0": "/tb3_0"}
    assert [r["robot_id"] for r in _get(server, "/api/robots")["robots"]] == ["tb3_0"]
    assert any("expected nav_msgs/msg/Odometry" in e for e in stats["errors"].values())
    assert "/tb3_0/fake_nav2" in stats["nodes"]

    # the bridge still takes good samples: a map-frame pose is stored as is
    node.put_raw(odom_key, good, node.attachment())

    def stored():
        s = _get(server, "/api/robots/tb3_0/telemetry", last_s=600, fields="x_m,y_m")["series"]
        return 5.0 in s["x_m"]["v"] and s

    s = wait_for(stored, 10, "the good sample after the bad ones")
    assert 6.0 in s["y_m"]["v"] and not any(math.isnan(v) for v in s["x_m"]["v"])


def test_live_clients_get_ros2_telemetry(served):
    import websockets.sync.client as wsc

    server, node = served
    wait_for(lambda: (_drive(node, 1) or True) and server.http.get("/api/robots/tb3_0").status_code == 200,
             20, "the ROS 2 robot to appear")
    with wsc.connect(server.ws_url, open_timeout=10) as ws:
        hello = json.loads(ws.recv(timeout=10))
        assert any(r["robot_id"] == "tb3_0" and r["source"] == "ros2" for r in hello["robots"])
        ws.send(json.dumps({"type": "subscribe", "robots": ["tb3_0"]}))
        _drive(node, 3, t0=300.0)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            msg = json.loads(ws.recv(timeout=10))
            if msg["type"] == "telemetry" and msg["sample"].get("t_robot_s", 0) >= 300.0:
                assert msg["source"] == "ros2" and math.isclose(msg["sample"]["x_m"], 1.0)
                break
        else:
            raise AssertionError("no live ros2 telemetry")


def test_namespace_mapping_setting():
    from pydantic import ValidationError

    from backend.core.settings import Settings

    s = Settings(ros2_namespaces="/tb3_0=tb3_0, /=ros_robot", zenoh_enabled=True)
    assert s.ros2_namespaces == {"/tb3_0": "tb3_0", "/": "ros_robot"}
    for bad, msg in [("/tb3_0", "has no '='"), ("tb3_0=x", "starting with '/'"), ("/a=bad id", "invalid robot id"),
                     ("/a=x,/b=x", "two ROS 2 namespaces")]:
        with pytest.raises(ValidationError, match=msg):
            Settings(ros2_namespaces=bad)
    with pytest.raises(ValidationError, match="needs ABHSMC_ZENOH_ENABLED=true"):
        Settings(ros2_enabled=True, zenoh_enabled=False)
    assert Settings().ros2_enabled is False and Settings().ros2_domain_id == 0


def test_a_map_published_before_the_service_started_arrives(tmp_path):
    """map_server publishes its map once, transient local: a late-joining service still gets it from the
    publisher's cache (zenoh's advanced publisher, as rmw_zenoh uses for transient-local QoS)."""
    import zenoh
    import zenoh.ext as zext
    from support import free_port

    from zenohsec.config import make_config

    ep = f"tcp/127.0.0.1:{free_port()}"
    conf = make_config("peer", listen=[ep])
    conf.insert_json5("timestamping/enabled", "true")  # as rmw_zenoh's session configuration has it
    session = zenoh.open(conf)
    try:
        cells = np.full((3, 3), 0, dtype=np.int8)
        cells[1, 1] = 100
        key = rz.topic_key(DOMAIN, "/map", rm.OCCUPANCY_GRID, rm.type_hash(rm.OCCUPANCY_GRID))
        pub = zext.declare_advanced_publisher(session, key, cache=zext.CacheConfig(max_samples=1),
                                              publisher_detection=True)
        grid = OccupancyGrid.from_cells(cells, 0.1, (0.0, 0.0, 0.0), stamp_s=1.0)
        pub.put(rm.encode(rm.occupancy_grid(grid), rm.OCCUPANCY_GRID),
                attachment=rz.encode_attachment(rz.Attachment(1, time.time_ns(), bytes(16))))
        # the action server's newest status is transient local too: its goal succeeded before the service came
        skey = rz.topic_key(DOMAIN, "/navigate_to_pose/_action/status", rm.GOAL_STATUS_ARRAY,
                            rm.type_hash(rm.GOAL_STATUS_ARRAY))
        spub = zext.declare_advanced_publisher(session, skey, cache=zext.CacheConfig(max_samples=1),
                                               publisher_detection=True)
        spub.put(rm.encode(rm.goal_status_array([rm.GoalState(b"\x05" * 16, 3.0, 4)]), rm.GOAL_STATUS_ARRAY),
                 attachment=rz.encode_attachment(rz.Attachment(1, time.time_ns(), bytes(16))))
        server = LiveServer(tmp_path, ros2_enabled=True, ros2_namespaces="/=ros_robot", zenoh_connect=[ep])
        try:
            m = wait_for(lambda: (r := server.http.get("/api/robots/ros_robot/map")).status_code == 200 and r.json(),
                         20, "the cached map")
            assert np.array_equal(np.array(m["data"]).reshape(3, 3), cells)
            (row,) = [r for r in _get(server, "/api/robots")["robots"] if r["robot_id"] == "ros_robot"]
            assert (row["kind"], row["source"]) == ("real", "ros2")
            st = wait_for(lambda: (x := _get(server, "/api/robots/ros_robot")["status"]) and x, 20, "the cached status")
            assert st["nav_state"] == "goal_reached"
        finally:
            server.stop()
        pub.undeclare()
        spub.undeclare()
    finally:
        session.close()


def test_transient_local_samples_before_the_robot_appears_are_kept_in_automatic_mode(tmp_path):
    """In automatic mode a namespace becomes a robot with its first odometry; the map, tf_static and action
    status its publishers cached arrive before that (at subscription) and are held, then applied when the
    robot appears, whatever the order."""
    import zenoh
    import zenoh.ext as zext
    from support import free_port

    from zenohsec.config import make_config

    ep = f"tcp/127.0.0.1:{free_port()}"
    conf = make_config("peer", listen=[ep])
    conf.insert_json5("timestamping/enabled", "true")
    session = zenoh.open(conf)
    pubs = []
    try:
        def cached(topic, typ, msg):
            key = rz.topic_key(DOMAIN, f"/tb3_7/{topic}", typ, rm.type_hash(typ))
            pub = zext.declare_advanced_publisher(session, key, cache=zext.CacheConfig(max_samples=1),
                                                  publisher_detection=True)
            pub.put(rm.encode(msg, typ), attachment=rz.encode_attachment(rz.Attachment(1, time.time_ns(), bytes(16))))
            pubs.append(pub)

        cells = np.zeros((2, 4), dtype=np.int8)
        cells[1, 3] = 100
        cached("map", rm.OCCUPANCY_GRID, rm.occupancy_grid(OccupancyGrid.from_cells(cells, 0.5, (1.0, 2.0, 0.0))))
        cached("tf_static", rm.TF_MESSAGE, rm.tf_message([rm.Transform2D("base_link", "base_scan", 0.2, 0.0, 0.0, 1.0)]))
        cached("navigate_to_pose/_action/status", rm.GOAL_STATUS_ARRAY,
               rm.goal_status_array([rm.GoalState(b"\x07" * 16, 3.0, 4)]))
        server = LiveServer(tmp_path, ros2_enabled=True, zenoh_connect=[ep], ros2_map_hz=50.0)
        try:
            ros2 = lambda: _get(server, "/api/stats")["ros2"]  # noqa: E731
            wait_for(lambda: ros2()["counts"]["held"] >= 3, 20, "the three cached samples, held")
            assert server.http.get("/api/robots/tb3_7").status_code == 404  # no robot before its odometry
            okey = rz.topic_key(DOMAIN, "/tb3_7/odom", rm.ODOMETRY, rm.type_hash(rm.ODOMETRY))
            for i in range(3):
                session.put(okey, rm.encode(rm.odometry(0.1 * i, 0.0, 0.0, 0.2, 0.0, 10.0 + i), rm.ODOMETRY),
                            attachment=rz.encode_attachment(rz.Attachment(i + 1, time.time_ns(), bytes(16))))
            m = wait_for(lambda: (r := server.http.get("/api/robots/tb3_7/map")).status_code == 200 and r.json(),
                         20, "the held map")
            assert np.array_equal(np.array(m["data"]).reshape(2, 4), cells)
            st = wait_for(lambda: (x := _get(server, "/api/robots/tb3_7")["status"]) and x, 20, "the held status")
            assert st["nav_state"] == "goal_reached"
            counts = ros2()["counts"]
            assert counts["replayed"] == 3 and counts["unmapped"] == 0
            bridge = next(a for a in server.app.state.adapters if a.name == "ros2").bridge
            t = wait_for(lambda: bridge._by_id["tb3_7"].transforms.get(("base_link", "base_scan")), 20, "tf_static")
            assert (t.x_m, t.y_m) == (pytest.approx(0.2), pytest.approx(0.0))
        finally:
            server.stop()
    finally:
        for p in pubs:
            p.undeclare()
        session.close()


def test_goals_reach_a_humble_system_and_are_refused_when_nobody_subscribes(tmp_path):
    """A Humble rmw_zenoh announces no type hashes (``TypeHashNotSupported``): its odometry is read, and the
    goal goes on the key its ``goal_pose`` subscriber announced, not Jazzy's; a namespace whose goal_pose
    nobody subscribes to gets 409 with the reason, never 200."""
    import zenoh

    from zenohsec.config import make_config

    server = LiveServer(tmp_path, ros2_enabled=True)
    conf = make_config("peer", connect=[server.zenoh_endpoint])
    conf.insert_json5("timestamping/enabled", "true")
    session = zenoh.open(conf)
    got: list[str] = []
    try:
        zid = str(session.info.zid())
        none = rz.NO_TYPE_HASH
        toks = [session.liveliness().declare_token(rz.node_token(DOMAIN, zid, 0, "/humble", "bt_navigator"))]
        gkey = rz.topic_key(DOMAIN, "/humble/goal_pose", rm.POSE_STAMPED, none)
        sub = session.declare_subscriber(gkey, lambda smp: got.append(str(smp.key_expr)))
        toks.append(session.liveliness().declare_token(rz.endpoint_token(
            DOMAIN, zid, 0, 2, "MS", "/humble", "bt_navigator", "/humble/goal_pose", rm.POSE_STAMPED, none)))
        for ns in ("/humble", "/deaf"):  # /deaf: odometry, but nobody takes goals
            okey = rz.topic_key(DOMAIN, f"{ns}/odom", rm.ODOMETRY, none)
            for i in range(3):
                session.put(okey, rm.encode(rm.odometry(0.1 * i, 0.0, 0.0, 0.2, 0.0, 10.0 + i), rm.ODOMETRY),
                            attachment=rz.encode_attachment(rz.Attachment(i + 1, time.time_ns(), bytes(16))))
        for rid in ("humble", "deaf"):
            wait_for(lambda rid=rid: server.http.get(f"/api/robots/{rid}").status_code == 200, 20, f"robot {rid}")
        wait_for(lambda: next(a for a in server.app.state.adapters if a.name == "ros2").bridge
                 .goal_type_hashes("/humble") == [none], 20, "the Humble subscriber's token")
        r = server.http.post("/api/robots/humble/goal", json={"x_m": 1.0, "y_m": 2.0, "theta_rad": 0.0},
                             headers=server.control())
        assert r.status_code == 200, r.text
        assert r.json()["detail"]["type_hash"] == none
        assert wait_for(lambda: got, 10, "the goal at the Humble node") == [gkey]
        r = server.http.post("/api/robots/deaf/goal", json={"x_m": 1.0, "y_m": 2.0}, headers=server.control())
        assert r.status_code == 409, r.text
        assert "no subscriber of /deaf/goal_pose" in r.text
        sub.undeclare()
        for t in toks:
            t.undeclare()
    finally:
        session.close()
        server.stop()


# --------------------------------------------------------------------------- Nav2: navigation state, laser, graph

A, B, C = (bytes([n]) * 16 for n in (0xA1, 0xB2, 0xC3))


def _goal(gid, stamp_s, status):
    return rm.GoalState(gid, stamp_s, status)


@pytest.mark.parametrize("goals, state, decider", [
    ([], "idle", None),
    ([_goal(A, 1.0, 0)], "idle", None),  # STATUS_UNKNOWN is no goal state
    ([_goal(A, 1.0, 1)], "following", A),  # ACCEPTED
    ([_goal(A, 1.0, 2)], "following", A),  # EXECUTING
    ([_goal(A, 1.0, 3)], "following", A),  # CANCELING: Nav2 still drives until it confirms
    ([_goal(A, 1.0, 4)], "goal_reached", A),
    ([_goal(A, 1.0, 5)], "idle", A),
    ([_goal(A, 1.0, 6)], "failed", A),
    # a running goal wins over a newer finished one; the newest finished goal decides when none runs
    ([_goal(A, 1.0, 2), _goal(B, 5.0, 6)], "following", A),
    ([_goal(A, 9.0, 4), _goal(B, 5.0, 6)], "goal_reached", A),
    ([_goal(B, 5.0, 6), _goal(A, 5.0, 4)], "goal_reached", A),  # same stamp: the later in the list
    ([_goal(A, 1.0, 1), _goal(C, 2.0, 2)], "following", C),
])
def test_nav_state_of_nav2_goal_states(goals, state, decider):
    from backend.adapters.ros2.decode import nav_state_of

    got, g = nav_state_of(goals)
    assert got == state and (None if g is None else g.goal_id) == decider


def _robot(server):
    return _get(server, "/api/robots/tb3_0")


def _wait_state(server, state, what):
    return wait_for(lambda: (st := _robot(server)["status"]) and st["nav_state"] == state and st, 10, what)


def test_nav2_goal_states_become_the_robots_nav_state_with_events(served):
    server, node = served
    wait_for(lambda: (_drive(node, 2) or True) and server.http.get("/api/robots/tb3_0").status_code == 200,
             20, "the ROS 2 robot to appear")

    def status(*goals):
        node.publish("navigate_to_pose/_action/status", rm.goal_status_array(list(goals)))

    status()
    st = _wait_state(server, "idle", "idle from an empty status array")
    assert st["kind"] == "real" and "goal" not in st
    # a goal from the page; Nav2 accepts it as goal A
    r = server.http.post("/api/robots/tb3_0/goal", json={"x_m": 2.5, "y_m": -1.0, "theta_rad": 0.75},
                         headers=server.control())
    assert r.status_code == 200, r.text
    status(_goal(A, 10.0, 1))
    st = _wait_state(server, "following", "following once A is accepted")
    assert st["goal"] == {"x_m": 2.5, "y_m": -1.0, "theta_rad": 0.75}
    status(_goal(A, 10.0, 2))  # executing: still following, no event
    # the feedback's distance_remaining is the telemetry's distance to the goal while A runs
    node.publish("navigate_to_pose/_action/feedback", rm.navigate_to_pose_feedback(A, 1.0, 1.4, 1.57, 2.75))
    tel = wait_for(lambda: (_drive(node, 1, t0=400.0) or True) and (t := _robot(server)["telemetry"])
                   and t.get("distance_to_goal_m") == 2.75 and t, 10, "the distance to the goal")
    assert tel["nav_state"] == "following"
    # feedback of another goal is not A's distance
    node.publish("navigate_to_pose/_action/feedback", rm.navigate_to_pose_feedback(B, 1.0, 1.4, 1.57, 9.0))
    status(_goal(A, 10.0, 4))
    st = _wait_state(server, "goal_reached", "goal_reached once A succeeded")
    assert st["goal"]["x_m"] == 2.5
    _drive(node, 1, t0=410.0)
    tel = wait_for(lambda: (t := _robot(server)["telemetry"]) and t["t_robot_s"] >= 410.0 and t, 10)
    assert tel["nav_state"] == "goal_reached" and "distance_to_goal_m" not in tel
    status(_goal(A, 10.0, 4), _goal(B, 20.0, 2))  # a goal from elsewhere (RViz): no pose known here
    st = _wait_state(server, "following", "following B")
    assert "goal" not in st
    status(_goal(A, 10.0, 4), _goal(B, 20.0, 5))
    _wait_state(server, "idle", "idle once B is canceled")
    status(_goal(A, 10.0, 4), _goal(B, 20.0, 5), _goal(C, 30.0, 2))
    _wait_state(server, "following", "following C")
    status(_goal(A, 10.0, 4), _goal(B, 20.0, 5), _goal(C, 30.0, 6))
    st = _wait_state(server, "failed", "failed once C is aborted")
    assert st["failure_reason"] == f"Nav2 aborted goal {C.hex()} of /tb3_0/navigate_to_pose"
    status()  # Nav2 forgot its finished goals
    _wait_state(server, "idle", "idle again")
    assert _get(server, "/api/robots")["robots"][0]["nav_state"] == "idle"

    evs = wait_for(lambda: (e := _get(server, "/api/robots/tb3_0/events", kind="nav_state")["events"])
                   and len(e) >= 7 and e, 10, "the transitions")
    assert [(e["detail"]["from"], e["detail"]["to"], e["detail"].get("goal_status"), e["detail"].get("goal_id"))
            for e in evs] == [
        ("idle", "following", "ACCEPTED", A.hex()),
        ("following", "goal_reached", "SUCCEEDED", A.hex()),
        ("goal_reached", "following", "EXECUTING", B.hex()),
        ("following", "idle", "CANCELED", B.hex()),
        ("idle", "following", "EXECUTING", C.hex()),
        ("following", "failed", "ABORTED", C.hex()),
        ("failed", "idle", None, None),
    ]
    assert all(e["source"] == "robot" and e["detail"]["action"] == "/tb3_0/navigate_to_pose" for e in evs)

    # a status array our shapes refuse (status 9) is counted and changes nothing
    bad = rm.goal_status_array([_goal(A, 1.0, 2)])
    bad.status_list[0].status = 9
    node.publish("navigate_to_pose/_action/status", bad)
    wait_for(lambda: any("goal status 9" in v for v in _get(server, "/api/stats")["ros2"]["errors"].values()), 10)
    assert _robot(server)["status"]["nav_state"] == "idle"


def _points(scan):
    """Scan end points in the map frame: pose + r (cos(theta + a), sin(theta + a))."""
    p = scan["pose"]
    return np.array([(p["x"] + r * math.cos(p["theta"] + scan["angle_min"] + i * scan["angle_increment"]),
                      p["y"] + r * math.sin(p["theta"] + scan["angle_min"] + i * scan["angle_increment"]))
                     for i, r in enumerate(scan["ranges"]) if r is not None])


def test_scans_are_drawn_from_the_lasers_pose(served):
    server, node = served
    wait_for(lambda: (_drive(node, 2) or True) and server.http.get("/api/robots/tb3_0").status_code == 200,
             20, "the ROS 2 robot to appear")
    # the laser 0.1 m ahead of base_link; a rear laser 0.2 m behind, turned around, on a mount
    node.publish("tf_static", rm.tf_message([
        rm.Transform2D("base_link", "laser", 0.1, 0.0, 0.0, 0.0),
        rm.Transform2D("base_link", "mount", -0.15, 0.0, 0.0, 0.0),
        rm.Transform2D("mount", "laser_rear", -0.05, 0.0, math.pi, 0.0)]))
    _drive(node, 10)  # base_link at map (1, 1.4), heading +90 degrees

    def scan_in(frame, want_y):
        node.publish("scan", rm.laser_scan(LaserScan(angle_min=-0.5, angle_max=0.5, angle_increment=0.5,
                                                     range_min=0.1, range_max=5.0, ranges=[1.0, 2.0, 3.0],
                                                     frame_id=frame, stamp_s=101.0)))
        sc = server.http.get("/api/robots/tb3_0/scan").json()
        return sc.get("frame_id") == frame and math.isclose(sc["pose"]["y"], want_y, abs_tol=1e-9) and sc

    sc = wait_for(lambda: scan_in("laser", 1.5), 10, "the scan from the laser's pose")
    assert math.isclose(sc["pose"]["x"], 1.0, abs_tol=1e-12) and math.isclose(sc["pose"]["theta"], math.pi / 2)
    base = dict(sc, pose={"x": 1.0, "y": 1.4, "theta": math.pi / 2})
    # every point is shifted by exactly the offset, turned with the robot: 0.1 m along map +y
    assert np.allclose(_points(sc) - _points(base), [0.0, 0.1], atol=1e-12)

    sc = wait_for(lambda: scan_in("laser_rear", 1.2), 10, "the scan from the rear laser's pose")
    assert math.isclose(sc["pose"]["x"], 1.0, abs_tol=1e-12) and math.isclose(sc["pose"]["theta"], -math.pi / 2)
    # a ray straight ahead of the rear laser (angle 0, 2 m) points backwards: map (1, 1.2 - 2)
    assert np.allclose(_points(sc)[1], [1.0, -0.8], atol=1e-12)

    # a laser frame without a transform is drawn from the base
    sc = wait_for(lambda: scan_in("base_scan", 1.4), 10, "the scan without a transform")
    assert math.isclose(sc["pose"]["theta"], math.pi / 2)


def test_the_service_is_listed_as_a_subscriber_of_the_robots_topics(served):
    server, node = served
    wait_for(lambda: (_drive(node, 1) or True) and server.http.get("/api/robots/tb3_0").status_code == 200,
             20, "the ROS 2 robot to appear")
    from backend.adapters.ros2.decode import TOPICS

    def subs():
        replies = node.session.liveliness().get(rz.liveliness_selector(DOMAIN), timeout=5)
        ents = [rz.parse_token(str(rep.ok.key_expr)) for rep in replies if rep.ok is not None]
        out = {e.topic: e for e in ents if e.kind == "MS" and e.node_name == "abhsmc_service"}
        return len(out) == len(TOPICS) and out

    ms = wait_for(subs, 10, "the service's subscription tokens")
    through = ms["/tb3_0/navigate_through_poses/_action/status"]
    assert through.ros_type == rm.GOAL_STATUS_ARRAY and through.qos == rz.Qos(durability=1, depth=1)
    assert ms["/tb3_0/navigate_through_poses/_action/feedback"].ros_type == rm.NAV_THROUGH_POSES_FEEDBACK
    assert set(ms) == {f"/tb3_0/{name}" for name in TOPICS}
    assert ms["/tb3_0/odom"].ros_type == rm.ODOMETRY and ms["/tb3_0/odom"].type_hash == rm.type_hash(rm.ODOMETRY)
    assert ms["/tb3_0/odom"].qos == rz.Qos()
    status = ms["/tb3_0/navigate_to_pose/_action/status"]
    assert status.ros_type == rm.GOAL_STATUS_ARRAY and status.qos == rz.Qos(durability=1, depth=1)
    fb = ms["/tb3_0/navigate_to_pose/_action/feedback"]
    assert fb.ros_type == rm.NAV_TO_POSE_FEEDBACK and fb.type_hash == rz.NO_TYPE_HASH
    assert ms["/tb3_0/scan"].qos.reliability == 2 and ms["/tb3_0/tf_static"].qos.durability == 1
    assert len({e.entity_id for e in ms.values()}) == len(TOPICS)  # one entity each


def test_exports_keep_the_ros2_robots_frames_and_transforms_as_received(served, tmp_path):
    """A robot that sends odometry in ``odom`` with child ``base_footprint``, ``map -> odom`` on tf and
    ``base_footprint -> base_link`` on tf_static: its MCAP export, read by rosbags with the Jazzy and
    Humble type stores and by mcap-ros2-support, holds /odom in odom -> base_footprint with the poses as sent, those two
    transforms as sent, and no ``map -> base_link`` the robot never sent."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    server, node = served
    node.publish("tf_static", rm.tf_message([rm.Transform2D("base_footprint", "base_link", 0.0, 0.0, 0.0, 0.0)]))

    def drive(n, t0):
        node.publish("tf", rm.tf_message([rm.Transform2D("map", "odom", 1.0, 0.5, math.pi / 2, t0)]))
        time.sleep(0.05)
        for i in range(n):
            node.publish("odom", rm.odometry(0.1 * i, 0.0, 0.0, 0.2, 0.05, t0 + 0.1 * i,
                                             child_frame_id="base_footprint"))
            time.sleep(0.01)

    wait_for(lambda: (drive(2, 50.0) or True) and server.http.get("/api/robots/tb3_0").status_code == 200,
             20, "the ROS 2 robot to appear")
    t_start = time.time()  # the frames of the drive below may be stored after its first samples
    drive(10, 100.0)
    s = wait_for(lambda: (d := _get(server, "/api/robots/tb3_0/telemetry", start_s=t_start, fields="x_m"))
                 ["series"]["x_m"]["n"] >= 10 and d, 10, "telemetry rows")
    assert np.allclose(s["series"]["x_m"]["v"], 1.0)  # the live view and history stay in the map frame
    r = server.http.get("/api/robots/tb3_0/export.mcap", params={"start_s": t_start})
    assert r.status_code == 200, r.text
    path = tmp_path / "tb3_0.mcap"
    path.write_bytes(r.content)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    readers = []
    for store in (Stores.ROS2_JAZZY, Stores.ROS2_HUMBLE):
        with AnyReader([path], default_typestore=get_typestore(store)) as reader:
            got: dict[str, list] = {}
            for c, _t, raw in reader.messages(connections=[c for c in reader.connections
                                                           if c.topic in ("/odom", "/tf", "/tf_static")]):
                got.setdefault(c.topic, []).append(reader.deserialize(raw, c.msgtype))
        readers.append(got)
    with path.open("rb") as f:  # mcap-ros2-support: decodes from the definitions in the file alone
        got = {}
        for _s, c, _m, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/odom", "/tf", "/tf_static"]):
            got.setdefault(c.topic, []).append(msg)
        readers.append(got)
    for got in readers:
        odom = got["/odom"]
        assert len(odom) == 10
        assert {(m.header.frame_id, m.child_frame_id) for m in odom} == {("odom", "base_footprint")}
        assert np.allclose([m.pose.pose.position.x for m in odom], [0.1 * i for i in range(10)], atol=1e-9)
        assert np.allclose([m.pose.pose.position.y for m in odom], 0.0, atol=1e-9)
        assert np.allclose([m.pose.pose.orientation.z for m in odom], 0.0, atol=1e-9)  # yaw 0 in odom
        tf = [t for m in got["/tf"] for t in m.transforms]
        assert {(t.header.frame_id, t.child_frame_id) for t in tf} == {("map", "odom")}
        t = tf[0].transform
        assert (t.translation.x, t.translation.y) == pytest.approx((1.0, 0.5))
        assert 2 * math.atan2(t.rotation.z, t.rotation.w) == pytest.approx(math.pi / 2)
        static = [(t.header.frame_id, t.child_frame_id) for m in got["/tf_static"] for t in m.transforms]
        assert static == [("base_footprint", "base_link")]
