"""The routers' ``Annotated`` dependencies: one per part of the service, and the robot-id path parameter.

Each part lives on ``app.state`` (put there by :func:`backend.core.factory.build_app`); the getters take a
:class:`~starlette.requests.HTTPConnection`, so they serve HTTP routes and the websocket alike.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path
from starlette.requests import HTTPConnection

from backend.core.components import Components
from backend.core.gateway import CommandGateway
from backend.core.hub import Hub
from backend.core.ingest import Ingest
from backend.core.latest import LatestState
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

SettingsDep = Annotated[Settings, Depends(get_settings)]
StorageDep = Annotated[Storage, Depends(get_storage)]
ComponentsDep = Annotated[Components, Depends(get_components)]
HubDep = Annotated[Hub, Depends(get_hub)]
RegistryDep = Annotated[RobotRegistry, Depends(get_registry)]
IngestDep = Annotated[Ingest, Depends(get_ingest)]
MapsDep = Annotated[MapCache, Depends(get_maps)]
GatewayDep = Annotated[CommandGateway, Depends(get_gateway)]
LatestDep = Annotated[LatestState, Depends(get_latest)]

RobotId = Annotated[
    str,
    Path(pattern=ROBOT_ID_PATTERN, max_length=64, description="robot id: letters, digits, '_' or '-'",
         examples=["robot1"]),
]
