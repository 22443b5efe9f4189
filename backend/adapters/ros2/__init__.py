"""ROS 2 robots over rmw_zenoh: pure decoding into our messages (:mod:`~backend.adapters.ros2.decode`),
the zenoh transport (:mod:`~backend.adapters.ros2.transport`), Nav2 commands
(:mod:`~backend.adapters.ros2.nav2`), joined to the service by
:class:`~backend.adapters.ros2.adapter.Ros2Adapter`."""

from backend.adapters.ros2.adapter import Ros2Adapter

__all__ = ["Ros2Adapter"]
