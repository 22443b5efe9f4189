"""Websocket /ws: snapshot then live, rate limit with trailing delivery, slow-client isolation, auth."""

from __future__ import annotations

import base64
import json
import os
import socket
import time

import pytest
from service_support import LiveServer, connect_robot, small_grid
from support import wait_for
from websockets.sync.client import connect

from protocol.messages import Gains, Path, Pose2D, Status, Telemetry


def _recv_until(ws, pred, timeout=10.0):
    got = []
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            msg = json.loads(ws.recv(timeout=max(0.01, deadline - time.time())))
        except TimeoutError:
            break
        got.append(msg)
        if pred(msg):
            return got
    raise AssertionError(f"condition not met; received types {[m['type'] for m in got][-20:]}")


def _publish(live, robot, samples):
    before = live.parts.storage.count_telemetry(robot.robot_id)
    for s in samples:
        robot.put("telemetry", s)
    wait_for(lambda: live.parts.storage.count_telemetry(robot.robot_id) >= before + len(samples), 10, "commit")


def test_snapshot_then_live_without_duplicates(live, robot_factory):
    robot = robot_factory("ws1", small_grid())
    wait_for(lambda: live.parts.latest.get("ws1", "map") is not None, 10, "map")
    robot.put("gains", Gains(controller_id="abhsmc", values={"c1": 50.0}))
    robot.put("plan/global", Path(kind="global", poses=[Pose2D(x=0, y=0), Pose2D(x=2, y=1)]))
    robot.put("status", Status(nav_state="following", controller_id="abhsmc", kind="sim"))
    now = time.time()
    _publish(live, robot, [Telemetry(seq=i, t_robot_s=i * 0.02, t_wall_s=now - 1 + i * 0.01, v_mps=0.01 * i)
                           for i in range(50)])
    wait_for(lambda: live.parts.latest.get("ws1", "plan/global") is not None
             and live.parts.latest.get("ws1", "status").nav_state == "following", 5, "plan+status")
    with connect(live.ws_url, open_timeout=5) as ws:
        hello = json.loads(ws.recv(timeout=5))
        assert hello["type"] == "hello" and "ws1" in [r["robot_id"] for r in hello["robots"]]
        ws.send(json.dumps({"type": "subscribe", "robots": ["ws1"], "snapshot_s": 30}))
        msgs = _recv_until(ws, lambda m: m["type"] == "snapshot")
        assert msgs[-2]["type"] == "subscribed" and msgs[-2]["snapshots"] == ["ws1"]
        snap = msgs[-1]
        assert snap["robot"]["robot_id"] == "ws1" and snap["status"]["nav_state"] == "following"
        assert snap["gains"]["values"] == {"c1": 50.0}
        assert [p["x"] for p in snap["plans"]["global"]["poses"]] == [0.0, 2.0] and snap["plans"]["local"] is None
        assert snap["map"]["info"]["width"] == 8 and len(snap["map"]["data"]) == 48
        seqs = [s["seq"] for s in snap["telemetry"]]
        assert seqs[-50:] == list(range(50))
        assert snap["telemetry"][-1]["v_mps"] == pytest.approx(0.49)
        # live: new samples arrive once, in order, none of the snapshot's again
        robot.put("telemetry", Telemetry(seq=50, t_robot_s=1.0, v_mps=0.5))
        live_msgs = _recv_until(ws, lambda m: m["type"] == "telemetry")
        tel = live_msgs[-1]
        assert tel["robot_id"] == "ws1" and tel["source"] == "zenoh" and tel["sample"]["seq"] == 50
        assert tel["sample"]["v_mps"] == 0.5
        robot.put("status", Status(nav_state="goal_reached", controller_id="abhsmc"))
        got = _recv_until(ws, lambda m: m["type"] == "status")
        assert got[-1]["status"]["nav_state"] == "goal_reached"
        ev = _recv_until(ws, lambda m: m["type"] == "event")
        assert ev[-1]["event"]["kind"] == "nav_state" and ev[-1]["event"]["detail"] == {
            "from": "following", "to": "goal_reached"}
        ws.send(json.dumps({"type": "ping", "id": 7}))
        assert _recv_until(ws, lambda m: m["type"] == "pong")[-1]["id"] == 7
        ws.send("not json")
        assert "invalid JSON" in _recv_until(ws, lambda m: m["type"] == "error")[-1]["message"]
        ws.send(json.dumps({"type": "subscribe", "robots": ["bad id"]}))
        assert "invalid robot id" in _recv_until(ws, lambda m: m["type"] == "error")[-1]["message"]


