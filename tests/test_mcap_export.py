"""MCAP recordings read back with the ``mcap`` reader and the rosbags CDR deserializer.

* the writer alone: known records in, the same values out on every topic, in time order;
* ``GET /api/robots/{id}/export.mcap`` of a real service (uvicorn, SQLite file) holding a few thousand
  samples ingested over HTTP: same message count per topic and the same values as the storage, a run
  filter, the viewer token, bad ranges;
* ``abhsmc export`` on the same kind of data directory, and its errors;
* ``abhsmc run --mcap`` against the run's own CSV trace, ``abhsmc nav --mcap`` against its metrics.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from support import AppServer

from interop import ros2msg
from interop.mcap_export import ROS_TOPICS, write_recording
from protocol.messages import OccupancyGrid, Pose2D, Status
from protocol.messages import Path as PathMsg

REPO = Path(__file__).resolve().parents[1]
VIEWER = "viewer-mcap"
INGEST = "ingest-mcap"
T0 = 1.8e9


def _own_type(store: dict, schema):
    """A rosbags type store holding the type a file's schema defines, built from the file's definition
    text alone (as any reader of the file would)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if schema.name not in store:
        ts = get_typestore(Stores.EMPTY)
        text = schema.data.decode()
        types = {}
        for i, part in enumerate(text.split("=" * 80 + "\n")):
            if i == 0:
                types.update(get_types_from_msg(part, schema.name))
            else:
                name, _, body = part.partition("\n")
                types.update(get_types_from_msg(body, name.removeprefix("MSG: ").strip()))
        ts.register(types)
        store[schema.name] = ts
    return store[schema.name]


def _record(topic: str, schema, msg) -> dict:
    """Our records as plain data, whichever encoding carried them."""
    from interop.mcap_export import telemetry_from_cdr

    if topic == "/telemetry":
        return telemetry_from_cdr(msg)
    if topic == "/events":
        kind, _, detail = msg.msg.partition(": ")
        robot, _, source = msg.name.partition("/")
        assert msg.function == kind
        return {"kind": kind, "detail": json.loads(detail) if detail else {}, "source": source, "robot": robot,
                "level": {20: "info", 30: "warning"}[msg.level], "t_s": ros2msg.stamp_s(msg.stamp)}
    return json.loads(msg.data)  # std_msgs/msg/String holding JSON


def read_mcap(data: bytes):
    """``(header, {topic: [(log_time_ns, schema, channel, decoded)]}, summary)`` of an MCAP file; our own
    records (/telemetry, /events, /status, /gains) decoded to plain data in either encoding."""
    from mcap.reader import make_reader

    reader = make_reader(io.BytesIO(data))
    header = reader.get_header()
    out: dict[str, list] = {}
    stores: dict = {}
    encodings = set()
    for schema, channel, message in make_reader(io.BytesIO(data)).iter_messages(log_time_order=False):
        encodings.add(channel.message_encoding)
        if channel.message_encoding == "cdr":
            assert schema.encoding == "ros2msg"
            if schema.name in ros2msg.TYPES:
                decoded = ros2msg.decode(message.data, schema.name)
            else:
                decoded = _record(channel.topic, schema,
                                  _own_type(stores, schema).deserialize_cdr(message.data, schema.name))
        else:
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            decoded = json.loads(message.data)
            if channel.topic == "/events":
                decoded["level"] = {2: "info", 3: "warning"}[decoded["level"]]
        out.setdefault(channel.topic, []).append((message.log_time, schema, channel, decoded))
    assert len(encodings) == 1 or set(out) - {"/telemetry", "/events", "/status", "/gains"}
    return header, out, make_reader(io.BytesIO(data)).get_summary()


