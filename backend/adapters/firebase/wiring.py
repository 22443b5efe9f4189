"""Glue between the Firebase service and the application (storage, ingest, settings, tokens).

:func:`make_firebase_service` builds the app's :class:`~backend.adapters.firebase.service.FirebaseService`
from :class:`~backend.core.settings.Settings`, over the application's storage
(:class:`StorageCommitBackend`); the app's lifespan calls it and keeps the result on
``app.state.firebase``.
"""

from __future__ import annotations

import hmac
import logging
import time
from typing import Any

from fastapi import HTTPException, Request

from backend.adapters.firebase import store as S
from backend.adapters.firebase import tree as T
from backend.adapters.firebase.service import FirebaseService
from backend.core.auth import auth_failures, check_token, client_address
from backend.core.ingest import Ingest
from backend.core.settings import Settings
from backend.core.storage import Storage, WriteBatch

log = logging.getLogger("abhsmc.firebase")


class StorageCommitBackend:
    """Adapter over the service's :class:`backend.core.storage.SqliteStorage` (same database file).

    The tree rows, the telemetry rows and the ``robots`` upsert of one write go into one
    ``storage.transaction()`` — committed together or not at all.
    """

    def __init__(self, storage: Storage) -> None:
        self.storage = storage

    def load_tree(self) -> T.Node | None:
        """The stored tree; string leaves holding a lone surrogate are repaired in the file first
        (:func:`backend.adapters.firebase.store.scrub_rows`)."""
        rows, fixed = S.scrub_rows(self.storage.tree_leaves())
        if fixed:
            with self.storage.transaction() as tx:
                for path, value in fixed:
                    tx.replace_subtree(path, [(path, value)])
            log.warning("firebase tree: %d string(s) held a lone UTF-16 surrogate and could not be served; each "
                        "one is replaced by U+FFFD: %s", len(fixed), ", ".join(p or "/" for p, _ in fixed[:10]))
        return S.tree_from_rows(rows)

    def commit(self, updates: list[T.Update], samples: list[tuple[str, Any]]) -> None:
        now = time.time()
        with self.storage.transaction() as tx:
            S.write_updates(tx, updates)
            if samples:
                batch = WriteBatch()
                for rid, sample in samples:
                    batch.telemetry.append(("firebase", now, {**sample.model_dump(exclude_none=True), "robot_id": rid}))
                    batch.touch(rid, "real", "firebase", now)
                tx.write_batch(batch)


def make_firebase_service(settings: Settings, storage: Storage, ingest: Ingest) -> FirebaseService:
    """The app's Firebase service: tree and telemetry in ``storage``, telemetry published through ``ingest``
    (robot registry and live clients) and rate limited by the robot's ingest limit."""

    def publish(samples: list[tuple[str, Any]]) -> None:
        ingest.committed_elsewhere(samples, "firebase", "real")

    def admit(samples: list[tuple[str, Any]]) -> None:
        counts: dict[str, int] = {}
        for rid, _ in samples:
            counts[rid] = counts.get(rid, 0) + 1
        for rid, n in counts.items():
            ingest.admit(rid, n)

    return FirebaseService(StorageCommitBackend(storage), publish=publish, admit=admit,
                           keepalive_s=settings.firebase_keepalive_s, max_pushes=settings.firebase_max_pushes,
                           max_values=settings.firebase_max_values,
                           stream_queue_bytes=settings.stream_queue_bytes, max_streams=settings.max_streams)


def _matches(token: str | None, secret: Any) -> bool:
    if secret is None:
        return True
    expected = secret.get_secret_value() if hasattr(secret, "get_secret_value") else str(secret)
    return token is not None and hmac.compare_digest(token.encode("utf-8", "surrogatepass"), expected.encode())


def auth_retry_after_s(request: Request) -> float:
    """0, or the seconds the client must wait after too many wrong tokens (:class:`backend.core.auth.AuthFailures`);
    asked only of a request that carries a token."""
    failures = auth_failures(request)
    has_token = request.query_params.get("auth") or request.headers.get("authorization")
    if failures is None or not has_token:
        return 0.0
    wait = failures.retry_after_s(client_address(request))
    if wait > 0:
        failures.refused += 1
    return wait


def authorized(request: Request, write: bool) -> bool:
    """Writes need the ingest token (``?auth=`` or Bearer, :func:`backend.core.auth.check_token`); reads are
    open unless a viewer token is set, then the viewer, control or ingest token is accepted. A wrong token
    counts against the client's address (:class:`backend.core.auth.AuthFailures`)."""
    ok = _authorized(request, write)
    failures = auth_failures(request)
    if not ok and failures is not None and (request.query_params.get("auth") or request.headers.get("authorization")):
        failures.failed(client_address(request))
    return ok


def _authorized(request: Request, write: bool) -> bool:
    settings = request.app.state.settings
    roles = ("ingest",) if write else ("viewer",)
    if not write:
        if getattr(settings, "viewer_token", None) is None:
            return True
        if getattr(settings, "ingest_token", None) is not None:
            roles = ("viewer", "ingest")
        if _matches(request.query_params.get("auth"), settings.viewer_token):
            return True
    for role in roles:
        try:
            check_token(role, settings, request.headers, request.query_params)
            return True
        except HTTPException:
            continue
    return False
