"""The zenoh path reads a receive batch of telemetry in one call: first by the strict decoder
(``backend.core.ingest._STRICT_TELEMETRY``), which may refuse what the model accepts but must never accept
what it refuses, nor yield other values; then by the model's own validators into plain dicts
(``_TELEMETRY_DICTS``), which must accept and refuse exactly what the Telemetry model does and name the
same fields. A batch through ``Ingest.handle_batch`` must store what validating each payload with the
model would."""

from __future__ import annotations

import itertools
import json
import math

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from backend.core.components import Components
from backend.core.ingest import _STRICT_TELEMETRY, _TELEMETRY_DICTS, joined_flat_objects, single_flat_object
from backend.core.settings import Settings
from backend.core.storage import TELEMETRY_COLUMNS, SqliteStorage
from protocol.messages import TELEMETRY_FIELDS, Telemetry

#: values a hostile or broken robot may put in any field, as JSON text
HOSTILE_VALUES = [
    "0", "1", "-1", "0.5", "-0.0", "1e6", "1e6.5", "1000000.0001", "-1000000.0001", "1e10", "1.0000001e10",
    "1e308", "1e309", "-1e309", "NaN", "Infinity", "-Infinity", "nan", "inf", "9223372036854775807",
    "9223372036854775808", "-9223372036854775809", "123456789012345678901234567890", "1.5e-320", "true",
    "false", "null", '""', '"1.5"', '"abhsmc"', '"following"', '"idle"', '"FOLLOWING"', '"a b"', '"x}{"',
    '"' + "r" * 64 + '"', '"' + "r" * 65 + '"', '"robot-1"', '"-robot"', '"\\u00e9t\\u00e9"', '"\\ud800"',
    "[]", "[1]", "{}", '{"a":1}', "2", "100.0", "100.000001", "-100.5", "200", "1000.5", "1e4", "10000.1",
    "1e9", "1000000000.5", "3.14159", '"20261216T193542Z-3fa9c1"', '"run:1.2"', "12.0", "-7",
    '"abhsmc\\n"', '"r1\\n"', '"\\u0061bhsmc"', '"idle "', '"\\u0000"', "0.1", "1E2", "-1e-7", "5e-324",
    "999999.99999999999", "1000000.00000000001", "1e-400", "0e0", "2.5e+2", '"goal_reached"', '"bhsmc"',
]
_ROBOTS = itertools.count()
FIELD_NAMES = [*TELEMETRY_FIELDS, "v", "t", "unknown", "X_M", ""]


def _json_key(k: str) -> str:
    return json.dumps(k)


#: a valid value of each field, as JSON text (a sample near the boundary between accepted and refused)
VALID = {"schema_version": "1", "robot_id": '"r1"', "seq": "3", "t_robot_s": "1.5", "t_wall_s": "1.8e9",
         "controller_id": '"abhsmc"', "nav_state": '"following"', "run_id": '"20261216T193542Z-3fa9c1"'}


@st.composite
def payloads(draw) -> bytes:
    """A JSON object of telemetry fields: mostly valid values with one to three fields given a hostile
    value (or an unknown or repeated field), sometimes the robot time left out; or a text that is not
    one flat object."""
    kind = draw(st.integers(0, 9))
    names = draw(st.lists(st.sampled_from(TELEMETRY_FIELDS), max_size=10, unique=True))
    if "t_robot_s" not in names and kind < 8:
        names.append("t_robot_s")
    parts = {k: VALID.get(k, draw(st.sampled_from(["0.25", "-3", "0", "12.5"]))) for k in names}
    for _ in range(draw(st.integers(0 if kind < 5 else 1, 3))):
        parts[draw(st.sampled_from(FIELD_NAMES))] = draw(st.sampled_from(HOSTILE_VALUES))
    items = [f"{_json_key(k)}:{v}" for k, v in parts.items()]
    if kind == 6 and items:
        items.append(items[0].split(":")[0] + ":" + draw(st.sampled_from(HOSTILE_VALUES)))  # a key twice
    text = "{" + ",".join(items) + "}"
    if kind == 7:
        text = draw(st.sampled_from(["[", "", " ", "null", "1", "[]", '"x"', text[:-1], text + "}", " " + text]))
    elif kind == 8:
        text = text + "," + text
    return text.encode()


