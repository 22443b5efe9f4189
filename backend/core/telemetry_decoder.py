"""A strict, fast first reader of zenoh telemetry batches, made from the Telemetry model itself.

:func:`strict_decoder` turns a model's pydantic core schema (each field's type, bounds, pattern, literal
values and default; unknown fields forbidden) into a msgspec ``Struct`` and a JSON decoder of a list of
them. It decodes a receive batch joined into one JSON array in one C call, without building a Python
dict per sample, into structs the garbage collector does not track; their values in field order are the
storage's rows.

It is *stricter* than the model, never looser: msgspec refuses a string, a bool or a fraction where the
model's lax JSON mode would convert them ("1.5" -> 1.5, true -> 1.0, 1.0 -> 1), and whatever it refuses
is validated again by the model, which decides and names the field. What it accepts the model accepts
with the same values (``tests/backend/test_ingest_fastpath.py`` checks both over hostile inputs).
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal, Optional

import msgspec
from pydantic import BaseModel

#: bound names of pydantic's core schema that msgspec.Meta takes as they are
_BOUNDS = ("ge", "gt", "le", "lt")


def _pattern(pattern: str) -> str:
    """A pydantic (Rust regex) ``^...$`` pattern as a Python ``re`` pattern that matches the same strings.

    Python's ``$`` also matches before a final newline, Rust's does not: the end becomes ``\\Z``. Only
    patterns of plain character classes and counts are taken; anything else raises.
    """
    if not (pattern.startswith("^") and pattern.endswith("$")) or not re.fullmatch(r"\^(\[[^\]\\]*\](\{\d+(,\d+)?\})?)+\$", pattern):
        raise TypeError(f"pattern {pattern!r} is not a plain anchored run of character classes")
    if not pattern.isascii():
        raise TypeError(f"pattern {pattern!r} is not ASCII")
    return pattern[:-1] + r"\Z"


def _field_type(schema: dict[str, Any]) -> Any:
    """The msgspec type of one pydantic core schema (nullable, float, int, str, literal)."""
    kind = schema["type"]
    if kind == "nullable":
        return Optional[_field_type(schema["schema"])]  # noqa: UP045 - a runtime type for msgspec
    if kind == "literal":
        expected = schema["expected"]
        if not expected or not all(type(v) is str for v in expected):
            raise TypeError(f"literal {expected!r} is not of strings")
        return Literal[tuple(expected)]
    extra = set(schema) - {"type", "metadata", "ref", *_BOUNDS, "pattern", "strict"}
    if extra or schema.get("strict"):
        raise TypeError(f"a {kind} field with {sorted(extra)} has no strict equivalent here")
    meta = {b: schema[b] for b in _BOUNDS if b in schema}
    if kind == "float":
        base: Any = float
    elif kind == "int":
        base = int
    elif kind == "str":
        base = str
        if "pattern" in schema:
            meta["pattern"] = _pattern(schema["pattern"])
    else:
        raise TypeError(f"no strict equivalent of a {kind} field")
    if kind != "str" and "pattern" in schema:
        raise TypeError("a pattern on a number")
    return Annotated[base, msgspec.Meta(**meta)] if meta else base


def strict_decoder(model: type[BaseModel]) -> tuple[type[msgspec.Struct], msgspec.json.Decoder]:
    """The struct of ``model``'s fields (in the model's order) and a strict decoder of a JSON array of them.

    Raises
    ------
    TypeError
        The model has a field this reader cannot check exactly as the model does (a validator, a nested
        model, an unknown constraint); validate such a model with pydantic alone.
    """
    schema = model.__pydantic_core_schema__
    config = schema.get("config", {})
    if (schema["type"] != "model" or schema["schema"]["type"] != "model-fields" or schema["schema"].get("computed_fields")
            or config.get("extra_fields_behavior") != "forbid" or config.get("allow_inf_nan", True)
            or model.__pydantic_decorators__.model_validators or model.__pydantic_decorators__.field_validators):
        raise TypeError(f"{model.__name__} is not a plain model of fields with unknown fields forbidden and "
                        "finite floats only")
    fields = []
    for name, f in schema["schema"]["fields"].items():
        if f["type"] != "model-field" or f.get("validation_alias") or f.get("serialization_exclude"):
            raise TypeError(f"field {name!r} has an alias or an exclusion")
        inner = f["schema"]
        if inner["type"] == "default":
            if "default_factory" in inner or set(inner) - {"type", "schema", "default", "metadata"}:
                raise TypeError(f"field {name!r} has a default this reader cannot take as it is")
            fields.append((name, _field_type(inner["schema"]), inner["default"]))
        else:
            fields.append((name, _field_type(inner)))
    struct = msgspec.defstruct(f"Strict{model.__name__}", fields, kw_only=True, forbid_unknown_fields=True, gc=False)
    return struct, msgspec.json.Decoder(list[struct])
