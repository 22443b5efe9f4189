"""Inputs that must never poison the Firebase tree or stall a writer (real server, real SQLite file)."""

from __future__ import annotations

import json
import socket
import sqlite3
import time

import httpx
import pytest
from service_support import AppServer as LiveServer
from support import wait_for
from test_firebase_rest import TOKEN, client, make_app, put, server, tree  # noqa: F401 (fixtures)


def _is_firebase_error(r, status=400):
    assert r.status_code == status, r.text
    assert r.content.startswith(b'{\n  "error" : ') and r.content.endswith(b"\n}\n")
    return r.json()["error"]


@pytest.mark.parametrize(
    "first,body",
    [
        (None, b'{".sv": {"increment": 1e999}}'),
        (1e308, b'{".sv": {"increment": 1e308}}'),
        (-1e308, b'{".sv": {"increment": -1e308}}'),
        (None, b"1e999"),
        (None, b'{"deep": {"v": -1e999}}'),
    ],
)
def test_non_finite_numbers_are_refused_with_400_and_nothing_changes(client, first, body):
    assert put(client, "/keep", {"a": 1}).status_code == 200
    if first is not None:
        assert put(client, "/x", first).status_code == 200
    before = tree(client)
    msg = _is_firebase_error(client.put("/x.json", content=body))
    assert "finite" in msg or "overflows" in msg
    assert tree(client) == before
    assert tree(client, "/x") == first


def test_a_finite_increment_still_adds(client):
    assert put(client, "/n", 1e308).status_code == 200
    r = client.put("/n.json", content=b'{".sv": {"increment": -1e308}}')
    assert r.status_code == 200 and r.json() == 0.0


def _first_event(srv, path=""):
    with httpx.Client(base_url=srv.url, timeout=10) as sc, sc.stream(
        "GET", f"{path}.json", params={"auth": TOKEN}, headers={"Accept": "text/event-stream"}
    ) as resp:
        assert resp.status_code == 200
        lines = resp.iter_lines()
        assert next(lines) == "event: put"
        return json.loads(next(lines)[len("data: "):])


def test_non_finite_rows_in_the_database_file_load_and_read_as_null(tmp_path):
    with LiveServer(make_app(tmp_path)) as srv, httpx.Client(base_url=srv.url, params={"auth": TOKEN}) as c:
        assert put(c, "/m", {"ok": 1, "arr": [1, 2, 3]}).status_code == 200
    db = sqlite3.connect(tmp_path / "abhsmc.sqlite3")
    with db:
        db.executemany("INSERT OR REPLACE INTO firebase_nodes (path, value) VALUES (?, ?)",
                       [("/m/inf", "Infinity"), ("/m/big", "1e999"), ("/m/nan", "NaN"), ("/m/arr/1", "-1e999"),
                        ("/m/junk", "{not json"), ("/only/bad", "Infinity")])
    db.close()
    for _restart in range(2):  # a new service on the same file, twice: it loads and serves every time
        with LiveServer(make_app(tmp_path)) as srv, httpx.Client(base_url=srv.url, params={"auth": TOKEN}) as c:
            assert tree(c) == {"m": {"ok": 1, "arr": [1, None, 3]}}
            assert tree(c, "/m") == {"ok": 1, "arr": [1, None, 3]}
            assert tree(c, "/m/inf") is None and tree(c, "/only") is None
            assert _first_event(srv) == {"path": "/", "data": {"m": {"ok": 1, "arr": [1, None, 3]}}}
            # the node is writable again; an increment over a bad leaf starts from the delta
            r = c.put("/m/inf.json", content=b'{".sv": {"increment": 2}}')
            assert r.status_code == 200 and r.json() == 2
            assert put(c, "/m/inf", None).status_code == 200


def test_a_non_finite_number_in_memory_is_served_as_null(server, client):
    assert put(client, "/p", {"a": 1, "b": {"c": 2}, "l": [1, 2]}).status_code == 200
    fb = server.app.state.firebase
    fb.tree.root["p"]["b"]["c"] = float("inf")  # as if it had slipped in
    fb.tree.root["p"]["l"]["1"] = float("nan")
    assert tree(client) == {"p": {"a": 1, "l": [1, None]}}
    assert client.get("/p.json", params={"print": "pretty"}).json() == {"a": 1, "l": [1, None]}
    assert tree(client, "/p/b") is None
    assert _first_event(server) == {"path": "/", "data": {"p": {"a": 1, "l": [1, None]}}}
    assert put(client, "/p/a", 5).status_code == 200  # a write beside it is answered too


def test_a_watcher_that_never_reads_does_not_block_writers(server, client):
    """A stream on the root whose client never reads: every PUT below it is still answered, promptly."""
    assert put(client, "/w", {"start": 1}).status_code == 200
    fb = server.app.state.firebase
    watching = {lst for lst in fb.listeners if lst.path == ()}
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", server.port))
    try:
        sock.sendall((f"GET /.json?auth={TOKEN} HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                      "Accept: text/event-stream\r\n\r\n").encode())
        # subscribed; from now on the socket is never read
        wait_for(lambda: {lst for lst in fb.listeners if lst.path == ()} - watching, 10, "the stream on the root")
        blob = "x" * 40_000
        t0 = time.monotonic()
        with httpx.Client(base_url=server.url, params={"auth": TOKEN}, timeout=5) as c:
            for i in range(200):  # ~8 MB of events: far more than the socket buffers hold
                r = c.put(f"/w/k{i}.json", content=json.dumps(blob))
                assert r.status_code == 200, (i, r.text)
        assert time.monotonic() - t0 < 60
        assert len(tree(client, "/w")) == 201
    finally:
        sock.close()


def test_a_failing_watcher_is_dropped_and_the_write_is_answered(server, client):
    from backend.adapters.firebase.service import Listener

    class Broken(Listener):
        def offer(self, payload: bytes) -> None:
            raise RuntimeError("this stream is broken")

    fb = server.app.state.firebase
    broken = Broken(("f",))
    fb.listeners.add(broken)
    with httpx.Client(base_url=server.url, timeout=10) as sc, sc.stream(
        "GET", "/f.json", params={"auth": TOKEN}, headers={"Accept": "text/event-stream"}
    ) as resp:
        lines = resp.iter_lines()
        assert [next(lines), next(lines)] == ["event: put", 'data: {"path":"/","data":null}']
        r = client.put("/f/a.json", content=b"1", timeout=5)
        assert r.status_code == 200 and r.json() == 1
        assert broken not in fb.listeners  # dropped
        rest = [next(line for line in lines if line) for _ in range(2)]
        assert rest == ["event: put", 'data: {"path":"/a","data":1}']  # the healthy stream got the event
    assert tree(client, "/f") == {"a": 1}
