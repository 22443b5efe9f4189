"""Pure Firebase Realtime Database tree semantics (no I/O).

The database is one JSON tree.  Internally a node is either a primitive
(``bool``, ``int``, ``float``, ``str``) or a ``dict`` mapping child keys to
non-null nodes; "absent" is ``None``.  The rules Firebase applies, and this
module implements:

* Writing ``null`` deletes; objects that end up with no children vanish (a
  node never holds an empty object), all the way up the ancestors.
* Arrays are stored as objects whose keys are the indices (``"0"``, ``"1"``,
  ...).  When read back, an object is returned as an array when *all* of its
  keys are non-negative integers and the largest key is smaller than twice the
  number of keys (Firebase's "more than half of the slots are filled" rule);
  missing slots read as ``null``.
* Keys are non-empty UTF-8 strings of at most 768 bytes containing none of
  ``. $ # [ ] /`` and no ASCII control character (0x00-0x1F, 0x7F); the
  tree is at most 32 levels deep.
* Server values: ``{".sv": "timestamp"}`` becomes the server's time in ms since
  the epoch, ``{".sv": {"increment": n}}`` adds ``n`` to the current numeric
  value (or becomes ``n``).  ``.priority`` members are accepted and dropped
  (this service does not order by priority); ``{".value": v, ".priority": p}``
  stands for ``v`` and a body holding only ``{".priority": p}`` leaves the node's value as it is.
* ``PUT`` replaces the node at the path, ``PATCH`` replaces each named child
  (keys may be multi-segment paths such as ``"a/b"``; two keys where one is an
  ancestor of the other are rejected), ``POST`` writes under a new push id,
  ``DELETE`` writes ``null``.

A write is described as a list of *updates* ``(absolute path, normalized value)``
computed first (validation happens here, so a rejected request changes
nothing) and applied afterwards with :func:`apply_update`.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable
from typing import Any

Node = dict | bool | int | float | str
Path = tuple[str, ...]
Update = tuple[Path, Any]

MAX_DEPTH = 32
"""Maximum depth of the tree (number of keys from the root to a leaf)."""
MAX_KEY_BYTES = 768
"""Maximum length of one key, in UTF-8 bytes."""

_FORBIDDEN_KEY_CHARS = frozenset(".$#[]/") | frozenset(chr(c) for c in range(0x20)) | {"\x7f"}
_ARRAY_INDEX_RE = re.compile(r"^(0|[1-9][0-9]*)\Z")
_INT_KEY_RE = re.compile(r"^-?(0|[1-9][0-9]*)\Z")
_LONE_SURROGATE = re.compile("[\ud800-\udfff]")
_INT32_MAX = 2**31 - 1
_INT32_MIN = -(2**31)


class FirebaseError(Exception):
    """A request Firebase would refuse; ``status`` is the HTTP code, ``message`` the error text."""

    status = 400

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        if status is not None:
            self.status = status


class InvalidPath(FirebaseError):
    """The URL path is not a valid database location."""


class InvalidData(FirebaseError):
    """The request body is not valid data for the database."""


def _describe_char(ch: str) -> str:
    return repr(ch) if ch.isprintable() else f"U+{ord(ch):04X}"


def key_problem(key: str) -> str | None:
    """Return why ``key`` is not a valid Firebase key, or ``None`` if it is valid."""
    if not isinstance(key, str) or key == "":
        return "keys can't be empty"
    for ch in key:
        if ch in _FORBIDDEN_KEY_CHARS:
            return (
                f"key {key!r} contains {_describe_char(ch)}; keys can't contain . $ # [ ] / "
                "or ASCII control characters"
            )
    if len(key.encode("utf-8")) > MAX_KEY_BYTES:
        return f"key beginning {key[:20]!r} is longer than {MAX_KEY_BYTES} bytes"
    return None


def parse_path(raw: str) -> Path:
    """Split a URL path (already percent-decoded, without ``.json``) into keys.

    Empty segments (leading, trailing or doubled slashes) are ignored, as
    Firebase does.  Raises :class:`InvalidPath` naming the offending segment.
    """
    keys = tuple(seg for seg in raw.split("/") if seg != "")
    for seg in keys:
        problem = key_problem(seg)
        if problem is not None:
            raise InvalidPath(f"Invalid path: {problem}")
    if len(keys) > MAX_DEPTH:
        raise InvalidPath(f"Invalid path: {len(keys)} levels deep; the database is at most {MAX_DEPTH} levels deep")
    return keys


def path_str(path: Path) -> str:
    """Render a path the way Firebase's streaming events do (``"/"`` for the root)."""
    return "/" + "/".join(path)


