"""The fast lane: the busiest write routes found first, with the answer the full route table would give.

FastAPI walks its route table in order for every request (and the routes of an included router twice:
once to find the router, once to find the route in it). The service's table has some thirty routes
before the ESP32 ingest route and more before the Firebase-compatible catch-all ``/{path}.json``; at a
few thousand requests per second that walk is a good part of a request's CPU. :func:`install` puts one
route at the head of the table that recognises the requests of the routes marked with :func:`mark`
(the plain Starlette routes that serve HTTP ingest and the Firebase tree) and hands them straight to
that route; every other request falls through to the table as before.

It never changes which route answers a request. At build time each marked route is compared with every
route before it in the table:

* a route that cannot match the marked route's methods and scope type (a websocket route, a ``GET``
  route in front of a ``POST`` one) is no obstacle;
* a route whose path template is disjoint from the marked route's (same number of ``/`` segments, and
  at one position two different literal segments, e.g. ``.../{robot_id}/goal`` and
  ``.../{robot_id}/telemetry``) is no obstacle;
* any other route (a catch-all, a mount) is an obstacle: the lane then only takes requests whose first
  path segment is none of the obstacles' first segments (``/robots/r1/state.json`` for the Firebase
  tree, never ``/openapi.json`` or ``/api/...``); an obstacle that begins with a parameter or is mounted
  at ``/`` takes the marked route out of the lane altogether.

The middleware (Host check, token-in-URL refusal, token before body, body limit) and the exception
handlers are outside the router and see every request as before.
"""

from __future__ import annotations

from typing import Any

from starlette.routing import BaseRoute, Match, Mount, Route, WebSocketRoute
from starlette.types import Receive, Scope, Send

_MARK = "_abhsmc_fast_lane"


def mark(route: BaseRoute) -> BaseRoute:
    """Mark a plain Starlette :class:`~starlette.routing.Route` for the fast lane (returns it)."""
    if not isinstance(route, Route) or type(route) is not Route:
        raise TypeError(f"only a plain starlette Route can go in the fast lane, got {type(route).__name__}")
    setattr(route, _MARK, True)
    return route


def _segments(path: str) -> list[str]:
    return path.strip("/").split("/") if path.strip("/") else []


def _is_literal(segment: str) -> bool:
    return "{" not in segment


def _unbounded(segments: list[str]) -> bool:
    """True if a template can match paths with more segments than it has (a ``:path`` parameter)."""
    return any(":path}" in s for s in segments)


def disjoint(a: str, b: str) -> bool:
    """True if no path can match both path templates ``a`` and ``b`` (a sound, not complete, test)."""
    sa, sb = _segments(a), _segments(b)
    if not (_unbounded(sa) or _unbounded(sb)) and len(sa) != len(sb):
        return True
    for x, y in zip(sa, sb, strict=False):  # literal prefix positions are exact whatever follows
        if _is_literal(x) and _is_literal(y):
            if x != y:
                return True
        elif ":path}" in x or ":path}" in y:
            break  # positions after a :path parameter do not line up
    return False


def leaf_routes(routes: list[Any]) -> list[Any]:
    """The routes of a FastAPI/Starlette table in matching order, included routers flattened."""
    out: list[Any] = []
    for r in routes:
        inner = getattr(r, "original_router", None)
        if inner is not None:
            prefix = getattr(getattr(r, "include_context", None), "prefix", "") or ""
            if prefix:  # a prefixed router: its templates are not the paths; treat it as one obstacle
                out.append(Mount(prefix, routes=[]))
            else:
                out.append(("included", r, leaf_routes(list(inner.routes))))
        else:
            out.append(r)
    flat: list[Any] = []
    for r in out:
        if isinstance(r, tuple):
            flat.extend(r[2])
        else:
            flat.append(r)
    return flat


def _can_take(earlier: Any, methods: set[str]) -> bool:
    """False if ``earlier`` can never FULL-match an http request with one of ``methods``."""
    if isinstance(earlier, WebSocketRoute) or type(earlier).__name__ == "APIWebSocketRoute":
        return False
    route_methods = getattr(earlier, "methods", None)
    if isinstance(earlier, Mount) or route_methods is None:
        return True
    return bool(set(route_methods) & methods)


class Lane:
    """One marked route and the first path segments it must leave to the table (``blocked``)."""

    def __init__(self, route: Route, blocked: frozenset[str]):
        self.route = route
        self.blocked = blocked
        self.methods = frozenset(route.methods or ())


class FastLane(BaseRoute):
    """The head of the route table: FULL for a request a :class:`Lane` takes, NONE for every other."""

    def __init__(self, lanes: list[Lane]):
        self.lanes = lanes
        self.taken = 0

    def matches(self, scope: Scope) -> tuple[Match, Scope]:
        if scope["type"] != "http" or scope.get("root_path"):
            return Match.NONE, {}  # (under a root path the table, which strips it, decides)
        method = scope["method"]
        path = scope["path"]
        for lane in self.lanes:
            if method not in lane.methods:
                continue
            if lane.blocked:
                end = path.find("/", 1)
                if (path[1:end] if end > 0 else path[1:]) in lane.blocked:
                    continue
            match, child = lane.route.matches(scope)
            if match is Match.FULL:
                child["_abhsmc_lane"] = lane.route
                return match, child
        return Match.NONE, {}

    async def handle(self, scope: Scope, receive: Receive, send: Send) -> None:
        self.taken += 1
        await scope.pop("_abhsmc_lane").handle(scope, receive, send)

    def url_path_for(self, name: str, /, **path_params: Any):  # noqa: ANN201
        from starlette.routing import NoMatchFound

        raise NoMatchFound(name, path_params)


def plan(routes: list[Any]) -> list[Lane]:
    """The lanes for the marked routes of a table (see the module documentation for the rules)."""
    leaves = leaf_routes(routes)
    lanes: list[Lane] = []
    for i, route in enumerate(leaves):
        if not getattr(route, _MARK, False):
            continue
        methods = set(route.methods or ())
        blocked: set[str] = set()
        usable = True
        for earlier in leaves[:i]:
            if not _can_take(earlier, methods):
                continue
            template = getattr(earlier, "path", None)
            if template is None:
                usable = False
                break
            if not isinstance(earlier, Mount) and disjoint(template, route.path):
                continue
            first = _segments(template)[:1]
            if not first or not _is_literal(first[0]):
                usable = False  # a mount at "/" or a template starting with a parameter: could be anything
                break
            blocked.add(first[0])
        if usable:
            lanes.append(Lane(route, frozenset(blocked)))
    return lanes


def install(app: Any) -> FastLane | None:
    """Put a :class:`FastLane` for the app's marked routes at the head of its route table (None if no
    marked route can go in it). Call it once every route is in the table."""
    lanes = plan(list(app.router.routes))
    if not lanes:
        return None
    lane = FastLane(lanes)
    app.router.routes.insert(0, lane)
    return lane
