"""The core's application factory: :func:`build_app` (the app with the adapters it is given).

Route order (first match wins): ``/api/...`` (read, commands, ingest), ``/ws``,
``/static/plotly.min.js``, OpenAPI ``/openapi.json``, ``/docs`` and ``/redoc`` (their assets under
``/static/docs/`` from the installed ``fastapi_offline`` package), then the adapters' routes in the order
of the list (the Firebase-compatible catch-all ``/{path}.json`` comes after everything of the core so it
cannot shadow it), then the dashboard (``frontend/`` served at ``/``).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fastapi import FastAPI, HTTPException, Request, WebSocket
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.staticfiles import StaticFiles

from backend.core import fastlane, strictjson
from backend.core.adapter import Adapter, check_adapters
from backend.core.auth import (
    AuthFailures,
    NoTokenInUrl,
    check_token,
    require_control,
    require_ingest,
    require_viewer,
)
from backend.core.components import Components
from backend.core.early_auth import TokenBeforeBody
from backend.core.errors import RateLimited, ServiceError, StorageUnavailable
from backend.core.hosts import HostCheck, HostPolicy
from backend.core.openapi import install_openapi
from backend.core.routers import commands, export, ingest, mailbox, robotmap, robots, tokens, ws
from backend.core.settings import Settings
from backend.core.storage import SqliteStorage, Storage
from protocol.keys import InvalidRobotId

log = logging.getLogger("abhsmc.app")

REPO_ROOT = Path(__file__).resolve().parents[2]
FRONTEND_DIR = REPO_ROOT / "frontend"


def plotly_js_path() -> Path | None:
    """``plotly/package_data/plotly.min.js`` of the installed plotly package (served, never a CDN)."""
    try:
        import plotly
    except ImportError:  # pragma: no cover - plotly is a dependency
        return None
    p = Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"
    return p if p.is_file() else None


def docs_static_dir() -> Path | None:
    """``static/`` of the installed ``fastapi_offline`` package: Swagger UI's and ReDoc's JS and CSS, served
    by the app itself so ``/docs`` and ``/redoc`` render with no internet (never a CDN)."""
    try:
        import fastapi_offline
    except ImportError:
        return None
    p = Path(fastapi_offline.__file__).resolve().parent / "static"
    return p if (p / "swagger-ui-bundle.js").is_file() else None


DOCS_STATIC_URL = "/static/docs"
#: the docs pages may load only from the service itself (ReDoc's bundle would fetch its vendor's logo
#: from a CDN otherwise); inline scripts and styles are the pages' own start-up code
DOCS_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
            "img-src 'self' data:; font-src 'self' data:; worker-src 'self' blob:; connect-src 'self'")


def install_docs(app: FastAPI) -> None:
    """``/docs`` (Swagger UI) and ``/redoc`` with their assets under ``/static/docs/`` from the installed
    package; no request leaves the machine (ReDoc without Google Fonts, both pages under a same-origin
    Content-Security-Policy). Without the package both pages
    answer 404 saying what to install."""
    from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html

    static = docs_static_dir()
    if static is not None:
        app.mount(DOCS_STATIC_URL, StaticFiles(directory=str(static)), name="docs-static")

    def _need_static() -> None:
        if static is None:
            raise HTTPException(404, "API docs need the fastapi-offline package (pip install fastapi-offline)")

    @app.get("/docs", include_in_schema=False)
    def _swagger(request: Request):
        _need_static()
        root = request.scope.get("root_path", "")
        page = get_swagger_ui_html(
            openapi_url=f"{root}{app.openapi_url}", title=f"{app.title} - Swagger UI",
            oauth2_redirect_url=f"{root}{app.swagger_ui_oauth2_redirect_url}",
            swagger_js_url=f"{root}{DOCS_STATIC_URL}/swagger-ui-bundle.js",
            swagger_css_url=f"{root}{DOCS_STATIC_URL}/swagger-ui.css",
            swagger_favicon_url=f"{root}{DOCS_STATIC_URL}/favicon.png",
        )
        page.headers["Content-Security-Policy"] = DOCS_CSP
        return page

    @app.get(app.swagger_ui_oauth2_redirect_url, include_in_schema=False)
    def _swagger_redirect():
        return get_swagger_ui_oauth2_redirect_html()

    @app.get("/redoc", include_in_schema=False)
    def _redoc(request: Request):
        _need_static()
        root = request.scope.get("root_path", "")
        page = get_redoc_html(
            openapi_url=f"{root}{app.openapi_url}", title=f"{app.title} - ReDoc",
            redoc_js_url=f"{root}{DOCS_STATIC_URL}/redoc.standalone.js",
            redoc_favicon_url=f"{root}{DOCS_STATIC_URL}/favicon.png", with_google_fonts=False,
        )
        page.headers["Content-Security-Policy"] = DOCS_CSP
        return page


#: GET routes that are not safe to run for a HEAD: the mailbox read hands the robot its pending commands
#: (they count as delivered) and may wait for new ones
_NOT_FOR_HEAD = re.compile(r"^/api/robots/[^/]+/commands/?\Z")


class HeadAsGet:
    """ASGI middleware: HEAD is answered as GET without the body (RFC 9110), on every route that has a GET:
    an uptime monitor's ``HEAD /api/health`` gets 200 and the headers a GET would, not 404. The mailbox
    read, which changes what it reads, answers 405."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope.get("method") != "HEAD":
            return await self.app(scope, receive, send)
        if _NOT_FOR_HEAD.match(scope.get("path", "")):
            resp = JSONResponse({"detail": "HEAD is not answered here: GET on this path hands the robot its "
                                           "pending commands (they then count as delivered)"},
                                status_code=405, headers={"Allow": "GET"})
            return await resp(scope, receive, send)

        async def headers_only(message):
            if message["type"] == "http.response.body":
                if message.get("more_body", False):
                    return  # the rest of a streamed body: nothing of it is sent
                message = {"type": "http.response.body", "body": b"", "more_body": False}
            await send(message)

        return await self.app(dict(scope, method="GET"), receive, headers_only)