def _reject_constant(name: str) -> Any:
    raise InvalidData(f"Invalid data; {name} is not a JSON value (use null or a finite number)")


def parse_json(body: bytes | str) -> Any:
    """Parse a request body as strict JSON (``NaN``/``Infinity`` are rejected)."""
    if isinstance(body, bytes | bytearray):
        try:
            body = bytes(body).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise InvalidData("Invalid data; the body is not UTF-8 encoded text") from exc
    if body.strip() == "":
        raise InvalidData("No data supplied.")
    try:
        return json.loads(body, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise InvalidData(
            f"Invalid data; couldn't parse JSON object, array, or value ({exc.msg} at line {exc.lineno} "
            f"column {exc.colno})."
        ) from exc


def _server_value(spec: Any, existing: Any, now_ms: int, where: Path) -> Node:
    if spec == "timestamp":
        return now_ms
    if isinstance(spec, dict) and set(spec) == {"increment"}:
        delta = spec["increment"]
        if isinstance(delta, bool) or not isinstance(delta, int | float):
            raise InvalidData(f"Invalid data at {path_str(where)}; increment needs a number, got {delta!r}")
        if not math.isfinite(delta):
            raise InvalidData(f"Invalid data at {path_str(where)}; increment needs a finite number, got {delta}")
        if isinstance(existing, bool) or not isinstance(existing, int | float) or not math.isfinite(existing):
            return delta
        total = existing + delta
        if isinstance(total, float) and not math.isfinite(total):
            raise InvalidData(f"Invalid data at {path_str(where)}; {existing!r} + {delta!r} overflows to {total} "
                              "(only finite numbers can be stored)")
        return total
    raise InvalidData(
        f"Invalid data at {path_str(where)}; unknown server value {spec!r} "
        '(supported: {".sv": "timestamp"} and {".sv": {"increment": <number>}})'
    )


def normalize(value: Any, path: Path, now_ms: int, existing: Any = None) -> Node | None:
    """Validate ``value`` for writing at ``path`` and return its stored form.

    Parameters
    ----------
    value : any
        Parsed JSON.
    path : tuple of str
        Absolute location the value is written at (for depth checks and messages).
    now_ms : int
        Server time in ms since the epoch, for ``{".sv": "timestamp"}``.
    existing : node or None
        The value currently stored at ``path`` (for ``increment``).

    Returns
    -------
    node or None
        The normalized node (``None`` when the value is null or empties out).

    Raises
    ------
    InvalidData
        On invalid keys, excessive depth, non-finite numbers or unknown server values.
    """
    if value is None:
        return None
    if isinstance(value, bool | str):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            # a literal such as 1e999 parses to infinity: never stored.  Below robots/<id>/telemetry and
            # robots/<id>/state the telemetry rule names the field (422); anywhere else it is Firebase's 400
            field = repr(path[-1]) if path else "the value"
            telemetry = len(path) >= 3 and path[0] == "robots" and path[2] in ("telemetry", "state")
            raise InvalidData(
                f"Invalid data; field {field} at {path_str(path)}: {value} is not a finite number",
                status=422 if telemetry else 400,
            )
        return value
    if isinstance(value, list):
        value = {str(i): item for i, item in enumerate(value)}
    if not isinstance(value, dict):
        raise InvalidData(f"Invalid data at {path_str(path)}; unsupported value of type {type(value).__name__}")
    if value and set(value) == {".priority"}:
        # only a priority: this service keeps no priorities, so the node keeps its value (it is not deleted)
        return copy_node(existing)
    if ".sv" in value:
        if len(value) != 1:
            raise InvalidData(f"Invalid data at {path_str(path)}; a server value object must hold only '.sv'")
        return _server_value(value[".sv"], existing, now_ms, path)
    if ".value" in value:
        extra = set(value) - {".value", ".priority"}
        if extra:
            raise InvalidData(
                f"Invalid data at {path_str(path)}; '.value' can only be combined with '.priority', "
                f"not {sorted(extra)}"
            )
        return normalize(value[".value"], path, now_ms, existing)
    if len(path) >= MAX_DEPTH and any(k != ".priority" for k in value):
        raise InvalidData(
            f"Invalid data at {path_str(path)}; the data is more than {MAX_DEPTH} levels deep "
            f"(the database allows at most {MAX_DEPTH})"
        )
    out: dict[str, Node] = {}
    existing_children = existing if isinstance(existing, dict) else {}
    for key, child in value.items():
        if key == ".priority":
            continue
        problem = key_problem(key)
        if problem is not None:
            raise InvalidData(f"Invalid data at {path_str(path)}; {problem}")
        norm = normalize(child, (*path, key), now_ms, existing_children.get(key))
        if norm is not None:
            out[key] = norm
    return out or None


def get_node(root: Node | None, path: Path) -> Node | None:
    """Return the node at ``path`` (``None`` when absent)."""
    node = root
    for key in path:
        if not isinstance(node, dict):
            return None
        node = node.get(key)
        if node is None:
            return None
    return node


def apply_update(root: Node | None, path: Path, value: Node | None) -> Node | None:
    """Write normalized ``value`` at ``path`` into ``root`` and return the new root.

    Dicts along the path are modified in place; primitives on the path are
    replaced by objects; deleting prunes ancestors that become empty.
    """
    if not path:
        return value
    if not isinstance(root, dict):
        if value is None:
            return root
        root = {}
    trail: list[tuple[dict, str]] = []
    node = root
    for key in path[:-1]:
        child = node.get(key)
        if not isinstance(child, dict):
            if value is None:
                return root  # nothing stored there, nothing to delete
            child = {}
            node[key] = child
        trail.append((node, key))
        node = child
    if value is None:
        node.pop(path[-1], None)
        while not node and trail:
            parent, key = trail.pop()
            del parent[key]
            node = parent
        return root or None
    node[path[-1]] = value
    return root


def copy_node(node: Node | None) -> Node | None:
    """A copy of ``node`` sharing nothing mutable with it (primitives are immutable; dicts are copied)."""
    if not isinstance(node, dict):
        return node
    return {k: copy_node(v) if isinstance(v, dict) else v for k, v in node.items()}


def value_after(root: Node | None, updates: Iterable[Update], target: Path) -> Node | None:
    """Return what the node at ``target`` would be after ``updates``, without modifying ``root``."""
    current = copy_node(get_node(root, target))
    for upath, uvalue in updates:
        n = min(len(upath), len(target))
        if upath[:n] != target[:n]:
            continue
        if len(upath) <= len(target):  # the update covers the target
            current = copy_node(get_node(uvalue, target[len(upath):]))
        else:
            current = apply_update(current, upath[len(target):], copy_node(uvalue))
    return current


def is_prefix(a: Path, b: Path) -> bool:
    """True when ``a`` is ``b`` or an ancestor of ``b``."""
    return len(a) <= len(b) and b[: len(a)] == a


def patch_updates(path: Path, value: Any, now_ms: int, root: Node | None) -> list[Update]:
    """The updates of ``PATCH path`` with body ``value`` (an object; keys may be multi-segment)."""
    if not isinstance(value, dict):
        raise InvalidData("Invalid data; PATCH needs a JSON object whose keys are the children to update.")
    targets: list[tuple[str, Path]] = []
    for key in value:
        segs = tuple(s for s in key.split("/") if s != "")
        if not segs:
            raise InvalidData(f"Invalid data; PATCH key {key!r} names no child")
        for seg in segs:
            problem = key_problem(seg)
            if problem is not None:
                raise InvalidData(f"Invalid data; {problem}")
        targets.append((key, (*path, *segs)))
    ordered = sorted(targets, key=lambda kt: kt[1])
    for (ka, pa), (kb, pb) in zip(ordered, ordered[1:], strict=False):
        if is_prefix(pa, pb):
            raise InvalidData(f"Invalid data; PATCH key {ka!r} is an ancestor of (or the same as) {kb!r}")
    return [(p, normalize(value[k], p, now_ms, get_node(root, p))) for k, p in targets]


def _int_key(key: str) -> int | None:
    if _INT_KEY_RE.match(key):
        v = int(key)
        if _INT32_MIN <= v <= _INT32_MAX:
            return v
    return None


def _order_key(key: str) -> tuple[int, int, str]:
    iv = _int_key(key)
    return (0, iv, "") if iv is not None else (1, 0, key)


def ordered_keys(node: dict) -> list[str]:
    """Keys in Firebase's order: 32-bit integer keys numerically first, then strings lexicographically."""
    return sorted(node, key=_order_key)


def _as_array(node: dict) -> list | None:
    slots = _array_slots(node)
    return None if slots is None else [export(child) for child in slots]


def export(node: Node | None) -> Any:
    """The JSON value Firebase returns for ``node`` (objects with dense integer keys become arrays)."""
    if not isinstance(node, dict):
        return node
    arr = _as_array(node)
    if arr is not None:
        return arr
    return {key: export(node[key]) for key in ordered_keys(node)}


def export_shallow(node: Node | None) -> Any:
    """``shallow=true``: an object's children become ``true``; a primitive is returned as is."""
    if not isinstance(node, dict):
        return node
    return {key: True for key in ordered_keys(node)}


def leaves(node: Node | None, path: Path = ()) -> Iterable[tuple[Path, Node]]:
    """Yield ``(path, primitive)`` for every leaf under ``node`` (rooted at ``path``)."""
    if node is None:
        return
    if not isinstance(node, dict):
        yield path, node
        return
    stack = [(path, node)]
    while stack:
        p, n = stack.pop()
        for key, child in n.items():
            if isinstance(child, dict):
                stack.append(((*p, key), child))
            else:
                yield (*p, key), child


def from_leaves(items: Iterable[tuple[Path, Node]]) -> Node | None:
    """Rebuild a tree from ``(path, primitive)`` leaves (inverse of :func:`leaves`)."""
    root: Node | None = None
    for path, value in items:
        root = apply_update(root, path, value)
    return root


def finite_only(value: Any) -> Any:
    """``value`` (exported JSON) with every non-finite number served as ``null``.

    Writes never store one (:func:`normalize` refuses them), but a tree that somehow holds one (a row
    edited in the database file) must still be served: such a leaf reads as absent, i.e. ``null`` —
    an object member disappears (an object left empty reads as ``null`` too), an array slot is ``null``.
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        out = {}
        for key, child in value.items():
            child = finite_only(child)
            if child is not None:
                out[key] = child
        return out or None
    if isinstance(value, list):
        return [finite_only(child) for child in value]
    return value


def _utf8(text: str) -> bytes:
    # a lone surrogate (never written now, but the last line of defence for any read) reads as U+FFFD
    try:
        return text.encode("utf-8")
    except UnicodeEncodeError:
        return _LONE_SURROGATE.sub("\ufffd", text).encode("utf-8")


def dumps_compact(value: Any) -> bytes:
    """Compact JSON as Firebase writes it (``{"name":"-N..."}``); non-finite numbers read as ``null``."""
    try:
        text = json.dumps(value, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    except ValueError:
        text = json.dumps(finite_only(value), separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return _utf8(text)


def dumps_pretty(value: Any) -> bytes:
    """``print=pretty`` JSON in Firebase's style (two-space indent, ``" : "`` between key and value)."""
    try:
        text = json.dumps(value, indent=2, separators=(",", " : "), ensure_ascii=False, allow_nan=False)
    except ValueError:
        text = json.dumps(finite_only(value), indent=2, separators=(",", " : "), ensure_ascii=False,
                          allow_nan=False)
    return _utf8(text)


def max_array_index(keys: Iterable[str]) -> int | None:
    """The largest of ``keys`` read as array indices (-1 for none); None when one is not an index."""
    max_index = -1
    for key in keys:
        if not _ARRAY_INDEX_RE.match(key):
            return None
        max_index = max(max_index, int(key))
    return max_index


def reads_as_array(max_index: int | None, n_keys: int) -> bool:
    """Firebase's rule: index keys only, and more than half of the slots up to the largest filled."""
    return max_index is not None and max_index < 2 * n_keys and max_index <= _INT32_MAX


def _array_slots(node: dict) -> list | None:
    """The children of ``node`` by index (None for an empty slot) when Firebase reads it as an array."""
    max_index = max_array_index(node)
    if not reads_as_array(max_index, len(node)):
        return None
    slots: list = [None] * (max_index + 1)
    for key, child in node.items():
        slots[int(key)] = child
    return slots


def error_body(message: str) -> bytes:
    """An error body shaped like Firebase's: ``{\\n  "error" : "..."\\n}``."""
    return b'{\n  "error" : ' + json.dumps(message, ensure_ascii=False).encode("utf-8") + b"\n}\n"


# --------------------------------------------------------------------------- queries (orderBy & co)

def _value_rank(value: Any) -> tuple:
    """Firebase's order of values: null < false < true < numbers < strings < objects."""
    if value is None:
        return (0,)
    if isinstance(value, bool):
        return (1, int(value))
    if isinstance(value, int | float):
        return (2, value)
    if isinstance(value, str):
        return (3, value)
    return (4,)


def parse_query(params: dict[str, str]) -> dict[str, Any] | None:
    """The query of a GET (``orderBy``, ``startAt``, ``endAt``, ``equalTo``, ``limitToFirst``,
    ``limitToLast``) with JSON-decoded values, or ``None`` without ``orderBy``.

    Raises :class:`InvalidData` (400) with Firebase's messages for malformed queries.
    """
    names = ("orderBy", "startAt", "endAt", "equalTo", "limitToFirst", "limitToLast")
    given = {n: params[n] for n in names if n in params}
    if not given:
        return None
    if "orderBy" not in given:
        raise InvalidData("orderBy must be defined when other query parameters are defined")
    out: dict[str, Any] = {}
    for name, raw in given.items():
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            raise InvalidData(f"{name} must be a valid JSON encoded value (strings in double quotes, "
                              f'e.g. {name}="$key")') from None
        out[name] = value
    order = out["orderBy"]
    if not isinstance(order, str) or not order:
        raise InvalidData('orderBy must be a valid JSON encoded path, e.g. orderBy="$key"')
    if order not in ("$key", "$value", "$priority"):
        out["orderBy_path"] = parse_path(order)
    for name in ("limitToFirst", "limitToLast"):
        if name in out and (isinstance(out[name], bool) or not isinstance(out[name], int) or out[name] < 0):
            raise InvalidData(f"{name} must be a non-negative integer")
    if "limitToFirst" in out and "limitToLast" in out:
        raise InvalidData("limitToFirst and limitToLast cannot both be given")
    if "equalTo" in out and ("startAt" in out or "endAt" in out):
        raise InvalidData("equalTo cannot be combined with startAt or endAt")
    return out


def run_query(node: Node | None, q: dict[str, Any]) -> Any:
    """Apply a parsed query to the children of ``node``; returns the exported matching children.

    Children are ordered by key (``$key``), by their own value (``$value``) or by the value at a
    child path (``orderBy="height"`` or ``"a/b"``), ties broken by key; ``startAt``/``endAt``/``equalTo``
    filter on that ordering value, then ``limitToFirst``/``limitToLast`` keep the first/last n.
    ``$priority`` orders by key (this service keeps no priorities).
    """
    if not isinstance(node, dict):
        return export(node)
    order = q["orderBy"]
    by_key = order in ("$key", "$priority")

    def sort_value(key: str) -> Any:
        if by_key:
            return key
        child = node[key]
        if order == "$value":
            return child
        return get_node(child, q["orderBy_path"])

    def rank(key: str) -> tuple:
        if by_key:
            return _order_key(key)
        return (*_value_rank(sort_value(key)), _order_key(key))

    def cmp_rank(value: Any) -> tuple:
        if by_key:
            return _order_key(str(value))
        return _value_rank(value)

    items = sorted(node, key=rank)
    if "equalTo" in q:
        target = cmp_rank(q["equalTo"])
        items = [k for k in items if (rank(k) if by_key else rank(k)[:-1]) == target]
    if "startAt" in q:
        lo = cmp_rank(q["startAt"])
        items = [k for k in items if (rank(k) if by_key else rank(k)[:-1]) >= lo]
    if "endAt" in q:
        hi = cmp_rank(q["endAt"])
        items = [k for k in items if (rank(k) if by_key else rank(k)[:-1]) <= hi]
    if "limitToFirst" in q:
        items = items[: q["limitToFirst"]]
    if "limitToLast" in q:
        n = q["limitToLast"]
        items = items[len(items) - n:] if n else []
    return {k: export(node[k]) for k in items}
