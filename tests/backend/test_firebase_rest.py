"""Firebase RTDB REST compatibility over a real server (uvicorn with the service's Title-Case HTTP protocol) and a real SQLite file.

Each case states the request and the response Firebase gives (status, exact body), and what the tree
holds afterwards.
"""

from __future__ import annotations

import json
import sqlite3

import httpx
import pytest
from service_support import AppServer as LiveServer
from service_support import EspClient

from backend.adapters.firebase.pushid import PUSH_CHARS, decode_timestamp

TOKEN = "fb-test-token"


def make_app(data_dir, keepalive_s=30.0, **overrides):
    """The real service app (zenoh off) on a data directory; the Firebase keep-alive shortened for tests."""
    from backend.app import create_app
    from backend.core.settings import Settings

    settings = Settings(data_dir=data_dir, zenoh_enabled=False, ingest_token=TOKEN, control_token="control",
                        retention_days=0, firebase_keepalive_s=keepalive_s, **overrides)
    return create_app(settings)


def stored_samples(db_path):
    """(robot_id, sample) of the telemetry rows the Firebase path stored, oldest first."""
    from backend.core.storage import TELEMETRY_COLUMNS

    conn = sqlite3.connect(db_path)
    try:
        rows = conn.execute(f"SELECT {', '.join(TELEMETRY_COLUMNS)} FROM telemetry WHERE source = 'firebase' "
                            "ORDER BY rowid").fetchall()
    finally:
        conn.close()
    return [(r[0], {k: v for k, v in zip(TELEMETRY_COLUMNS, r, strict=True) if v is not None}) for r in rows]


@pytest.fixture()
def server(tmp_path):
    app = make_app(tmp_path)
    with LiveServer(app) as srv:
        srv.db = tmp_path / "abhsmc.sqlite3"
        srv.app = app
        yield srv


@pytest.fixture()
def client(server):
    with httpx.Client(base_url=server.url, params={"auth": TOKEN}, timeout=10) as c:
        yield c


def put(client, path, body, **kw):
    return client.put(f"{path}.json", content=json.dumps(body), **kw)


def tree(client, path=""):
    r = client.get(f"{path}.json")
    assert r.status_code == 200
    return r.json()


# (case, method, path, body, extra params, expected status, expected exact body or None, tree afterwards)
CASES = [
    ("PUT writes and echoes", "PUT", "/a", {"x": 1, "y": {"z": True}}, {}, 200, b'{"x":1,"y":{"z":true}}',
     {"a": {"x": 1, "y": {"z": True}}, "base": {"a": 1, "b": 2}}),
    ("PUT replaces", "PUT", "/base", {"c": 3}, {}, 200, b'{"c":3}', {"base": {"c": 3}}),
    ("PATCH merges", "PATCH", "/base", {"b": 20, "d": 4}, {}, 200, b'{"b":20,"d":4}',
     {"base": {"a": 1, "b": 20, "d": 4}}),
    ("PATCH multi-path", "PATCH", "", {"base/a": None, "other/k": "v"}, {}, 200, b'{"base/a":null,"other/k":"v"}',
     {"base": {"b": 2}, "other": {"k": "v"}}),
    ("DELETE answers null", "DELETE", "/base", None, {}, 200, b"null", None),
    ("PUT null deletes", "PUT", "/base/a", None, {}, 200, b"null", {"base": {"b": 2}}),
    ("PUT array stays array", "PUT", "/arr", [1, 2, 3], {}, 200, b"[1,2,3]", {"arr": [1, 2, 3], "base": {"a": 1, "b": 2}}),
    ("print=silent is 204", "PUT", "/base/c", 5, {"print": "silent"}, 204, b"", {"base": {"a": 1, "b": 2, "c": 5}}),
    ("print=pretty", "PUT", "/p", {"k": 1}, {"print": "pretty"}, 200, b'{\n  "k" : 1\n}', None),
    ("tolerated params", "PUT", "/q", 1, {"ns": "x", "timeout": "3s", "writeSizeLimit": "tiny", "format": "export"},
     200, b"1", None),
    ("invalid key", "PUT", "/base", {"a.b": 1}, {}, 400, None, {"base": {"a": 1, "b": 2}}),
    ("invalid path", "PUT", "/ba$e", 1, {}, 400, None, {"base": {"a": 1, "b": 2}}),
    ("orderBy needs JSON quoting", "GET", "/base", None, {"orderBy": "$key"}, 400, None, None),
    ("limit without orderBy", "GET", "/base", None, {"limitToFirst": "1"}, 400, None, None),
    ("query on a write", "PUT", "/base", 1, {"orderBy": '"$key"'}, 400, None, {"base": {"a": 1, "b": 2}}),
    ("orderBy $key limitToLast", "GET", "/base", None, {"orderBy": '"$key"', "limitToLast": "1"}, 200,
     b'{"b":2}', None),
    ("bad print value", "PUT", "/base", 1, {"print": "loud"}, 400, None, {"base": {"a": 1, "b": 2}}),
    ("shallow on a write", "PUT", "/base", 1, {"shallow": "true"}, 400, None, {"base": {"a": 1, "b": 2}}),
]