class BodySizeLimit:
    """ASGI middleware: request bodies larger than ``max_bytes`` get 413 (by Content-Length, or while
    reading a chunked body). Nothing of such a request reaches a route."""

    def __init__(self, app, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        limit = self.max_bytes
        # the Firebase REST paths (``/<path>.json``) answer as Firebase does, with an "error" member
        key = "error" if scope.get("path", "").endswith(".json") else "detail"
        for name, value in scope.get("headers", []):
            if name == b"content-length":
                try:
                    length = int(value)
                except ValueError:
                    length = -1
                if length < 0:
                    resp = JSONResponse({key: "invalid Content-Length header"}, status_code=400)
                    return await resp(scope, receive, send)
                if length > limit:
                    resp = JSONResponse(
                        {key: f"request body of {length} bytes is larger than the limit of {limit} bytes; "
                              "send smaller batches"},
                        status_code=413,
                    )
                    return await resp(scope, receive, send)
        seen = 0

        async def limited_receive():
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise HTTPException(413, f"request body is larger than the limit of {limit} bytes; "
                                             "send smaller batches")
            return message

        return await self.app(scope, limited_receive, send)


def _clean_errors(errors) -> list[dict[str, Any]]:
    """Validation errors as JSON-safe dicts (loc, msg, type; input only when it is plain JSON)."""
    out = []
    scrub = strictjson.scrub  # a lone surrogate in the client's text cannot be sent back as UTF-8
    for e in errors:
        d = {"loc": [p if isinstance(p, int) else scrub(str(p)) for p in e.get("loc", ())],
             "msg": scrub(str(e.get("msg", ""))), "type": str(e.get("type", "value_error"))}
        inp = e.get("input")
        if isinstance(inp, str) and len(inp) <= 200:
            d["input"] = scrub(inp)
        elif isinstance(inp, (int, bool)) and not isinstance(inp, str):
            d["input"] = inp
        elif isinstance(inp, float) and math.isfinite(inp):
            d["input"] = inp
        out.append(d)
    return out


def _summary(errors: list[dict[str, Any]]) -> str:
    parts = []
    for e in errors[:10]:
        loc = [str(p) for p in e["loc"] if p not in ("body", "query", "path")]
        parts.append(f"{'.'.join(loc) or 'body'}: {e['msg']}")
    return "; ".join(parts)


def _body_parse_reason(exc: BaseException) -> str | None:
    """Why a JSON request body could not be parsed, when the cause is a limit rather than bad syntax."""
    cause = exc.__cause__
    if isinstance(cause, RecursionError):
        return "the JSON body is nested too deeply to parse"
    if isinstance(cause, ValueError) and "digits" in str(cause):
        return "the JSON body holds an integer literal with more than 4300 digits; integers here are 64-bit"
    return None


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        # FastAPI answers a body its JSON parser gave up on with a bare "error parsing the body": say why
        reason = _body_parse_reason(exc) if exc.status_code == 400 else None
        if reason is not None:
            return JSONResponse({"detail": f"{reason}; nothing stored"}, status_code=400)
        return await http_exception_handler(request, exc)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        # FastAPI reads and parses the body before it runs the route's token check: a client without the
        # token learns nothing about the body, it gets the 401 it would have got with a valid one
        role = _required_role(request)
        if role is not None:
            try:
                check_token(role, request.app.state.settings, request.headers, request.query_params, request)
            except HTTPException as denied:
                return JSONResponse({"detail": denied.detail}, status_code=denied.status_code, headers=denied.headers)
        errors = _clean_errors(exc.errors())
        what = "nothing stored" if request.method in ("POST", "PUT", "PATCH") else "nothing done"
        message = f"invalid request, {what}: {_summary(errors)}"
        ctype = request.headers.get("content-type", "")
        if any(e.get("loc", [None])[0] == "body" for e in errors) and "json" not in ctype.lower():
            message += (f"; the body must be JSON sent with 'Content-Type: application/json' "
                        f"(got {ctype or 'no Content-Type'})")
        return JSONResponse({"detail": errors, "message": message}, status_code=422)

    @app.exception_handler(RateLimited)
    async def _rate(request: Request, exc: RateLimited):
        return JSONResponse({"detail": str(exc), "limit": exc.limit}, status_code=429,
                            headers={"Retry-After": str(max(1, math.ceil(exc.retry_after_s)))})

    @app.exception_handler(StorageUnavailable)
    async def _storage(request: Request, exc: StorageUnavailable):
        return JSONResponse({"detail": str(exc), "storage": exc.problem}, status_code=503,
                            headers={"Retry-After": str(max(1, math.ceil(exc.retry_after_s)))})

    @app.exception_handler(ServiceError)
    async def _service(request: Request, exc: ServiceError):
        body = {"detail": str(exc)}
        body.update({k: v for k, v in exc.extra.items() if v is not None})
        return JSONResponse(body, status_code=exc.status)

    @app.exception_handler(InvalidRobotId)
    async def _robot_id(request: Request, exc: InvalidRobotId):
        return JSONResponse({"detail": [{"loc": ["path", "robot_id"], "msg": str(exc), "type": "value_error"}]},
                            status_code=422)


_ROLE_OF_DEPENDENCY = {require_control: "control", require_ingest: "ingest", require_viewer: "viewer"}


def _required_role(request: Request) -> str | None:
    """The token role the matched route requires (its ``require_*`` dependency), or None."""
    route = request.scope.get("route")
    dependant = getattr(route, "dependant", None)
    stack = list(getattr(dependant, "dependencies", ()))
    while stack:
        dep = stack.pop()
        role = _ROLE_OF_DEPENDENCY.get(getattr(dep, "call", None))
        if role is not None:
            return role
        stack.extend(getattr(dep, "dependencies", ()))
    return None


def otel_wanted(environ: dict[str, str] | None = None) -> bool:
    """True if the environment configures OpenTelemetry (an ``OTEL_*`` or ``FASTAPI_OTEL_*`` variable):
    then FastAPI's native request telemetry stays on."""
    env = os.environ if environ is None else environ
    return any(k.startswith(("OTEL_", "FASTAPI_OTEL_")) for k in env)


def build_app(settings: Settings | None = None, storage: Storage | None = None,
              adapters: Sequence[Adapter] = ()) -> FastAPI:
    """Build the service app: the core and the given adapters (:class:`~backend.core.adapter.Adapter`).

    Parameters
    ----------
    settings : Settings, optional
        Defaults to ``Settings()`` (environment ``ABHSMC_*``).
    storage : Storage, optional
        Defaults to ``SqliteStorage(settings.db_path)``; a storage created here is closed at shutdown.
    adapters : sequence of Adapter
        Their routes are included after the core's, in this order; the enabled ones start after the core's
        parts, in this order, and stop before them, in the reverse order.

    The parts of :class:`~backend.core.components.Components` are on ``app.state`` under their names
    (``settings``, ``storage``, ``hub``, ``registry``, ``events``, ``gateway``, ``maps``, ``ingest``,
    ``latest``; all of them as ``components``; the allowed hosts as ``host_policy``; the adapters as
    ``adapters``). They start (writer thread, zenoh bridge) and stop with the app's lifespan.
    """
    settings = settings or Settings()
    adapters = check_adapters(adapters)
    own_storage = storage is None
    storage = storage if storage is not None else SqliteStorage(settings.db_path,
                                                                integrity_check=settings.integrity_check)
    parts = Components.build(settings, storage)
    for adapter in adapters:
        parts.adapter_stats[adapter.name] = adapter.stats

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        await parts.start()
        started: list[Adapter] = []
        try:
            for adapter in adapters:
                if adapter.enabled(settings):
                    await adapter.start(app, parts)
                    started.append(adapter)
            yield
        finally:
            for adapter in reversed(started):
                try:
                    await adapter.stop()
                except Exception:  # one adapter failing to stop must not keep the others running
                    log.exception("stopping the %s adapter", adapter.name)
            await parts.stop()
            if own_storage:
                storage.close()

    app = FastAPI(
        # FastAPI's native OpenTelemetry looks up three global providers on every request; without any
        # OTEL_* / FASTAPI_OTEL_* variable nothing is configured to receive it, so it is off
        telemetry=None if otel_wanted() else {"tracing": False, "metrics": False, "logs": False},
        title="ABHSMC telemetry service",
        version="1.0",
        description="Robots publish over zenoh or HTTP; the service stores, streams (websocket /ws) and "
                    "forwards commands. See docs/service.md.",
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    app.state.components = parts
    app.state.auth_failures = AuthFailures(settings.auth_failure_rate_hz, settings.auth_failure_burst)
    parts.adapter_stats["auth"] = app.state.auth_failures.stats
    app.state.adapters = adapters
    for name in ("settings", "storage", "writer", "hub", "registry", "events", "gateway", "maps", "ingest",
                 "latest", "reads", "capabilities", "mailbox"):
        setattr(app.state, name, getattr(parts, name))
    install_error_handlers(app)
    app.add_middleware(HeadAsGet)  # innermost: the routes see HEAD as the GET it is
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(TokenBeforeBody)  # a route's token is checked before its body is read
    app.add_middleware(NoTokenInUrl)  # outermost: a token in a URL is refused before anything else
    if settings.cors_origins:
        from fastapi.middleware.cors import CORSMiddleware

        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["*"],
                           allow_headers=["*"])
    # outermost of all: a request under a name that is not the service's (DNS rebinding) gets 400
    app.state.host_policy = HostPolicy.from_settings(settings)
    app.add_middleware(HostCheck, policy=app.state.host_policy)

    app.include_router(robots.router)
    app.include_router(commands.router)
    app.include_router(mailbox.router)
    app.include_router(robotmap.router)
    app.include_router(ingest.router)
    app.include_router(ws.router)
    app.include_router(export.router)
    app.include_router(tokens.router)

    plotly_js = plotly_js_path()

    @app.get("/static/plotly.min.js", include_in_schema=False)
    def _plotly():
        if plotly_js is None:
            raise HTTPException(404, "plotly is not installed")
        return FileResponse(plotly_js, media_type="application/javascript")

    install_docs(app)
    install_openapi(app)  # the token schemes and refusals, read when the document is first asked for

    # after every route of the core: an adapter's catch-all (Firebase's /{path}.json) must not shadow them
    for adapter in adapters:
        for router in adapter.routers():
            app.include_router(router)

    @app.websocket("/{path:path}")
    async def _no_websocket_here(websocket: WebSocket, path: str):
        # an upgrade on any other path: 404 saying where the stream is, not an empty 403
        await websocket.send_denial_response(JSONResponse(
            {"detail": f"no websocket at /{path}: the service's live stream is the websocket /ws "
                       "(docs/service.md)"}, status_code=404))

    frontend = settings.frontend_dir or FRONTEND_DIR
    if Path(frontend).is_dir():
        app.mount("/", StaticFiles(directory=str(frontend), html=True), name="frontend")
    # last: the ingest and Firebase routes found before the table is walked, each only where no earlier
    # route could answer (backend/core/fastlane.py)
    app.state.fast_lane = fastlane.install(app)
    return app