def _model(p: bytes):
    try:
        return Telemetry.model_validate_json(p).model_dump(), None
    except ValidationError as exc:
        return None, [(tuple(e["loc"]), e["type"]) for e in exc.errors()]


def _strict(p: bytes):
    try:
        got = _STRICT_TELEMETRY.decode(b"[" + p + b"]")
    except msgspec.MsgspecError:
        return None
    if len(got) != 1:  # "" or "{},{}": the count check refuses it (and joined_flat_objects first)
        return None
    return dict(zip(got[0].__struct_fields__, msgspec.structs.astuple(got[0]), strict=True))


def _fast(p: bytes):
    try:
        got = _TELEMETRY_DICTS.validate_json(b"[" + p + b"]")
    except ValidationError as exc:
        return None, [(tuple(e["loc"][1:]), e["type"]) for e in exc.errors()]
    return (got[0], None) if len(got) == 1 else (None, [((), "count")])


def _same(a, b) -> bool:
    """Equal values, NaN nowhere (both refuse it), -0.0 and 0.0 told apart."""
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if type(x) is not type(y) or x != y or (isinstance(x, float) and math.copysign(1, x) != math.copysign(1, y)):
            return False
    return True


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(payloads())
def test_batch_validator_accepts_and_refuses_what_the_model_does(p):
    model_ok, model_err = _model(p)
    fast_ok, fast_err = _fast(p)
    strict_ok = _strict(p)
    if strict_ok is not None:  # the strict reader accepts only what the model accepts, with its values
        assert model_ok is not None and _same(model_ok, strict_ok), (p, model_err, strict_ok)
    if not single_flat_object(p):
        # never joined with others; only the acceptance of a lone flat object matters
        assert (fast_ok is None) or (model_ok is not None and _same(model_ok, fast_ok))
        return
    assert (model_ok is None) == (fast_ok is None), (p, model_err, fast_err)
    if model_ok is not None:
        assert _same(model_ok, fast_ok), (p, model_ok, fast_ok)
    else:
        # the same fields for the same reasons (an unknown field given twice is listed once by the model,
        # twice by the dict validator; its errors are never shown: a refused batch is validated again
        # one by one with the model, which names them)
        assert set(model_err) == set(fast_err), (p, model_err, fast_err)


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(["robot_id", "controller_id", "run_id", "nav_state"]),
       st.one_of(st.text(alphabet="ab1_-.:Z \n\r\t\u00e9\u0130\u212a{}\"\\", max_size=70),
                 st.sampled_from(["idle", "following", "abhsmc", "r" * 64, "r" * 65, "a\n", "idle\n", "\u212a"])))
def test_strict_reader_checks_strings_as_the_model_does(field, value):
    p = json.dumps({"t_robot_s": 1.0, field: value}).encode()
    model_ok, _ = _model(p)
    strict_ok = _strict(p)
    if strict_ok is not None:
        assert model_ok is not None and _same(model_ok, strict_ok), (p, strict_ok)
    # the strict reader takes every string the model takes (none of them needs a lax conversion)
    assert (strict_ok is None) == (model_ok is None), p


def test_known_answers_of_the_batch_validator():
    ok = b'{"t_robot_s": 1, "seq": 7, "x_m": -2.5, "nav_state": "following", "run_id": "r1"}'
    (d,) = _TELEMETRY_DICTS.validate_json(b"[" + ok + b"]")
    assert d == Telemetry.model_validate_json(ok).model_dump()
    assert d["t_robot_s"] == 1.0 and isinstance(d["t_robot_s"], float) and d["seq"] == 7 and d["y_m"] is None
    assert d["schema_version"] == 1 and set(d) == set(TELEMETRY_FIELDS)
    for bad, field in ((b'{"t_robot_s": 1, "v_mps": NaN}', "v_mps"), (b'{"t_robot_s": 1, "x_m": 1e7}', "x_m"),
                       (b'{"t_robot_s": 1, "zz": 1}', "zz"), (b'{"seq": 1}', "t_robot_s"),
                       (b'{"t_robot_s": 1, "seq": -1}', "seq"), (b'{"t_robot_s": 1, "seq": 1.5}', "seq"),
                       (b'{"t_robot_s": 1, "nav_state": "bad"}', "nav_state")):
        with pytest.raises(ValidationError) as exc:
            _TELEMETRY_DICTS.validate_json(b"[" + bad + b"]")
        assert [e["loc"] for e in exc.value.errors()] == [(0, field)], bad


