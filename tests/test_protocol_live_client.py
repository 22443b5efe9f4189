"""protocol.live: the messages a browser sends on ``/ws`` parse into their models with the values sent,
and each bad shape is refused with its own text (what is wrong, how to fix it, the value sent)."""

from __future__ import annotations

import json

import pytest

from protocol.live import (
    CLIENT_TYPES,
    AuthRequest,
    ClientMessageError,
    PingRequest,
    SubscribeRequest,
    UnsubscribeRequest,
    parse_client_message,
)

HINT = "use auth, subscribe, unsubscribe or ping"


def refusal(data) -> ClientMessageError:
    with pytest.raises(ClientMessageError) as ei:
        parse_client_message(data)
    return ei.value


def from_json(text: str):
    """As the service reads a frame: ``json.loads`` (NaN, Infinity and 1e400 become floats), then the model."""
    return parse_client_message(json.loads(text))


# ---- auth

def test_auth_parses_token_and_allows_none():
    assert parse_client_message({"type": "auth", "token": "view-secret"}) == AuthRequest(type="auth",
                                                                                         token="view-secret")
    assert parse_client_message({"type": "auth"}).token is None  # the service answers "missing viewer token"
    assert parse_client_message({"type": "auth", "token": None}).token is None
    assert parse_client_message({"type": "auth", "token": "t" * 4096}).token == "t" * 4096


@pytest.mark.parametrize("token, got", [(5, "got 5"), ("", "got 0 characters"), ("t" * 4097, "got 4097 characters"),
                                        (["a"], 'got ["a"]'), (True, "got true")])
def test_auth_bad_token_is_refused_without_echoing_it(token, got):
    exc = refusal({"type": "auth", "token": token})
    assert str(exc) == ("auth: token must be a string of 1 to 4096 characters (the viewer or control token), "
                        + got)
    assert exc.message_type == "auth"
    assert "tttt" not in str(exc)


# ---- subscribe

def test_subscribe_defaults_and_known_values():
    m = parse_client_message({"type": "subscribe"})
    assert isinstance(m, SubscribeRequest)
    assert (m.robots, m.snapshot_s, m.map_encoding) == (["*"], None, None)  # None: the service's default
    m = from_json('{"type": "subscribe", "robots": ["robot1", "r-2_b"], "snapshot_s": 60, '
                  '"map_encoding": "zlib_b64", "newer_key": {"x": 1}}')
    assert (m.robots, m.snapshot_s, m.map_encoding) == (["robot1", "r-2_b"], 60.0, "zlib_b64")
    assert isinstance(m.snapshot_s, float)
    assert from_json('{"type": "subscribe", "robots": "a,,b"}').robots == ["a", "b"]  # a comma string
    assert from_json('{"type": "subscribe", "robots": ""}').robots == []
    assert from_json('{"type": "subscribe", "robots": ["*", "r1"]}').robots == ["*", "r1"]
    edges = [from_json(f'{{"type": "subscribe", "snapshot_s": {s}}}').snapshot_s for s in ("0", "3600", "0.5")]
    assert edges == [0.0, 3600.0, 0.5]
    assert len(from_json(json.dumps({"type": "subscribe", "robots": ["r"] * 1000})).robots) == 1000
    assert from_json('{"type": "subscribe", "map_encoding": "list"}').map_encoding == "list"
    assert from_json(json.dumps({"type": "subscribe", "robots": ["a" * 64]})).robots == ["a" * 64]


ROBOTS_SHAPE = "subscribe: 'robots' must be a list of at most 1000 robot ids, or [\"*\"] for all, got "


@pytest.mark.parametrize("robots, got", [
    ("5", "5"), ("null", "null"), ('{"r1": 1}', '{"r1": 1}'), ("[1, 2]", "[1, 2]"),
    ('["bad id", 3]', '["bad id", 3]'),  # a wrong shape is reported before a wrong id
    (json.dumps(["r"] * 1001), '["r", "r", "r", "r", "r", "r", "r", "r",...'),
])
def test_subscribe_robots_of_the_wrong_shape(robots, got):
    exc = refusal(json.loads(f'{{"type": "subscribe", "robots": {robots}}}'))
    assert str(exc) == ROBOTS_SHAPE + got
    assert exc.message_type == "subscribe"


def test_subscribe_invalid_robot_ids_are_listed_with_the_rule():
    rule = ("use 1 to 64 characters of letters, digits, '_' or '-', starting with a letter or digit "
            "(e.g. 'robot1'), or \"*\" for all")
    exc = refusal({"type": "subscribe", "robots": ["ok", "../x", "bad id", "", "_lead", "a" * 65]})
    # each shown in at most 24 characters of JSON
    assert str(exc) == ('subscribe: invalid robot id(s) ["../x", "bad id", "", "_lead", "' + "a" * 23 + '...]: '
                        + rule)
    exc = refusal({"type": "subscribe", "robots": [f"bad{i}!" for i in range(9)]})
    assert str(exc).count("bad") == 5  # at most five are listed
    assert str(refusal({"type": "subscribe", "robots": "r1,bad id"})) == ('subscribe: invalid robot id(s) ["bad id"]: '
                                                                          + rule)


