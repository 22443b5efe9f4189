"""Maps of robots that serve none: posted with the ingest token (OccupancyGrid or ROS YAML + PGM), attached
with the control token, served by ``GET /api/robots/{id}/map`` with the same cells, the robot's capabilities
gaining ``map``; hostile bodies refused 4xx naming the field, on the real service (uvicorn, SQLite file)."""

from __future__ import annotations

import base64
import zlib

import numpy as np
import pytest
from service_support import CONTROL, INGEST, LiveServer

from planner.maps import OccupancyMap, map_to_image
from protocol.messages import OccupancyGrid, Pose2D

ING = {"Authorization": f"Bearer {INGEST}"}
CTL = {"Authorization": f"Bearer {CONTROL}"}


@pytest.fixture(scope="module")
def svc(tmp_path_factory):
    s = LiveServer(tmp_path_factory.mktemp("rmap"), zenoh_enabled=False)
    yield s
    s.stop()


def _cells(h: int = 6, w: int = 9) -> np.ndarray:
    rng = np.random.default_rng(7)
    return rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(h, w))


def _got_cells(svc, rid: str) -> tuple[np.ndarray, dict]:
    r = svc.http.get(f"/api/robots/{rid}/map")
    assert r.status_code == 200, r.text
    g = OccupancyGrid.model_validate_json(r.text)
    return g.cells(), r.json()


def _pgm(image: np.ndarray) -> bytes:
    h, w = image.shape
    return f"P5\n{w} {h}\n255\n".encode() + image.tobytes()


def test_an_occupancy_grid_body_round_trips_and_the_robot_gains_map(svc):
    r = svc.http.post("/api/robots/og1/telemetry", content=b'{"t": 1.0, "x": 12.0, "y": 1.0}', headers=ING)
    assert r.status_code == 200
    assert "map" not in svc.http.get("/api/robots/og1").json()["robot"]["capabilities"]["can"]
    cells = _cells()
    grid = OccupancyGrid.from_cells(cells, 0.25, Pose2D(x=10.0, y=-1.0), compress=False)
    r = svc.http.put("/api/robots/og1/map", content=grid.to_json(), headers=ING)
    assert r.status_code == 200, r.text
    assert r.json() == {"robot_id": "og1", "width": 9, "height": 6, "resolution": 0.25, "pending": False}
    got, body = _got_cells(svc, "og1")
    np.testing.assert_array_equal(got, cells)
    assert body["info"]["origin"]["x"] == 10.0 and body["info"]["resolution"] == 0.25
    can = svc.http.get("/api/robots/og1").json()["robot"]["capabilities"]
    assert "map" in can["can"] and "map" not in can["why_not"]


def test_a_ros_map_yaml_and_pgm_round_trip_with_map_servers_cells(svc):
    # the cells an image loads to under trinary mode, and the image written for them (planner.maps)
    cells = _cells(5, 7)
    occ = OccupancyMap(grid=cells, resolution_m=0.1, origin=(-2.0, 3.0, 0.0))
    body = {"yaml": "image: ignored.pgm\nresolution: 0.1\norigin: [-2.0, 3.0, 0.0]\nnegate: 0\n"
                    "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
            "pgm_base64": base64.b64encode(_pgm(map_to_image(occ))).decode()}
    r = svc.http.put("/api/robots/ros1/map", json=body, headers=ING)
    assert r.status_code == 200, r.text
    got, meta = _got_cells(svc, "ros1")
    np.testing.assert_array_equal(got, cells)
    assert meta["info"]["origin"] == {"x": -2.0, "y": 3.0, "theta": 0.0}
    # a robot first heard from by its map is an HTTP robot
    row = svc.http.get("/api/robots/ros1").json()["robot"]
    assert row["source"] == "http" and "map" in row["capabilities"]["can"]