def test_compressed_map_and_wildcard_subscription(live, robot_factory):
    robot_factory("ws2", small_grid())
    wait_for(lambda: live.parts.latest.get("ws2", "map") is not None, 10, "map")
    with connect(live.ws_url + "?robots=*", open_timeout=5) as ws:
        msgs = _recv_until(ws, lambda m: m["type"] == "snapshot" and m["robot_id"] == "ws2")
        assert msgs[-1]["map"]["info"]["height"] == 6
        ws.send(json.dumps({"type": "subscribe", "robots": ["ws2"], "map_encoding": "zlib_b64"}))
    with connect(live.ws_url, open_timeout=5) as ws:
        ws.send(json.dumps({"type": "subscribe", "robots": ["ws2"], "map_encoding": "zlib_b64"}))
        snap = _recv_until(ws, lambda m: m["type"] == "snapshot")[-1]
        import zlib

        cells = zlib.decompress(base64.b64decode(snap["map"]["data_zlib_b64"]))
        assert len(cells) == 48 and cells[2 * 8 + 3] == 100


def test_rate_limit_delivers_last_sample(live, robot_factory):
    robot = robot_factory("ws3")
    with connect(live.ws_url + "?robots=ws3", open_timeout=5) as ws:
        _recv_until(ws, lambda m: m["type"] == "snapshot")
        t0 = time.time()
        for i in range(60):  # 60 samples in ~0.3 s = 200 Hz, limit 30 Hz per robot
            robot.put("telemetry", Telemetry(seq=1000 + i, t_robot_s=i * 0.005))
            time.sleep(0.005)
        got = _recv_until(ws, lambda m: m["type"] == "telemetry" and m["sample"]["seq"] == 1059, timeout=5)
        elapsed = time.time() - t0
        tel = [m for m in got if m["type"] == "telemetry"]
        seqs = [m["sample"]["seq"] for m in tel]
        assert seqs == sorted(seqs) and seqs[-1] == 1059  # the newest one always arrives
        assert len(tel) <= 30 * elapsed + 2, (len(tel), elapsed)
        assert len(tel) < 60
    # all 60 are stored regardless of the live rate limit
    wait_for(lambda: live.parts.storage.count_telemetry("ws3") == 60, 5, "stored")


