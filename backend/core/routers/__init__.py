"""One router module per resource: ``robots`` (read), ``commands``, ``ingest`` (ESP32 HTTP telemetry),
``ws`` (websocket); the Firebase-compatible API is ``backend.adapters.firebase.router``. Each module exposes
``router``."""
