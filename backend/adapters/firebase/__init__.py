"""Firebase Realtime Database compatible REST API (tree engine, push ids, store, router), joined to the
service by :class:`~backend.adapters.firebase.adapter.FirebaseAdapter`."""

from backend.adapters.firebase.adapter import FirebaseAdapter

__all__ = ["FirebaseAdapter"]