def sample(i: int, run: str | None = None) -> dict:
    th = 0.5 * math.sin(0.01 * i) + 3.0 * (i % 7 == 0)  # some headings beyond pi: stored unwrapped
    d = {"seq": i, "t_robot_s": 0.02 * i, "t_wall_s": T0 + 0.02 * i, "x_m": 0.001 * i, "y_m": math.cos(0.003 * i),
         "theta_rad": th, "v_mps": 0.25 + 1e-4 * i, "omega_radps": -0.1, "x_r_m": 0.001 * i + 0.01,
         "y_r_m": 1.0, "theta_r_rad": th - 0.01, "v_r_mps": 0.25, "omega_r_radps": -0.09, "e_x_m": -0.01,
         "e_y_m": math.cos(0.003 * i) - 1.0, "e_theta_rad": 0.01, "nav_state": "following",
         "controller_id": "abhsmc"}
    if i % 10 == 3:  # a sample without velocities: no /odom and no /cmd_vel for it
        for k in ("v_mps", "omega_radps", "v_r_mps", "omega_r_radps"):
            d.pop(k)
    if run is not None:
        d["run_id"] = run
    return d


def expected_counts(samples: list[dict]) -> dict[str, int]:
    def has(d, *ks):
        return all(d.get(k) is not None for k in ks)

    return {"/telemetry": len(samples),
            "/odom": sum(has(d, "x_m", "y_m", "theta_rad", "v_mps", "omega_radps") for d in samples),
            "/tf": sum(has(d, "x_m", "y_m", "theta_rad") for d in samples),
            "/cmd_vel": sum(has(d, "v_r_mps", "omega_r_radps") for d in samples),
            "/reference": sum(has(d, "x_r_m", "y_r_m", "theta_r_rad") for d in samples)}


def check_samples(topics: dict, samples: list[dict], robot_id: str | None = None) -> None:
    """Every sample's values on /telemetry, /odom, /tf, /cmd_vel and /reference, in time order (stored
    samples carry ``robot_id`` too)."""
    for topic, lst in topics.items():
        times = [t for t, *_ in lst]
        assert times == sorted(times), f"{topic} out of time order"
    tel = [d for *_, d in topics["/telemetry"]]
    assert len(tel) == len(samples)
    for got, want in zip(tel, samples, strict=True):
        assert got == {**{k: v for k, v in want.items() if v is not None},
                       **({"robot_id": robot_id} if robot_id else {})}
    by_seq = {d["seq"]: d for d in samples}
    ns = {round(d["t_wall_s"] * 1e9): d for d in samples}
    for t, _s, _c, m in topics["/odom"]:
        d = ns[t]
        o = ros2msg.odom_from_msg(m)
        assert (o.x_m, o.y_m, o.v_mps, o.omega_radps) == (d["x_m"], d["y_m"], d["v_mps"], d["omega_radps"])
        assert o.theta_rad == pytest.approx(math.atan2(math.sin(d["theta_rad"]), math.cos(d["theta_rad"])), abs=1e-12)
        assert o.frame_id == "map" and o.child_frame_id == "base_link"
        assert ros2msg.stamp_s(m.header.stamp) == pytest.approx(d["t_wall_s"], abs=2e-9)
    for t, _s, _c, m in topics["/cmd_vel"]:
        assert ros2msg.twist_from_msg(m) == (ns[t]["v_r_mps"], ns[t]["omega_r_radps"])
    for t, _s, _c, m in topics["/reference"]:
        pose, frame, _ = ros2msg.pose2d_from_pose_stamped(m)
        assert (pose.x, pose.y, frame) == (ns[t]["x_r_m"], ns[t]["y_r_m"], "map")
    for t, _s, _c, m in topics["/tf"]:
        (tr,) = ros2msg.transforms_from_msg(m)
        assert (tr.parent, tr.child, tr.x_m, tr.y_m) == ("map", "base_link", ns[t]["x_m"], ns[t]["y_m"])
    assert set(by_seq) == {d["seq"] for d in tel}


# --------------------------------------------------------------------------- the writer alone


