"""Adapters: the parts of the service outside its core, each joining it through
:class:`backend.core.adapter.Adapter`.

============  ==========================================================================================
adapter       what it adds
============  ==========================================================================================
``firebase``  the Firebase Realtime Database compatible REST API (``/<path>.json``) for ESP32 firmware
              written for Firebase (:mod:`backend.adapters.firebase`)
``ros2``      ROS 2 robots over rmw_zenoh on the service's zenoh session when ``ABHSMC_ROS2_ENABLED``
              (:mod:`backend.adapters.ros2`)
``foxglove``  the Foxglove WebSocket server fed from the hub, and ``GET /api/foxglove``
              (:mod:`backend.adapters.foxglove`)
============  ==========================================================================================

The core imports none of them; adapters import the core, never each other (import-linter contracts in
``pyproject.toml``).
"""

from __future__ import annotations

from backend.adapters.firebase import FirebaseAdapter
from backend.adapters.foxglove import FoxgloveAdapter
from backend.adapters.ros2 import Ros2Adapter
from backend.core.adapter import Adapter


def default_adapters() -> list[Adapter]:
    """Fresh instances of the adapters the service ships with, in the order their routes are included and
    they start: Firebase (its ``/{path}.json`` catch-all after the core's routes), ROS 2, Foxglove."""
    return [FirebaseAdapter(), Ros2Adapter(), FoxgloveAdapter()]


__all__ = ["default_adapters", "FirebaseAdapter", "FoxgloveAdapter", "Ros2Adapter"]
