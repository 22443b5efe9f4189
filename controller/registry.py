"""The registry of tracking controllers: the one definition of the controller ids.

Each entry ties a controller id to its gains model (:mod:`controller.gains`), the factory that makes the
controller and a display label. The three controllers of the paper are registered when :mod:`controller`
is imported (:data:`PAPER_CONTROLLER_IDS`, in the order the paper compares them); a researcher adds
another with :func:`register`::

    from controller.registry import register

    register("my_smc", MySmcGains, MySmc, label="my SMC")   # MySmc(gains, variant, robot_params, ...)
    make_controller("my_smc")

An unknown id is a :class:`controller.errors.GainError` with a "did you mean" hint. The wire contract
(``protocol.messages.CONTROLLER_IDS``), world files (``sim.world.CONTROLLER_IDS``) and the study name the
paper's ids through this module; a test checks the wire's copy equals it.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel

from common.hints import did_you_mean
from controller.errors import GainError

#: the paper's three controllers, in the order the paper compares them (tables, figures, studies)
PAPER_CONTROLLER_IDS: tuple[str, ...] = ("abhsmc", "bhsmc", "rbfn_sosmc")
#: what a controller id may be (the wire's pattern: a short safe identifier)
ID_PATTERN = re.compile(r"^[A-Za-z0-9_.-]{1,32}\Z")


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller.

    Attributes
    ----------
    controller_id : str
        Its id (``"abhsmc"``).
    gains_model : type
        Its gains model, a pydantic model (frozen ``common.config.StrictModel``) whose defaults are its
        default gains; :func:`controller.gains.gains_from_dict` builds it from a mapping.
    factory : callable
        ``factory(gains, variant, robot_params, control_dt_s, torque_limit_nm)`` -> an object satisfying
        :class:`controller.interface.TrackingController` (the controller classes themselves).
    label : str
        Display name (tables, figures, the page).
    """

    controller_id: str
    gains_model: type
    factory: Callable[..., Any]
    label: str


_ENTRIES: dict[str, ControllerEntry] = {}


def register(controller_id: str, gains_model: type, factory: Callable[..., Any], *, label: str | None = None,
             replace: bool = False) -> ControllerEntry:
    """Add a controller to the registry (see :class:`ControllerEntry` for the arguments).

    Raises
    ------
    GainError
        An id that is not a short safe identifier, one already registered (unless ``replace``), a gains
        model that is not a pydantic model, or a factory that is not callable.
    """
    if not isinstance(controller_id, str) or not ID_PATTERN.match(controller_id):
        raise GainError(f"controller id {controller_id!r} must be 1-32 letters, digits, '_', '.' or '-'")
    if controller_id in _ENTRIES and not replace:
        raise GainError(f"controller id {controller_id!r} is already registered; pass replace=True to replace it")
    if not (isinstance(gains_model, type) and issubclass(gains_model, BaseModel)):
        raise GainError(f"the gains model of {controller_id!r} must be a pydantic model class "
                        f"(common.config.StrictModel), got {gains_model!r}")
    if not callable(factory):
        raise GainError(f"the factory of {controller_id!r} must be callable, got {factory!r}")
    entry = ControllerEntry(controller_id, gains_model, factory, label or controller_id)
    _ENTRIES[controller_id] = entry
    return entry


def unregister(controller_id: str) -> None:
    """Remove a registered controller (the paper's three cannot be removed)."""
    if controller_id in PAPER_CONTROLLER_IDS:
        raise GainError(f"controller id {controller_id!r} is one of the paper's and stays registered")
    entry(controller_id)
    del _ENTRIES[controller_id]


def entry(controller_id: str) -> ControllerEntry:
    """The entry of ``controller_id``; an unknown id raises :class:`GainError` with a hint."""
    try:
        return _ENTRIES[controller_id]
    except (KeyError, TypeError):
        ids = list(_ENTRIES)
        raise GainError(f"unknown controller id {controller_id!r}{did_you_mean(controller_id, ids)}; "
                        f"choose one of {sorted(ids)}") from None


def controller_ids() -> tuple[str, ...]:
    """Every registered id: the paper's first (in :data:`PAPER_CONTROLLER_IDS` order), then in order of
    registration."""
    return tuple(_ENTRIES)


def label(controller_id: str) -> str:
    """Display name of a registered controller (its id for an unknown one)."""
    found = _ENTRIES.get(controller_id)
    return found.label if found else controller_id


class _Factories(Mapping):
    """Read-only view ``controller id -> factory`` of the registry."""

    def __getitem__(self, key: str) -> Callable[..., Any]:
        return _ENTRIES[key].factory

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(_ENTRIES))

    def __len__(self) -> int:
        return len(_ENTRIES)

    def __repr__(self) -> str:
        return f"CONTROLLERS({', '.join(_ENTRIES)})"


#: the registry by id (read-only view, follows :func:`register`): id -> factory
CONTROLLERS: Mapping[str, Callable[..., Any]] = _Factories()

__all__ = ["CONTROLLERS", "ID_PATTERN", "PAPER_CONTROLLER_IDS", "ControllerEntry", "controller_ids", "entry",
           "label", "register", "unregister"]