def _raw_ws_that_never_reads(port: int, path: str) -> socket.socket:
    """A websocket client that completes the handshake and then never reads (tiny receive buffer)."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(1)
    assert b" 101 " in head.split(b"\r\n")[0]
    return s


@pytest.mark.slow
def test_slow_client_is_dropped_and_never_delays_others(tmp_path):
    """A client that stops reading fills its queue, is disconnected (1013) after sustained overflow; a
    reading client meanwhile receives every sample with nothing dropped."""
    import threading

    srv = LiveServer(tmp_path, ws_telemetry_hz=0, ws_queue=512, ws_overflow_s=1.0)
    robot = None
    try:
        robot = connect_robot(srv, "slow1")
        slow = _raw_ws_that_never_reads(srv.port, "/ws?robots=slow1")
        with connect(srv.ws_url + "?robots=slow1", open_timeout=5, max_queue=None) as fast:
            _recv_until(fast, lambda m: m["type"] == "snapshot")
            wait_for(lambda: len(srv.parts.hub.clients) == 2, 5, "two clients")
            fast_id = max(c.id for c in srv.parts.hub.clients)
            pad = {f: 98.7654321012345 for f in ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "x_r_m", "y_r_m",
                                               "theta_r_rad", "v_r_mps", "omega_r_radps", "e_x_m", "e_y_m")}
            seqs: list[int] = []
            stop = threading.Event()

            def reader():
                while not stop.is_set():
                    try:
                        m = json.loads(fast.recv(timeout=0.2))
                    except TimeoutError:
                        continue
                    if m["type"] == "telemetry":
                        seqs.append(m["sample"]["seq"])

            th = threading.Thread(target=reader, daemon=True)
            th.start()
            n = 0
            deadline = time.time() + 30
            while time.time() < deadline and len(srv.parts.hub.clients) == 2:
                for _ in range(20):
                    robot.put("telemetry", Telemetry(seq=n, t_robot_s=n * 0.001, **pad))
                    n += 1
                time.sleep(0.004)
            assert len(srv.parts.hub.clients) == 1, srv.parts.hub.stats()
            wait_for(lambda: len(seqs) >= n, 10, "the fast client to receive every sample")
            stop.set()
            th.join(2)
            assert seqs == list(range(n))
            fast_stats = [c for c in srv.parts.hub.stats()["per_client"] if c["id"] == fast_id][0]
            assert fast_stats["dropped"] == 0
        slow.close()
    finally:
        if robot is not None:
            robot.close()  # zenoh callback threads are not daemons: close or the interpreter waits at exit
        srv.stop()


def test_hub_serialises_once_for_all_clients(live, robot_factory):
    """The same string object is queued for every subscribed client."""
    import asyncio

    hub = live.parts.hub
    robot_factory("ws4")

    async def check():
        sent: list[list[str]] = [[], [], []]
        clients = []
        for i in range(3):
            async def send(text, i=i):
                sent[i].append(text)
            c = hub.add_client(send)
            c.robots.add("ws4")
            c.rate_hz = 0
            clients.append(c)
        hub.publish_telemetry("ws4", {"t_robot_s": 1.0, "seq": 5}, "zenoh")
        texts = [c.telemetry[0] for c in clients]
        for c in clients:
            hub.remove_client(c)
        return texts

    texts = asyncio.run_coroutine_threadsafe(check(), hub.loop).result(5)
    assert texts[0] is texts[1] is texts[2]
    assert json.loads(texts[0])["sample"] == {"t_robot_s": 1.0, "seq": 5, "robot_id": "ws4"}


def test_viewer_token_on_websocket(tmp_path):
    """With a viewer token set, a socket reads after its first message {"type": "auth", "token"} (or an
    Authorization header); a missing, wrong or late token closes it with 4401, and a token in the URL is
    refused even when it is right."""
    srv = LiveServer(tmp_path, viewer_token="view-secret", zenoh_enabled=False)
    try:
        from websockets.exceptions import ConnectionClosed

        def refused(ws, first=None):
            if first is not None:
                ws.send(first)
            with pytest.raises(ConnectionClosed) as ei:
                ws.recv(timeout=15)
            return ei.value.rcvd.code, ei.value.rcvd.reason

        with connect(srv.ws_url, open_timeout=5) as ws:
            code, reason = refused(ws, json.dumps({"type": "subscribe", "robots": ["*"]}))
            assert code == 4401 and "first message must be" in reason
        with connect(srv.ws_url, open_timeout=5) as ws:
            code, reason = refused(ws, json.dumps({"type": "auth", "token": "nope"}))
            assert code == 4401 and "wrong viewer token" in reason
        with connect(srv.ws_url, open_timeout=5) as ws:
            code, reason = refused(ws, json.dumps({"type": "auth"}))
            assert code == 4401 and "missing viewer token" in reason
        with connect(srv.ws_url, open_timeout=5) as ws:
            code, reason = refused(ws, "not json" * 10_000)
            assert code == 4401
        with connect(srv.ws_url + "?token=view-secret", open_timeout=5) as ws:
            code, reason = refused(ws)
            assert code == 4401 and "tokens in URLs are refused" in reason
        with connect(srv.ws_url, open_timeout=5) as ws:
            ws.send(json.dumps({"type": "auth", "token": "view-secret"}))
            assert json.loads(ws.recv(timeout=5))["type"] == "hello"
        # the dashboard sends the token it holds, often the control token: that reads too
        control = srv.control()["Authorization"].split(" ", 1)[1]
        with connect(srv.ws_url, open_timeout=5) as ws:
            ws.send(json.dumps({"type": "auth", "token": control}))
            assert json.loads(ws.recv(timeout=5))["type"] == "hello"
        # a client that can set headers needs no auth message
        with connect(srv.ws_url, open_timeout=5, additional_headers={"Authorization": "Bearer view-secret"}) as ws:
            assert json.loads(ws.recv(timeout=5))["type"] == "hello"
    finally:
        srv.stop()


def test_open_reading_websocket_ignores_auth_and_refuses_url_tokens(live):
    """Reading open (no viewer token): hello at once; the page's auth message changes nothing; a token in
    the URL is still refused so it never reaches a log."""
    from websockets.exceptions import ConnectionClosed

    with connect(live.ws_url, open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=5))["type"] == "hello"
        ws.send(json.dumps({"type": "auth", "token": "anything"}))
        ws.send(json.dumps({"type": "ping", "id": 7}))
        assert json.loads(ws.recv(timeout=5)) == {"type": "pong", "server_time_s": pytest.approx(time.time(), abs=60),
                                                  "id": 7}
    with connect(live.ws_url + "?robots=r1&access_token=x", open_timeout=5) as ws:
        with pytest.raises(ConnectionClosed) as ei:
            ws.recv(timeout=5)
        assert ei.value.rcvd.code == 4401


def test_a_websocket_on_another_path_gets_404_naming_the_stream(live):
    """A client pointed at the wrong path (the page's address, an API route) is told where the stream is,
    not answered an empty 403."""
    from websockets.exceptions import InvalidStatus

    base = live.ws_url.rsplit("/ws", 1)[0]
    for path in ("/", "/api/robots", "/robots/r1.json", "/ws/extra"):
        with pytest.raises(InvalidStatus) as ei:
            connect(base + path, open_timeout=5)
        response = ei.value.response
        assert response.status_code == 404, (path, response.status_code)
        detail = json.loads(response.body)["detail"]
        assert detail.startswith(f"no websocket at {path}:") and "websocket /ws" in detail, detail


def test_bad_client_messages_get_their_refusal_and_the_socket_stays_usable(live, robot_factory):
    """Over a real socket: each bad message is answered by one ``error`` with the text of its field (the
    models of protocol.live), nothing is subscribed by a refused subscribe, and good messages still work."""
    robot_factory("wsbad1")
    hint = "use auth, subscribe, unsubscribe or ping"
    cases = [
        (b"\x00binary", "binary frames are not read: send each message as a JSON text frame"),
        ("x" * 70_000, "message too large: 70000 characters, the limit is 65536; send shorter messages "
                       "(e.g. fewer robot ids per subscribe)"),
        ("{", 'invalid JSON at line 1 column 2: send one JSON object per text frame, e.g. {"type": "ping"}'),
        ("[" * 20_000 + "]" * 20_000, 'JSON nested more than 32 levels deep; at most 32 levels are accepted: send '
                                      'one JSON object per text frame, e.g. {"type": "ping"}'),
        ("[1]", 'messages must be JSON objects with a "type", got [1]; ' + hint),
        ("{}", 'a message needs a "type": ' + hint),
        ('{"type": "goal", "x_m": 1}', 'unknown message type "goal"; ' + hint),
        ('{"type": "subscribe", "robots": 5}',
         "subscribe: 'robots' must be a list of at most 1000 robot ids, or [\"*\"] for all, got 5"),
        ('{"type": "subscribe", "robots": ["wsbad1", "../x"]}',
         'subscribe: invalid robot id(s) ["../x"]: use 1 to 64 characters of letters, digits, \'_\' or \'-\', '
         "starting with a letter or digit (e.g. 'robot1'), or \"*\" for all"),
        ('{"type": "subscribe", "robots": ["wsbad1"], "snapshot_s": NaN}',
         "subscribe: snapshot_s must be a number in [0, 3600] (seconds of telemetry in the snapshot; leave it out "
         "for the default), got NaN"),
        ('{"type": "subscribe", "robots": ["wsbad1"], "map_encoding": "gzip"}',
         "subscribe: map_encoding must be 'list' or 'zlib_b64', got \"gzip\""),
        ('{"type": "unsubscribe", "robots": 7}',
         "unsubscribe: 'robots' must be a list of robot ids or [\"*\"] for all, got 7"),
        ('{"type": "auth", "token": 5}',
         "auth: token must be a string of 1 to 4096 characters (the viewer or control token), got 5"),
    ]
    with connect(live.ws_url, open_timeout=5, max_size=None) as ws:
        assert json.loads(ws.recv(timeout=5))["type"] == "hello"
        for i, (frame, text) in enumerate(cases):
            ws.send(frame)
            ws.send(json.dumps({"type": "ping", "id": i}))
            got = _recv_until(ws, lambda m, i=i: m["type"] == "pong" and m["id"] == i)
            assert [m for m in got if m["type"] != "pong"] == [{"type": "error", "message": text}], frame[:60]
        ws.send(json.dumps({"type": "unsubscribe", "robots": ["nobody"]}))
        assert json.loads(ws.recv(timeout=5)) == {"type": "subscribed", "robots": []}  # no refused subscribe took
        ws.send(json.dumps({"type": "subscribe", "robots": "wsbad1", "snapshot_s": 0, "ignored": True}))
        got = _recv_until(ws, lambda m: m["type"] == "snapshot")
        assert got[0] == {"type": "subscribed", "robots": ["wsbad1"], "snapshots": ["wsbad1"], "unknown": []}
        assert got[-1]["robot_id"] == "wsbad1" and got[-1]["map_encoding"] == "list"
        ws.send(json.dumps({"type": "unsubscribe", "robots": "*"}))
        assert _recv_until(ws, lambda m: m["type"] == "subscribed")[-1] == {"type": "subscribed", "robots": []}
    with connect(live.ws_url + "?robots=wsbad1,bad%20id", open_timeout=5) as ws:
        got = _recv_until(ws, lambda m: m["type"] == "error")
        assert got[-1]["message"].startswith('?robots=: subscribe: invalid robot id(s) ["bad id"]: use 1 to 64')


def test_first_message_auth_with_a_malformed_token_is_closed_with_what_is_wrong(tmp_path):
    """A viewer token is set: an auth message whose token is not a string of 1..4096 characters closes
    the socket with 4401 and the field's refusal; a first message of another type keeps its own reason."""
    from websockets.exceptions import ConnectionClosed

    srv = LiveServer(tmp_path, viewer_token="view-secret", zenoh_enabled=False)
    try:
        for first, reason in [
            ({"type": "auth", "token": 5},
             "auth: token must be a string of 1 to 4096 characters (the viewer or control token), got 5"),
            ({"type": "auth", "token": "v" * 5000},
             "auth: token must be a string of 1 to 4096 characters (the viewer or control token), got 5000 characters"),
            ({"type": "ping"}, "the first message must be {\"type\": \"auth\", \"token\": ...} (reading needs the "
                               "viewer token)"),
        ]:
            with connect(srv.ws_url, open_timeout=5) as ws:
                ws.send(json.dumps(first))
                with pytest.raises(ConnectionClosed) as ei:
                    ws.recv(timeout=15)
                assert (ei.value.rcvd.code, ei.value.rcvd.reason) == (4401, reason)
        with connect(srv.ws_url, open_timeout=5) as ws:
            ws.send(json.dumps({"type": "auth", "token": "view-secret", "client": "newer page"}))
            assert json.loads(ws.recv(timeout=5))["type"] == "hello"
    finally:
        srv.stop()


def test_subscribe_during_publishing_has_no_gap_and_no_duplicate(tmp_path):
    """Snapshot (from the in-memory ring) + live messages = every sample exactly once, in order."""
    import threading


    srv = LiveServer(tmp_path, ws_telemetry_hz=0, ws_queue=5000)
    robot = None
    try:
        robot = connect_robot(srv, "gap1")
        n_total = 600
        started = threading.Event()

        def publish():
            for i in range(n_total):
                robot.put("telemetry", Telemetry(seq=i, t_robot_s=i * 0.002))
                if i == 100:
                    started.set()
                time.sleep(0.002)

        th = threading.Thread(target=publish)
        th.start()
        started.wait(10)
        with connect(srv.ws_url, open_timeout=5, max_queue=None) as ws:
            ws.send(json.dumps({"type": "subscribe", "robots": ["gap1"], "snapshot_s": 60}))
            msgs = _recv_until(ws, lambda m: m["type"] == "telemetry" and m["sample"]["seq"] == n_total - 1,
                               timeout=30)
        th.join()
        snap = [m for m in msgs if m["type"] == "snapshot"][0]
        snap_seqs = [s["seq"] for s in snap["telemetry"]]
        live_seqs = [m["sample"]["seq"] for m in msgs if m["type"] == "telemetry"]
        assert snap_seqs and snap_seqs[0] == 0 and 100 <= snap_seqs[-1] < n_total - 1
        assert snap_seqs + live_seqs == list(range(n_total))
    finally:
        if robot is not None:
            robot.close()
        srv.stop()


def test_full_queue_drops_oldest_telemetry_never_status_or_events():
    """A client's outbox (no event loop needed): telemetry beyond the queue length drops the oldest
    samples and says how many; status/event messages queued meanwhile are all kept and sent first; an
    overflow that lasts longer than ws_overflow_s disconnects with 1013."""
    from types import SimpleNamespace

    from backend.core.outbox import Client

    settings = SimpleNamespace(ws_queue=4, ws_telemetry_hz=0.0, ws_overflow_s=1.0)
    c = Client(SimpleNamespace(settings=settings, loop=None), send_text=None, client_id=1)
    c.robots.add("r1")
    for i in range(10):
        c.offer_telemetry("r1", i, f"t{i}", now=0.0)
        if i % 3 == 0:
            c.offer_control(f"status{i}", "r1")
            c.offer_control(f"event{i}", "r1")
    assert not c.closed and c.dropped == 6
    out = []
    while (text := c._next()) is not None:
        out.append(text)
    controls = [f"{k}{i}" for i in (0, 3, 6, 9) for k in ("status", "event")]
    assert out == [*controls, json.dumps({"type": "dropped", "telemetry_dropped": 6}, separators=(",", ":")),
                   "t6", "t7", "t8", "t9"]
    # overflowing again, continuously for more than ws_overflow_s: disconnected
    for i in range(10, 20):
        c.offer_telemetry("r1", i, f"t{i}", now=0.5)
    assert not c.closed
    c.offer_telemetry("r1", 20, "t20", now=1.6)
    assert c.closed and c.close_code == 1013 and "overflowed" in c.close_reason


def test_a_websocket_outlives_the_request_body_time_out(tmp_path):
    """The upgrade request's h11 state stays in "body" after the switch to the websocket protocol; the HTTP
    protocol's body time-out once fired on it anyway and wrote a 408 into the open websocket, which the
    client read as a broken frame. A socket stays open (and usable) well past that time-out."""
    srv = LiveServer(tmp_path, body_timeout_s=0.5)
    try:
        with connect(srv.ws_url, additional_headers={"Origin": srv.url}) as ws:
            assert json.loads(ws.recv(5))["type"] == "hello"
            ws.send(json.dumps({"type": "subscribe", "robots": ["r1"]}))
            assert json.loads(ws.recv(5))["type"] == "subscribed"
            time.sleep(2.0)  # four body time-outs
            ws.send(json.dumps({"type": "subscribe", "robots": ["r2"]}))
            reply = json.loads(ws.recv(5))
            assert reply["type"] == "subscribed" and "r2" in reply["robots"], reply
    finally:
        srv.stop()


def test_a_subscription_holds_at_most_1000_ids_across_its_messages(live):
    """Each subscribe may name 1000 ids; adding them up over several messages is refused the same way (one
    client had reached 183,000 ids, each reply listing them all)."""
    from protocol.live import MAX_SUBSCRIBE_ROBOTS

    with connect(live.ws_url, open_timeout=5) as ws:
        json.loads(ws.recv(timeout=5))  # hello
        ws.send(json.dumps({"type": "subscribe", "robots": [f"d{j}" for j in range(600)], "snapshot_s": 0}))
        first = _recv_until(ws, lambda m: m["type"] == "subscribed")[-1]
        assert len(first["robots"]) == 600
        ws.send(json.dumps({"type": "subscribe", "robots": [f"d{j}" for j in range(300, 1100)], "snapshot_s": 0}))
        err = _recv_until(ws, lambda m: m["type"] == "error")[-1]
        assert f"at most {MAX_SUBSCRIBE_ROBOTS} robot ids: it has 600, this subscribe adds 500" in err["message"]
        ws.send(json.dumps({"type": "subscribe", "robots": [f"d{j}" for j in range(300, 1000)], "snapshot_s": 0}))
        again = _recv_until(ws, lambda m: m["type"] == "subscribed")[-1]
        assert len(again["robots"]) == 1000  # up to the cap it is taken


def test_a_websocket_message_far_over_the_limit_is_closed_before_it_is_held_whole(live):
    """The transport takes at most WS_MAX_MESSAGE_BYTES of one message (instead of 16 MiB, inflated): a
    longer one closes the socket with 1009, a message just over the app's 64 Ki characters gets its error."""
    from websockets.exceptions import ConnectionClosed

    from backend.http11 import WS_MAX_MESSAGE_BYTES

    with connect(live.ws_url, open_timeout=5, max_size=None) as ws:
        json.loads(ws.recv(timeout=5))
        ws.send("x" * (64 * 1024 + 10))
        err = _recv_until(ws, lambda m: m["type"] == "error")[-1]
        assert "message too large" in err["message"]
        ws.send("y" * (WS_MAX_MESSAGE_BYTES + 1))
        with pytest.raises(ConnectionClosed) as ei:
            while True:
                ws.recv(timeout=5)
    assert ei.value.rcvd is not None and ei.value.rcvd.code == 1009, ei.value
