"""Firebase Realtime Database REST API: ``GET/PUT/PATCH/POST/DELETE /<path>.json``.

Included after every route of the core (:mod:`backend.core.adapter`) (it is a catch-all for paths
ending in ``.json``).  Semantics follow Firebase's REST reference:

=================  ==========================================================
request            result
=================  ==========================================================
``PUT``            replaces the node; answers the data written
``PATCH``          replaces the named children (keys may be ``"a/b"`` paths);
                   answers the data written
``POST``           writes under a new push id; answers ``{"name":"<id>"}``
``DELETE``         deletes; answers ``null``
``GET``            the subtree (``null`` when absent); ``shallow=true`` turns
                   child objects into ``true``; ``Accept: text/event-stream``
                   streams ``put``/``patch``/``keep-alive`` events
``POST`` + ``X-HTTP-Method-Override: PUT|PATCH|DELETE`` (header, or the
``x-http-method-override`` query parameter) acts as that method
``print=silent``   204 with no body; ``print=pretty`` indented output
=================  ==========================================================

Errors are 400 (invalid path/data), 401 (missing or wrong ``auth``), 413
(body over 1 MiB), 422 (a write that implies telemetry carries an invalid
sample), with bodies shaped ``{\\n  "error" : "..."\\n}`` as Firebase's.
Parameters ``ns``, ``timeout``, ``writeSizeLimit``, ``format``, ``download``
are accepted and ignored.  ``GET`` queries ``orderBy`` (``"$key"``, ``"$value"``,
a child path) with ``startAt``/``endAt``/``equalTo`` and ``limitToFirst``/
``limitToLast`` are answered (:func:`backend.adapters.firebase.tree.run_query`; no
``.indexOn`` rules needed).  ``callback`` (JSONP) is refused with 400 rather than
silently ignored.  ``X-Firebase-ETag: true`` adds the value's ``ETag``;
``if-match: <etag>`` makes PUT/PATCH/DELETE conditional (412 with the current
value when it does not match).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import Response, StreamingResponse

from backend.adapters.firebase import tree as T
from backend.adapters.firebase import wiring
from backend.adapters.firebase.service import (
    CommitFailed,
    FirebaseService,
    PreconditionFailed,
    TelemetryRejected,
    etag,
    sse_event,
)
from backend.core import fastlane, strictjson
from backend.core.errors import RateLimited
from backend.core.hosts import refused_origin
from backend.core.samples import body_limit, json_constant, read_limited_body

router = APIRouter(tags=["firebase"])

_UNSUPPORTED_PARAMS = ("callback",)
_WRITE_METHODS = ("PUT", "PATCH", "POST", "DELETE")
_JSON = "application/json; charset=utf-8"


def _error(status: int, message: str, headers: dict[str, str] | None = None) -> Response:
    return Response(T.error_body(message), status_code=status, media_type=_JSON, headers=headers)


def _service(request: Request) -> FirebaseService:
    # read directly, not as a dependency: the lean route below skips dependency solving
    return request.app.state.firebase


def _authorized(request: Request, write: bool) -> bool:
    return wiring.authorized(request, write=write)


async def _read_body(request: Request) -> bytes | Response:
    limit = body_limit(request)
    raw = await read_limited_body(request, limit)
    if raw is None:
        return _error(413, f"Request body exceeds the limit of {limit} bytes.")
    return raw


def _render(value: Any, request: Request, status: int = 200, headers: dict | None = None) -> Response:
    pretty = request.query_params.get("print") == "pretty"
    body = T.dumps_pretty(value) if pretty else T.dumps_compact(value)
    return Response(body, status_code=status, media_type=_JSON, headers=headers)


async def _handle(request: Request, path: str) -> Response:
    method = request.method.upper()  # a HEAD reaches here as GET (backend/core/factory.py, HeadAsGet)
    qp = request.query_params
    override = request.headers.get("x-http-method-override") or qp.get("x-http-method-override")
    if override:
        override = override.upper()
        if method != "POST" or override not in _WRITE_METHODS + ("GET",):
            return _error(400, f"X-HTTP-Method-Override {override!r} is only honoured on POST, with one of "
                          "PUT, PATCH, DELETE, POST, GET.")
        method = override
    for name in _UNSUPPORTED_PARAMS:
        if name in qp:
            return _error(400, f"Query parameter {name!r} is not supported by this service; read the whole "
                          "node and filter on the client.")
    printing = qp.get("print")
    if printing not in (None, "pretty", "silent"):
        return _error(400, f"print={printing!r} is not valid; use print=pretty or print=silent.")
    want_etag = request.headers.get("x-firebase-etag", "").lower() == "true"
    if_match = request.headers.get("if-match")
    shallow = qp.get("shallow")
    if shallow not in (None, "true", "false"):
        return _error(400, f"shallow={shallow!r} is not valid; use shallow=true.")
    raw_path = request.scope.get("raw_path") or b""
    if b"%2f" in raw_path.split(b"?", 1)[0].lower():
        # the URL decoder would turn %2F into a separator; Firebase keys can't contain '/', so it is refused
        return _error(400, "Invalid path: a key contains '/' (sent as %2F); keys can't contain . $ # [ ] / "
                      "or ASCII control characters")
    try:
        keys = T.parse_path(path)
    except T.FirebaseError as exc:
        return _error(exc.status, exc.message)
    write = method in _WRITE_METHODS
    if (wait := wiring.auth_retry_after_s(request)) > 0:
        seconds = max(1, math.ceil(wait))
        return _error(429, f"Too many failed authentications from this address; try again in {seconds} s.",
                      headers={"Retry-After": str(seconds)})
    if not _authorized(request, write=write):
        if write:
            which = "the service's ingest token"
        else:
            which = "the service's viewer token (or the control or ingest token)"
        return _error(401, f"Permission denied: missing or wrong auth token. Pass {which} "
                      "as ?auth=<token> or as 'Authorization: Bearer <token>'.")
    service = _service(request)
    if method != "GET" and any(n in qp for n in ("orderBy", "limitToFirst", "limitToLast", "startAt", "endAt",
                                                 "equalTo")):
        return _error(400, "query parameters (orderBy, limitTo..., startAt, endAt, equalTo) apply to GET only")
    if method == "GET":
        if "text/event-stream" in request.headers.get("accept", ""):
            if (why := refused_origin(request)) is not None:  # a page of another site; see backend/core/hosts.py
                return _error(403, why)
            return await _stream(request, service, keys)
        try:
            query = T.parse_query(dict(qp))
        except T.FirebaseError as exc:
            return _error(exc.status, exc.message)
        if query is not None and shallow == "true":
            return _error(400, "Mixing shallow with other query parameters is not allowed")
        node = service.get(keys)
        headers = {"ETag": etag(T.export(node))} if want_etag else None
        if printing == "silent":
            return Response(status_code=204, headers=headers)
        if query is not None:
            return _render(T.run_query(node, query), request, headers=headers)
        if shallow == "true":
            return _render(T.export_shallow(node), request, headers=headers)
        if want_etag:  # the ETag and the body of one state of the tree
            return _render(T.export(node), request, headers=headers)
        try:
            body = await service.render(keys, pretty=qp.get("print") == "pretty")
        except CommitFailed as exc:
            return _error(503, str(exc))
        return Response(body, media_type=_JSON, headers=headers)
    if shallow == "true":
        return _error(400, "shallow=true can only be used with GET.")
    if if_match is not None and method == "POST":
        return _error(400, "if-match is not supported with POST (push); use PUT, PATCH or DELETE.")
    if if_match is not None and printing == "silent":
        return _error(400, "print=silent is not supported with if-match (conditional requests).")
    if method == "DELETE":
        body: Any = None
    else:
        raw = await _read_body(request)
        if isinstance(raw, Response):
            return raw
        lenient = keys[:1] == ("robots",) or len(keys) == 0
        try:
            body = _parse(raw, lenient, keys, request.app.state.settings.max_json_depth)
        except T.FirebaseError as exc:
            return _error(exc.status, exc.message)
    if (why := _commands_refusal(service, method, keys, body)) is not None:
        return _error(403, why)
    try:
        result = await service.write(method, keys, body, if_match=if_match)
    except PreconditionFailed as exc:
        return _render(exc.current, request, status=412, headers={"ETag": etag(exc.current)})
    except TelemetryRejected as exc:
        return _error(422, str(exc))
    except CommitFailed as exc:
        return _error(503, str(exc))
    except RateLimited as exc:
        return _error(429, f"{exc}; nothing of this request was stored",
                      headers={"Retry-After": str(max(1, math.ceil(exc.retry_after_s)))})
    except T.FirebaseError as exc:
        return _error(exc.status, exc.message)
    headers = {"ETag": etag(T.export(service.get(keys)))} if want_etag else None
    if printing == "silent":
        return Response(status_code=204, headers=headers)
    return _render(result, request, headers=headers)


_COMMANDS_ARE_THE_SERVICES = ("robots/<id>/commands holds the commands the service queued for the robot and "
                              "only the service writes it; a robot answers one by writing "
                              "robots/<id>/commands/<command_id>/ack (true, false or {\"accepted\": ..., "
                              "\"reason\": ...})")


def _holds_commands(value: Any, depth: int) -> bool:
    """Whether ``value``, the node at a path ``depth`` segments deep (0: the root, 1: ``robots``, 2:
    ``robots/<id>``), has a ``robots/<id>/commands`` child below it."""
    if not isinstance(value, dict):
        return False
    if depth == 2:
        return "commands" in value
    children = [value.get("robots")] if depth == 0 else list(value.values())
    return any(_holds_commands(c, depth + 1) for c in children)


def _commands_refusal(service: FirebaseService, method: str, keys: T.Path, body: Any) -> str | None:
    """Why a client's write may not be made, when it touches a robot's commands (None: it may).

    The service mirrors each Firebase robot's mailbox to ``robots/<id>/commands`` (firebase/commands.py);
    a client may write only the ``ack`` of a command that is there. Writing anything else there, or
    replacing or deleting an ancestor that holds commands, would forge or change a command with the
    ingest token, which cannot command."""
    if method == "PATCH" and isinstance(body, dict):
        targets = [((*keys, *str(k).split("/")), v) for k, v in body.items()]
    elif method == "POST":  # a push: a new child under the path
        targets = [((*keys, "<push id>"), body)]
    else:
        targets = [(keys, body)]
    for path, value in targets:
        if len(path) >= 3 and path[0] == "robots" and path[2] == "commands":
            if len(path) < 5 or path[4] != "ack":
                return f"Permission denied: {T.path_str(path)}: {_COMMANDS_ARE_THE_SERVICES}"
            if service.get(path[:4]) is None:
                return (f"Permission denied: {T.path_str(path)}: there is no command {path[3]!r} for robot "
                        f"{path[1]!r} to answer; {_COMMANDS_ARE_THE_SERVICES}")
        elif len(path) < 3 and (path[:1] in ((), ("robots",))) and (
                _holds_commands(T.export(service.get(path)), len(path))
                or (method != "DELETE" and _holds_commands(value, len(path)))):
            return (f"Permission denied: writing {T.path_str(path) or '/'} would replace a robot's commands; "
                    f"write below robots/<id>/ instead. {_COMMANDS_ARE_THE_SERVICES}")
    return None


def _parse(raw: bytes, lenient: bool, keys: T.Path, max_depth: int) -> Any:
    """The body as JSON, under the same limits as the REST ingest (:mod:`backend.core.strictjson`):
    nesting deeper than ``max_depth`` and integers over 100 digits are 422 before parsing; duplicate keys
    and lone surrogates are Firebase's 400 "Invalid data", naming where."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise T.InvalidData("Invalid data; the body is not UTF-8 encoded text") from exc
    if not text.strip():
        raise T.InvalidData("No data supplied.")
    # under robots/ NaN/Infinity are parsed so the telemetry validation can name the field (422)
    try:
        return strictjson.loads(text, max_depth, parse_constant=json_constant if lenient else None)
    except strictjson.JsonRefused as exc:
        status = 422 if exc.kind in ("json_too_deep", "int_too_long") else 400
        where = f" at {T.path_str((*keys, *(strictjson.scrub(str(p)) for p in exc.loc)))}" if exc.loc else ""
        if exc.kind == "json_invalid" and not lenient and exc.message.startswith("invalid JSON"):
            message = f"Invalid data; couldn't parse JSON object, array, or value ({exc.message[14:]})."
        else:
            message = f"Invalid data{where}; {exc.message}"
        raise T.InvalidData(message, status=status) from None


