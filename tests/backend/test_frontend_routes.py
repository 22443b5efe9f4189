"""Every route the page calls (frontend/js/api.js, run under Node) exists in the service's OpenAPI with
the method the page uses, and the websocket route the page opens is served: a route renamed on one side
only fails here, not in a browser."""

from __future__ import annotations

import json
import shutil
import subprocess
from urllib.parse import unquote, urlsplit

import pytest
from fastapi.testclient import TestClient

from backend.app import create_app
from backend.core.settings import Settings

NODE = shutil.which("node")
ID = "{robot_id}"

# every route builder and every call of api.js, with the robot id as the OpenAPI path parameter
SCRIPT = r"""
globalThis.localStorage = { getItem: () => null, setItem: () => {}, removeItem: () => {} };
globalThis.location = { protocol: "http:", host: "127.0.0.1:8000" };
globalThis.document = { createElement: () => ({ click() {}, remove() {} }), body: { append() {} } };
const calls = [];
globalThis.fetch = async (url, opts = {}) => {
  calls.push([opts.method ?? "GET", url]);
  return { ok: true, text: async () => "{}", blob: async () => new Blob([]), headers: new Map() };
};
const m = await import(process.argv[1]);
const id = process.argv[2];
const routes = Object.fromEntries(Object.entries(m.routes).map(([k, f]) => [k, f(id, {})]));
for (const [name, fn] of Object.entries(m.api)) await fn(id, {}, "export.csv");
console.log(JSON.stringify({ routes, calls, api: Object.keys(m.api) }));
process.exit(0);
"""


@pytest.fixture(scope="module")
def page_calls(repo_root, tmp_path_factory):
    if NODE is None:
        pytest.skip("needs node to run the page's ES modules")
    mod = tmp_path_factory.mktemp("js") / "api.mjs"
    mod.write_text((repo_root / "frontend" / "js" / "api.js").read_text())
    run = subprocess.run([NODE, "--input-type=module", "-e", SCRIPT, str(mod), ID], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    settings = Settings(data_dir=tmp_path_factory.mktemp("data"), zenoh_enabled=False, foxglove_enabled=False,
                        retention_days=0)
    return create_app(settings)


def _path(url: str) -> str:
    """The OpenAPI path of a URL; a node of the Firebase-compatible tree (outside ``/api``) is its one
    route ``/{path}.json``."""
    path = unquote(urlsplit(url).path)
    return "/{path}.json" if path.endswith(".json") and not path.startswith("/api/") else path


def test_every_route_of_the_page_is_in_the_openapi(page_calls, app):
    paths = app.openapi()["paths"]
    http = {k: _path(u) for k, u in page_calls["routes"].items() if k != "ws"}
    assert len(http) >= 10, http
    missing = {k: p for k, p in http.items() if p not in paths}
    assert missing == {}, f"api.js routes the service does not serve: {missing}"


def test_every_call_of_the_page_uses_a_method_the_route_has(page_calls, app):
    paths = app.openapi()["paths"]
    calls = page_calls["calls"]
    assert len(calls) == len(page_calls["api"]), "one request per api.js call"
    wrong = [(method, _path(url)) for method, url in calls
             if method.lower() not in paths.get(_path(url), {})]
    assert wrong == [], f"api.js calls the service does not accept: {wrong}"
    assert ("POST", f"/api/robots/{ID}/gains") in [(m, _path(u)) for m, u in calls]


def test_the_websocket_route_of_the_page_is_served(page_calls, app):
    url = urlsplit(page_calls["routes"]["ws"])
    assert url.scheme == "ws" and url.netloc == "127.0.0.1:8000"
    with TestClient(app, base_url="http://localhost") as client, client.websocket_connect(f"ws://localhost{url.path}") as ws:
        assert ws.receive_json()["type"] == "hello"


def test_a_renamed_route_would_be_caught(app):
    """The check reads real paths: a route the service does not have is not in them."""
    paths = app.openapi()["paths"]
    assert f"/api/robots/{ID}/goal" in paths
    assert f"/api/robots/{ID}/goals" not in paths and f"/api/robot/{ID}/goal" not in paths
