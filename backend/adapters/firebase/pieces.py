"""A Firebase read encoded a piece at a time: the same bytes as :func:`tree.dumps_compact` (or
:func:`tree.dumps_pretty`) of :func:`tree.export`, made by a generator that yields between pieces so a big
read does not hold the event loop (:mod:`backend.adapters.firebase.readgate` drives it)."""

from __future__ import annotations

import heapq
import json
from collections.abc import Iterable
from typing import Any

from backend.adapters.firebase.tree import (
    Node,
    _array_slots,
    _order_key,
    _utf8,
    export,
    finite_only,
    max_array_index,
    ordered_keys,
    reads_as_array,
)


def count_upto(node: Node | None, limit: int) -> int:
    """The values (leaves) of ``node``, counted up to ``limit`` at most (a big tree is not walked whole)."""
    if not isinstance(node, dict):
        return 0 if node is None else 1
    n = 0
    stack = [node]
    while stack and n < limit:
        for child in stack.pop().values():
            if isinstance(child, dict):
                stack.append(child)
            else:
                n += 1
    return min(n, limit)


#: a subtree of at most this many values is encoded in one call of the json module (about 7 ms)
RENDER_PIECE_VALUES = 2000


def render_pieces(node: Node | None, out: list[bytes], pretty: bool = False):
    """Encode :func:`export` of ``node`` into ``out`` as :func:`dumps_compact` (or :func:`dumps_pretty`)
    would, the same bytes, a piece at a time: a generator that yields after each piece of at most about
    :data:`RENDER_PIECE_VALUES` values (the small children of a node are encoded together, in one call of
    the json module), so its caller can let other work run between pieces (a read of a big tree then holds
    the event loop for milliseconds at a time, not seconds)."""
    if not (yield from _render(node, out, pretty, 0)):
        out.append(b"null")


def _render(node: Node | None, out: list[bytes], pretty: bool, depth: int):
    """Append the encoding of ``node`` to ``out``; False (nothing appended) when it reads as absent."""
    if not isinstance(node, dict) or count_upto(node, RENDER_PIECE_VALUES + 1) <= RENDER_PIECE_VALUES:
        text = _encode_finite(export(node), pretty)
        if text is None:
            return False
        if pretty and depth:
            text = text.replace("\n", "\n" + "  " * depth)  # a JSON text has no raw newline but its own
        out.append(_utf8(text))
        yield
        return True
    # a node of a million children is classified and ordered in pieces too
    slots = yield from _array_slots_in_pieces(node)
    if slots is not None:
        children: Iterable[tuple[Any, Any]] = enumerate(slots)
    else:
        order = yield from _ordered_in_pieces(node)
        children = ((k, node[k]) for k in order)
    open_at = len(out)
    out.append(b"[" if slots is not None else b"{")
    units = 0  # members (or batches of members) written
    batch: list[tuple[Any, Any]] = []
    batch_values = 0

    def sep() -> bytes:
        return (b"," if units else b"") + (b"\n" if pretty else b"")

    def flush() -> bool:
        """Encode the batched small children in one call; False when all of them read as absent."""
        value = [export(c) for _, c in batch] if slots is not None else {k: export(c) for k, c in batch}
        batch.clear()
        text = _encode_finite(value, pretty)
        if text is None:  # every member absent
            return False
        inner = text[2:-2] if pretty else text[1:-1]  # the members, without the brackets
        if pretty and depth:
            inner = "  " * depth + inner.replace("\n", "\n" + "  " * depth)
        out.append(sep() + _utf8(inner))
        return True

    for key, child in children:
        n = 1 if not isinstance(child, dict) else count_upto(child, RENDER_PIECE_VALUES + 1)
        if n <= RENDER_PIECE_VALUES:
            batch.append((key, child))
            batch_values += n
            if batch_values >= RENDER_PIECE_VALUES:
                units += flush()
                batch_values = 0
                yield
            continue
        if batch:
            units += flush()
            batch_values = 0
            yield
        mark = len(out)
        out.append(sep() + ("  " * (depth + 1)).encode() if pretty else sep())
        if slots is None:
            out.append(_utf8(json.dumps(key, ensure_ascii=False) + (" : " if pretty else ":")))
        if not (yield from _render(child, out, pretty, depth + 1)):
            if slots is None:
                del out[mark:]  # a member that reads as absent is left out
                continue
            out.append(b"null")
        units += 1
    if batch:
        units += flush()
    if not units:
        del out[open_at:]
        return False
    out.append(("\n" + "  " * depth).encode() if pretty else b"")
    out.append(b"]" if slots is not None else b"}")
    return True


def _encode_finite(value: Any, pretty: bool) -> str | None:
    """The JSON text of ``value``, or of :func:`finite_only` of it if it holds a non-finite number (None:
    it reads as absent)."""
    try:
        return _encode(value, pretty)
    except ValueError:
        value = finite_only(value)
        return None if value is None else _encode(value, pretty)


def _array_slots_in_pieces(node: dict):
    """:func:`_array_slots` of ``node``, a generator yielding after each piece of keys (its value)."""
    step = 2 * RENDER_PIECE_VALUES or 1
    if len(node) <= step:
        return _array_slots(node)
    keys = list(node)
    max_index = -1
    for i in range(0, len(keys), step):
        m = max_array_index(keys[i:i + step])
        if m is None:
            return None
        max_index = max(max_index, m)
        yield
    if not reads_as_array(max_index, len(node)):
        return None
    slots: list = [None] * (max_index + 1)
    for i in range(0, len(keys), step):
        for key in keys[i:i + step]:
            slots[int(key)] = node[key]
        yield
    return slots


def _ordered_in_pieces(node: dict):
    """:func:`ordered_keys` of ``node`` as an iterator, a generator yielding after sorting each piece of the
    keys (the pieces are merged as the iterator is read)."""
    step = 2 * RENDER_PIECE_VALUES or 1
    if len(node) <= step:
        return iter(ordered_keys(node))
    keys = list(node)
    runs = []
    for i in range(0, len(keys), step):
        runs.append(sorted(keys[i:i + step], key=_order_key))
        yield
    return heapq.merge(*runs, key=_order_key)


def _encode(value: Any, pretty: bool) -> str:
    if pretty:
        return json.dumps(value, indent=2, separators=(",", " : "), ensure_ascii=False, allow_nan=False)
    return json.dumps(value, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