GRID = OccupancyGrid.from_cells(np.array([[0, 100, -1], [0, 0, 50]]), 0.05, Pose2D(x=-2.0, y=1.0, theta=0.25))
PLAN = PathMsg(kind="global", stamp_s=3.0, poses=[Pose2D(x=0, y=0), Pose2D(x=1, y=2, theta=1.0)])


@pytest.mark.parametrize("records", ["cdr", "json"])
def test_writer_round_trip_of_every_kind_of_record(records):
    samples = [sample(i) for i in range(600)]
    events = [{"t_wall_s": T0 + 1.0, "t_robot_s": 1.0, "kind": "goal", "detail": {"x_m": 4.39, "y_m": 0.0},
               "source": "robot"},
              {"t_wall_s": T0 + 5.5, "t_robot_s": 5.5, "kind": "invalid_message", "detail": {}, "source": "service"}]
    status = Status(nav_state="following", t_robot_s=2.0)
    messages = [(T0, "map", GRID), (T0 + 2.0, "status", status), (T0 + 3.0, "plan/global", PLAN)]
    buf = io.BytesIO()
    stats = write_recording(buf, "r1", iter(samples), iter(events), iter(messages), metadata={"note": "x"},
                            records=records)
    header, topics, summary = read_mcap(buf.getvalue())
    assert header.profile == ("ros2" if records == "cdr" else "")  # json channels are outside the ros2 profile
    encodings = {c.message_encoding for c in summary.channels.values()}
    # rosbag2 refuses a file whose topics mix serialization formats: the default keeps every topic CDR
    assert encodings == ({"cdr"} if records == "cdr" else {"cdr", "json"})
    counts = {t: len(v) for t, v in topics.items()}
    assert counts == {**expected_counts(samples), "/events": 2, "/map": 1, "/status": 1, "/plan": 1}
    assert stats.messages == counts and stats.bytes == len(buf.getvalue())
    assert {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()} == counts
    check_samples(topics, samples)
    # the whole file in time order across topics (the three inputs were merged), as written
    from mcap.reader import make_reader

    order = [(m.log_time, c.topic) for _, c, m in make_reader(io.BytesIO(buf.getvalue())).iter_messages(
        log_time_order=False)]
    assert [t for t, _ in order] == sorted(t for t, _ in order)
    assert order[0] == (round(T0 * 1e9), "/odom") and ((round(T0 * 1e9), "/map") in order[:8])
    assert order[-1][0] == round(samples[-1]["t_wall_s"] * 1e9)
    # ROS types and their definition text
    for topic, lst in topics.items():
        if topic in ROS_TOPICS:
            schema = lst[0][1]
            assert schema.name == ROS_TOPICS[topic]
            assert schema.data.decode() == ros2msg.message_definition(schema.name)
    # the map, cell for cell; the plan, pose for pose
    (_, _, _, m), = topics["/map"]
    back = ros2msg.occupancy_grid_from_msg(m)
    assert back.cells().tolist() == GRID.cells().tolist()
    assert back.info.origin.x == -2.0 and back.info.origin.theta == pytest.approx(0.25)
    (t, _, _, p), = topics["/plan"]
    assert t == round((T0 + 3.0) * 1e9)
    assert [(q.x, q.y) for q in ros2msg.path_from_msg(p).poses] == [(0, 0), (1, 2)]
    # events: Log lines carrying the stored values, at their times
    ev = [d for *_, d in topics["/events"]]
    assert [(e["kind"], e["detail"], e["source"]) for e in ev] == [(e["kind"], e["detail"], e["source"]) for e in events]
    assert [t for t, *_ in topics["/events"]] == [round(e["t_wall_s"] * 1e9) for e in events]
    assert [e["level"] for e in ev] == ["info", "warning"]
    assert topics["/status"][0][3] == status.model_dump(mode="json", exclude_none=True)
    tschema = topics["/telemetry"][0][1]
    if records == "json":  # the schema the Foxglove server advertises; robot time rides along
        assert [e["t_robot_s"] for e in ev] == [1.0, 5.5]
        s = json.loads(tschema.data)
        assert s["title"] == "abhsmc.Telemetry" and s["properties"]["e_theta_rad"]["type"] == "number"
    else:
        from interop.mcap_export import TELEMETRY_MSG

        fields = [ln for ln in TELEMETRY_MSG.splitlines() if ln and not ln.startswith("#")]
        assert tschema.name == "abhsmc_msgs/msg/Telemetry" and tschema.data.decode().splitlines() == fields
        assert topics["/events"][0][1].name == "rcl_interfaces/msg/Log"