def test_known_answers_of_the_strict_reader():
    ok = b'{"t_robot_s": 1, "seq": 7, "x_m": -2.5, "nav_state": "following", "run_id": "r1", "x_m": 3}'
    (got,) = _STRICT_TELEMETRY.decode(b"[" + ok + b"]")
    assert got.x_m == 3.0 and got.t_robot_s == 1.0 and type(got.t_robot_s) is float and got.seq == 7
    assert msgspec.structs.astuple(got) == tuple(Telemetry.model_validate_json(ok).model_dump().values())
    # refused here; the model accepts some of them (lax JSON), and decides
    for p, model_accepts in ((b'{"t_robot_s": "1"}', True), (b'{"t_robot_s": true}', True),
                             (b'{"t_robot_s": 1, "seq": 2.0}', True), (b'{"t_robot_s": 1, "run_id": "r\n"}', False),
                             (b'{"t_robot_s": 1, "run_id": "\xff"}', False), (b'{"t_robot_s": 1e309}', False),
                             (b'{"t_robot_s": NaN}', False), (b'{"t_robot_s": 1, "x_m": 1000000.1}', False),
                             (b'{"t_robot_s": 1, "nav_state": "Idle"}', False)):
        with pytest.raises(msgspec.MsgspecError):
            _STRICT_TELEMETRY.decode(b"[" + p + b"]")
        assert (_model(p)[0] is not None) == model_accepts, p


def test_joined_flat_objects_refuses_what_could_spill():
    a, b = b'{"t_robot_s": 1}', b'{"t_robot_s": 2}'
    assert joined_flat_objects([a, b]) == b"[" + a + b"," + b + b"]"
    assert joined_flat_objects([b" " + a + b"\n", b]) is not None  # white space: the slow check accepts it
    for parts in ([b'{"t_robot_s": 1},{"t_robot_s": 2', b'"x_m": 1}'], [a + b"," + b, b"{}"], [a, b""],
                  [b"[" + a, b], [a, b" " + b + b"}"]):
        assert joined_flat_objects(parts) is None, parts


@pytest.fixture
def service(tmp_path):
    st_ = SqliteStorage(tmp_path / "f.sqlite3")
    parts = Components.build(Settings(data_dir=tmp_path, zenoh_enabled=False), st_)
    parts.writer.start()
    yield parts
    parts.writer.stop()
    st_.close()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(st.lists(payloads(), min_size=1, max_size=40))
def test_a_receive_batch_stores_what_the_model_accepts(service, batch):
    ing = service.ingest
    before_invalid = ing.invalid_messages
    rid = f"h{next(_ROBOTS)}"  # a robot of its own per example
    good = [d for d, _ in map(_model, batch) if d is not None]
    # valid payloads mixed in, so most batches take the one-call path
    batch = [*batch, *[b'{"t_robot_s": %d, "seq": %d}' % (i, i) for i in range(5)]]
    good += [Telemetry.model_validate_json(b'{"t_robot_s": %d, "seq": %d}' % (i, i)).model_dump() for i in range(5)]
    ing.handle_batch([(f"robots/{rid}/telemetry", p) for p in batch])
    assert service.writer.flush()
    assert ing.invalid_messages - before_invalid == len(batch) - len(good)
    cols = [c for c in TELEMETRY_COLUMNS if c not in ("robot_id", "t_wall_s")]
    rows = service.storage.telemetry(rid, None, None, cols)
    # (SQLite gives -0.0 back as 0.0)
    assert sorted(map(_key, (r[1:] for r in rows))) == sorted(_key(tuple(d[c] for c in cols)) for d in good)


def _key(row: tuple) -> str:
    return repr(tuple(v + 0.0 if isinstance(v, float) else v for v in row))