@pytest.mark.parametrize("case,method,path,body,params,status,expected,after", CASES, ids=[c[0] for c in CASES])
def test_expectation_table(client, case, method, path, body, params, status, expected, after):
    assert put(client, "/base", {"a": 1, "b": 2}).status_code == 200
    content = None if body is None and method in ("GET", "DELETE") else json.dumps(body)
    r = client.request(method, f"{path}.json", content=content, params={"auth": TOKEN, **params})
    assert r.status_code == status, r.text
    if expected is not None:
        assert r.content == expected
    if status >= 400:
        assert r.content.startswith(b'{\n  "error" : "') and r.content.rstrip().endswith(b'"\n}')
        assert r.headers["content-type"].startswith("application/json")
    if after is not None or case == "DELETE answers null":
        assert tree(client) == after


def test_get_absent_is_null_and_shallow(client):
    assert client.get("/nothing/here.json").content == b"null"
    put(client, "/s", {"obj": {"deep": {"x": 1}}, "num": 2, "str": "t"})
    assert client.get("/s.json", params={"auth": TOKEN, "shallow": "true"}).json() == {
        "obj": True, "num": True, "str": True}
    assert client.get("/s/num.json", params={"auth": TOKEN, "shallow": "true"}).json() == 2
    assert client.get("/s.json", params={"auth": TOKEN, "print": "silent"}).status_code == 204


def test_post_push_ids_compact_and_chronological(client):
    names = []
    for i in range(5):
        r = client.post("/list.json", content=json.dumps({"i": i}))
        assert r.status_code == 200
        assert r.content == b'{"name":"' + r.json()["name"].encode() + b'"}'
        names.append(r.json()["name"])
    assert all(len(n) == 20 and set(n) <= set(PUSH_CHARS) for n in names)
    assert names == sorted(names)
    listed = tree(client, "/list")
    assert list(listed) == names and [listed[n]["i"] for n in names] == list(range(5))


def test_server_timestamp(client):
    import time

    before = int(time.time() * 1000)
    r = put(client, "/ts", {"at": {".sv": "timestamp"}})
    after = int(time.time() * 1000)
    assert before <= r.json()["at"] <= after
    assert tree(client, "/ts/at") == r.json()["at"]
    name = client.post("/ts/list.json", content=b'{".sv":"timestamp"}').json()["name"]
    assert abs(decode_timestamp(name) - tree(client, f"/ts/list/{name}")) <= 5


def test_method_override(client):
    put(client, "/m", {"a": 1})
    r = client.post("/m.json", content=b'{"b":2}', headers={"X-HTTP-Method-Override": "PATCH"})
    assert r.status_code == 200 and r.json() == {"b": 2}
    assert tree(client, "/m") == {"a": 1, "b": 2}
    r = client.post("/m.json", content=b'{"c":3}', headers={"X-HTTP-Method-Override": "PUT"})
    assert tree(client, "/m") == {"c": 3}
    r = client.post("/m.json", params={"auth": TOKEN, "x-http-method-override": "DELETE"})
    assert r.content == b"null" and tree(client, "/m") is None
    r = client.put("/m.json", content=b"1", headers={"X-HTTP-Method-Override": "DELETE"})
    assert r.status_code == 400


def test_depth_limit(client):
    ok = 1
    for _ in range(31):
        ok = {"k": ok}
    assert put(client, "/d", ok).status_code == 200  # 1 + 31 = 32 levels
    too_deep = {"k": ok}
    r = put(client, "/d", too_deep)
    assert r.status_code == 400 and "32" in r.json()["error"]