def test_the_page_attaches_a_map_with_the_control_token_only(svc):
    svc.http.post("/api/robots/att1/telemetry", content=b'{"t": 1.0}', headers=ING)
    grid = OccupancyGrid.from_cells(_cells(3, 4), 0.5, Pose2D(x=0.0, y=0.0))
    assert svc.http.put("/api/robots/att1/map/attach", content=grid.to_json(), headers=ING).status_code == 401
    assert svc.http.put("/api/robots/att1/map", content=grid.to_json(), headers=CTL).status_code == 401
    assert svc.http.put("/api/robots/att1/map", content=grid.to_json()).status_code == 401
    assert svc.http.get("/api/robots/att1/map").status_code == 404  # nothing stored by the refused ones
    r = svc.http.put("/api/robots/att1/map/attach", content=grid.to_json(), headers=CTL)
    assert r.status_code == 200, r.text
    np.testing.assert_array_equal(_got_cells(svc, "att1")[0], grid.cells())
    # attach is for robots already known
    assert svc.http.put("/api/robots/nobody/map/attach", content=grid.to_json(), headers=CTL).status_code == 404


def _grid_dict(**info) -> dict:
    base = {"resolution": 0.1, "width": 2, "height": 2, "origin": {"x": 0.0, "y": 0.0, "theta": 0.0}}
    base.update(info)
    return {"info": base, "data": [0, 0, 0, 0]}


HOSTILE = [
    (b"", ["body"]),
    (b"not json", ["body"]),
    (b"[1, 2]", ["body"]),
    (b'{"hello": 1}', ["body"]),
    (b'{"info": {"resolution": NaN, "width": 2, "height": 2, "origin": {"x": 0, "y": 0, "theta": 0}}, '
     b'"data": [0,0,0,0]}', ["body"]),
    (b'{"info": {"resolution": 1e999, "width": 2, "height": 2, "origin": {"x": 0, "y": 0, "theta": 0}}, '
     b'"data": [0,0,0,0]}', ["body"]),
    (_grid_dict(resolution=-0.1), ["body", "info", "resolution"]),
    (_grid_dict(width=100_000), ["body", "info", "width"]),
    ({"info": _grid_dict(width=4000, height=4001)["info"], "data_zlib_b64": base64.b64encode(zlib.compress(bytes(16))).decode()}, ["body"]),
    ({"info": _grid_dict()["info"], "data": [0, 0, 0, 101]}, ["body"]),
    ({"info": _grid_dict()["info"], "data_zlib_b64": "!!!"}, ["body"]),
    ({"yaml": "resolution: 0.1\n", "pgm_base64": ""}, ["body", "yaml"]),
    ({"yaml": "image: m.pgm\nresolution: .inf\norigin: [0, 0, 0]\n", "pgm_base64": ""}, ["body", "yaml"]),
    ({"yaml": "image: m.pgm\nresolution: 0.1\norigin: [0, .nan, 0]\n", "pgm_base64": ""}, ["body", "yaml"]),
    ({"yaml": "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nresolutoin: 2\n", "pgm_base64": ""},
     ["body", "yaml"]),
    ({"yaml": "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n", "pgm_base64": "***"}, ["body", "pgm_base64"]),
    ({"yaml": "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n",
      "pgm_base64": base64.b64encode(b"P5\n100000 100000\n255\n\x00").decode()}, ["body", "pgm_base64"]),
    ({"yaml": "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n",
      "pgm_base64": base64.b64encode(b"P5\n4 4\n255\n\x00\x00").decode()}, ["body", "pgm_base64"]),
    ({"yaml": "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n",
      "pgm_base64": base64.b64encode(b"\x89PNG\r\n\x1a\n....").decode()}, ["body", "pgm_base64"]),
    ({"yaml": "a: &a [*a]\n", "pgm_base64": ""}, ["body", "yaml"]),
    ({"yaml": "x" * 20_000, "pgm_base64": ""}, ["body", "yaml"]),
    ({"yaml": 5, "pgm_base64": ""}, ["body", "yaml"]),
]


