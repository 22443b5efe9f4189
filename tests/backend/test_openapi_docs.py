"""``/docs`` can drive the robot: the OpenAPI document declares the token schemes (an Authorize button),
each route's token requirement and refusals, and the answers' fields; real answers validate against the
documented models, and a goal sent the way the document says (its scheme, its body) reaches the robot."""

from __future__ import annotations

import math

import pytest
from service_support import CONTROL, INGEST

from backend.core import schemas

WRITES = {("post", "/api/robots/{robot_id}/goal"), ("post", "/api/robots/{robot_id}/cancel"),
          ("post", "/api/robots/{robot_id}/gains"), ("post", "/api/robots/{robot_id}/controller"),
          ("post", "/api/robots/{robot_id}/obstacles"), ("post", "/api/robots/{robot_id}/telemetry")}
MAIN_READS = ("/api/health", "/api/robots", "/api/robots/{robot_id}", "/api/robots/{robot_id}/gains",
              "/api/robots/{robot_id}/telemetry", "/api/robots/{robot_id}/runs", "/api/robots/{robot_id}/events",
              "/api/robots/{robot_id}/plans", "/api/robots/{robot_id}/map", "/api/robots/{robot_id}/scan")


@pytest.fixture(scope="module")
def doc(live):
    r = live.http.get("/openapi.json")
    assert r.status_code == 200
    return r.json()


def _resolve(doc: dict, schema: dict) -> dict:
    while "$ref" in schema:
        schema = doc["components"]["schemas"][schema["$ref"].rsplit("/", 1)[1]]
    return schema


def _schema_200(doc: dict, method: str, path: str) -> dict:
    return _resolve(doc, doc["paths"][path][method]["responses"]["200"]["content"]["application/json"]["schema"])


def test_the_token_schemes_are_declared(doc):
    schemes = doc["components"]["securitySchemes"]
    for name in ("ingestToken", "controlToken", "viewerToken"):
        assert schemes[name] == {**schemes[name], "type": "http", "scheme": "bearer"}
    assert schemes["ingestAuthQuery"]["in"] == "query" and schemes["ingestAuthQuery"]["name"] == "auth"
    assert "x-token-role" not in str(doc)  # the routes' own marker is replaced by the requirement


def test_every_write_route_names_its_token_and_its_refusals(doc):
    for method, path in WRITES:
        op = doc["paths"][path][method]
        want = "ingestToken" if path.endswith("/telemetry") else "controlToken"
        assert {want: []} in op["security"], (method, path)
        assert {} not in op["security"], (method, path)  # a write is never open
        for code in ("401", "422", "429"):
            assert code in op["responses"], (method, path, code)
        assert "Undocumented" not in str(op["responses"]["401"])
        assert _resolve(doc, op["responses"]["401"]["content"]["application/json"]["schema"])["properties"]["detail"]
        body = _resolve(doc, op["responses"]["422"]["content"]["application/json"]["schema"])
        assert set(body["properties"]) >= {"detail", "message"}
    for method in ("put", "patch", "post", "delete"):  # the Firebase-compatible writes take the ingest token
        assert {"ingestToken": []} in doc["paths"]["/{path}.json"][method]["security"]


def test_reads_are_open_or_take_the_viewer_or_control_token(doc):
    for path in MAIN_READS[1:]:
        assert doc["paths"][path]["get"]["security"] == [{"viewerToken": []}, {"controlToken": []}, {}]
    assert "security" not in doc["paths"]["/api/health"]["get"]  # liveness needs no token


def test_answers_are_documented_field_by_field(doc):
    for method, path in [*((m, p) for m, p in WRITES), *(("get", p) for p in MAIN_READS)]:
        schema = _schema_200(doc, method, path)
        assert schema.get("properties"), (method, path, schema)
    assert set(_schema_200(doc, "post", "/api/robots/{robot_id}/goal")["properties"]) == {"accepted", "reason", "detail"}
    assert set(_schema_200(doc, "post", "/api/robots/{robot_id}/telemetry")["properties"]) == {"stored", "robot_id"}


def test_a_goal_sent_as_documented_reaches_the_robot_and_the_answers_match_their_models(live, robot_factory, doc):
    robot = robot_factory("docs1")
    scheme = doc["components"]["securitySchemes"]["controlToken"]
    auth = {"Authorization": f"{scheme['scheme'].capitalize()} {CONTROL}"}
    goal_schema = _resolve(doc, doc["paths"]["/api/robots/{robot_id}/goal"]["post"]["requestBody"]["content"]
                           ["application/json"]["schema"])
    body = {"x_m": 1.5, "y_m": -0.5}
    assert set(body) <= set(goal_schema["properties"])
    assert live.http.post("/api/robots/docs1/goal", json=body).status_code == 401  # without the token
    r = live.http.post("/api/robots/docs1/goal", json=body, headers=auth)
    assert r.status_code == 200
    reply = schemas.CommandReplyBody.model_validate(r.json())
    assert reply.accepted is True
    topic, payload = robot.requests[-1]
    assert topic == "cmd/goal" and b"1.5" in payload
    bad = live.http.post("/api/robots/docs1/goal", json={"x_m": "far"}, headers=auth)
    assert bad.status_code == 422
    schemas.ValidationErrorBody.model_validate(bad.json())
    # the ingest route as documented: 200 {stored, robot_id}
    r = live.http.post("/api/robots/docs-esp/telemetry", json={"t": 1.0, "v": 0.1},
                       headers={"Authorization": f"Bearer {INGEST}"})
    assert r.status_code == 200
    assert schemas.IngestStored.model_validate(r.json()) == schemas.IngestStored(stored=1, robot_id="docs-esp")
    # the reads, validated against the models the document shows
    models = {"/api/health": schemas.Health, "/api/robots": schemas.RobotList,
              "/api/robots/docs1": schemas.RobotState, "/api/robots/docs1/gains": schemas.RobotGains,
              "/api/robots/docs-esp/telemetry?run_id=x": schemas.TelemetryHistory,
              "/api/robots/docs-esp/runs": schemas.Runs, "/api/robots/docs1/events": schemas.Events,
              "/api/robots/docs1/plans": schemas.RobotPlans}
    for url, model in models.items():
        r = live.http.get(url)
        assert r.status_code == 200, url
        model.model_validate(r.json())
    h = schemas.TelemetryHistory.model_validate(live.http.get("/api/robots/docs-esp/telemetry",
                                                              params={"start": 0}).json())
    assert h.rows == 1 and math.isclose(h.series["v_mps"].v[0], 0.1)