def test_invalid_json_and_empty_body(client):
    for body in (b"{", b"NaN", b"", b"\xff\xfe"):
        r = client.put("/j.json", content=body)
        assert r.status_code == 400, body
        assert "error" in r.json()
    assert tree(client, "/j") is None


def test_auth(server):
    with httpx.Client(base_url=server.url, timeout=10) as c:
        for kw in ({}, {"params": {"auth": "wrong"}}, {"headers": {"Authorization": "Bearer wrong"}}):
            r = c.put("/x.json", content=b"1", **kw)
            assert r.status_code == 401
            assert r.content.startswith(b'{\n  "error" : "Permission denied')
        assert c.put("/x.json", content=b"1", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200
        assert c.get("/x.json").json() == 1  # reading is open when no viewer token is set


def test_body_over_1_mib_is_413(client):
    big = json.dumps({"k": "x" * (1024 * 1024)})
    r = client.put("/big.json", content=big)
    assert r.status_code == 413  # answered by the app's body-size middleware before the route runs
    assert "1048576" in r.json()["error"]  # Firebase's error member, which its client libraries read
    assert tree(client, "/big") is None


def test_tree_survives_restart(tmp_path):
    with LiveServer(make_app(tmp_path)) as srv, httpx.Client(base_url=srv.url, params={"auth": TOKEN}) as c:
        put(c, "/keep", {"a": [1, 2], "b": {"c": "x"}})
        c.patch("/keep.json", content=b'{"b/d": 2.5}')
        put(c, "/gone", 1)
        c.delete("/gone.json")
        put(c, "/prim", 7)
        put(c, "/prim/child", 8)  # a primitive replaced by an object
    with LiveServer(make_app(tmp_path)) as srv, httpx.Client(base_url=srv.url, params={"auth": TOKEN}) as c:
        assert tree(c) == {"keep": {"a": [1, 2], "b": {"c": "x", "d": 2.5}}, "prim": {"child": 8}}


def test_esp_client_reads_firebase_responses(server):
    """The Firebase-ESP-Client way: no Content-Type, keep-alive, case-sensitive header search."""
    esp = EspClient(server.port)
    try:
        r = esp.request("PUT", f"/robots/esp1/state.json?auth={TOKEN}", b'{"t":1.0,"v":0.25}')
        assert r["status"] == 200 and json.loads(r["body"]) == {"t": 1.0, "v": 0.25}
        assert r["content_type"].startswith("application/json")
        r = esp.request("POST", f"/robots/esp1/telemetry.json?auth={TOKEN}", b'{"t":1.02,"w":0.5}')
        assert r["status"] == 200 and len(json.loads(r["body"])["name"]) == 20
        r = esp.request("GET", f"/robots/esp1/state/v.json?auth={TOKEN}")
        assert r["status"] == 200 and r["body"] == b"0.25"
        r = esp.request("PUT", f"/robots/esp1/state/v.json?auth={TOKEN}&print=silent", b"0.5")
        assert r["status"] == 204 and r["body"] == b""
        r = esp.request("PUT", f"/bad$key.json?auth={TOKEN}", b"1")
        assert r["status"] == 400 and b'"error" : ' in r["body"]
    finally:
        esp.close()


# ------------------------------------------------------------------ telemetry side effects


def test_writes_under_robots_become_telemetry(server, client):
    r = client.post("/robots/r1/telemetry.json", content=b'{"t": 1.5, "v": 0.4, "vr": 0.5, "ex": 0.01}')
    assert r.status_code == 200
    r = put(client, "/robots/r1/state", {"t": 2.0, "v": 0.3, "dist": 4.0})
    assert r.status_code == 200
    r = client.patch("/robots/r1/state.json", content=b'{"t": 2.1, "w": 0.2}')
    assert r.status_code == 200
    r = put(client, "/robots/r1/state/t", 2.2)  # a leaf write re-emits the merged state
    assert r.status_code == 200
    got = stored_samples(server.db)
    assert [rid for rid, _ in got] == ["r1"] * 4
    s = [g for _, g in got]
    assert s[0]["t_robot_s"] == 1.5 and s[0]["v_mps"] == 0.4 and s[0]["v_r_mps"] == 0.5 and s[0]["e_x_m"] == 0.01
    assert s[1] == {**s[1], "t_robot_s": 2.0, "v_mps": 0.3, "distance_to_goal_m": 4.0}
    assert s[2]["t_robot_s"] == 2.1 and s[2]["v_mps"] == 0.3 and s[2]["omega_radps"] == 0.2
    assert s[3]["t_robot_s"] == 2.2 and s[3]["omega_radps"] == 0.2
    assert all(x["robot_id"] == "r1" for x in s)
    live, _ = server.app.state.hub.recent_telemetry("r1", 0.0)
    assert [p["t_robot_s"] for p in live] == [1.5, 2.0, 2.1, 2.2]
    assert server.app.state.registry.known("r1")


@pytest.mark.parametrize(
    "method,path,body,field",
    [
        ("POST", "/robots/r1/telemetry", b'{"t": 1, "v": "fast"}', "v"),
        ("POST", "/robots/r1/telemetry", b'{"t": 1, "v": NaN}', "v"),
        ("POST", "/robots/r1/telemetry", b'{"t": "later", "v": 1}', "t"),
        ("PUT", "/robots/r1/state", b'{"t": 1, "dist": -2}', "dist"),
        ("PUT", "/robots/r1/state", b'{"t": 1, "battery": 3}', "battery"),
        ("PATCH", "/robots", b'{"r1/state/t": 1, "r1/state/w": Infinity}', "w"),
    ],
)
def test_invalid_telemetry_is_422_and_stores_nothing(server, client, method, path, body, field):
    r = client.request(method, f"{path}.json", content=body)
    assert r.status_code == 422, r.text
    assert r.content.startswith(b'{\n  "error" : ') and f"'{field}'" in r.json()["error"]
    assert tree(client) is None
    assert stored_samples(server.db) == []


def test_non_telemetry_robot_paths_are_plain_tree(server, client):
    assert put(client, "/robots/r1/config", {"anything": [1, "x"]}).status_code == 200
    assert stored_samples(server.db) == []


# ------------------------------------------------------------------ streaming


def _events(lines_iter, n):
    out = []
    event = None
    for line in lines_iter:
        if line.startswith("event: "):
            event = line[7:]
        elif line.startswith("data: "):
            out.append((event, json.loads(line[6:])))
            if len(out) == n:
                return out
    return out


def test_event_stream(tmp_path):
    with LiveServer(make_app(tmp_path, keepalive_s=0.3)) as srv, httpx.Client(
        base_url=srv.url, params={"auth": TOKEN}, timeout=10
    ) as c:
        put(c, "/w", {"a": 1})
        with httpx.Client(base_url=srv.url, timeout=10) as sc, sc.stream(
            "GET", "/w.json", params={"auth": TOKEN}, headers={"Accept": "text/event-stream"}
        ) as resp:
            assert resp.status_code == 200
            assert resp.headers["content-type"].startswith("text/event-stream")
            lines = resp.iter_lines()
            assert _events(lines, 1) == [("put", {"path": "/", "data": {"a": 1}})]
            put(c, "/w/b", {"c": 2})
            c.patch("/w.json", content=b'{"a": 5, "b/d": 3}')
            c.delete("/w/a.json")
            put(c, "/elsewhere", 1)  # unrelated: no event
            put(c, "", {"w": {"z": 0}, "elsewhere": 1})  # ancestor write: full put at "/"
            got = _events(lines, 5)
            assert got == [
                ("put", {"path": "/b", "data": {"c": 2}}),
                ("patch", {"path": "/", "data": {"a": 5, "b/d": 3}}),
                ("put", {"path": "/a", "data": None}),
                ("put", {"path": "/", "data": {"z": 0}}),
                ("keep-alive", None),
            ]


def test_concurrent_increments_are_serialised(server):
    """Writes in flight together are planned one after the other: 8 connections x 25 increments = 200."""
    import concurrent.futures

    def increments(_):
        with httpx.Client(base_url=server.url, params={"auth": TOKEN}, timeout=10) as c:
            for _ in range(25):
                r = c.put("/counter.json", content=b'{".sv": {"increment": 1}}')
                assert r.status_code == 200

    with concurrent.futures.ThreadPoolExecutor(8) as pool:
        list(pool.map(increments, range(8)))
    with httpx.Client(base_url=server.url, params={"auth": TOKEN}) as c:
        assert c.get("/counter.json").json() == 200


def test_openapi_documents_firebase_and_ingest_routes(server):
    with httpx.Client(base_url=server.url) as c:
        paths = c.get("/openapi.json").json()["paths"]
    assert set(paths["/{path}.json"]) == {"get", "put", "patch", "post", "delete"}
    assert "post" in paths["/api/robots/{robot_id}/telemetry"]


def test_etag_and_conditional_writes(client):
    """X-Firebase-ETag: true returns the value's ETag; if-match makes PUT/PATCH/DELETE conditional (412)."""
    r = client.get("/cond.json", headers={"X-Firebase-ETag": "true"})
    assert r.content == b"null" and r.headers["etag"] == "null_etag"
    r = client.put("/cond.json", content=b'{"v": 1}', headers={"if-match": "null_etag", "X-Firebase-ETag": "true"})
    assert r.status_code == 200
    tag1 = r.headers["etag"]
    assert client.get("/cond.json", headers={"X-Firebase-ETag": "true"}).headers["etag"] == tag1 != "null_etag"
    r = client.put("/cond.json", content=b'{"v": 2}', headers={"if-match": "null_etag"})
    assert r.status_code == 412 and r.json() == {"v": 1} and r.headers["etag"] == tag1  # current value back
    r = client.patch("/cond.json", content=b'{"w": 3}', headers={"if-match": tag1})
    assert r.status_code == 200
    assert client.get("/cond.json").json() == {"v": 1, "w": 3}
    assert client.delete("/cond.json", headers={"if-match": tag1}).status_code == 412
    assert client.put("/cond.json", content=b"1", params={"auth": TOKEN, "print": "silent"},
                      headers={"if-match": "null_etag"}).status_code == 400
    assert client.get("/cond.json").json() == {"v": 1, "w": 3}


def test_esp_client_event_stream_headers_and_first_event(server, client):
    """A stream opened the way Firebase-ESP-Client does (raw socket), headers found case-sensitively."""
    import socket

    put(client, "/live", {"v": 1})
    sock = socket.create_connection(("127.0.0.1", server.port), timeout=10)
    try:
        sock.sendall((f"GET /live.json?auth={TOKEN} HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: text/event-stream\r\n"
                      "Connection: keep-alive\r\nKeep-Alive: timeout=30, max=100\r\n\r\n").encode())
        buf = b""
        while b"\r\n\r\n" not in buf:
            buf += sock.recv(4096)
        head, rest = buf.split(b"\r\n\r\n", 1)
        text = head.decode("latin-1") + "\r\n"
        assert text.startswith("HTTP/1.1 200 ")
        assert "\r\nContent-Type: text/event-stream" in text
        assert "\r\nTransfer-Encoding: chunked\r\n" in text
        put(client, "/live/v", 2)
        while b'"path":"/v"' not in rest:
            rest += sock.recv(4096)
        assert b'event: put\ndata: {"path":"/","data":{"v":1}}\n\n' in rest
        assert b'event: put\ndata: {"path":"/v","data":2}\n\n' in rest
    finally:
        sock.close()


def test_head_is_answered_like_get(client):
    put(client, "/h", {"a": 1})
    r = client.head("/h.json")
    assert r.status_code == 200 and r.content == b"" and r.headers["content-length"] == str(len(b'{"a":1}'))


# ------------------------------------------------------------------ semantics matching Firebase


def test_a_priority_only_body_keeps_the_node(client):
    assert put(client, "/pr", {"a": 1, "b": {"c": 2}}).status_code == 200
    r = put(client, "/pr", {".priority": 5})
    assert r.status_code == 200 and r.json() == {"a": 1, "b": {"c": 2}}
    assert put(client, "/pr/b", {".priority": 1.5}).json() == {"c": 2}
    assert client.patch("/pr.json", content=b'{"a": {".priority": 2}, "d": 4}').json() == {"a": 1, "d": 4}
    assert tree(client, "/pr") == {"a": 1, "b": {"c": 2}, "d": 4}
    assert put(client, "/absent", {".priority": 5}).json() is None  # nothing there: still nothing
    assert tree(client, "/absent") is None


def test_percent_encoded_slash_in_a_path_is_refused(client):
    assert put(client, "/s", {"a": {"b": 1}}).status_code == 200
    for raw in ("/s/a%2Fb.json", "/s%2fa.json"):
        r = client.put(raw, content=b"2")
        assert r.status_code == 400 and r.content.startswith(b'{\n  "error" : "Invalid path')
        assert "%2F" in r.json()["error"]
        assert client.get(raw).status_code == 400
    assert tree(client, "/s") == {"a": {"b": 1}}


def test_infinite_literal_is_400_outside_the_telemetry_paths(client):
    for path in ("/num", "/robots/r1/config"):
        r = client.put(f"{path}.json", content=b'{"v": 1e999}')
        assert r.status_code == 400 and r.content.startswith(b'{\n  "error" : "Invalid data')
    assert tree(client) is None


def test_read_401_names_the_viewer_token(tmp_path):
    with LiveServer(make_app(tmp_path, viewer_token="viewer")) as srv, httpx.Client(base_url=srv.url) as c:
        r = c.get("/x.json")
        assert r.status_code == 401 and "viewer token" in r.json()["error"]
        assert c.get("/x.json", params={"auth": "viewer"}).status_code == 200
        r = c.put("/x.json", content=b"1")
        assert r.status_code == 401 and "ingest token" in r.json()["error"]
        assert "viewer" not in r.json()["error"]


def test_state_without_robot_time_is_stored_and_stamped_with_receive_time(server, client):
    import time

    t0 = time.time()
    r = put(client, "/robots/r9/state", {"v": 0.5, "w": 0.1})
    t1 = time.time()
    assert r.status_code == 200 and r.json() == {"v": 0.5, "w": 0.1}
    assert tree(client, "/robots/r9/state") == {"v": 0.5, "w": 0.1}  # the tree keeps the JSON as sent
    [(rid, s)] = stored_samples(server.db)
    assert rid == "r9" and s["v_mps"] == 0.5 and s["omega_radps"] == 0.1
    assert t0 - 0.01 <= s["t_robot_s"] <= t1 + 0.01
    assert put(client, "/robots/r9/state", {"t": 3.0, "v": 0.6}).status_code == 200  # a sent time is kept
    assert stored_samples(server.db)[-1][1]["t_robot_s"] == 3.0
    # a telemetry push without a time is stamped the same way (firmware that pushes {v, w} only)
    t2 = time.time()
    r = client.post("/robots/r9/telemetry.json", content=json.dumps({"v": 0.7, "w": 0.2}))
    assert r.status_code == 200, r.text
    rid, s = stored_samples(server.db)[-1]
    assert rid == "r9" and s["v_mps"] == 0.7 and t2 - 0.01 <= s["t_robot_s"] <= time.time() + 0.01


def test_the_tree_holds_at_most_max_values_outside_the_telemetry_nodes(tmp_path):
    """Writes past ABHSMC_FIREBASE_MAX_VALUES get 507 and store nothing (22 writes of 70,000 keys once took
    the service from 224 to 395 MB, with no bound); pushes under robots/<id>/telemetry do not count (they are
    trimmed to max_pushes), deleting makes room, and the count survives a restart."""
    with LiveServer(make_app(tmp_path, firebase_max_values=100)) as srv, \
            httpx.Client(base_url=srv.url, params={"auth": TOKEN}, timeout=10) as c:
        assert put(c, "/a", {f"k{i}": i for i in range(60)}).status_code == 200
        assert put(c, "/robots/r1/state", {"t": 1.0, "v": 0.1}).status_code == 200  # 2 more: 62
        r = put(c, "/b", {f"k{i}": i for i in range(50)})
        assert r.status_code == 507, r.text
        assert "holds 62 values" in r.json()["error"] and "adds 50" in r.json()["error"]
        assert tree(c, "/b") is None
        for i in range(150):  # telemetry pushes are not counted
            assert c.post("/robots/r1/telemetry.json", content=json.dumps({"t": float(i), "v": 0.1})).status_code == 200
        assert put(c, "/a/k0", "replaced").status_code == 200  # a value for a value: no growth
        assert c.delete("/a.json").status_code == 200
        assert put(c, "/b", {f"k{i}": i for i in range(50)}).status_code == 200  # room again: 52
    with LiveServer(make_app(tmp_path, firebase_max_values=100)) as srv, \
            httpx.Client(base_url=srv.url, params={"auth": TOKEN}, timeout=10) as c:
        r = put(c, "/c", {f"k{i}": i for i in range(49)})
        assert r.status_code == 507 and "holds 52 values" in r.json()["error"], r.text
        assert put(c, "/c", {f"k{i}": i for i in range(48)}).status_code == 200
