"""The telemetry service (FastAPI + zenoh bridge + SQLite). See docs/service.md for the HTTP/websocket API.

Layout: a core and adapters
---------------------------
* :mod:`backend.core` — settings, auth, storage, ingest, hub, registry, the zenoh gateway, the routers
  (``robots``, ``commands``, ``ingest``, ``ws``, ``export``), and :class:`backend.core.adapter.Adapter`, the
  one interface an adapter joins the service through. The core imports no adapter.
* :mod:`backend.adapters` — ``firebase`` (the Firebase-compatible REST API), ``ros2`` (ROS 2 robots over
  rmw_zenoh), ``foxglove`` (the Foxglove WebSocket server); each registers its routes and its start-up and
  shutdown work through ``Adapter``; none imports another.
* :mod:`backend.app` — ``create_app(settings=None, storage=None, adapters=None) -> FastAPI``: the core with
  :func:`backend.adapters.default_adapters` (or the adapters given).
* :mod:`backend.http11` — the HTTP/1.1 server the CLI runs the app under (:mod:`backend.http_tools`: its
  protocol on httptools, the default parser).

Parts, one job each, are on ``app.state`` and are ``Annotated`` dependencies in :mod:`backend.core.deps`.
Errors (:mod:`backend.core.errors`): ``NotFound`` 404, ``RobotRefused`` 409, ``RateLimited`` 429,
``RobotBadReply`` 502, ``ZenohUnavailable`` 503, ``RobotTimeout`` 504 — raise them from routes.
"""
