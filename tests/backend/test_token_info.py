"""``GET /api/auth/token`` answers 200 with what the sent token is good for, right or wrong, without echoing
it; wrong tokens count against the client's address like on every other route (a real server on loopback)."""

from __future__ import annotations

import httpx
import pytest
from service_support import CONTROL, INGEST
from support import AppServer

from backend.core.schemas import TokenInfo

BURST = 4
VIEW = "view-secret"
ROUTE = "/api/auth/token"


def _server(tmp_path, **overrides):
    from backend.app import create_app
    from backend.core.settings import Settings

    values = dict(data_dir=tmp_path, ingest_token=INGEST, control_token=CONTROL, zenoh_enabled=False,
                  foxglove_enabled=False, retention_days=0, auth_failure_burst=BURST, auth_failure_rate_hz=0.2)
    values.update(overrides)
    return AppServer(create_app(Settings(**values)))


@pytest.fixture
def server(tmp_path):
    with _server(tmp_path, viewer_token=VIEW) as srv:
        yield srv


def _ask(http: httpx.Client, token: str | None) -> dict:
    r = http.get(ROUTE, headers={"Authorization": f"Bearer {token}"} if token is not None else {})
    assert r.status_code == 200, r.text
    if token:
        assert token not in r.text, "the token is never echoed"
    TokenInfo.model_validate(r.json())
    return r.json()


def test_each_token_is_told_what_it_may_do(server):
    with httpx.Client(base_url=server.url, timeout=10.0) as http:
        assert _ask(http, CONTROL) == {"presented": True, "valid": True, "roles": ["viewer", "control"],
                                       "scopes": ["read", "control"], "open": [], "robots": "all"}
        assert _ask(http, VIEW) == {"presented": True, "valid": True, "roles": ["viewer"], "scopes": ["read"],
                                    "open": [], "robots": "all"}
        assert _ask(http, INGEST) == {"presented": True, "valid": True, "roles": ["ingest"], "scopes": ["ingest"],
                                      "open": [], "robots": "all"}
        assert _ask(http, "not-a-token") == {"presented": True, "valid": False, "roles": [], "scopes": [],
                                             "open": [], "robots": "all"}
        assert _ask(http, None) == {"presented": False, "valid": False, "roles": [], "scopes": [], "open": [],
                                    "robots": "all"}
        # a token differing from the control token in its last character only, or a prefix of it, is wrong
        assert _ask(http, CONTROL[:-1] + "X")["valid"] is False
        assert _ask(http, CONTROL[:-1])["valid"] is False
        # what the answer says is what the routes do: the viewer token reads, it does not command
        view = {"Authorization": f"Bearer {VIEW}"}
        assert http.get("/api/robots", headers=view).status_code == 200
        assert http.post("/api/robots/r1/cancel", json={}, headers=view).status_code == 401


def test_open_roles_are_scopes_of_every_request(tmp_path):
    with _server(tmp_path) as srv, httpx.Client(base_url=srv.url, timeout=10.0) as http:
        assert _ask(http, None) == {"presented": False, "valid": False, "roles": [], "scopes": ["read"],
                                    "open": ["read"], "robots": "all"}
        assert _ask(http, CONTROL)["scopes"] == ["read", "control"]
        assert _ask(http, CONTROL)["roles"] == ["control"]  # reading needs no token here


def test_wrong_tokens_count_like_every_failed_authentication(server):
    with httpx.Client(base_url=server.url, timeout=10.0) as http:
        for _ in range(5):  # no token is no guess: it costs nothing
            assert _ask(http, None)["presented"] is False
        assert [_ask(http, f"guess-{i}")["valid"] for i in range(BURST)] == [False] * BURST
        r = http.get(ROUTE, headers={"Authorization": f"Bearer {CONTROL}"})
        assert r.status_code == 429 and int(r.headers["Retry-After"]) >= 1, r.text  # not even compared
        assert CONTROL not in r.text
        # the budget is the address's, shared with the other routes
        goal = http.post("/api/robots/r1/goal", json={"x_m": 1, "y_m": 1},
                         headers={"Authorization": f"Bearer {CONTROL}"})
        assert goal.status_code == 429
        assert http.get("/api/stats", headers={"Authorization": f"Bearer {VIEW}"}).status_code == 429
    # another address is not limited
    with httpx.Client(base_url=server.url, timeout=10.0,
                      transport=httpx.HTTPTransport(local_address="127.0.0.2")) as other:
        assert _ask(other, CONTROL)["valid"] is True
        auth = other.get("/api/stats", headers={"Authorization": f"Bearer {VIEW}"}).json()["auth"]
        assert auth["failures"] == BURST and auth["refused"] >= 3, auth


def test_the_route_is_documented_with_any_token_or_none(server):
    with httpx.Client(base_url=server.url, timeout=10.0) as http:
        doc = http.get("/openapi.json").json()
    op = doc["paths"][ROUTE]["get"]
    assert op["security"] == [{"controlToken": []}, {"viewerToken": []}, {"ingestToken": []}, {}]
    assert "401" not in op["responses"], "a wrong token is answered 200, never 401"
    ref = op["responses"]["200"]["content"]["application/json"]["schema"]["$ref"]
    schema = doc["components"]["schemas"][ref.rsplit("/", 1)[1]]
    assert set(schema["properties"]) == {"presented", "valid", "roles", "scopes", "open", "robots"}
    assert "Retry-After" in op["responses"]["429"]["description"]
