"""Tracking controllers of the paper: BHSMC, ABHSMC and an RBFN-SOSMC reconstruction.

- :mod:`controller._kernels` — the compiled control law of all three (paper eqs. 11, 18-25, 31-32, 43);
- :mod:`controller.kernel_abi` — the public layout of the law's arrays (gain vector ``G_*``, outputs
  ``OUT_*``, ``KIND_*``, sizes) and the gain vector of a gains model, for the batch engine and the C port;
- :mod:`controller.controllers` — the controller objects and :func:`make_controller`; each satisfies
  :class:`TrackingController` (:mod:`controller.interface`);
- :mod:`controller.registry` — the controller ids (:data:`CONTROLLERS`, :func:`register`);
- :mod:`controller.gains` — one frozen, validated pydantic gains model per controller (Table 2 defaults,
  bounds, units, descriptions);
- :mod:`controller.specs` — the gain specification derived from those models (what the robot announces);
- :mod:`controller.model` — :class:`NominalModel`, the plant numbers the laws are designed on;
- :mod:`controller.errors` — :class:`ControllerError` and its family;

The package imports numpy, numba, pydantic, the standard library and :mod:`common` only; see docs/controllers.md.
"""

from controller.controllers import (
    ABHSMC,
    BHSMC,
    CONTROLLERS,
    RBFNSOSMC,
    VARIANTS,
    Controller,
    make_controller,
)
from controller.errors import ControllerError, GainError, ModelError
from controller.gains import (
    ABHSMCGains,
    BHSMCGains,
    RBFNSOSMCGains,
    gains_from_dict,
    gains_type,
    levant_gains,
)
from controller.interface import TrackingController
from controller.model import NominalModel
from controller.registry import PAPER_CONTROLLER_IDS, controller_ids, register

__all__ = [
    "ABHSMC", "BHSMC", "CONTROLLERS", "RBFNSOSMC", "VARIANTS", "Controller", "make_controller",
    "ControllerError", "GainError", "ModelError", "TrackingController", "NominalModel",
    "ABHSMCGains", "BHSMCGains", "RBFNSOSMCGains", "gains_from_dict", "gains_type", "levant_gains",
    "PAPER_CONTROLLER_IDS", "controller_ids", "register",
]
