"""Failed authentication is rate limited per client address, on every route that takes a token (REST
ingest, commands, reads with a viewer token, Firebase writes, the websocket's auth message); a real server
on loopback, a second client address from 127.0.0.2."""

from __future__ import annotations

import json
import time

import httpx
import pytest
from conftest import CONTROL, INGEST
from support import AppServer
from websockets.sync.client import connect

BURST = 5
RATE_HZ = 0.5


@pytest.fixture
def server(tmp_path):
    from backend.app import create_app
    from backend.core.settings import Settings

    app = create_app(Settings(data_dir=tmp_path, ingest_token=INGEST, control_token=CONTROL, viewer_token="view-1",
                              zenoh_enabled=False, foxglove_enabled=False, retention_days=0,
                              auth_failure_burst=BURST, auth_failure_rate_hz=RATE_HZ))
    with AppServer(app) as srv:
        yield srv


def _wrong(i: int) -> dict[str, str]:
    return {"Authorization": f"Bearer guess-{i}"}


REQUESTS = [
    ("POST", "/api/robots/r1/telemetry", b'{"t":1}'),
    ("POST", "/api/robots/r1/goal", b'{"x_m":1,"y_m":1}'),
    ("GET", "/api/robots", None),
    ("PUT", "/x.json", b"1"),
]


@pytest.mark.parametrize("method,path,body", REQUESTS)
def test_wrong_tokens_past_the_burst_get_429_with_retry_after(server, method, path, body):
    with httpx.Client(base_url=server.url, timeout=10.0) as http:
        codes = [http.request(method, path, content=body, headers=_wrong(i)).status_code for i in range(BURST + 3)]
        assert codes[:BURST] == [401] * BURST and codes[BURST:] == [429] * 3, codes
        r = http.request(method, path, content=body, headers=_wrong(99))
        assert r.status_code == 429 and 1 <= int(r.headers["Retry-After"]) <= 2
        # while limited even the right token is not compared: guessing gets no faster by mixing it in
        right = {"Authorization": f"Bearer {INGEST if method in ('PUT',) or path.endswith('telemetry') else CONTROL}"}
        assert http.request(method, path, content=body, headers=right).status_code == 429
        # a request without a token is no guess: its 401 (or an open read) costs nothing
        assert http.request(method, path, content=body).status_code in (401, 200)
    # another address is not limited
    with httpx.Client(base_url=server.url, timeout=10.0,
                      transport=httpx.HTTPTransport(local_address="127.0.0.2")) as other:
        assert other.request(method, path, content=body, headers=right).status_code not in (401, 429)
        auth = other.get("/api/stats", headers={"Authorization": "Bearer view-1"}).json()["auth"]
        assert auth["failures"] == BURST and auth["refused"] == 5
    # the budget refills at the rate
    time.sleep(1.2 / RATE_HZ + 0.1)
    with httpx.Client(base_url=server.url, timeout=10.0) as http:
        assert http.request(method, path, content=body, headers=right).status_code not in (401, 429)


def test_the_websocket_auth_message_counts_too(server):
    url = f"ws://127.0.0.1:{server.port}/ws"
    reasons = []
    for i in range(BURST + 1):
        with connect(url, open_timeout=5) as ws:
            ws.send(json.dumps({"type": "auth", "token": f"guess-{i}"}))
            try:
                ws.recv(timeout=5)
            except Exception as exc:  # closed with 4401 and the reason
                reasons.append((exc.rcvd.code, exc.rcvd.reason))
    assert [c for c, _ in reasons] == [4401] * (BURST + 1)
    assert all("wrong viewer token" in r for _, r in reasons[:BURST])
    assert "too many failed authentications" in reasons[BURST][1]
    r = httpx.get(f"{server.url}/api/robots", headers={"Authorization": "Bearer view-1"})
    assert r.status_code == 429
