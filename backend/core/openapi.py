"""The OpenAPI document completed with what FastAPI cannot see: the tokens and the refusals.

The token checks are plain dependencies (:mod:`backend.core.auth`), not FastAPI ``Security`` schemes, so
FastAPI would publish no security scheme (``/docs`` without an Authorize button) and label every 401
"Undocumented". :func:`install_openapi` makes ``app.openapi()`` add:

* ``components.securitySchemes``: ``ingestToken``, ``controlToken``, ``viewerToken`` (HTTP bearer) and
  ``ingestAuthQuery`` (the Firebase-style ``?auth=`` of the ingest role);
* per operation, the ``security`` requirement of the token its route asks for (its ``require_*``
  dependency, or ``openapi_extra={"x-token-role": ...}`` for a route that checks its token inline) and
  the answers that requirement brings: 401 (missing or wrong token, ``WWW-Authenticate: Bearer``) and 429
  (too many failed authentications, ``Retry-After``);
* the service's own 422 body (:class:`backend.core.schemas.ValidationErrorBody`: ``detail`` and
  ``message``) in place of FastAPI's default, on every operation with parameters or a body.

Reading routes are open unless ``ABHSMC_VIEWER_TOKEN`` is set: their requirement lists the viewer token,
the control token and no token (``{}``), as OpenAPI writes "optional".
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.routing import APIRoute, iter_route_contexts
from pydantic import BaseModel

from backend.core.early_auth import route_role
from backend.core.schemas import ErrorBody, RateLimitedBody, ValidationErrorBody

#: the extension a route that checks its token itself names its role with (removed from the document)
ROLE_EXTENSION = "x-token-role"

SECURITY_SCHEMES: dict[str, dict[str, Any]] = {
    "ingestToken": {
        "type": "http", "scheme": "bearer",
        "description": "Robots' writes (HTTP telemetry ingest, Firebase-compatible tree): the value of "
                       "ABHSMC_INGEST_TOKEN, sent as 'Authorization: Bearer <token>'. `abhsmc serve` and "
                       "`abhsmc demo` print it.",
    },
    "ingestAuthQuery": {
        "type": "apiKey", "in": "query", "name": "auth",
        "description": "The ingest token as the Firebase-style query parameter ?auth=<token> (what the ESP32 "
                       "Firebase client sends); the only token accepted in a URL.",
    },
    "controlToken": {
        "type": "http", "scheme": "bearer",
        "description": "Commands (goal, cancel, gains, controller, obstacles): the value of "
                       "ABHSMC_CONTROL_TOKEN, sent as 'Authorization: Bearer <token>'. It may also read.",
    },
    "viewerToken": {
        "type": "http", "scheme": "bearer",
        "description": "Reading (REST GET), only when ABHSMC_VIEWER_TOKEN is set (reading is open otherwise): "
                       "'Authorization: Bearer <token>' with the viewer or the control token.",
    },
}

#: the security requirement of each token role (alternatives: any one of them is enough)
ROLE_SECURITY: dict[str, list[dict[str, list[str]]]] = {
    "ingest": [{"ingestToken": []}, {"ingestAuthQuery": []}],
    "control": [{"controlToken": []}],
    "viewer": [{"viewerToken": []}, {"controlToken": []}, {}],
}

_ROLE_NAMES = {"ingest": "ingest token (ABHSMC_INGEST_TOKEN)", "control": "control token (ABHSMC_CONTROL_TOKEN)",
               "viewer": "viewer token (ABHSMC_VIEWER_TOKEN, when set) or the control token"}


def _ref(model: type[BaseModel]) -> dict[str, str]:
    return {"$ref": f"#/components/schemas/{model.__name__}"}


def _add_models(schema: dict[str, Any], *models: type[BaseModel]) -> None:
    comps = schema.setdefault("components", {}).setdefault("schemas", {})
    for model in models:
        js = model.model_json_schema(ref_template="#/components/schemas/{model}")
        for name, sub in js.pop("$defs", {}).items():
            comps.setdefault(name, sub)
        comps[model.__name__] = js


def _json(model: type[BaseModel]) -> dict[str, Any]:
    return {"application/json": {"schema": _ref(model)}}


def role_of(route: APIRoute) -> str | None:
    """The token role of a route: its ``require_*`` dependency's, or the one it declares."""
    return route_role(route) or (route.openapi_extra or {}).get(ROLE_EXTENSION)


def api_routes(routes) -> list[APIRoute]:
    """The documented :class:`APIRoute` s among ``routes``, those of included routers too."""
    out = []
    for ctx in iter_route_contexts(list(routes)):
        route = ctx.original_route
        if isinstance(route, APIRoute) and route.include_in_schema:
            out.append(route)
    return out


def document(schema: dict[str, Any], routes) -> dict[str, Any]:
    """Add the security schemes, requirements and refusals to an OpenAPI ``schema`` (in place)."""
    _add_models(schema, ErrorBody, RateLimitedBody, ValidationErrorBody)
    schema["components"]["securitySchemes"] = SECURITY_SCHEMES
    paths = schema.get("paths", {})
    for route in api_routes(routes):
        ops = paths.get(route.path_format, {})
        role = role_of(route)
        for method in route.methods:
            op = ops.get(method.lower())
            if op is None:
                continue
            op.pop(ROLE_EXTENSION, None)
            responses = op.setdefault("responses", {})
            model = (route.responses or {}).get(200, {}).get("model")
            if model is not None:  # the documented answer, not the route's dict[str, Any] annotation
                _add_models(schema, model)
                responses.setdefault("200", {}).setdefault("content", {})["application/json"] = {"schema": _ref(model)}
            if op.get("parameters") or op.get("requestBody"):
                r422 = responses.setdefault("422", {})
                r422["description"] = ("invalid input, each error naming the field; nothing stored or done"
                                       if r422.get("description") in (None, "Validation Error") else r422["description"])
                r422.setdefault("content", {}).setdefault("application/json", {})["schema"] = _ref(ValidationErrorBody)
            if role is None:
                continue
            op["security"] = ROLE_SECURITY[role]
            r401 = responses.setdefault("401", {})
            r401["description"] = f"missing or wrong {_ROLE_NAMES[role]}; the body says which token and how to send it"
            r401["content"] = _json(ErrorBody)
            r401["headers"] = {"WWW-Authenticate": {"description": "Bearer", "schema": {"type": "string"}}}
            r429 = responses.setdefault("429", {})
            auth = "too many failed authentications from this address (ABHSMC_AUTH_FAILURE_BURST)"
            before = r429.get("description")
            r429["description"] = auth if not before or auth in before else f"{before}; or {auth}"
            r429.setdefault("content", _json(RateLimitedBody))
            r429["headers"] = {"Retry-After": {"description": "seconds until a retry may succeed",
                                               "schema": {"type": "integer"}}}
    return schema


def install_openapi(app: FastAPI) -> None:
    """Make ``app.openapi()`` (``/openapi.json``, ``/docs``, ``/redoc``) return :func:`document`'s result."""
    original = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = document(original(), app.routes)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