def test_rosbags_reads_cdr_recordings_and_refuses_json_ones_by_their_profile(tmp_path):
    """rosbags (the independent rosbag2 reader) opens a ``records=cdr`` file and decodes every message
    of the ROS topics with its Jazzy and Humble type stores; a ``records=json`` file is refused with its
    own error naming the profile, never a KeyError on the first JSON schema."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    samples = [sample(i) for i in range(50)]
    for records in ("cdr", "json"):
        with open(tmp_path / f"{records}.mcap", "wb") as f:
            write_recording(f, "r1", iter(samples), (), iter([(T0, "map", GRID)]), records=records)
    for store in (Stores.ROS2_JAZZY, Stores.ROS2_HUMBLE):
        with AnyReader([tmp_path / "cdr.mcap"], default_typestore=get_typestore(store)) as reader:
            conns = [c for c in reader.connections if c.topic in ("/odom", "/tf", "/map")]
            got = {}
            for conn, _t, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                got.setdefault(conn.topic, []).append(msg)
        want = expected_counts(samples)
        assert {k: len(v) for k, v in got.items()} == {"/odom": want["/odom"], "/tf": want["/tf"], "/map": 1}
        posed = [d for d in samples if all(d.get(k) is not None for k in ("x_m", "y_m", "theta_rad"))]
        assert [m.transforms[0].transform.translation.x for m in got["/tf"]] == [d["x_m"] for d in posed]
        assert list(got["/map"][0].data) == [0, 100, -1, 0, 0, 50]
    with pytest.raises(AnyReaderError, match="Profile is not ros2"), AnyReader([tmp_path / "json.mcap"]):
        pass


def test_writer_yields_the_file_in_pieces_while_it_writes():
    from interop.mcap_export import CHUNK_BYTES, iter_recording

    pieces = []
    consumed = 0

    def telemetry():
        nonlocal consumed
        for i in range(20_000):
            consumed = i
            yield sample(i)

    seen_at = []
    for piece in iter_recording("r1", telemetry()):
        pieces.append(piece)
        seen_at.append(consumed)
    assert len(pieces) > 3
    assert seen_at[0] < 19_999  # the first bytes came before the input was read to its end
    assert max(len(p) for p in pieces) < 2 * CHUNK_BYTES
    _, topics, _ = read_mcap(b"".join(pieces))
    assert len(topics["/telemetry"]) == 20_000


# --------------------------------------------------------------------------- the route


class Service:
    def __init__(self, tmp: Path):
        from backend.app import create_app
        from backend.core.settings import Settings

        self.app = create_app(Settings(data_dir=tmp, ingest_token=INGEST, control_token="control-mcap",
                                       viewer_token=VIEWER, zenoh_enabled=False, retention_days=0,
                                       ingest_rate_hz=0, ingest_token_rate_hz=0, foxglove_enabled=False))
        self.server = AppServer(self.app).start()
        self.http = httpx.Client(base_url=self.server.url, timeout=30.0)

    def stop(self):
        self.http.close()
        self.server.stop()


RUN_A, RUN_B = "20261216T100000Z-aaaaaa", "20261216T110000Z-bbbbbb"
N_A, N_B = 2500, 1500


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """A service holding two runs of robot r1 (ingested over HTTP), its events, map and plan."""
    from backend.core.storage import WriteBatch

    s = Service(tmp_path_factory.mktemp("mcap"))
    samples = [sample(i, RUN_A) for i in range(N_A)] + [sample(i, RUN_B) for i in range(N_A, N_A + N_B)]
    auth = {"Authorization": f"Bearer {INGEST}"}
    for i in range(0, len(samples), 1000):
        r = s.http.post("/api/robots/r1/telemetry", json=samples[i:i + 1000], headers=auth)
        assert r.status_code == 200, r.text
    b = WriteBatch()
    b.events.append(("r1", T0 + 10.0, 10.0, "goal", {"x_m": 1.5}, "robot"))
    b.events.append(("r1", T0 + 60.0, 60.0, "nav_state", {"from": "following", "to": "goal_reached"}, "service"))
    b.events.append(("r1", T0 - 100.0, None, "gains", {"k": 1}, "robot"))  # before every sample: not exported
    b.latest.append(("r1", "map", T0 - 50.0, GRID.to_json()))
    b.latest.append(("r1", "plan/global", T0 + 20.0, PLAN.model_copy(update={"robot_id": "r1"}).to_json()))
    s.app.state.storage.write_batch(b)
    yield s, samples
    s.stop()


def _get(s, query: str = "", token: str | None = VIEWER):
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    return s.http.get(f"/api/robots/r1/export.mcap{query}", headers=headers)


def test_route_exports_every_stored_stream(stored):
    s, samples = stored
    r = _get(s)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/x-mcap"
    assert r.headers["content-disposition"] == 'attachment; filename="r1.mcap"'
    assert "content-length" not in r.headers  # streamed while written
    header, topics, _ = read_mcap(r.content)
    assert header.profile == "ros2"
    counts = {t: len(v) for t, v in topics.items()}
    assert counts == {**expected_counts(samples), "/events": 2, "/map": 1, "/plan": 1}
    rows = s.app.state.storage.telemetry("r1", None, None, ("seq",))
    assert counts["/telemetry"] == len(rows) == N_A + N_B
    check_samples(topics, samples, "r1")
    # the map arrived before the first sample: logged at the first sample; the plan at its receive time
    assert topics["/map"][0][0] == round(samples[0]["t_wall_s"] * 1e9)
    assert topics["/plan"][0][0] == round((T0 + 20.0) * 1e9)
    assert [d["kind"] for *_, d in topics["/events"]] == ["goal", "nav_state"]


def test_route_json_records(stored):
    s, samples = stored
    r = _get(s, "?records=json&run_id=" + RUN_A)
    assert r.status_code == 200
    header, topics, summary = read_mcap(r.content)
    assert header.profile == ""
    assert {c.topic: c.message_encoding for c in summary.channels.values()}["/telemetry"] == "json"
    check_samples({k: v for k, v in topics.items() if k in expected_counts([])}, samples[:N_A], "r1")
    assert [d["t_robot_s"] for *_, d in topics["/events"]] == [10.0]
    assert _get(s, "?records=xml").status_code == 422


def test_route_run_and_range_filters(stored):
    s, samples = stored
    r = _get(s, f"?run_id={RUN_B}")
    assert r.status_code == 200
    assert r.headers["content-disposition"] == f'attachment; filename="r1-{RUN_B}.mcap"'
    _, topics, _ = read_mcap(r.content)
    check_samples({k: v for k, v in topics.items() if k in expected_counts([])}, samples[N_A:], "r1")
    assert [d["kind"] for *_, d in topics["/events"]] == ["nav_state"]  # the goal event is in run A's span
    assert "/plan" in topics and topics["/plan"][0][0] == round(samples[N_A]["t_wall_s"] * 1e9)
    lo, hi = samples[100]["t_wall_s"], samples[199]["t_wall_s"]
    _, topics, _ = read_mcap(_get(s, f"?start_s={lo!r}&end_s={hi!r}").content)
    assert [d["seq"] for *_, d in topics["/telemetry"]] == list(range(100, 200))


def test_route_refusals_say_why(stored):
    s, _ = stored
    r = _get(s, token=None)
    assert r.status_code == 401 and "viewer token" in r.json()["detail"]
    assert _get(s, token="wrong").status_code == 401
    r = s.http.get("/api/robots/nobody/export.mcap", headers={"Authorization": f"Bearer {VIEWER}"})
    assert r.status_code == 404
    r = _get(s, "?start_s=10&end_s=5")
    assert r.status_code == 422 and "before start_s" in r.text
    r = _get(s, "?start_s=5&end_s=10")
    assert r.status_code == 404 and "no telemetry" in r.json()["detail"] and "/runs" in r.json()["detail"]
    r = _get(s, "?run_id=no such run")
    assert r.status_code == 422
    r = _get(s, "?start_s=nan")
    assert r.status_code == 422


# --------------------------------------------------------------------------- the CLI


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    from backend.core.storage import SqliteStorage

    d = tmp_path_factory.mktemp("cli")
    st = SqliteStorage(d / "abhsmc.sqlite3")
    st.insert_telemetry("robot-7", [sample(i) for i in range(3000)], "http")
    st.close()
    return d


def test_cli_export_writes_the_recording(data_dir, tmp_path, capsys):
    from abhsmc import cli

    out = tmp_path / "r.mcap"
    rc = cli.main(["export", "--data-dir", str(data_dir), "--robot", "robot-7", "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "/telemetry 3000" in cap.out and "3000/3000" in cap.err  # the summary; the progress bar on stderr
    _, topics, _ = read_mcap(out.read_bytes())
    check_samples(topics, [sample(i) for i in range(3000)], "robot-7")
    assert not (tmp_path / "r.mcap.part").exists()
    lo, hi = sample(10)["t_wall_s"], sample(19)["t_wall_s"]
    rc = cli.main(["export", "--data-dir", str(data_dir), "--robot", "robot-7", "--start-s", repr(lo),
                   "--end-s", repr(hi), "--out", str(out), "--quiet"])
    assert rc == 0
    _, topics, _ = read_mcap(out.read_bytes())
    assert [d["seq"] for *_, d in topics["/telemetry"]] == list(range(10, 20))


@pytest.mark.parametrize(("argv", "needle"), [
    (["--robot", "robot-8"], "did you mean 'robot-7'"),
    (["--robot", "robot 7"], "a robot id has letters"),
    (["--robot", "robot-7", "--run-id", "x y"], "a run id has letters"),
    (["--robot", "robot-7", "--start-s", "20", "--end-s", "10"], "is before --start-s"),
    (["--robot", "robot-7", "--start-s", "10", "--end-s", "20"], "has no telemetry"),
    (["--robot", "robot-7", "--run-id", "nope"], "has no telemetry in run 'nope'"),
])
def test_cli_export_refusals(data_dir, tmp_path, capsys, argv, needle):
    from abhsmc import cli

    rc = cli.main(["export", "--data-dir", str(data_dir), *argv, "--out", str(tmp_path / "x.mcap"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and "Traceback" not in err
    assert not (tmp_path / "x.mcap").exists()


def test_cli_export_needs_a_data_dir_and_an_mcap_name(tmp_path, data_dir, capsys):
    from abhsmc import cli

    rc = cli.main(["export", "--data-dir", str(tmp_path / "none"), "--robot", "r", "--out", str(tmp_path / "x.mcap")])
    assert rc == 2 and "no abhsmc.sqlite3 there" in capsys.readouterr().err
    assert not (tmp_path / "none").exists()
    rc = cli.main(["export", "--data-dir", str(data_dir), "--robot", "robot-7", "--out", str(tmp_path / "x.bag")])
    assert rc == 2 and "ending in .mcap" in capsys.readouterr().err


def test_cli_export_changes_nothing_in_the_file_it_reads(tmp_path, data_dir, capsys):
    """An export opens the database read-only: the service's own file comes out byte for byte the same, and
    an empty file or another program's SQLite file are refused (exit 3) and left as they were, where the
    export once wrote the service's tables into them."""
    import hashlib
    import shutil
    import sqlite3

    from abhsmc import cli

    own = tmp_path / "own"
    shutil.copytree(data_dir, own)
    db = own / "abhsmc.sqlite3"
    before = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in own.iterdir()}
    assert cli.main(["export", "--data-dir", str(own), "--robot", "robot-7", "--out", str(tmp_path / "a.mcap"),
                     "--quiet"]) == 0
    assert {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in own.iterdir()} == before
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "abhsmc.sqlite3").write_bytes(b"")
    other = tmp_path / "other"
    other.mkdir()
    with sqlite3.connect(other / "abhsmc.sqlite3") as conn:
        conn.execute("CREATE TABLE foo (x)")
    other_bytes = (other / "abhsmc.sqlite3").read_bytes()
    for d in (empty, other):
        capsys.readouterr()
        rc = cli.main(["export", "--data-dir", str(d), "--robot", "r1", "--out", str(tmp_path / "b.mcap"), "--quiet"])
        err = capsys.readouterr().err
        assert rc == 3 and "holds no data of this service" in err and "Traceback" not in err, err
    assert (empty / "abhsmc.sqlite3").read_bytes() == b""
    assert (other / "abhsmc.sqlite3").read_bytes() == other_bytes
    assert db.is_file()


