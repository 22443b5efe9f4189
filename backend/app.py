"""The service as it ships: the core (:mod:`backend.core`) with the default adapters.

:func:`create_app` is :func:`backend.core.factory.build_app` with :func:`backend.adapters.default_adapters`
(Firebase-compatible REST API, ROS 2 robots over rmw_zenoh, Foxglove WebSocket server) unless it is given
another list. This module and :mod:`backend.adapters` are the only places that name the adapters.
"""

from __future__ import annotations

from collections.abc import Sequence

from fastapi import FastAPI

from backend.adapters import default_adapters
from backend.core.adapter import Adapter
from backend.core.factory import build_app
from backend.core.settings import Settings
from backend.core.storage import Storage


def create_app(settings: Settings | None = None, storage: Storage | None = None,
               adapters: Sequence[Adapter] | None = None) -> FastAPI:
    """Build the service app.

    Parameters
    ----------
    settings : Settings, optional
        Defaults to ``Settings()`` (environment ``ABHSMC_*``).
    storage : Storage, optional
        Defaults to ``SqliteStorage(settings.db_path)``; a storage created here is closed at shutdown.
    adapters : sequence of Adapter, optional
        Defaults to fresh instances of :func:`~backend.adapters.default_adapters`; ``[]`` gives the core
        alone.

    Besides the core's parts (see :func:`~backend.core.factory.build_app`), the default adapters keep the
    Firebase service on ``app.state.firebase`` and the Foxglove server on ``app.state.foxglove`` once the
    app has started.
    """
    return build_app(settings, storage, default_adapters() if adapters is None else adapters)
