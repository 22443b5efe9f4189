"""The one interface through which an adapter joins the service: :class:`Adapter`.

The core (:mod:`backend.core`) knows no adapter; the app that wires everything
(:func:`backend.app.create_app`) hands :func:`backend.core.factory.build_app` a list of adapters, and the
core

* includes every adapter's :meth:`~Adapter.routers` after its own routes and the API docs (so a catch-all
  route of an adapter cannot shadow a route of the core), in the order of the list;
* at start-up, after its own parts run (:meth:`backend.core.components.Components.start`), awaits
  :meth:`~Adapter.start` of each adapter whose :meth:`~Adapter.enabled` is true, in the order of the list;
* at shutdown awaits :meth:`~Adapter.stop` of the started ones in the reverse order, before its own parts
  stop;
* reports what :meth:`~Adapter.stats` returns under the adapter's :attr:`~Adapter.name` in ``GET
  /api/stats`` (nothing when it returns None).

An adapter reaches the core through the :class:`~backend.core.components.Components` given to ``start``
(ingest, registry, hub, gateway, storage, settings, ...) and may keep objects on ``app.state`` for its
routes. It never imports another adapter.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from fastapi import APIRouter, FastAPI

from backend.core.settings import Settings

if TYPE_CHECKING:  # pragma: no cover - types only
    from backend.core.components import Components


@runtime_checkable
class Adapter(Protocol):
    """A part of the service outside its core (a second API, a bridge to another ecosystem)."""

    #: short lower-case name, unique in the app's list; the key of its counters in ``/api/stats``
    name: str

    def enabled(self, settings: Settings) -> bool:
        """True if the settings ask for this adapter to run (its routes are included either way)."""
        ...

    def routers(self) -> Sequence[APIRouter]:
        """The adapter's routes, included after the core's."""
        ...

    async def start(self, app: FastAPI, core: Components) -> None:
        """Start (in the app's lifespan, after the core's parts). A failure the rest of the service can
        run without is kept and reported by :meth:`stats`, not raised."""
        ...

    async def stop(self) -> None:
        """Stop what :meth:`start` started (in the app's lifespan, before the core's parts stop)."""
        ...

    def stats(self) -> dict[str, Any] | None:
        """Counters for ``GET /api/stats`` under :attr:`name`, or None for none."""
        ...


def check_adapters(adapters: Sequence[Adapter]) -> list[Adapter]:
    """The adapters as a list, refused with a clear message when one lacks a member or two share a name.

    Raises
    ------
    TypeError
        An object that is not an :class:`Adapter`.
    ValueError
        Two adapters with the same name.
    """
    out = list(adapters)
    seen: set[str] = set()
    for a in out:
        if not isinstance(a, Adapter):
            missing = [m for m in ("name", "enabled", "routers", "start", "stop", "stats") if not hasattr(a, m)]
            raise TypeError(f"{a!r} is not a service adapter: it lacks {', '.join(missing)} "
                            "(see backend.core.adapter.Adapter)")
        if a.name in seen:
            raise ValueError(f"two adapters are named {a.name!r}; each adapter needs its own name")
        seen.add(a.name)
    return out
