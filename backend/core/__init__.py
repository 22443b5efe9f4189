"""The service's core: what every deployment runs, and the one interface adapters join it through.

==========================  ===================================================================
module                      job
==========================  ===================================================================
``settings``                :class:`~backend.core.settings.Settings`, every ``ABHSMC_*`` setting
``auth``                    tokens per role (``IngestAuth``, ``ControlAuth``, ``ViewerAuth``)
``hosts``                   allowed ``Host`` and ``Origin`` names (DNS rebinding)
``errors``                  the service's errors and their HTTP codes
``storage``                 :class:`~backend.core.storage.Storage` (repository methods), SQLite
``writer``                  the one writer thread (group commit)
``ingest``                  everything robots send: validated, stored, fanned out
``samples``                 telemetry samples as robots post them over HTTP
``hub``                     live fan-out to websocket clients and listeners
``registry``, ``events``,   robots heard from, events, newest state, maps, rate limits, retention
``latest``, ``maps``,
``ratelimit``, ``retention``
``bridge``, ``gateway``     the zenoh link: received batches, commands, map queries
``recording``               a robot's stored streams read for a recording, page by page
``components``              the parts built from the settings and a storage, started and stopped
``deps``                    the routers' ``Annotated`` dependencies
``routers``                 one router per resource: ``robots``, ``commands``, ``ingest``, ``ws``, ``export``
``adapter``                 :class:`~backend.core.adapter.Adapter`, the interface of an adapter
``factory``                 :func:`~backend.core.factory.build_app`, the app with the adapters it is given
==========================  ===================================================================

Nothing here imports an adapter (:mod:`backend.adapters`) or the app that wires them (:mod:`backend.app`);
an import-linter contract in ``pyproject.toml`` keeps it so.
"""
