"""Telemetry samples as robots send them over HTTP (ESP32 ingest, Firebase writes): read the body,
parse it, validate every sample strictly, all or nothing.

* Validation is strict (no string-to-number coercion): NaN, +/-inf, wrong types, out-of-range values
  and unknown fields give one error per problem, each naming the sample index and the field as the
  client spelled it (contract names of :class:`protocol.messages.Telemetry` or the ESP32 short aliases
  ``v, vr, w, wr, ex, ey, etheta, dist, t, x, y, theta``).
* :func:`read_limited_body` enforces the body-size limit while reading.
"""

from __future__ import annotations

import math
import re
import time
from typing import Any

from pydantic import ValidationError
from starlette.exceptions import HTTPException
from starlette.requests import ClientDisconnect, Request

from backend.core import strictjson
from common.hints import closest
from protocol.keys import ROBOT_ID_PATTERN
from protocol.messages import TELEMETRY_ALIASES, TELEMETRY_FIELDS, Telemetry

MAX_BODY_BYTES = 1024 * 1024
"""Largest accepted request body (1 MiB); larger bodies get 413."""

MAX_JSON_DEPTH = 32
"""Deepest accepted nesting of JSON arrays/objects in a body (a telemetry batch needs 2); deeper gets 422."""

MAX_INT_DIGITS = strictjson.MAX_INT_DIGITS
"""Longest accepted JSON integer literal [digits]; every integer field fits in 20, longer ones get 422."""

json_depth = strictjson.json_depth

_KNOWN_NAMES = sorted(set(TELEMETRY_FIELDS) | set(TELEMETRY_ALIASES))
#: the sample's field names (a set: the model's own ``model_fields`` is a descriptor call per lookup)
_FIELD_NAMES = frozenset(Telemetry.model_fields)


class SampleValidationError(ValueError):
    """A telemetry payload was rejected; ``errors`` lists FastAPI-shaped error dicts."""

    def __init__(self, errors: list[dict[str, Any]]) -> None:
        self.errors = errors
        super().__init__(self.summary())

    def summary(self) -> str:
        """One line naming every rejected field."""
        parts = []
        for err in self.errors:
            where = ".".join(str(p) for p in err["loc"][1:]) or "body"
            parts.append(f"{where}: {err['msg']}")
        return "; ".join(parts)

    def body(self) -> dict[str, Any]:
        """The 422 response body."""
        return {"detail": self.errors, "message": f"telemetry rejected, nothing stored: {self.summary()}"}


def json_constant(name: str) -> float:
    """``parse_constant`` hook of :func:`json.loads` mapping ``NaN``/``Infinity``/``-Infinity`` to floats."""
    # NaN / Infinity are not JSON, but ESP32 sketches print them; parse them so that the
    # validation error names the field instead of failing on the whole body.
    return {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}[name]


