"""Token authentication as ``Annotated`` FastAPI dependencies.

* ``require_ingest`` — robots' writes (HTTP telemetry ingest, Firebase-compatible tree). Token from
  ``Authorization: Bearer <token>`` or the Firebase-style query parameter ``?auth=<token>``.
* ``require_control`` — commands (goal, gains, controller, cancel, obstacles). ``Authorization: Bearer``.
* ``require_viewer`` — reading (REST GET, websocket). Open unless ``ABHSMC_VIEWER_TOKEN`` is set; then
  ``Authorization: Bearer`` with the viewer or the control token (whoever may command may also read).
  A browser's websocket cannot set headers: it sends ``{"type": "auth", "token": "..."}`` as its first
  message (:func:`websocket_token_ok`).

Tokens never travel in URLs (they would end up in access logs, proxies and browser history): a request
with ``?token=`` or ``?access_token=`` is refused with 401 before any route runs
(:class:`NoTokenInUrl`; a websocket is closed with code 4401). The one exception is the Firebase-style
``?auth=`` of the ingest role, which the ESP32 Firebase client library can only send that way.

Failed authentication is rate limited per client address (:class:`AuthFailures`): a client that sent
``auth_failure_burst`` wrong tokens gets ``429`` with ``Retry-After`` for every further request carrying a
token, right or wrong, until its budget refills at ``auth_failure_rate_hz`` (its tokens are not even
compared meanwhile, so guessing is slowed to that rate). A request without any token is not a guess: it
gets its 401 and costs nothing.

``GET /api/auth/token`` (:func:`token_scopes`) says what a token is good for with a 200 answer, right or
wrong, so a page can check the token a user typed without a refused request.

A role whose token is unset in the settings is open (``abhsmc serve`` always sets ingest and control
tokens, generating them if the environment has none). Comparison is constant-time
(:func:`hmac.compare_digest`). A missing or wrong token answers 401 with a JSON body saying which token
is expected and how to send it, and ``WWW-Authenticate: Bearer``.

Usage::

    @router.post("/api/robots/{robot_id}/telemetry")
    async def ingest(robot_id: str, _: IngestAuth): ...
"""

from __future__ import annotations

import hmac
import math
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Request, WebSocket

from backend.core.ratelimit import TokenBucket


class AuthFailures:
    """Failed authentications per client address: a token bucket of ``burst`` failures refilled at
    ``rate_hz``; an address whose bucket is empty is refused (429) before its token is compared."""

    def __init__(self, rate_hz: float, burst: int) -> None:
        self.bucket = TokenBucket(rate_hz, burst)
        self.rate_hz = float(rate_hz)
        self.burst = int(burst)
        self.failures = 0
        self.refused = 0

    def retry_after_s(self, client: str) -> float:
        """0 while ``client`` may try a token, else the seconds until it may."""
        return self.bucket.wait(client)

    def failed(self, client: str) -> None:
        self.failures += 1
        self.bucket.take(client)

    def refusal(self, client: str, wait_s: float) -> HTTPException:
        self.refused += 1
        seconds = max(1, math.ceil(wait_s))
        return HTTPException(429, detail=f"too many failed authentications from {client}: try again in {seconds} s "
                             f"(at most {self.burst} wrong tokens at once, then {self.rate_hz:g} per second: "
                             "ABHSMC_AUTH_FAILURE_BURST, ABHSMC_AUTH_FAILURE_RATE_HZ)",
                             headers={"Retry-After": str(seconds)})

    def stats(self) -> dict[str, int]:
        return {"failures": self.failures, "refused": self.refused, "clients_limited": len(self.bucket)}


def client_address(conn: Any) -> str:
    """The client's address of a request or websocket (``"unknown"`` without one)."""
    client = getattr(conn, "client", None)
    return client.host if client is not None and client.host else "unknown"


def auth_failures(conn: Any) -> AuthFailures | None:
    """The app's :class:`AuthFailures` (None for an app built without one)."""
    app = getattr(conn, "app", None)
    return getattr(getattr(app, "state", None), "auth_failures", None)

_ROLES = {
    "ingest": ("ingest_token", "ABHSMC_INGEST_TOKEN", "'Authorization: Bearer <token>' or '?auth=<token>'"),
    "control": ("control_token", "ABHSMC_CONTROL_TOKEN", "'Authorization: Bearer <token>'"),
    "viewer": ("viewer_token", "ABHSMC_VIEWER_TOKEN",
               "'Authorization: Bearer <token>' (a websocket: first message {\"type\": \"auth\", \"token\": ...})"),
}


def _bearer(headers) -> str | None:
    value = headers.get("authorization")
    if not value:
        return None
    scheme, _, token = value.partition(" ")
    if scheme.lower() != "bearer":
        return None
    return token.strip() or None


def _matches(given: str | None, secret) -> bool:
    if secret is None:
        return True
    if given is None:
        return False
    return hmac.compare_digest(given.encode("utf-8", "surrogatepass"), secret.get_secret_value().encode())


def check_token(role: str, settings, headers, query_params, conn: Any = None) -> None:
    """Raise HTTPException(401) unless the request carries the token of ``role``.

    With ``conn`` (the request or websocket) a wrong token counts against its client address, and an
    address past its budget gets HTTPException(429) with ``Retry-After`` instead (:class:`AuthFailures`).
    """
    attr, env, how = _ROLES[role]
    secret = getattr(settings, attr)
    if secret is None:
        return
    candidates = [_bearer(headers)]
    if role == "ingest":
        candidates.append(query_params.get("auth"))
    candidates = [c for c in candidates if c]
    failures = auth_failures(conn) if conn is not None and candidates else None
    if failures is not None:
        wait = failures.retry_after_s(client_address(conn))
        if wait > 0:
            raise failures.refusal(client_address(conn), wait)
    ok = any(_matches(c, secret) for c in candidates)
    if not ok and role == "viewer" and settings.control_token is not None:
        ok = any(_matches(c, settings.control_token) for c in candidates)
    if ok:
        return
    if failures is not None:
        failures.failed(client_address(conn))
    what = "missing" if not candidates else "wrong"
    raise HTTPException(
        status_code=401,
        detail=f"{what} {role} token: send the value of {env} as {how}",
        headers={"WWW-Authenticate": "Bearer"},
    )


