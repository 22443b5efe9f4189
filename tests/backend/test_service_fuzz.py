"""Fuzz the whole app's OpenAPI schema (schemathesis) against a real uvicorn server with a live zenoh
robot: no request may produce a 500 (502/503/504 are the documented robot-side answers of commands)."""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from service_support import LiveServer, connect_robot

from protocol.messages import Gains, Telemetry

pytestmark = pytest.mark.slow

#: the fuzzing client's time-out per request [s]
CLIENT_TIMEOUT_S = 10.0


@pytest.fixture(scope="module")
def fuzz_server(tmp_path_factory):
    # a robot's long poll of its mailbox is answered within commands_max_wait_s (longer waits are refused
    # with 422): kept below the client's time-out, or a generated wait_s of 11 s (the default limit is 30 s)
    # would fail as a time-out of the client, not of the service
    srv = LiveServer(tmp_path_factory.mktemp("fuzz"), ingest_token=None, control_token=None,
                     command_timeout_s=0.5, ingest_rate_hz=0, commands_max_wait_s=CLIENT_TIMEOUT_S / 4)
    robots = []
    for rid in ("robot1", "a", "0"):  # ids the fuzzer is likely to produce, so routes go past the 404
        r = connect_robot(srv, rid)
        r.put("gains", Gains(controller_id="abhsmc", values={"c1": 50.0}))
        for i in range(20):
            r.put("telemetry", Telemetry(seq=i, t_robot_s=i * 0.02, v_mps=0.1))
        robots.append(r)
    yield srv
    for r in robots:
        r.close()
    srv.stop()


def _check(case, response, url: str) -> None:
    code = response.status_code
    where = f"{case.method} {case.formatted_path}"
    assert code != 500, f"{where} -> 500: {response.text[:500]}"
    if code >= 500:
        assert code in (502, 503, 504) and "/api/robots/" in case.formatted_path, (where, code, response.text[:300])
    ctype = (response.headers.get("content-type") or [""])[0]
    if code >= 400 and ctype.startswith("application/json"):
        body = response.json()
        assert body is None or isinstance(body, dict), (where, body)  # errors are JSON objects


def test_no_server_error_anywhere(fuzz_server):
    """Every operation of the OpenAPI schema (ours and the ingest/Firebase routes), 25 generated cases each."""
    from hypothesis import given

    schema = schemathesis.openapi.from_url(fuzz_server.url + "/openapi.json")
    ops = [r.ok() for r in schema.get_all_operations()]
    assert len(ops) >= 12
    failures = []
    codes: dict[int, int] = {}
    for op in ops:
        @given(case=op.as_strategy())
        @settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck), database=None)
        def run(case):
            response = case.call(base_url=fuzz_server.url, timeout=CLIENT_TIMEOUT_S)
            codes[response.status_code] = codes.get(response.status_code, 0) + 1
            _check(case, response, fuzz_server.url)

        try:
            run()
        except Exception as exc:
            failures.append(f"{op.method.upper()} {op.path}: {exc}")
    assert not failures, "\n".join(failures)
    print("fuzz status codes:", dict(sorted(codes.items())))
    assert sum(codes.values()) >= 5 * len(ops)
    assert any(200 <= c < 300 for c in codes) and 422 in codes  # both accepted and rejected inputs were sent
