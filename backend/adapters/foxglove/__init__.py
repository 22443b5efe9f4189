"""Live data for the Foxglove app: the Foxglove WebSocket server fed from the hub
(:class:`~backend.adapters.foxglove.live.FoxgloveLive`), joined to the service by
:class:`~backend.adapters.foxglove.adapter.FoxgloveAdapter`."""

from backend.adapters.foxglove.adapter import FoxgloveAdapter

__all__ = ["FoxgloveAdapter"]