#: what each role's token is good for, as :func:`token_scopes` names it
SCOPE_OF_ROLE = {"viewer": "read", "control": "control", "ingest": "ingest"}


def token_scopes(settings, headers, conn: Any = None) -> dict[str, Any]:
    """What the ``Authorization: Bearer`` token of a request is good for, never refusing it.

    Returns ``{"presented", "valid", "roles", "scopes", "open", "robots"}``: ``roles`` the token roles
    whose (set) token it is (the control token is also good for reading), ``scopes`` what a request with it
    may do (``read``, ``control``, ``ingest``: its roles' and those of open roles, whose token is unset),
    ``open`` the scopes that need no token. Tokens are service-wide, so ``robots`` is ``"all"``. Each
    secret is compared in constant time (:func:`hmac.compare_digest`), all of them every time. A token that
    is none of them counts against the client's address like any wrong token, and an address past its
    budget gets HTTPException(429) with ``Retry-After`` before anything is compared (:class:`AuthFailures`).
    """
    given = _bearer(headers)
    failures = auth_failures(conn) if conn is not None and given else None
    if failures is not None:
        wait = failures.retry_after_s(client_address(conn))
        if wait > 0:
            raise failures.refusal(client_address(conn), wait)
    secrets = {role: getattr(settings, attr) for role, (attr, _, _) in _ROLES.items()}
    matched = {role: given is not None and secret is not None and _matches(given, secret)
               for role, secret in secrets.items()}  # every secret compared: no early exit
    roles = {role for role, hit in matched.items() if hit}
    if "control" in roles and secrets["viewer"] is not None:
        roles.add("viewer")  # whoever may command may also read
    open_roles = {role for role, secret in secrets.items() if secret is None}
    if given is not None and not roles and len(open_roles) < len(secrets) and failures is not None:
        failures.failed(client_address(conn))
    order = ["viewer", "control", "ingest"]
    return {
        "presented": given is not None,
        "valid": bool(roles),
        "roles": [r for r in order if r in roles],
        "scopes": [SCOPE_OF_ROLE[r] for r in order if r in roles | open_roles],
        "open": [SCOPE_OF_ROLE[r] for r in order if r in open_roles],
        "robots": "all",
    }


def require_ingest(request: Request) -> None:
    check_token("ingest", request.app.state.settings, request.headers, request.query_params, request)


def require_control(request: Request) -> None:
    check_token("control", request.app.state.settings, request.headers, request.query_params, request)


def require_viewer(request: Request) -> None:
    check_token("viewer", request.app.state.settings, request.headers, request.query_params, request)


#: query parameters that would carry a token in a URL (refused everywhere)
URL_TOKEN_PARAMS = ("token", "access_token")
URL_TOKEN_REFUSED = ("tokens in URLs are refused (they end up in logs and browser history): send it as "
                     "'Authorization: Bearer <token>', on a websocket as the first message "
                     "{\"type\": \"auth\", \"token\": \"...\"}")


def token_in_url(query_string: bytes) -> bool:
    """True if the raw query string has a ``token`` or ``access_token`` parameter (any value)."""
    from urllib.parse import parse_qsl

    if b"token" not in query_string.lower() and b"%" not in query_string:
        return False  # no key can read "token" or "access_token" (a %-escape could spell one)
    try:
        pairs = parse_qsl(query_string.decode("latin-1"), keep_blank_values=True)
    except ValueError:
        return False
    return any(k in URL_TOKEN_PARAMS for k, _ in pairs)


class NoTokenInUrl:
    """ASGI middleware: an HTTP request with a token in its query string gets 401 (nothing of it reaches
    a route); websockets are refused by the ``/ws`` route itself (close code 4401, with the reason)."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http" and token_in_url(scope.get("query_string", b"")):
            from fastapi.responses import JSONResponse

            resp = JSONResponse({"detail": URL_TOKEN_REFUSED}, status_code=401,
                                headers={"WWW-Authenticate": "Bearer"})
            return await resp(scope, receive, send)
        return await self.app(scope, receive, send)


def websocket_needs_token(websocket: WebSocket) -> bool:
    """True if reading needs a token and the upgrade request's headers did not carry a good one."""
    try:
        check_token("viewer", websocket.app.state.settings, websocket.headers, {})
    except HTTPException:
        return True
    return False


def websocket_token_ok(websocket: WebSocket, token) -> str | None:
    """None if ``token`` (from the first message) lets the websocket read, else the reason."""
    if not isinstance(token, str) or not token or len(token) > 4096:
        return "missing viewer token: send the value of ABHSMC_VIEWER_TOKEN (or the control token) as " \
               "the first message {\"type\": \"auth\", \"token\": ...}"
    try:
        check_token("viewer", websocket.app.state.settings, {"authorization": f"Bearer {token}"}, {}, websocket)
    except HTTPException as exc:
        if exc.status_code == 429:
            return str(exc.detail)
        return "wrong viewer token: send the value of ABHSMC_VIEWER_TOKEN (or the control token)"
    return None


IngestAuth = Annotated[None, Depends(require_ingest)]
ControlAuth = Annotated[None, Depends(require_control)]
ViewerAuth = Annotated[None, Depends(require_viewer)]
