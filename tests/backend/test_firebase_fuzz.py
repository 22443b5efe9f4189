"""Property tests of the Firebase REST API on the real server: no 5xx for any input, and what a GET
returns after a successful write is what the pure engine (backend.adapters.firebase.tree) predicts."""

from __future__ import annotations

import json
from urllib.parse import quote

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from service_support import AppServer as LiveServer
from test_firebase_rest import TOKEN, make_app

from backend.adapters.firebase import tree as T

keys = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=0, max_size=6)
safe_keys = st.text(alphabet="abcxyz019_-", min_size=1, max_size=4)
scalars = st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False, allow_infinity=False,
                                                                             width=32) | st.text(max_size=5)
values = st.recursive(scalars, lambda kids: st.lists(kids, max_size=4) | st.dictionaries(keys, kids, max_size=4),
                      max_leaves=12)
paths = st.lists(keys, min_size=0, max_size=4).map("/".join)
safe_paths = st.lists(safe_keys, min_size=1, max_size=3).map("/".join)
params = st.dictionaries(st.sampled_from(["print", "shallow", "format", "timeout", "ns", "x-http-method-override"]),
                         st.sampled_from(["pretty", "silent", "true", "false", "export", "PUT", "DELETE", "3s", ""]),
                         max_size=2)


@pytest.mark.slow
@settings(max_examples=80, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_no_server_error_and_reads_match_the_engine(tmp_path_factory, data):
    srv = _server(tmp_path_factory)
    c = srv.client
    method = data.draw(st.sampled_from(["GET", "PUT", "PATCH", "POST", "DELETE"]))
    path = data.draw(paths)
    qp = data.draw(params)
    raw = data.draw(st.one_of(values.map(lambda v: json.dumps(v).encode()), st.binary(max_size=20)))
    # an absolute URL: httpx refuses a relative one whose path starts with "//" (a path such as "///")
    r = c.request(method, f"{srv.url}/{quote(path, safe='/')}.json", params={"auth": TOKEN, **qp}, content=raw)
    assert r.status_code < 500, (method, path, qp, raw, r.text)
    if r.status_code >= 400:
        assert b'"error" : ' in r.content or b'"detail"' in r.content

    # round trip through a known-good path: the stored value is the engine's normalization
    where = data.draw(safe_paths)
    value = data.draw(values)
    r = c.put(f"/fz/{where}.json", params={"auth": TOKEN}, content=json.dumps(value))
    try:
        expected = T.export(T.normalize(value, ("fz", *where.split("/")), 0))
    except T.InvalidData:
        assert r.status_code == 400, r.text
        return
    assert r.status_code == 200, r.text
    assert r.json() == expected
    assert c.get(f"/fz/{where}.json").json() == expected


_SERVERS: dict = {}


def _server(tmp_path_factory):
    # one server for all examples of this module (hypothesis re-runs the test body many times)
    if "srv" not in _SERVERS:
        srv = LiveServer(make_app(tmp_path_factory.mktemp("fuzz"))).__enter__()
        srv.client = httpx.Client(base_url=srv.url, params={"auth": TOKEN}, timeout=10)
        _SERVERS["srv"] = srv
    return _SERVERS["srv"]


def teardown_module(module):
    srv = _SERVERS.pop("srv", None)
    if srv is not None:
        srv.client.close()
        srv.__exit__(None, None, None)
