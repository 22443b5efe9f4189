"""What each robot can do: telemetry only, or also goals, cancel, gains, controller switches, obstacles, a map
and missions.

A robot's capabilities are inferred from the way it reaches the service (its ``source``) unless it declared
them: a simulated robot over zenoh takes every command of the page; a ROS 2 robot takes goals and cancel
(Nav2) and publishes its map; a robot that posts over HTTP or the Firebase API sends telemetry only until it
says what else it accepts (``PUT /api/robots/{id}/capabilities`` with the ingest token, or a write of
``robots/<id>/capabilities`` through the Firebase API). The commands it accepts then reach it through its
mailbox (:mod:`backend.core.mailbox`). Such a robot has a map once it posted one (``PUT /api/robots/{id}/map``)
or the page attached one (:meth:`Capabilities.mark_map`).

What a robot declared is stored (the ``latest`` table, topic :data:`STORED_TOPIC`), and so is the map it
posted or the page attached (topic ``map``): a restarted service reads both back
(:meth:`Capabilities.load`, called at start-up) and offers the same controls and the map before the robot
posts again.

Every absent capability comes with the reason the page shows where the control would be, e.g. "this robot
posts telemetry over HTTP and has not said it accepts goals".
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable, Iterable
from typing import Any

from common.hints import did_you_mean

#: every capability, in the order the API lists them
CAPABILITIES: tuple[str, ...] = ("telemetry", "goal", "cancel", "gains", "controller", "obstacles", "map", "mission")

#: what a robot that posts over HTTP or the Firebase API may declare (obstacles exist in a simulation only)
DECLARABLE: tuple[str, ...] = ("goal", "cancel", "gains", "controller", "map", "mission")

#: the capabilities of a robot that did not declare them, by source
INFERRED: dict[str, tuple[str, ...]] = {
    "zenoh": ("telemetry", "goal", "cancel", "gains", "controller", "obstacles", "map", "mission"),
    "ros2": ("telemetry", "goal", "cancel", "map", "mission"),
    "http": ("telemetry",),
    "firebase": ("telemetry",),
}

#: the ``latest`` topic a robot's declaration is stored under, as ``{"accepts": [names]}``
STORED_TOPIC = "capabilities"

#: sources whose robots are commanded through the mailbox
MAILBOX_SOURCES: tuple[str, ...] = ("http", "firebase")

#: how each capability reads in a sentence ("has not said it accepts goals")
NOUNS: dict[str, str] = {
    "goal": "goals", "cancel": "cancel", "gains": "gains", "controller": "controller switches",
    "obstacles": "obstacles", "map": "a map", "mission": "missions", "telemetry": "telemetry",
}

_TRANSPORT = {"http": "HTTP", "firebase": "the Firebase API", "zenoh": "zenoh", "ros2": "ROS 2"}


def _reason(name: str, source: str, kind: str | None, declared: bool) -> str:
    """Why a robot of ``source`` lacks the capability ``name``."""
    if name == "obstacles" and (kind == "real" or source != "zenoh"):
        return "obstacles can only be placed in a simulation; this is a real robot"
    if source in MAILBOX_SOURCES:
        how = _TRANSPORT[source]
        if name == "map":
            return (f"this robot posts telemetry over {how} and has sent no map; it may PUT one to "
                    "/api/robots/{id}/map, or attach a map file in the map panel")
        if declared:
            return f"this robot posts telemetry over {how} and said it does not accept {NOUNS[name]}"
        return f"this robot posts telemetry over {how} and has not said it accepts {NOUNS[name]}"
    if source == "ros2":
        return f"a ROS 2 robot takes goals and cancel through Nav2; {NOUNS[name]} are not part of its interface"
    return f"this robot does not offer {NOUNS[name]}"


class CapabilityError(ValueError):
    """A declaration names an unknown capability (its message says which and what is known)."""


def parse_declaration(accepts: Any) -> tuple[str, ...]:
    """The capabilities of a declaration: a list of names, or an object ``{name: true|false}``.

    Raises
    ------
    CapabilityError
        Not a list or object, a name that is not declarable, or more names than there are capabilities.
    """
    if isinstance(accepts, dict):
        if not all(isinstance(v, bool) for v in accepts.values()):
            raise CapabilityError("each capability's value must be true or false")
        names = [k for k, v in accepts.items() if v]
        checked = list(accepts)
    elif isinstance(accepts, list):
        names = checked = accepts
    else:
        raise CapabilityError("give the capabilities as a list of names, e.g. [\"goal\", \"cancel\"], "
                              "or an object {\"goal\": true}")
    if len(checked) > 4 * len(CAPABILITIES):
        raise CapabilityError(f"at most {4 * len(CAPABILITIES)} names")
    for name in checked:
        if not isinstance(name, str):
            raise CapabilityError("each capability is a name (a string)")
        if name == "telemetry":
            continue
        if name not in DECLARABLE:
            raise CapabilityError(f"unknown capability {name[:64]!r}{did_you_mean(name, DECLARABLE)}; a robot "
                                  f"posting over HTTP or Firebase may declare {', '.join(DECLARABLE)}")
    return tuple(c for c in CAPABILITIES if c == "telemetry" or c in names)


def stored_declaration(names: tuple[str, ...]) -> str:
    """A declaration as it is stored (JSON text under :data:`STORED_TOPIC`)."""
    return json.dumps({"accepts": list(names)})


def parse_stored(text: str) -> tuple[str, ...]:
    """The capabilities of a stored declaration (:func:`stored_declaration`).

    Raises
    ------
    CapabilityError
        Not the stored form, or a name that is not declarable (the message says which).
    """
    try:
        body = json.loads(text)
    except ValueError as exc:
        raise CapabilityError(f"not JSON: {exc}") from None
    if not isinstance(body, dict) or "accepts" not in body:
        raise CapabilityError('expected {"accepts": [names]}')
    return parse_declaration(body["accepts"])


class Capabilities:
    """Declared capabilities by robot (thread-safe); :meth:`of` adds the inferred ones and the reasons.

    Parameters
    ----------
    persist : callable, optional
        Called with ``(robot_id, names)`` after a declaration changed what a robot accepts (the service
        stores it; :meth:`load` reads it back after a restart).
    """

    def __init__(self, persist: Callable[[str, tuple[str, ...]], None] | None = None) -> None:
        self._declared: dict[str, tuple[str, ...]] = {}
        #: robots posting over HTTP or Firebase whose map the service holds (posted or attached)
        self._mapped: set[str] = set()
        self._lock = threading.Lock()
        self.persist = persist

    def declare(self, robot_id: str, names: tuple[str, ...]) -> bool:
        """Record what ``robot_id`` says it accepts (and store it); True if that changed anything."""
        with self._lock:
            before = self._declared.get(robot_id)
            self._declared[robot_id] = names
        changed = before != names
        if changed and self.persist is not None:
            self.persist(robot_id, names)
        return changed

    def load(self, declared: dict[str, tuple[str, ...]], mapped: Iterable[str]) -> None:
        """What an earlier run stored: each robot's declaration, and the robots whose map it holds (nothing
        is stored again)."""
        with self._lock:
            self._declared.update(declared)
            self._mapped.update(mapped)

    def mark_map(self, robot_id: str) -> bool:
        """The service holds a map of ``robot_id`` now (posted or attached); True if that is news."""
        with self._lock:
            new = robot_id not in self._mapped
            self._mapped.add(robot_id)
        return new

    def declared(self, robot_id: str) -> tuple[str, ...] | None:
        with self._lock:
            return self._declared.get(robot_id)

    def of(self, robot_id: str, source: str, kind: str | None = None) -> dict[str, Any]:
        """``{"can": [...], "declared": bool, "commands_via": "zenoh"|"ros2"|"mailbox", "why_not": {name: reason}}``."""
        declared = self.declared(robot_id) if source in MAILBOX_SOURCES else None
        can = declared if declared is not None else INFERRED.get(source, ("telemetry",))
        if source in MAILBOX_SOURCES and "map" not in can:
            with self._lock:
                mapped = robot_id in self._mapped
            if mapped:  # the service holds the map it posted (or the page attached)
                can = tuple(c for c in CAPABILITIES if c in can or c == "map")
        if kind == "real":  # a real robot over zenoh has no simulated world to place obstacles in
            can = tuple(c for c in can if c != "obstacles")
        return {
            "can": list(can),
            "declared": declared is not None,
            "commands_via": "mailbox" if source in MAILBOX_SOURCES else source,
            "why_not": {c: _reason(c, source, kind, declared is not None) for c in CAPABILITIES if c not in can},
        }

    def allows(self, robot_id: str, source: str, name: str, kind: str | None = None) -> str | None:
        """None if ``robot_id`` accepts ``name``, else the reason it does not."""
        got = self.of(robot_id, source, kind)
        return None if name in got["can"] else got["why_not"][name]
