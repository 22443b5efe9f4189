"""The token of a route checked before its request body is read.

FastAPI reads and parses a route's body before it solves the route's dependencies, the token check
among them: a client without a token could make the service receive, hold and parse up to
``ABHSMC_MAX_BODY_BYTES`` per request (or keep a connection waiting for a body it sends one byte at a
time). :class:`TokenBeforeBody` finds the route a request with a body will reach and, if that route
needs a token (its ``require_*`` dependency from :mod:`backend.core.auth`), checks the token from the
headers first: a missing or wrong one is answered 401, exactly as the route would, and nothing of the
body is read. Routes that check their token themselves before reading (HTTP ingest, the
Firebase-compatible tree) are not touched.
"""

from __future__ import annotations

from fastapi import HTTPException
from fastapi.responses import JSONResponse
from starlette.routing import Match
from starlette.types import ASGIApp, Receive, Scope, Send

from backend.core.auth import check_token, require_control, require_ingest, require_viewer

_ROLE_OF_DEPENDENCY = {require_control: "control", require_ingest: "ingest", require_viewer: "viewer"}
#: methods whose requests carry a body
_BODY_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})


def route_role(route) -> str | None:
    """The token role a route requires (its ``require_*`` dependency, at any depth), or None."""
    stack = list(getattr(getattr(route, "dependant", None), "dependencies", ()))
    while stack:
        dep = stack.pop()
        role = _ROLE_OF_DEPENDENCY.get(getattr(dep, "call", None))
        if role is not None:
            return role
        stack.extend(getattr(dep, "dependencies", ()))
    return None


class TokenBeforeBody:
    """ASGI middleware: a request with a body to a route that needs a token gets 401 before its body
    is read when the headers carry no good token."""

    def __init__(self, app: ASGIApp):
        self.app = app
        self._roles: dict[int, str | None] = {}

    def _role(self, scope: Scope) -> str | None:
        app = scope.get("app")
        for route in getattr(getattr(app, "router", None), "routes", ()):
            match, _ = route.matches(scope)
            if match is Match.FULL:
                key = id(route)
                if key not in self._roles:
                    self._roles[key] = route_role(route)
                return self._roles[key]
            if match is Match.PARTIAL:  # the path is right, the method not: the route answers 405
                return None
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope.get("method") in _BODY_METHODS:
            role = self._role(scope)
            if role is not None:
                from starlette.datastructures import Headers, QueryParams

                try:
                    check_token(role, scope["app"].state.settings, Headers(scope=scope),
                                QueryParams(scope.get("query_string", b"")))
                except HTTPException as denied:
                    resp = JSONResponse({"detail": denied.detail}, status_code=denied.status_code,
                                        headers=denied.headers)
                    return await resp(scope, receive, send)
        return await self.app(scope, receive, send)