# --------------------------------------------------------------------------- simulated runs


def test_run_mcap_matches_the_runs_own_trace(tmp_path, capsys):
    from abhsmc import cli

    scenario = REPO / "examples" / "scenarios" / "line_nominal_abhsmc.yaml"
    mc, trace = tmp_path / "run.mcap", tmp_path / "trace.csv"
    t_before = time.time()
    rc = cli.main(["run", str(scenario), "--duration-s", "2", "--quiet", "--mcap", str(mc), "--trace", str(trace)])
    assert rc == 0, capsys.readouterr().err
    rows = list(csv.DictReader(trace.open()))
    _, topics, _ = read_mcap(mc.read_bytes())
    assert {t: len(v) for t, v in topics.items()} == {t: len(rows) for t in
                                                       ("/telemetry", "/odom", "/tf", "/cmd_vel", "/reference")}
    t0 = topics["/telemetry"][0][0] / 1e9 - float(rows[0]["t_s"])
    assert t_before - 1.0 <= t0 <= time.time()  # times: the run's start + simulated time
    for row, (_, _, _, d), (_, _, _, o) in zip(rows, topics["/telemetry"], topics["/odom"], strict=True):
        assert d["t_robot_s"] == pytest.approx(float(row["t_s"]), rel=1e-8, abs=1e-9)
        for k in ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "x_r_m", "y_r_m", "theta_r_rad",
                  "torque_right_nm", "torque_left_nm"):
            assert d[k] == pytest.approx(float(row[k]), rel=1e-8, abs=1e-9), k  # the CSV keeps 9 digits
        assert d["e_x_m"] == pytest.approx(d["x_m"] - d["x_r_m"], abs=1e-15)
        odo = ros2msg.odom_from_msg(o)
        assert (odo.x_m, odo.v_mps) == (d["x_m"], d["v_mps"])