#: a large event (a snapshot of a big node) is written in slices of this size [bytes], so a client that
#: does not read holds one slice in the transport's buffer rather than a copy of the whole event
STREAM_SLICE_BYTES = 64 * 1024


async def _stream(request: Request, service: FirebaseService, keys: T.Path) -> Response:
    full = service.streams_full()
    if full is not None:
        return _error(503, full, headers={"Retry-After": "5"})
    try:
        listener = await service.subscribe(keys)
    except CommitFailed as exc:
        return _error(503, str(exc))

    async def events():
        try:
            while True:
                try:
                    payload = await asyncio.wait_for(listener.queue.get(), timeout=service.keepalive_s)
                except TimeoutError:
                    payload = sse_event("keep-alive", None)
                else:
                    listener.taken(payload)
                if len(payload) <= STREAM_SLICE_BYTES:
                    yield payload
                else:
                    view = memoryview(payload)
                    for i in range(0, len(payload), STREAM_SLICE_BYTES):
                        yield bytes(view[i:i + STREAM_SLICE_BYTES])
                if payload.startswith(b"event: cancel"):
                    return
        finally:
            service.unsubscribe(listener)

    async def guarded():
        with contextlib.suppress(asyncio.CancelledError):
            async for chunk in events():
                yield chunk

    return StreamingResponse(guarded(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache"})


async def firebase_rest(request: Request, path: str) -> Response:
    """Firebase RTDB REST compatibility; see the module documentation for the semantics."""
    return await _handle(request, path)


async def _firebase_lean(request: Request) -> Response:
    """The same handler behind a plain Starlette route (no FastAPI dependency solving per request)."""
    return await _handle(request, request.path_params["path"])


# registered before the documented routes below, so it serves the requests; the APIRoutes document them
# and marked for the fast lane (backend.core.fastlane), which leaves every path a core route may match to
# the table
router.add_route("/{path:path}.json", _firebase_lean, methods=["GET", "PUT", "PATCH", "POST", "DELETE"],
                 include_in_schema=False)
fastlane.mark(router.routes[-1])

_DOC = {"GET": "read the subtree at <path> (JSON, shallow=true, or Accept: text/event-stream for streaming)",
        "PUT": "replace the node at <path>", "PATCH": "update the named children of <path> (multi-path keys)",
        "POST": "push a child under a new push id; answers {\"name\": id}", "DELETE": "delete the node"}
for _method, _summary in _DOC.items():
    router.add_api_route(
        "/{path:path}.json", firebase_rest, methods=[_method], name=f"firebase_{_method.lower()}",
        operation_id=f"firebase_{_method.lower()}", summary=f"Firebase RTDB REST: {_summary}",
        openapi_extra={"x-token-role": "viewer" if _method == "GET" else "ingest"},  # checked inline
        responses={400: {"description": "invalid path or data"}, 401: {"description": "bad auth"},
                   413: {"description": "body over 1 MiB"}, 422: {"description": "bad telemetry"},
                   429: {"description": "ingest rate exceeded"}},
    )
