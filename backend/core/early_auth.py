"""The token of a route checked before its request body is read.

FastAPI reads and parses a route's body before it solves the route's dependencies, the token check
among them: a client without a token could make the service receive, hold and parse up to
``ABHSMC_MAX_BODY_BYTES`` per request (or keep a connection waiting for a body it sends one byte at a
time). :class:`TokenBeforeBody` checks, when the route asks for the first part of the body, the token
the route needs (its ``require_*`` dependency from :mod:`backend.core.auth`) from the headers: a
missing or wrong one is answered 401, exactly as the route would, and nothing of the body is read. Routes that check their token themselves before reading (HTTP ingest, the
Firebase-compatible tree) are not touched.
"""

from __future__ import annotations

from starlette.datastructures import Headers, QueryParams
from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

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
    """ASGI middleware: the first time a route reads its request's body, the token its ``require_*``
    dependency asks for is checked from the headers; a missing or wrong one raises
    ``HTTPException(401)`` (answered as the route would answer it) and the body is never read.

    The route is known by then (the router has put it in the scope before calling the endpoint), so no
    second route table is kept here."""

    def __init__(self, app: ASGIApp):
        self.app = app
        self._roles: dict[int, str | None] = {}

    def _role(self, scope: Scope) -> str | None:
        route = scope.get("route")
        if route is None:
            return None
        key = id(route)
        if key not in self._roles:
            self._roles[key] = route_role(route)
        return self._roles[key]

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("method") not in _BODY_METHODS:
            return await self.app(scope, receive, send)
        checked = False

        async def receive_after_token() -> Message:
            nonlocal checked
            if not checked:
                checked = True
                role = self._role(scope)
                if role is not None:
                    # HTTPException(401); a wrong token counts against the client's address (429 past it)
                    check_token(role, scope["app"].state.settings, Headers(scope=scope),
                                QueryParams(scope.get("query_string", b"")), Request(scope))
            return await receive()

        return await self.app(scope, receive_after_token, send)
