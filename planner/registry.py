"""Planners chosen by id (Nav2's planner and controller plugin names, without pluginlib).

:data:`GLOBAL_PLANNERS` maps an id to a :class:`planner.interfaces.GlobalPlanner` class built on a
costmap, :data:`LOCAL_PLANNERS` an id to a :class:`planner.interfaces.LocalPlanner` class. This package
registers its own (``astar``, ``teb``); a package that builds on it registers its planners the same way
(``LOCAL_PLANNERS.register("path", PathFollowerPlanner)`` in :mod:`nav.follower`), and every caller
constructs them by id through :func:`make_global_planner` / :func:`make_local_planner`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any

from common.hints import unknown
from planner.astar import AStarPlanner
from planner.interfaces import GlobalPlanner, LocalPlanner
from planner.teb.planner import TebLocalPlanner


class PlannerRegistry(Mapping[str, Callable[..., Any]]):
    """A read-only mapping ``id -> planner class`` that only :meth:`register` adds to.

    Parameters
    ----------
    kind : str
        What the registry holds (``"global planner"``, ``"local planner"``), for its messages.
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._entries: dict[str, Callable[..., Any]] = {}

    def register(self, planner_id: str, factory: Callable[..., Any]) -> Callable[..., Any]:
        """Add ``factory`` (a planner class, or any callable returning a planner) as ``planner_id``.

        Registering the same factory again under its id is allowed (a module imported twice); another
        factory under a taken id is refused. Returns ``factory``, so it can decorate a class.

        Raises
        ------
        ValueError
            ``planner_id`` is not a non-empty string, ``factory`` is not callable, or the id is taken.
        """
        if not isinstance(planner_id, str) or not planner_id:
            raise ValueError(f"a {self.kind} id must be a non-empty string, got {planner_id!r}")
        if not callable(factory):
            raise ValueError(f"the {self.kind} registered as {planner_id!r} must be a class or callable, "
                             f"got {type(factory).__name__}")
        taken = self._entries.get(planner_id)
        if taken is not None and taken is not factory:
            raise ValueError(f"{self.kind} id {planner_id!r} is taken by {taken.__module__}.{taken.__qualname__}; "
                             "register under another id")
        self._entries[planner_id] = factory
        return factory

    def lookup(self, planner_id: str) -> Callable[..., Any]:
        """The factory registered as ``planner_id``; ValueError with a "did you mean" hint if none."""
        try:
            return self._entries[planner_id]
        except (KeyError, TypeError):
            raise ValueError(unknown(f"{self.kind} id", planner_id, sorted(self._entries))) from None

    def __getitem__(self, planner_id: str) -> Callable[..., Any]:
        return self._entries[planner_id]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"PlannerRegistry({self.kind!r}, {sorted(self._entries)})"


GLOBAL_PLANNERS = PlannerRegistry("global planner")
GLOBAL_PLANNERS.register("astar", AStarPlanner)

LOCAL_PLANNERS = PlannerRegistry("local planner")
LOCAL_PLANNERS.register("teb", TebLocalPlanner)


def make_global_planner(planner_id: str, costmap, **params) -> GlobalPlanner:
    """Construct the global planner registered as ``planner_id`` on ``costmap``.

    Raises
    ------
    ValueError
        Unknown id (with a "did you mean" hint) or a bad parameter.
    """
    cls = GLOBAL_PLANNERS.lookup(planner_id)
    try:
        return cls(costmap, **params)
    except TypeError as exc:
        raise ValueError(f"bad parameter for global planner {planner_id!r}: {exc}") from None


def make_local_planner(planner_id: str, **params) -> LocalPlanner:
    """Construct the local planner registered as ``planner_id`` (e.g. ``"teb"``, ``config=TebConfig(...)``).

    Raises
    ------
    ValueError
        Unknown id (with a "did you mean" hint) or a bad parameter.
    """
    cls = LOCAL_PLANNERS.lookup(planner_id)
    try:
        return cls(**params)
    except TypeError as exc:
        raise ValueError(f"bad parameter for local planner {planner_id!r}: {exc}") from None


__all__ = ["GLOBAL_PLANNERS", "LOCAL_PLANNERS", "PlannerRegistry", "make_global_planner", "make_local_planner"]
