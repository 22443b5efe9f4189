"""Firebase tree semantics (pure engine) and push ids, against written-down expectations."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.adapters.firebase import pieces as P
from backend.adapters.firebase import tree as T
from backend.adapters.firebase.pushid import PUSH_CHARS, PushIdGenerator, decode_timestamp, encode_timestamp

NOW_MS = 1_700_000_000_123


def run(ops, root=None):
    """Apply (method, path, body) ops and return the exported root."""
    for method, path, body in ops:
        p = T.parse_path(path)
        if method == "PUT":
            ups = [(p, T.normalize(body, p, NOW_MS, T.get_node(root, p)))]  # as the service's PUT
        elif method == "PATCH":
            ups = T.patch_updates(p, body, NOW_MS, root)
        elif method == "DELETE":
            ups = [(p, None)]
        else:
            raise AssertionError(method)
        for up, uv in ups:
            root = T.apply_update(root, up, uv)
    return T.export(root)


# (case, operations, expected exported root)
EXPECTATIONS = [
    ("put at root", [("PUT", "", {"a": 1})], {"a": 1}),
    ("put replaces the whole node", [("PUT", "a", {"x": 1, "y": 2}), ("PUT", "a", {"z": 3})], {"a": {"z": 3}}),
    ("patch merges children", [("PUT", "a", {"x": 1, "y": 2}), ("PATCH", "a", {"y": 5, "z": 3})],
     {"a": {"x": 1, "y": 5, "z": 3}}),
    ("patch multi-path keys", [("PUT", "a", {"b": {"c": 1, "d": 2}}), ("PATCH", "", {"a/b/c": 9, "e/f": True})],
     {"a": {"b": {"c": 9, "d": 2}}, "e": {"f": True}}),
    ("patch null deletes child", [("PUT", "a", {"x": 1, "y": 2}), ("PATCH", "a", {"x": None})], {"a": {"y": 2}}),
    ("put null deletes", [("PUT", "a/b", 1), ("PUT", "c", 2), ("PUT", "a/b", None)], {"c": 2}),
    ("delete prunes empty ancestors", [("PUT", "a/b/c", 1), ("DELETE", "a/b/c", None)], None),
    ("empty objects vanish", [("PUT", "a", {"b": {}, "c": {"d": {}}, "e": 1})], {"a": {"e": 1}}),
    ("putting {} deletes", [("PUT", "a", 1), ("PUT", "a", {})], None),
    ("write below a primitive replaces it", [("PUT", "a", 5), ("PUT", "a/b", 1)], {"a": {"b": 1}}),
    ("delete of absent path is a no-op", [("PUT", "a", 5), ("DELETE", "a/b/c", None)], {"a": 5}),
    ("array round trip", [("PUT", "arr", [10, 20, 30])], {"arr": [10, 20, 30]}),
    ("array with null slot stays array", [("PUT", "arr", [10, None, 30])], {"arr": [10, None, 30]}),
    ("sparse integer keys stay an object", [("PUT", "o", {"0": "a", "5": "b"})], {"o": {"0": "a", "5": "b"}}),
    ("dense-ish integer keys become an array", [("PUT", "o", {"0": "a", "2": "c", "3": "d"})],
     {"o": ["a", None, "c", "d"]}),
    ("max key == 2n is not an array", [("PUT", "o", {"1": "a", "4": "b"})], {"o": {"1": "a", "4": "b"}}),
    ("leading-zero keys are not indices", [("PUT", "o", {"0": 1, "01": 2})], {"o": {"0": 1, "01": 2}}),
    ("server timestamp", [("PUT", "t", {".sv": "timestamp"})], {"t": NOW_MS}),
    ("server increment", [("PUT", "n", 2), ("PUT", "n", {".sv": {"increment": 3}})], {"n": 5}),
    ("increment of absent", [("PATCH", "", {"n": {".sv": {"increment": 3}}})], {"n": 3}),
    ("priority dropped", [("PUT", "a", {".value": 4, ".priority": 1})], {"a": 4}),
]


@pytest.mark.parametrize("case,ops,expected", EXPECTATIONS, ids=[c[0] for c in EXPECTATIONS])
def test_semantics_table(case, ops, expected):
    assert run(ops) == expected


def test_export_orders_integer_keys_numerically_then_strings():
    root = run([("PUT", "", {"b": 1, "10": 1, "a": 1, "9": 1, "-3": 1})])
    assert list(root) == ["-3", "9", "10", "a", "b"]


def test_shallow():
    root = T.normalize({"a": {"x": 1}, "b": 2, "c": "s"}, (), NOW_MS)
    assert T.export_shallow(root) == {"a": True, "b": True, "c": True}
    assert T.export_shallow(T.get_node(root, ("b",))) == 2
    assert T.export_shallow(None) is None


@pytest.mark.parametrize("bad", ["a.b", "a$", "a#b", "a[0]", "x]", "a\x01", "a\x7f", "k" * 769])
def test_invalid_keys_rejected(bad):
    with pytest.raises(T.InvalidData):
        T.normalize({bad: 1}, (), NOW_MS)
    if "/" not in bad:
        with pytest.raises(T.InvalidPath):
            T.parse_path(f"ok/{bad}")


def test_key_of_768_bytes_allowed_and_multibyte_counted():
    assert T.key_problem("k" * 768) is None
    assert T.key_problem("é" * 384) is None  # 768 bytes
    assert T.key_problem("é" * 385) is not None


def test_depth_limit():
    def nest(n):
        v = 1
        for _ in range(n):
            v = {"k": v}
        return v

    assert T.normalize(nest(32), (), NOW_MS) is not None
    with pytest.raises(T.InvalidData, match="32 levels"):
        T.normalize(nest(33), (), NOW_MS)
    with pytest.raises(T.InvalidData):
        T.normalize(nest(2), tuple("k" * 31), NOW_MS)
    T.parse_path("/".join(["k"] * 32))
    with pytest.raises(T.InvalidPath):
        T.parse_path("/".join(["k"] * 33))


def test_strict_json():
    assert T.parse_json(b'{"a": [1, 2.5, "x", null, true]}') == {"a": [1, 2.5, "x", None, True]}
    for bad in (b"NaN", b'{"a": Infinity}', b'{"a": -Infinity}', b"{", b"\xff", b"", b"  "):
        with pytest.raises(T.InvalidData):
            T.parse_json(bad)


def test_patch_rejects_overlap_and_non_object():
    with pytest.raises(T.InvalidData, match="ancestor"):
        T.patch_updates((), {"a": 1, "a/b": 2}, NOW_MS, None)
    with pytest.raises(T.InvalidData):
        T.patch_updates((), [1, 2], NOW_MS, None)
    with pytest.raises(T.InvalidData):
        T.patch_updates((), {"a.b": 1}, NOW_MS, None)


def test_unknown_server_value_rejected():
    with pytest.raises(T.InvalidData):
        T.normalize({".sv": "now"}, (), NOW_MS)
    with pytest.raises(T.InvalidData):
        T.normalize({".sv": "timestamp", "x": 1}, (), NOW_MS)


def test_value_after_does_not_modify_and_matches_apply():
    root = T.normalize({"robots": {"r1": {"state": {"v": 1, "t": 0}}}}, (), NOW_MS)
    ups = T.patch_updates(("robots", "r1", "state"), {"v": 2, "w": 3}, NOW_MS, root)
    target = ("robots", "r1", "state")
    after = T.value_after(root, ups, target)
    assert after == {"v": 2, "t": 0, "w": 3}
    assert T.get_node(root, target) == {"v": 1, "t": 0}
    ups2 = [(("robots",), T.normalize({"r1": {"state": {"t": 5}}}, ("robots",), NOW_MS, T.get_node(root, ("robots",))))]
    assert T.value_after(root, ups2, target) == {"t": 5}


def test_leaves_round_trip():
    value = T.normalize({"a": {"b": [1, 2], "c": "x"}, "d": 1.5, "e": False}, (), NOW_MS)
    assert T.from_leaves(T.leaves(value)) == value


def test_error_body_shape():
    assert T.error_body("Permission denied") == b'{\n  "error" : "Permission denied"\n}\n'
    assert T.dumps_compact({"name": "-abc"}) == b'{"name":"-abc"}'


# ---------------------------------------------------------------- push ids


def test_push_id_timestamp_prefix_round_trip():
    gen = PushIdGenerator(clock_ms=lambda: NOW_MS)
    pid = gen()
    assert len(pid) == 20 and set(pid) <= set(PUSH_CHARS)
    assert decode_timestamp(pid) == NOW_MS
    assert encode_timestamp(0) == "--------"
    assert encode_timestamp(64**8 - 1) == "zzzzzzzz"


def test_push_ids_same_millisecond_increment_by_one():
    rng = random.Random(1)
    gen = PushIdGenerator(clock_ms=lambda: NOW_MS, randbelow=rng.randrange)
    ids = [gen() for _ in range(200)]
    assert ids == sorted(ids) and len(set(ids)) == 200
    for a, b in zip(ids, ids[1:], strict=False):
        ra = int("".join(f"{PUSH_CHARS.index(c):06b}" for c in a[8:]), 2)
        rb = int("".join(f"{PUSH_CHARS.index(c):06b}" for c in b[8:]), 2)
        assert rb == ra + 1


def test_push_ids_carry():
    digits = iter([63] * 12)
    gen = PushIdGenerator(clock_ms=lambda: NOW_MS, randbelow=lambda n: next(digits, 0))
    first = gen()
    assert first[8:] == "z" * 12
    second = gen()  # all 12 digits overflow: moves to the next millisecond
    assert decode_timestamp(second) == NOW_MS + 1 and second > first


def test_push_ids_chronological_across_time_and_clock_steps_back():
    times = iter([1000, 1001, 5000, 4000, 4000])
    gen = PushIdGenerator(clock_ms=lambda: next(times))
    ids = [gen() for _ in range(5)]
    assert ids == sorted(ids)
    assert [decode_timestamp(i) for i in ids] == [1000, 1001, 5000, 5000, 5000]


# ---------------------------------------------------------------- queries

SCORES = {"alice": {"h": 1.7, "age": 30}, "bob": {"h": 1.8, "age": 25}, "carl": {"h": 1.7},
          "dan": {"h": "tall"}, "eve": {"h": {"x": 1}}, "10": {"h": 1.9}, "9": {"h": 1.6}}


def q(**params):
    import json as _json

    return T.parse_query({k: _json.dumps(v) for k, v in params.items()})


@pytest.mark.parametrize("params,expected_keys", [
    ({"orderBy": "$key"}, ["9", "10", "alice", "bob", "carl", "dan", "eve"]),
    ({"orderBy": "$key", "limitToFirst": 2}, ["9", "10"]),
    ({"orderBy": "$key", "startAt": "b", "endAt": "d"}, ["bob", "carl"]),
    # by child 'h': null (absent) < numbers < strings < objects; ties by key
    ({"orderBy": "h"}, ["9", "alice", "carl", "bob", "10", "dan", "eve"]),
    ({"orderBy": "h", "equalTo": 1.7}, ["alice", "carl"]),
    ({"orderBy": "h", "startAt": 1.75, "limitToLast": 1}, ["eve"]),
    ({"orderBy": "h", "startAt": 1.75, "endAt": 2}, ["bob", "10"]),
    ({"orderBy": "age", "limitToFirst": 3}, ["9", "10", "carl"]),  # absent age (null) first, ties by key
])
def test_query_ordering_and_filters(params, expected_keys):
    node = T.normalize(SCORES, (), NOW_MS)
    assert list(T.run_query(node, q(**params))) == expected_keys


def test_query_by_value_and_errors():
    node = T.normalize({"a": 3, "b": "x", "c": 1, "d": True}, (), NOW_MS)
    assert list(T.run_query(node, q(orderBy="$value"))) == ["d", "c", "a", "b"]
    for bad in ({"limitToFirst": "1"}, {"orderBy": "$key"}, {"orderBy": '"$key"', "limitToFirst": "-1"},
                {"orderBy": '"$key"', "limitToFirst": "1", "limitToLast": "1"}):
        with pytest.raises(T.InvalidData):
            T.parse_query(bad)
    assert T.parse_query({"print": "pretty"}) is None


# ---- a big read encoded a piece at a time: the same bytes as the one-call encoding

_leaf = st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=4)
_key = st.sampled_from(["a", "b", "zz", "0", "1", "2", "3", "5", "9", "10", "-1", "é", "k\"q"])
_trees = st.recursive(_leaf, lambda kids: st.dictionaries(_key, kids, min_size=1, max_size=6), max_leaves=60)


def _pieces(node, pretty, monkeypatch, piece_values):
    monkeypatch.setattr(P, "RENDER_PIECE_VALUES", piece_values)
    out: list[bytes] = []
    steps = sum(1 for _ in P.render_pieces(node, out, pretty))
    return b"".join(out), steps


@settings(max_examples=300, deadline=None)
@given(tree=_trees, pretty=st.booleans(), piece_values=st.sampled_from([1, 2, 3, 7, 1000]))
def test_a_tree_encoded_in_pieces_is_the_same_json(tree, pretty, piece_values):
    with pytest.MonkeyPatch.context() as mp:
        got, _ = _pieces(tree, pretty, mp, piece_values)
    want = (T.dumps_pretty if pretty else T.dumps_compact)(T.export(tree))
    assert got == want


def test_pieces_are_bounded_and_a_non_finite_leaf_reads_as_absent(monkeypatch):
    tree = {f"r{i}": {"x": float(i), "y": {"a": i, "b": "s"}} for i in range(50)}  # 150 values
    got, steps = _pieces(tree, False, monkeypatch, 10)
    assert got == T.dumps_compact(T.export(tree)) and steps >= 11  # pieces of 10 to 12 values
    # a row edited by hand into the database file: served as the one-call encoding serves it
    bad = {"a": {"x": float("inf"), "y": 1.0}, "b": {"x": float("nan")}, "c": {"0": 1.0, "1": float("inf")},
           "d": 1}
    for pretty in (False, True):
        got, _ = _pieces(bad, pretty, monkeypatch, 1)
        assert got == (T.dumps_pretty if pretty else T.dumps_compact)(T.export(bad)), pretty
    assert _pieces({"x": float("inf")}, False, monkeypatch, 0)[0] == b"null"
    assert _pieces(None, False, monkeypatch, 10)[0] == b"null"
    assert P.count_upto(tree, 1000) == 150 and P.count_upto(tree, 40) == 40 and P.count_upto(None, 5) == 0