SNAPSHOT = ("subscribe: snapshot_s must be a number in [0, 3600] (seconds of telemetry in the snapshot; leave it "
            "out for the default), got ")


@pytest.mark.parametrize("value, got", [
    ("-1", "-1"), ("3600.5", "3600.5"), ("NaN", "NaN"), ("Infinity", "Infinity"), ("1e400", "Infinity"),
    ("true", "true"), ('"5"', '"5"'), ("null", "null"), ("[1]", "[1]"),
])
def test_subscribe_snapshot_s_out_of_range_or_not_a_number(value, got):
    assert str(refusal(json.loads(f'{{"type": "subscribe", "snapshot_s": {value}}}'))) == SNAPSHOT + got


@pytest.mark.parametrize("value, got", [('"gzip"', '"gzip"'), ("null", "null"), ("1", "1"), ('"LIST"', '"LIST"')])
def test_subscribe_map_encoding_must_be_list_or_zlib_b64(value, got):
    text = str(refusal(json.loads(f'{{"type": "subscribe", "map_encoding": {value}}}')))
    assert text == "subscribe: map_encoding must be 'list' or 'zlib_b64', got " + got


def test_subscribe_reports_the_first_wrong_field_in_field_order():
    """robots, then snapshot_s, then map_encoding, whatever order the keys came in."""
    exc = refusal({"map_encoding": "gzip", "snapshot_s": -1, "robots": ["bad id"], "type": "subscribe"})
    assert str(exc).startswith("subscribe: invalid robot id(s)")
    assert str(refusal({"map_encoding": "gzip", "snapshot_s": -1, "type": "subscribe"})).startswith(SNAPSHOT)


# ---- unsubscribe

def test_unsubscribe_values():
    assert parse_client_message({"type": "unsubscribe"}) == UnsubscribeRequest(type="unsubscribe", robots=[])
    assert parse_client_message({"type": "unsubscribe", "robots": "*"}).robots == ["*"]
    assert parse_client_message({"type": "unsubscribe", "robots": ["*"]}).robots == ["*"]
    assert parse_client_message({"type": "unsubscribe", "robots": ["r1", "r2"]}).robots == ["r1", "r2"]


@pytest.mark.parametrize("robots, got", [("7", "7"), ("[{}]", "[{}]"), ('"r1"', '"r1"'), ("null", "null")])
def test_unsubscribe_robots_of_the_wrong_shape(robots, got):
    text = str(refusal(json.loads(f'{{"type": "unsubscribe", "robots": {robots}}}')))
    assert text == "unsubscribe: 'robots' must be a list of robot ids or [\"*\"] for all, got " + got


# ---- ping

def test_ping_echoes_any_json_id():
    assert parse_client_message({"type": "ping"}) == PingRequest(type="ping", id=None)
    assert parse_client_message({"type": "ping", "id": 7}).id == 7
    assert parse_client_message({"type": "ping", "id": {"deep": [[[]]]}}).id == {"deep": [[[]]]}
    assert parse_client_message({"type": "ping", "id": "abc", "extra": 1}).id == "abc"


@pytest.mark.parametrize("bad", [float("inf"), float("-inf"), float("nan"), [1, float("inf")], {"a": float("nan")}])
def test_a_ping_id_json_cannot_carry_is_refused(bad):
    # (it was echoed as null: the client could not match its pong)
    assert "ping: 'id' holds NaN or Infinity" in str(refusal({"type": "ping", "id": bad}))


# ---- the envelope

@pytest.mark.parametrize("data, text", [
    ([], 'messages must be JSON objects with a "type", got []; ' + HINT),
    ("subscribe", 'messages must be JSON objects with a "type", got "subscribe"; ' + HINT),
    (None, 'messages must be JSON objects with a "type", got null; ' + HINT),
    ({}, 'a message needs a "type": ' + HINT),
    ({"robots": ["*"]}, 'a message needs a "type": ' + HINT),
    ({"type": 1}, "unknown message type 1; " + HINT),
    ({"type": None}, "unknown message type null; " + HINT),
    ({"type": ["subscribe"]}, 'unknown message type ["subscribe"]; ' + HINT),
    ({"type": "goal", "x_m": 1}, 'unknown message type "goal"; ' + HINT),
    ({"type": "t" * 10_000}, 'unknown message type "' + "t" * 39 + '...; ' + HINT),
])
def test_envelope_refusals(data, text):
    exc = refusal(data)
    assert str(exc) == text
    assert exc.message_type is None


def test_every_client_type_has_a_model():
    for t in CLIENT_TYPES:
        assert parse_client_message({"type": t}).type == t


def test_models_are_frozen():
    m = parse_client_message({"type": "subscribe", "robots": ["r1"]})
    with pytest.raises(ValueError, match="frozen"):
        m.snapshot_s = 5.0
