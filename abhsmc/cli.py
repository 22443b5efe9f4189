"""The ``abhsmc`` command line.

Each sub-command lives in its own module under :mod:`abhsmc.commands` and
provides two functions::

    def add_arguments(parser: argparse.ArgumentParser) -> None: ...
    def run(args: argparse.Namespace) -> int: ...

Command modules must keep heavy imports (numpy, numba, fastapi, zenoh) inside
``run`` so that ``abhsmc --help`` stays fast.  Errors the user can fix are
raised as :class:`abhsmc.errors.UserError`, or by the library as an invalid input
file (:class:`common.config.ConfigError`), and printed without a traceback
(:func:`abhsmc.errors.user_error`).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from abhsmc.errors import user_error

# (name, module, one-line help)
COMMANDS: list[tuple[str, str, str]] = [
    ("paper", "abhsmc.commands.paper", "reproduce the paper's simulation study (metrics table + figures)"),
    ("run", "abhsmc.commands.run", "run one tracking scenario described by a YAML file"),
    ("sweep", "abhsmc.commands.sweep", "grid of runs over keys of a scenario file (one batch, or on Dask)"),
    ("montecarlo", "abhsmc.commands.montecarlo", "randomised robustness study of the three controllers"),
    ("plan", "abhsmc.commands.plan", "A* global plan on a ROS map file"),
    ("nav", "abhsmc.commands.nav", "run the navigation stack headless on a world file"),
    ("map", "abhsmc.commands.map", "build a map while driving a route (lidar scan matching + wheel odometry)"),
    ("serve", "abhsmc.commands.serve", "start the telemetry service (REST, websockets, zenoh bridge)"),
    ("robot", "abhsmc.commands.robot", "run a simulated robot process publishing over zenoh"),
    ("demo", "abhsmc.commands.demo", "start the service and simulated robot(s); prints the dashboard URL"),
    ("export", "abhsmc.commands.export", "write a robot's stored streams as an MCAP recording (ROS 2, Foxglove)"),
    ("firmware", "abhsmc.commands.firmware", "build the Arduino Mega 2560 firmware; run a scenario with the law on the simulated chip"),
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="abhsmc",
        description="ABHSMC mobile-robot controllers, navigation stack and live monitor.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name, help_text in COMMANDS:
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except Exception as exc:
        err = user_error(exc)
        if err is None:
            raise
        print(f"abhsmc {args.command}: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print(f"abhsmc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
