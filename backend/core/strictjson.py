"""Strict JSON for everything a client sends (ingest bodies, Firebase writes, websocket messages).

One loader, :func:`loads`, with the limits checked where they are cheap:

* nesting deeper than ``max_depth`` is refused **before** parsing (no deep recursion);
* an integer literal longer than :data:`MAX_INT_DIGITS` digits is refused while parsing, before it
  costs a quadratic conversion (and before Python's own 4300-digit ``ValueError``);
* an object that names one key twice is refused (JSON parsers disagree on which one wins);
* a string (key or value) holding a lone UTF-16 surrogate (``"\\ud800"``: valid JSON escape syntax,
  but no Unicode character, so it cannot be stored as UTF-8 text nor sent back) is refused, naming
  where it is.

Every refusal is a :class:`JsonRefused` whose ``kind`` says which rule and ``loc`` where (a list of
keys and indices), and whose message never echoes the offending text.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from typing import Any

MAX_INT_DIGITS = 100
"""Longest accepted JSON integer literal [digits]; every integer field fits in 20, longer ones are refused."""

# a string literal, also an unterminated one (to the end); possessive, so linear on any input
_JSON_STRING = re.compile(r'"(?:[^"\\]++|\\.)*+"?', re.DOTALL)
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")
# a \uD800-\uDFFF escape: the only way a lone surrogate gets into a string parsed from UTF-8 text
_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F]")
_SURROGATE = re.compile("[\ud800-\udfff]")


class JsonRefused(ValueError):
    """A body or message that is refused before or while parsing.

    Attributes
    ----------
    kind : str
        ``json_invalid``, ``json_too_deep``, ``int_too_long``, ``duplicate_key`` or ``lone_surrogate``.
    loc : list
        Where (keys and array indices from the top); empty for the whole text.
    message : str
        What is wrong and how to fix it; never holds the offending text itself.
    position : tuple of int or None
        (line, column) of a syntax error.
    """

    def __init__(self, kind: str, message: str, loc: list | None = None,
                 position: tuple[int, int] | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.message = message
        self.loc = list(loc or [])
        self.position = position


def json_depth(text: str, stop: int | None = None) -> int:
    """The deepest nesting of arrays/objects in ``text`` (brackets inside strings do not count).

    Linear in the length of ``text``. With ``stop`` it answers only whether the depth exceeds ``stop``:
    it returns as soon as it does, and a text with no more than ``stop`` opening brackets (which cannot
    nest deeper than that) gets their count without being scanned.
    """
    opens = text.count("[") + text.count("{")
    if opens <= 1 or (stop is not None and opens <= stop):
        return opens
    brackets = _NOT_BRACKET.sub("", _JSON_STRING.sub("", text))
    depth = deepest = 0
    for c in brackets:
        if c in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if stop is not None and deepest > stop:
                    return deepest
        else:
            depth -= 1
    return deepest


class _TooManyDigits(ValueError):
    pass


class _DuplicateKey(ValueError):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _parse_int(literal: str) -> int:
    if len(literal) - (literal[0] == "-") > MAX_INT_DIGITS:
        raise _TooManyDigits(str(len(literal) - (literal[0] == "-")))
    return int(literal)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise _DuplicateKey(key)
            seen.add(key)
    return out


def has_surrogate(text: str) -> bool:
    """True when ``text`` holds a lone surrogate (a code point U+D800..U+DFFF)."""
    return _SURROGATE.search(text) is not None


def scrub(text: str) -> str:
    """``text`` with every lone surrogate replaced by U+FFFD, so it always encodes as UTF-8."""
    return _SURROGATE.sub("\ufffd", text) if has_surrogate(text) else text


def surrogate_loc(value: Any) -> list | None:
    """Where the first string (key or value) holding a lone surrogate is in ``value``, or None.

    Iterative, so any depth is walked without recursion.
    """
    stack: list[tuple[list, Any]] = [([], value)]
    while stack:
        loc, node = stack.pop()
        if isinstance(node, str):
            if has_surrogate(node):
                return loc
        elif isinstance(node, dict):
            for key, child in node.items():
                if has_surrogate(key):
                    return [*loc, scrub(key)]
                stack.append(([*loc, key], child))
        elif isinstance(node, list):
            stack.extend(([*loc, i], child) for i, child in enumerate(node))
    return None


def loc_text(loc: list) -> str:
    """A location as a readable path (``v``, ``0.controller_id``; ``the top level`` when empty)."""
    return ".".join(str(p) for p in loc) if loc else "the top level"


def surrogate_message(loc: list) -> str:
    """The refusal of a lone surrogate at ``loc``."""
    return (f"the string at {loc_text(loc)} holds a lone UTF-16 surrogate (an escape \\ud800..\\udfff "
            "without its pair), which is no Unicode character and cannot be stored; send valid UTF-8 text "
            "or a complete surrogate pair")


def loads(text: str | bytes, max_depth: int, *, parse_constant: Callable[[str], Any] | None = None) -> Any:
    """Parse ``text`` as JSON under the rules of the module.

    Parameters
    ----------
    text : str or bytes
        The body; bytes must be UTF-8.
    max_depth : int
        Deepest accepted nesting of arrays and objects.
    parse_constant : callable, optional
        Hook for ``NaN``/``Infinity``/``-Infinity`` (default: refused as invalid JSON).

    Raises
    ------
    JsonRefused
        Naming the rule broken and where.
    """
    if isinstance(text, bytes | bytearray):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError:
            raise JsonRefused("json_invalid", "the body is not UTF-8 text; send JSON encoded as UTF-8") from None
    if json_depth(text, stop=max_depth) > max_depth:
        raise JsonRefused("json_too_deep", f"JSON nested more than {max_depth} levels deep; at most {max_depth} "
                          "levels are accepted")

    def _constant(name: str) -> Any:
        raise JsonRefused("json_invalid", f"{name} is not a JSON value; send null or a finite number")

    try:
        value = json.loads(text, parse_int=_parse_int, object_pairs_hook=_no_duplicates,
                           parse_constant=parse_constant or _constant)
    except json.JSONDecodeError as exc:
        raise JsonRefused("json_invalid", f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}",
                          position=(exc.lineno, exc.colno)) from None
    except _TooManyDigits as exc:
        raise JsonRefused("int_too_long", f"integer literal of {exc} digits; at most {MAX_INT_DIGITS} are "
                          "accepted (integers here are 64-bit)") from None
    except _DuplicateKey as exc:
        raise JsonRefused("duplicate_key", f"the key {scrub(exc.key)!r} appears twice in one object; send each "
                          "key once (parsers disagree on which one would win)", [scrub(exc.key)]) from None
    except RecursionError:  # pragma: no cover - the depth check comes first
        raise JsonRefused("json_too_deep", f"JSON nested too deeply; at most {max_depth} levels are accepted") \
            from None
    if _SURROGATE_ESCAPE.search(text) is not None:
        loc = surrogate_loc(value)
        if loc is not None:
            raise JsonRefused("lone_surrogate", surrogate_message(loc), loc)
    return value

