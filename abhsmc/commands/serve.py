"""``abhsmc serve``: run the telemetry service (REST, websockets, zenoh bridge)."""

from __future__ import annotations

import argparse

EXIT_STATUS_HELP = ("exit status: 0 stopped, 2 bad option or setting (or the port is taken), "
                    "3 the data store is unusable (database corrupt or read-only, data directory not "
                    "writable, database in use by another service): a restart cannot help until it is fixed")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EXIT_STATUS_HELP
    parser.add_argument("--host", default=None, help="bind address (default 127.0.0.1, env ABHSMC_HOST)")
    parser.add_argument("--port", type=int, default=None, help="HTTP port (default 8000, env ABHSMC_PORT)")
    parser.add_argument(
        "--data-dir", default=None,
        help="data directory (default ./abhsmc-data in the current working directory, env ABHSMC_DATA_DIR)",
    )
    parser.add_argument("--config", default=None,
                        help="YAML file of settings (names as in backend/core/settings.py, e.g. zenoh_mode: client)")
    parser.add_argument("--integrity-check", default=None, choices=["quick", "full", "off"],
                        help="check of the database at start-up (default quick; full also checks every index, "
                             "slower; env ABHSMC_INTEGRITY_CHECK)")
    parser.add_argument("--log-level", default="warning", choices=["debug", "info", "warning", "error"])


def config_file_model():
    """The service config file: every :class:`backend.core.settings.Settings` field, each optional; unknown keys
    are errors (:class:`common.config.StrictModel`). The values themselves are validated by ``Settings``."""
    from typing import Any

    from pydantic import create_model

    from backend.core.settings import Settings
    from common.config import StrictModel

    return create_model("ServiceConfigFile", __base__=StrictModel,
                        **{name: (Any, None) for name in Settings.model_fields})


