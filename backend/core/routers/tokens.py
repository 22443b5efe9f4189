"""``GET /api/auth/token``: what the token of a request is good for, answered 200 whether it is right or not.

A page checking the token a user typed (or passed in a link) would otherwise have to call a route the
token may be refused on and read the refusal. The answer never holds the token; the comparison and the
counting of wrong tokens are those of every token check (:func:`backend.core.auth.token_scopes`).
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from backend.core.auth import token_scopes
from backend.core.schemas import RateLimitedBody, TokenInfo, ok

router = APIRouter(prefix="/api/auth", tags=["auth"])

#: any token, or none: the route tells them apart instead of refusing one
ANY_TOKEN = [{"controlToken": []}, {"viewerToken": []}, {"ingestToken": []}, {}]


@router.get(
    "/token",
    summary="What the sent token is good for",
    responses={**ok(TokenInfo, "what the token is good for (valid false: it is none of the service's tokens)"),
               429: {"model": RateLimitedBody, "description": "too many failed authentications from this address "
                     "(ABHSMC_AUTH_FAILURE_BURST); Retry-After says when to try again"}},
    openapi_extra={"security": ANY_TOKEN},
)
def token_info(request: Request) -> dict[str, Any]:
    """Send a token as ``Authorization: Bearer <token>``; the answer says whether it is one of the service's
    tokens and what it may do (``read``, ``control``, ``ingest``). A wrong token is answered 200 with
    ``valid: false`` but counts as a failed authentication, like any wrong token."""
    return token_scopes(request.app.state.settings, request.headers, request)