def parse_body_json(body: bytes, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Parse a raw body as JSON; raises :class:`SampleValidationError` when it is not JSON.

    Nesting deeper than ``max_depth`` and integer literals longer than :data:`MAX_INT_DIGITS` digits are
    refused before they cost deep recursion or quadratic integer conversion; so are duplicate keys and
    strings holding a lone surrogate (:mod:`backend.core.strictjson`).
    """
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        raise SampleValidationError(
            [{"loc": ["body"], "msg": "the body is not UTF-8 text; send a JSON object or array", "type": "json_invalid"}]
        ) from None
    if not text.strip():
        raise SampleValidationError(
            [{"loc": ["body"], "msg": "empty body; send a JSON object (one sample) or an array of samples",
              "type": "missing"}]
        )
    try:
        return strictjson.loads(text, max_depth, parse_constant=json_constant)
    except strictjson.JsonRefused as exc:
        msg = exc.message
        if exc.kind == "json_too_deep":
            msg += " (a sample is a flat object, a batch an array of them)"
        raise SampleValidationError([{"loc": ["body", *exc.loc], "msg": msg, "type": exc.kind}]) from None


_RANGE_ERRORS = ("less_than_equal", "less_than", "greater_than_equal", "greater_than")


def field_range(field: str) -> str | None:
    """The accepted range of a telemetry field as ``[lo, hi]`` (``(`` for an exclusive bound), or None."""
    info = Telemetry.model_fields.get(field)
    if info is None:
        return None
    lo = hi = None
    lo_open = hi_open = False
    for m in info.metadata:
        if getattr(m, "ge", None) is not None:
            lo = m.ge
        if getattr(m, "gt", None) is not None:
            lo, lo_open = m.gt, True
        if getattr(m, "le", None) is not None:
            hi = m.le
        if getattr(m, "lt", None) is not None:
            hi, hi_open = m.lt, True
    if lo is None and hi is None:
        return None
    return (f"{'(' if lo_open else '['}{'-inf' if lo is None else format(lo, 'g')}, "
            f"{'inf' if hi is None else format(hi, 'g')}{')' if hi_open else ']'}")


def _field_label(client_key: str) -> str:
    full = TELEMETRY_ALIASES.get(client_key)
    return f"'{client_key}' ({full})" if full else f"'{client_key}'"


#: problems one refusal lists at most; validation stops past them (a body of 80,000 unknown keys, each given
#: its "did you mean", held the event loop for 11 s and answered 9 MB)
MAX_LISTED_ERRORS = 50


def _sample_errors(robot_id: str, raw: Any, loc0: list, now_s: float,
                   room: int = MAX_LISTED_ERRORS) -> tuple[Telemetry | None, list[dict]]:
    """The sample, or its problems: at most ``room`` + 1 of them (more than ``room``: there were more)."""
    if not isinstance(raw, dict):
        return None, [{"loc": loc0, "msg": f"a sample must be a JSON object, got {type(raw).__name__}",
                       "type": "model_type"}]
    errors: list[dict] = []
    data: dict[str, Any] = {}
    spelled: dict[str, str] = {}
    for key, value in raw.items():
        if len(errors) > room:
            break
        full = TELEMETRY_ALIASES.get(key, key)
        if full in data:
            errors.append({"loc": [*loc0, key], "msg": f"field {full!r} given twice (as {spelled[full]!r} and "
                           f"{key!r}); send only one", "type": "duplicate"})
            continue
        if full not in _FIELD_NAMES:
            hint = closest(key, _KNOWN_NAMES)
            msg = f"unknown field {key!r}" + (f"; did you mean {hint!r}?" if hint else "")
            errors.append({"loc": [*loc0, key], "msg": msg, "type": "extra_forbidden"})
            continue
        data[full] = value
        spelled[full] = key
    body_robot = data.get("robot_id")
    if body_robot is not None and body_robot != robot_id:
        errors.append({"loc": [*loc0, spelled["robot_id"]], "msg": f"robot_id {body_robot!r} differs from the "
                       f"robot id in the URL ({robot_id!r}); omit it or make them equal", "type": "value_error"})
    data["robot_id"] = robot_id
    if data.get("t_wall_s") is None:
        data["t_wall_s"] = now_s
    if errors:
        return None, errors
    try:
        return Telemetry.model_validate(data, strict=True), []
    except ValidationError as exc:
        for err in exc.errors(include_url=False):
            field = str(err["loc"][0]) if err["loc"] else ""
            client_key = spelled.get(field, field or "sample")
            msg = err["msg"]
            if err["type"] == "missing" and field == "t_robot_s":
                msg = "field required: the robot time 't_robot_s' (alias 't') [s]"
            elif err["type"] in _RANGE_ERRORS and (span := field_range(field)) is not None:
                msg = f"{msg}: outside the physical range {span} of {field}"
            errors.append({"loc": [*loc0, client_key, *err["loc"][1:]], "field": field or None,
                           "msg": f"{_field_label(client_key)}: {msg}", "type": err["type"],
                           **({"input": err["input"]} if _jsonable(err.get("input")) else {})})
        return None, errors


def _jsonable(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, str):
        return not strictjson.has_surrogate(value)
    return isinstance(value, int | bool) or value is None


def validate_robot_id(robot_id: str) -> None:
    """Raise :class:`SampleValidationError` when ``robot_id`` does not match the contract's pattern."""
    if not re.fullmatch(ROBOT_ID_PATTERN, robot_id):
        raise SampleValidationError([{"loc": ["path", "robot_id"], "msg": f"robot id {robot_id!r} must match "
                                      f"{ROBOT_ID_PATTERN} (letters, digits, '_' and '-', at most 64)",
                                      "type": "string_pattern_mismatch"}])


def parse_samples(robot_id: str, payload: Any, now_s: float | None = None) -> list[Telemetry]:
    """Validate a parsed payload (one sample or a list) into :class:`Telemetry` samples, all or nothing.

    Parameters
    ----------
    robot_id : str
        The robot the samples belong to (from the URL).
    payload : dict or list of dict
        Parsed JSON.
    now_s : float, optional
        Receive time (unix s) filled into ``t_wall_s`` when a sample has none.

    Raises
    ------
    SampleValidationError
        Listing every problem (sample index, field as spelled by the client, reason).
    """
    validate_robot_id(robot_id)
    now_s = time.time() if now_s is None else now_s
    if isinstance(payload, list):
        if not payload:
            raise SampleValidationError([{"loc": ["body"], "msg": "empty array; send at least one sample",
                                          "type": "too_short"}])
        items = [(["body", i], raw) for i, raw in enumerate(payload)]
    else:
        items = [(["body"], payload)]
    samples: list[Telemetry] = []
    errors: list[dict] = []
    for n, (loc0, raw) in enumerate(items, 1):
        room = MAX_LISTED_ERRORS - len(errors)
        sample, errs = _sample_errors(robot_id, raw, loc0, now_s, room)
        errors.extend(errs[:room])
        if sample is not None:
            samples.append(sample)
        if len(errors) >= MAX_LISTED_ERRORS and (len(errs) > room or n < len(items)):
            errors.append({"loc": ["body"], "msg": f"validation stopped after the first {MAX_LISTED_ERRORS} "
                           "problems (listed above); fix them and send again", "type": "too_many_errors"})
            break
    if errors:
        raise SampleValidationError(errors)
    return samples


def body_limit(request: Request) -> int:
    """The request-body limit [bytes]: the app's ``settings.max_body_bytes``, else :data:`MAX_BODY_BYTES`."""
    settings = getattr(request.app.state, "settings", None)
    return int(getattr(settings, "max_body_bytes", MAX_BODY_BYTES) or MAX_BODY_BYTES)


async def read_limited_body(request: Request, limit: int) -> bytes | None:
    """The raw body, or ``None`` if it is larger than ``limit`` bytes (checked while reading)."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        return None
    chunks = []
    size = 0
    try:
        async for chunk in request.stream():
            size += len(chunk)
            if size > limit:
                return None
            chunks.append(chunk)
    except ClientDisconnect:
        # the client left, or the body time-out or a malformed chunk ended the request: nobody reads an
        # answer, and nothing was stored (400, not an error of the service with its traceback in the log)
        raise HTTPException(400, "the connection ended before the whole body came; nothing was stored") from None
    return b"".join(chunks)