def load_config_file(path: str) -> dict:
    """Settings from a YAML file; unknown keys are errors with a "did you mean" hint."""
    from pathlib import Path

    import yaml

    from abhsmc.errors import UserError
    from common.config import problems
    from common.yamlio import safe_load_unique

    p = Path(path)
    try:
        data = safe_load_unique(p.read_text(encoding="utf-8")) or {}
    except OSError as exc:
        raise UserError(f"cannot read config file {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise UserError(f"config file {path} is not UTF-8 text: give a YAML mapping of setting names to "
                        "values (docs/service.md lists them)") from None
    except yaml.YAMLError as exc:
        raise UserError(f"config file {path} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise UserError(f"config file {path} must be a mapping of setting names to values")
    _, found = problems(config_file_model(), data)
    if found:
        raise UserError(f"config file {path}: " + "; ".join(found))
    return data


def build_settings(args: argparse.Namespace):
    """Settings from (lowest to highest priority) the config file, the environment, the options."""
    import os

    from pydantic import ValidationError

    from abhsmc.errors import UserError
    from backend.core.settings import Settings

    file_values = load_config_file(args.config) if args.config else {}
    # the environment wins over the file: drop file values the environment sets
    file_values = {k: v for k, v in file_values.items() if f"ABHSMC_{k.upper()}" not in os.environ}
    cli = {k: v for k, v in {"host": args.host, "port": args.port, "data_dir": args.data_dir,
                             "integrity_check": getattr(args, "integrity_check", None)}.items()
           if v is not None}
    try:
        return Settings(**{**file_values, **cli})
    except ValidationError as exc:
        def line(e) -> str:  # a model-wide check (the zenoh settings) has no field location
            msg = e["msg"].removeprefix("Value error, ")
            return f"{'.'.join(str(p) for p in e['loc'])}: {msg}" if e["loc"] else msg

        errs = "; ".join(line(e) for e in exc.errors(include_url=False))
        raise UserError(f"invalid settings: {errs}") from None


def close_loopback(settings):
    """Give a service with zenoh on loopback and no credentials the installation's generated ones
    (:class:`zenohsec.local.LocalCredentials`): its users file, hence the same access control as on a
    network. Returns the credentials' directory, or None when the settings name credentials already, zenoh is
    off or in client mode (the router's configuration decides), or ``zenoh_open_loopback`` is set.

    Raises
    ------
    UserError
        The directory cannot be created, or ROS 2 in peer mode (rmw_zenoh nodes carry no credentials).
    """
    from abhsmc.errors import UserError
    from zenohsec.config import DEFAULT_SERVICE_USER
    from zenohsec.local import LocalCredentials, default_directory

    if not settings.zenoh_enabled or settings.zenoh_open_loopback or settings.zenoh_security() is not None:
        return None
    if settings.ros2_enabled:
        raise UserError("ABHSMC_ROS2_ENABLED=true on a loopback zenoh without credentials: rmw_zenoh nodes carry "
                        "none, so the closed default would refuse them; set ABHSMC_ZENOH_OPEN_LOOPBACK=true to accept "
                        "every local process, or join the ROS 2 router in client mode (docs/zenoh.md)")
    if settings.zenoh_mode == "client":  # a router's own configuration says who may connect to it
        return None
    creds = LocalCredentials(settings.zenoh_local_dir or default_directory())
    try:
        creds.ensure()
    except ValueError as exc:
        raise UserError(str(exc)) from None
    settings.zenoh_user = DEFAULT_SERVICE_USER
    settings.zenoh_password_file = creds.password_file(DEFAULT_SERVICE_USER)
    settings.zenoh_users_file = creds.users_file
    return creds.directory


def run(args: argparse.Namespace) -> int:
    import logging
    import secrets
    import socket
    import sys

    from pydantic import SecretStr

    from abhsmc.errors import UserError

    settings = build_settings(args)
    closed_loopback = close_loopback(settings)
    generated = []
    if settings.ingest_token is None:
        settings.ingest_token = SecretStr(secrets.token_urlsafe(24))
        generated.append(("ABHSMC_INGEST_TOKEN", settings.ingest_token.get_secret_value()))
    if settings.control_token is None:
        settings.control_token = SecretStr(secrets.token_urlsafe(24))
        generated.append(("ABHSMC_CONTROL_TOKEN", settings.control_token.get_secret_value()))

    # fail early with a clear message if the port is taken (uvicorn would log a traceback-like error)
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((settings.host, settings.port))
        except OSError as exc:
            raise UserError(f"cannot listen on {settings.host}:{settings.port}: {exc.strerror}; "
                            "choose another --port or stop the other server") from None
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    from backend.app import create_app

    app = create_app(settings)  # opens the database: StorageUnusable (exit 3) if it cannot be used
    print(f"abhsmc serve: http://{settings.host}:{settings.port}/  (API docs: /docs)", file=sys.stderr)
    print(f"abhsmc serve: data in {settings.db_path}", file=sys.stderr)
    print(f"abhsmc serve: answers to Host {app.state.host_policy.describe()} (ABHSMC_ALLOWED_HOSTS)",
          file=sys.stderr)
    if settings.zenoh_enabled:
        from zenohsec.config import describe, make_config_dict

        where = settings.zenoh_listen if settings.zenoh_mode == "peer" else settings.zenoh_connect
        zenoh_settings = make_config_dict(settings.zenoh_mode, settings.zenoh_listen if settings.zenoh_mode == "peer"
                                          else [], settings.zenoh_connect, security=settings.zenoh_security())
        print(f"abhsmc serve: zenoh {settings.zenoh_mode} {', '.join(where)}; {describe(zenoh_settings)}",
              file=sys.stderr)
        if closed_loopback is not None:
            print(f"abhsmc serve: zenoh on loopback closed with this installation's credentials ({closed_loopback}); "
                  "robots started with abhsmc robot use them", file=sys.stderr)
        elif settings.zenoh_security() is None:
            print("abhsmc serve: zenoh on loopback is OPEN: any local process may command robots and publish "
                  "telemetry (ABHSMC_ZENOH_OPEN_LOOPBACK=true)", file=sys.stderr)
    for name, value in generated:
        print(f"abhsmc serve: generated {name}={value}  (set it in the environment to keep it)", file=sys.stderr)
    from backend.http11 import run as run_http11

    run_http11(app, settings.host, settings.port, log_level=args.log_level,
               header_timeout_s=settings.header_timeout_s)
    return 0