@pytest.mark.parametrize("body, loc", HOSTILE)
def test_a_hostile_map_body_gets_422_naming_the_field(svc, body, loc):
    svc.http.post("/api/robots/bad1/telemetry", content=b'{"t": 1.0}', headers=ING)
    kw = {"content": body} if isinstance(body, bytes) else {"json": body}
    r = svc.http.put("/api/robots/bad1/map", headers=ING, **kw)
    assert r.status_code == 422, r.text
    errors = r.json()["detail"]
    assert errors and all(e["msg"] for e in errors)
    assert errors[0]["loc"][: len(loc)] == loc, errors
    assert svc.http.get("/api/robots/bad1/map").status_code == 404


def test_a_body_over_the_limit_gets_413_before_it_is_parsed(svc):
    limit = svc.settings.max_body_bytes
    big = {"yaml": "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n", "pgm_base64": "A" * (limit + 16)}
    r = svc.http.put("/api/robots/big1/map", json=big, headers=ING)
    assert r.status_code == 413
    assert svc.http.get("/api/robots/big1/map").status_code == 404


def test_a_zenoh_robot_keeps_the_map_it_serves(svc):
    svc.parts.registry.seen("zen1", "zenoh", "sim")
    grid = OccupancyGrid.from_cells(_cells(2, 2), 0.5, Pose2D(x=0.0, y=0.0))
    assert svc.http.put("/api/robots/zen1/map", content=grid.to_json(), headers=ING).status_code == 409
    assert svc.http.put("/api/robots/zen1/map/attach", content=grid.to_json(), headers=CTL).status_code == 409


def test_the_routes_are_documented_with_their_tokens_and_a_body_schema_that_resolves(svc):
    import json

    spec = svc.http.get("/openapi.json").json()
    text = json.dumps(spec)
    assert "#/$defs/" not in text  # every reference resolves inside the document
    put = spec["paths"]["/api/robots/{robot_id}/map"]["put"]
    attach = spec["paths"]["/api/robots/{robot_id}/map/attach"]["put"]
    assert put["security"] == [{"ingestToken": []}, {"ingestAuthQuery": []}]
    assert attach["security"] == [{"controlToken": []}]
    forms = put["requestBody"]["content"]["application/json"]["schema"]["oneOf"]
    assert {"info"} <= set(forms[0]["properties"]) and set(forms[1]["required"]) == {"yaml", "pgm_base64"}
    assert forms[0]["properties"]["info"]["properties"]["origin"]["properties"]["x"]["type"] == "number"


def test_the_encoded_maps_kept_for_readers_stay_within_their_bytes(tmp_path, monkeypatch):
    """Each first read of a large map in ``list`` form once kept that form for good (some 150 MB for a
    4000 x 4000 map, for every robot read); the cache now holds the most recently read up to FORMS_MAX_BYTES,
    and a read after an eviction gives the same text."""
    from backend.core import maps as maps_mod

    monkeypatch.setattr(maps_mod, "FORMS_MAX_BYTES", 3_000_000)  # a small budget, the same rule
    srv = LiveServer(tmp_path, zenoh_enabled=False)
    try:
        w = 400  # 160,000 cells: the list JSON about 0.5 MB, ~2.5 MB kept with its list of cells
        cells = np.zeros(w * w, np.uint8)
        cells[::7] = 100
        grid = {"info": {"resolution": 0.05, "width": w, "height": w, "origin": {"x": 0.0, "y": 0.0, "theta": 0.0}},
                "data_zlib_b64": base64.b64encode(zlib.compress(cells.tobytes(), 9)).decode()}
        texts = {}
        for i in range(4):
            assert srv.http.put(f"/api/robots/big{i}/map", json=grid, headers=ING).status_code == 200
            r = srv.http.get(f"/api/robots/big{i}/map", headers={"Authorization": f"Bearer {CONTROL}"})
            assert r.status_code == 200 and len(r.json()["data"]) == w * w
            texts[i] = r.text
            assert 0 < srv.parts.maps.forms_bytes() <= 3_000_000
        r = srv.http.get("/api/robots/big0/map", headers={"Authorization": f"Bearer {CONTROL}"})  # evicted: made again
        assert r.text == texts[0]
    finally:
        srv.stop()
