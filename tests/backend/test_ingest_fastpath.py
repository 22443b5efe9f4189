"""The zenoh path validates a receive batch of telemetry in one call into plain dicts
(``backend.core.ingest._TELEMETRY_DICTS``): it must accept and refuse exactly what the Telemetry model
accepts and refuses, name the same fields in its errors, and yield the model's values; and a batch
through ``Ingest.handle_batch`` must store what validating each payload with the model would."""

from __future__ import annotations

import itertools
import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from backend.core.components import Components
from backend.core.ingest import _TELEMETRY_DICTS, joined_flat_objects, single_flat_object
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
]
_ROBOTS = itertools.count()
FIELD_NAMES = [*TELEMETRY_FIELDS, "v", "t", "unknown", "X_M", ""]


def _json_key(k: str) -> str:
    return json.dumps(k)


@st.composite
def payloads(draw) -> bytes:
    """A JSON object of telemetry-like fields, each given a hostile value, sometimes a field twice, sometimes
    the robot time left out; or a text that is not one flat object."""
    kind = draw(st.integers(0, 9))
    fields = draw(st.lists(st.sampled_from(FIELD_NAMES), max_size=12))
    if kind < 7 and "t_robot_s" not in fields and draw(st.booleans()):
        fields.append("t_robot_s")
    parts = [f"{_json_key(k)}:{draw(st.sampled_from(HOSTILE_VALUES))}" for k in fields]
    text = "{" + ",".join(parts) + "}"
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
    assert sorted(map(repr, (r[1:] for r in rows))) == sorted(repr(tuple(d[c] for c in cols)) for d in good)
