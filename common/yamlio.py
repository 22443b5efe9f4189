"""YAML reading for the project's input files (map, world, scenario, service config): duplicate keys refused.

PyYAML's ``safe_load`` keeps the *last* of two equal keys in a mapping without a word, so a file that
sets ``goal:`` twice, or ``resolution:`` twice, silently runs with one of them.  Every file format here
refuses unknown keys with a hint; a duplicate is the same kind of mistake and is refused the same way, as
a :class:`yaml.YAMLError` whose message names the key and both lines (callers already turn YAML errors
into their own typed, readable errors).

PyYAML reads YAML 1.1, where a float needs a dot and a signed exponent: ``1e-1``, ``1e5`` and ``1.0e5`` are
strings there, and a file written by a YAML 1.2 tool (yaml-cpp, which ROS's map_server uses, writes
``1e-05``) would be refused as "expected a number". Here they are floats, as in YAML 1.2. No other
difference from ``yaml.safe_load``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

_MERGE_TAG = "tag:yaml.org,2002:merge"


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping in the file gives the same key twice."""


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` whose mappings refuse a key given twice (merge keys ``<<`` are exempt)."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: dict[Any, yaml.Mark] = {}
    for key_node, _value in node.value:
        if key_node.tag == _MERGE_TAG:
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.get(key)
        except TypeError:  # unhashable key: SafeLoader itself refuses it below
            continue
        if first is not None:
            raise DuplicateKeyError(
                "while constructing a mapping", node.start_mark,
                f"duplicate key {key!r} (first given at line {first.line + 1}); remove one of the two",
                key_node.start_mark)
        seen[key] = key_node.start_mark
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)
#: a YAML 1.2 float with an exponent, which YAML 1.1 reads as a string (``1e-1``, ``1e5``, ``1.0e5``)
YAML12_FLOAT = re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+\Z")
# tried after the YAML 1.1 rules, so ints stay ints
_UniqueKeyLoader.add_implicit_resolver("tag:yaml.org,2002:float", YAML12_FLOAT, list("-+0123456789."))


def safe_load_unique(text: str) -> Any:
    """``yaml.safe_load(text)``, but a mapping that gives a key twice raises :class:`DuplicateKeyError`."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


def describe_yaml_error(exc: yaml.YAMLError) -> str:
    """One line for a YAML error: ``not valid YAML at line 3, column 7: <problem>``."""
    mark = getattr(exc, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or str(exc).replace("\n", " ")
    return f"not valid YAML{where}: {problem}"


def read_yaml_file(path: str | Path, error: type[Exception], hint: str = "") -> Any:
    """The data of a YAML file (None if it is empty), or ``error`` with one readable line.

    ``error`` is the caller's typed error class; ``hint`` is added when the file does not exist (e.g.
    ``"see examples/worlds/"``).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{p}: no such file" + (f"; {hint}" if hint else "")) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{p}: cannot read the file ({exc})") from None
    try:
        return safe_load_unique(text)
    except yaml.YAMLError as exc:
        raise error(f"{p}: {describe_yaml_error(exc)}") from None


__all__ = ["YAML12_FLOAT", "DuplicateKeyError", "describe_yaml_error", "read_yaml_file", "safe_load_unique"]