def test_nav_mcap_holds_the_run_map_plans_and_events(tmp_path, capsys):
    from abhsmc import cli

    world = REPO / "examples" / "worlds" / "paper_experiment.yaml"
    mc = tmp_path / "nav.mcap"
    cli.main(["nav", str(world), "--out", str(tmp_path / "out"), "--quiet", "--no-figure", "--max-time-s", "4",
              "--mcap", str(mc)])
    capsys.readouterr()
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    _, topics, _ = read_mcap(mc.read_bytes())
    assert {"/telemetry", "/odom", "/cmd_vel", "/reference", "/map", "/plan", "/local_plan", "/events"} <= set(topics)
    assert len(topics["/map"]) == 1 and len(topics["/plan"]) >= 1
    tel = [d for *_, d in topics["/telemetry"]]
    xy = np.array([[d["x_m"], d["y_m"]] for d in tel])
    assert float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) == pytest.approx(metrics["path_length_m"], rel=1e-9)
    assert max(d["t_robot_s"] for d in tel) == pytest.approx(4.0, abs=0.05)
    grid = ros2msg.occupancy_grid_from_msg(topics["/map"][0][3])
    assert grid.info.width > 10 and set(np.unique(grid.cells())) <= set(range(-1, 101))
    assert all(d["controller_id"] == metrics["controller_id"] for d in tel[:5])


