"""The routers' ``Annotated`` dependencies: one per part of the service, the robot-id path parameter and
the time range of a read (:class:`TimeRange`).

Each part lives on ``app.state`` (put there by :func:`backend.core.factory.build_app`); the getters take a
:class:`~starlette.requests.HTTPConnection`, so they serve HTTP routes and the websocket alike.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Query
from starlette.requests import HTTPConnection

from backend.core.budget import ReadBudget
from backend.core.capabilities import Capabilities
from backend.core.components import Components
from backend.core.events import EventLog
from backend.core.gateway import CommandGateway
from backend.core.hub import Hub
from backend.core.ingest import Ingest
from backend.core.latest import LatestState
from backend.core.mailbox import Mailbox
from backend.core.maps import MapCache
from backend.core.registry import RobotRegistry
from backend.core.settings import Settings
from backend.core.storage import Storage
from protocol.keys import ROBOT_ID_PATTERN


def _part(name: str):
    """A dependency returning the service part kept on ``app.state`` under ``name``."""

    def get(conn: HTTPConnection):
        return getattr(conn.app.state, name)

    get.__name__ = f"get_{name}"
    return get


get_settings = _part("settings")
get_storage = _part("storage")
get_components = _part("components")
get_hub = _part("hub")
get_registry = _part("registry")
get_ingest = _part("ingest")
get_maps = _part("maps")
get_gateway = _part("gateway")
get_latest = _part("latest")
get_reads = _part("reads")
get_mailbox = _part("mailbox")
get_events = _part("events")
get_capabilities = _part("capabilities")

SettingsDep = Annotated[Settings, Depends(get_settings)]
StorageDep = Annotated[Storage, Depends(get_storage)]
ComponentsDep = Annotated[Components, Depends(get_components)]
HubDep = Annotated[Hub, Depends(get_hub)]
RegistryDep = Annotated[RobotRegistry, Depends(get_registry)]
IngestDep = Annotated[Ingest, Depends(get_ingest)]
MapsDep = Annotated[MapCache, Depends(get_maps)]
GatewayDep = Annotated[CommandGateway, Depends(get_gateway)]
LatestDep = Annotated[LatestState, Depends(get_latest)]
ReadsDep = Annotated[ReadBudget, Depends(get_reads)]
MailboxDep = Annotated[Mailbox, Depends(get_mailbox)]
EventsDep = Annotated[EventLog, Depends(get_events)]
CapabilitiesDep = Annotated[Capabilities, Depends(get_capabilities)]

RobotId = Annotated[
    str,
    Path(pattern=ROBOT_ID_PATTERN, max_length=64, description="robot id: letters, digits, '_' or '-'",
         examples=["robot1"]),
]


#: a time [unix s] given as a query parameter
Seconds = Annotated[float | None, Query(ge=0.0, le=1e11, allow_inf_nan=False)]
#: a duration [s] ending at ``end_s`` (or now) given as a query parameter
LastSeconds = Annotated[float | None, Query(gt=0.0, le=1e9, allow_inf_nan=False,
                                            description="the last N seconds (instead of start_s)")]


@dataclass(frozen=True)
class TimeRange:
    """The ``t_wall_s`` range [unix s] a read asks for: ``start_s``, ``end_s`` and ``last_s`` as given.

    Checked by :meth:`bounds`, which a route calls after it has checked the robot (an unknown robot is a
    404 before a bad range is a 422).
    """

    start_s: float | None = None
    end_s: float | None = None
    last_s: float | None = None

    @property
    def given(self) -> bool:
        """True if any bound was given."""
        return not (self.start_s is None and self.end_s is None and self.last_s is None)

    def bounds(self, default_last_s: float | None = None) -> tuple[float | None, float | None]:
        """``(start_s, end_s)``, either None for an open side; ``last_s`` becomes ``[end - last_s, end]``
        (end = ``end_s`` or now), and so does ``default_last_s`` when nothing was given.

        Raises
        ------
        HTTPException
            422 when ``start_s`` and ``last_s`` are both given or ``end_s`` is before ``start_s``.
        """
        last_s = self.last_s if self.given else default_last_s
        if last_s is not None:
            if self.start_s is not None:
                raise HTTPException(422, [{"loc": ["query", "last_s"], "type": "value_error",
                                           "msg": "give either start_s or last_s, not both"}])
            end = self.end_s if self.end_s is not None else time.time()
            return end - last_s, end
        if self.start_s is not None and self.end_s is not None and self.end_s < self.start_s:
            raise HTTPException(422, [{"loc": ["query", "end_s"], "type": "value_error",
                                       "msg": f"end_s ({self.end_s}) is before start_s ({self.start_s})"}])
        return self.start_s, self.end_s


def time_range(start_s: Seconds = None, end_s: Seconds = None, last_s: LastSeconds = None) -> TimeRange:
    """The query parameters ``start_s``, ``end_s`` and ``last_s`` of a read."""
    return TimeRange(start_s, end_s, last_s)


def time_span(start_s: Seconds = None, end_s: Seconds = None) -> TimeRange:
    """The query parameters ``start_s`` and ``end_s`` of a read that takes no ``last_s``."""
    return TimeRange(start_s, end_s)


TimeRangeDep = Annotated[TimeRange, Depends(time_range)]
TimeSpanDep = Annotated[TimeRange, Depends(time_span)]