def test_a_record_that_cannot_be_encoded_is_left_out_whole_and_counted():
    """A non-finite number (a row edited into the database by hand) costs that sample only: none of its
    messages is written, every other sample is, and the count is in the file's summary metadata."""
    from mcap.reader import make_reader

    samples = [sample(i) for i in range(50)]
    bad = dict(samples[20], theta_rad=math.inf)
    buf = io.BytesIO()
    stats = write_recording(buf, "r1", samples[:20] + [bad] + samples[21:])
    assert stats.skipped == 1 and stats.telemetry == 49
    _, topics, _ = read_mcap(buf.getvalue())
    kept = samples[:20] + samples[21:]
    assert {t: len(v) for t, v in topics.items()} == expected_counts(kept)
    check_samples(topics, kept)
    meta = {m.name: m.metadata for m in make_reader(io.BytesIO(buf.getvalue())).iter_metadata()}
    assert meta["abhsmc.summary"] == {"telemetry": "49", "skipped": "1"}
    assert meta["abhsmc"]["robot_id"] == "r1" and meta["abhsmc"]["records"] == "cdr"


def test_scans_are_stored_at_their_rate_and_exported_as_laser_scans(tmp_path):
    """Scans offered 20 times a second are stored at ``ABHSMC_SCAN_STORE_HZ`` (2 by default) and come back
    in the export as ``sensor_msgs/msg/LaserScan`` on ``/scan``, read by rosbags with the Jazzy type store."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from protocol.messages import LaserScan

    s = Service(tmp_path)
    try:
        samples = [sample(i) for i in range(100)]  # T0 .. T0 + 1.98 s
        r = s.http.post("/api/robots/r1/telemetry", json=samples, headers={"Authorization": f"Bearer {INGEST}"})
        assert r.status_code == 200, r.text
        ingest = s.app.state.ingest
        for k in range(40):  # 20 Hz for 2 s
            scan = LaserScan(angle_min=-1.0, angle_max=1.0, angle_increment=0.5, range_min=0.1, range_max=8.0,
                             ranges=[1.0 + k, 2.0, None, 3.0, 4.0], frame_id="base_scan")
            ingest.record_latest("r1", "scan", scan, "zenoh", T0 + 0.05 * k)
        assert s.app.state.writer.flush(10)
        r = _get(s)
        assert r.status_code == 200, r.text
        _, topics, _ = read_mcap(r.content)
        stamps = [t for t, *_ in topics["/scan"]]
        assert stamps == [round((T0 + 0.5 * j) * 1e9) for j in range(4)]  # 2 per second, within the span
        assert topics["/scan"][0][1].name == "sensor_msgs/msg/LaserScan"
        (tmp_path / "r1.mcap").write_bytes(r.content)
        with AnyReader([tmp_path / "r1.mcap"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            conns = [c for c in reader.connections if c.topic == "/scan"]
            msgs = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages(connections=conns)]
        assert [m.ranges[0] for m in msgs] == [1.0, 11.0, 21.0, 31.0]  # the scans of k = 0, 10, 20, 30
        assert msgs[0].header.frame_id == "base_scan"
        assert not math.isfinite(msgs[0].ranges[2])  # a ray without a return
    finally:
        s.stop()
