"""``abhsmc robot``: a simulated robot process publishing over zenoh (see :mod:`robot.node`)."""

from __future__ import annotations

import argparse
import math


def _speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--speed must be a number, got {text!r}") from None
    if not (value > 0) or math.isnan(value):
        raise argparse.ArgumentTypeError(f"--speed must be > 0 (1 = real time, 5 = five times faster), got {text}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", required=True, metavar="WORLD.yaml",
                        help="world file (map, start pose, goal, obstacles), e.g. examples/worlds/paper_experiment.yaml")
    parser.add_argument("--id", dest="robot_id", default="robot1",
                        help="robot id used in the zenoh keys robots/<id>/... (default: robot1)")
    parser.add_argument("--speed", type=_speed, default=1.0, metavar="K",
                        help="run K times faster than real time (default 1)")
    parser.add_argument("--controller", default=None, help="override the world's controller (abhsmc|bhsmc|rbfn_sosmc)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the simulation (lidar noise); default 0")
    parser.add_argument("--auto-goals", action="store_true",
                        help="drive on its own: go to the world's goal, back to the start, and so on, until the "
                             "first user command (the demo uses this)")
    parser.add_argument("--zenoh-mode", choices=("peer", "client"), default="peer",
                        help="peer (explicit endpoints, default) or client of a zenohd router")
    parser.add_argument("--zenoh-connect", action="append", default=[], metavar="EP",
                        help="zenoh endpoint to connect to (repeatable); retried until it answers, so the robot "
                             "may start before the service. Default in peer mode: tcp/127.0.0.1:7447, where "
                             "'abhsmc serve' listens by default")
    parser.add_argument("--zenoh-listen", action="append", default=[], metavar="EP",
                        help="zenoh endpoint to listen on (peer mode; repeatable), e.g. tcp/127.0.0.1:7448; "
                             "a robot with credentials does not listen")
    parser.add_argument("--restart-count", type=int, default=0, metavar="N",
                        help="set by a supervisor (abhsmc demo) that starts the robot again after it exited: "
                             "the robot reports a 'restarted' event with N and --last-exit-code")
    parser.add_argument("--last-exit-code", type=int, default=None, metavar="CODE",
                        help="exit code of the previous robot process (negative: killed by that signal)")
    parser.add_argument("--journal", default=None, metavar="FILE",
                        help="keep the user's accepted commands (controller, gains, obstacles, last goal) in FILE "
                             "and, when started with --restart-count > 0, apply them again (abhsmc demo uses this)")
    parser.add_argument("--fleet", default=None, metavar="FILE",
                        help="share one simulated world with the other robots mapping FILE (made by abhsmc demo): "
                             "each sees the others in its lidar and costmap; with --fleet-slot")
    parser.add_argument("--fleet-slot", type=int, default=0, metavar="I",
                        help="this robot's row of --fleet, 0-based: robot I starts and drives beside robot 0 "
                             "(default 0: the world's own start and goal)")
    board = parser.add_argument_group(
        "the paper's robot boards (docs/firmware.md)",
        "--firmware mega2560 runs the tracking law in the Mega 2560 firmware on a simulated ATmega2560 "
        "(simavr); the navigation stays here. The board's I2C telemetry goes to the ESP32 link logic "
        "(its host build), which posts it to the service's REST ingest as robot <id>-esp32 with the "
        "ingest token of ABHSMC_INGEST_TOKEN. Needs: sudo apt-get install make gcc g++ gcc-avr avr-libc "
        "binutils-avr simavr libsimavr-dev")
    board.add_argument("--firmware", choices=("mega2560",), default=None,
                       help="run the law on this board's firmware, simulated (default: the Python law)")
    board.add_argument("--esp32-host", default="127.0.0.1", metavar="HOST",
                       help="the service's HTTP address the ESP32 posts to (default 127.0.0.1)")
    board.add_argument("--esp32-port", type=int, default=8000, metavar="PORT",
                       help="the service's HTTP port the ESP32 posts to (default 8000)")
    board.add_argument("--esp32-api", choices=("rest", "firebase"), default="rest",
                       help="the ESP32's path: REST ingest (default) or the Firebase-compatible one")
    security = parser.add_argument_group(
        "zenoh security (docs/zenoh.md)",
        "Needed for any endpoint that is not on loopback (which must then be tls/...). Each option "
        "defaults to its environment variable; the password is only ever read from a file or the "
        "environment (ABHSMC_ZENOH_PASSWORD), never from the command line.")
    security.add_argument("--zenoh-open-loopback", action="store_true",
                          help="on loopback without credentials, connect openly instead of with this installation's "
                               "generated credentials (env ABHSMC_ZENOH_OPEN_LOOPBACK=true); the service must be open "
                               "as well")
    security.add_argument("--zenoh-user", default=None, metavar="USER",
                          help="zenoh user (env ABHSMC_ZENOH_USER; default: the robot id, which is what the "
                               "service's and the router's access control expect)")
    security.add_argument("--zenoh-password-file", default=None, metavar="FILE",
                          help="file whose first line is the zenoh password (env ABHSMC_ZENOH_PASSWORD_FILE)")
    security.add_argument("--zenoh-tls-root-ca", default=None, metavar="PEM",
                          help="CA certificate that signed the service's or router's TLS certificate "
                               "(env ABHSMC_ZENOH_TLS_ROOT_CA)")
    security.add_argument("--zenoh-tls-cert", default=None, metavar="PEM",
                          help="this robot's TLS client certificate, for an mTLS listener (env ABHSMC_ZENOH_TLS_CERT)")
    security.add_argument("--zenoh-tls-key", default=None, metavar="PEM",
                          help="private key of --zenoh-tls-cert (env ABHSMC_ZENOH_TLS_KEY)")


def robot_security(args: argparse.Namespace, environ=None):
    """The robot's :class:`~zenohsec.config.ZenohSecurity` from its options and the environment.

    Options win over ``ABHSMC_ZENOH_*`` variables. The user defaults to the robot id once a password is
    set, and must equal it: the access control of the service and of the router give user ``R`` the keys
    ``robots/R/**`` only. Returns None when nothing is set (the loopback default).

    Raises
    ------
    ValueError
        A missing or unreadable file, a password without user, a user that is not the robot id.
    """
    import os

    from zenohsec import config as zc

    env = os.environ if environ is None else environ

    def pick(option, name):
        value = option if option is not None else env.get(name)
        return value if value else None

    password_file = pick(args.zenoh_password_file, zc.ENV_PASSWORD_FILE)
    password = env.get(zc.ENV_PASSWORD) or None
    if args.zenoh_password_file is not None:
        password = None  # the option names the source explicitly
    user = pick(args.zenoh_user, zc.ENV_USER)
    if user is None and (password or password_file):
        user = args.robot_id
    if user is not None and user != args.robot_id:
        raise ValueError(f"zenoh user {user!r} is not the robot id {args.robot_id!r}: the access control lets "
                         f"user R publish and answer only under robots/R/**; use --id {user} or the user "
                         f"{args.robot_id!r}")
    security = zc.load_security(
        user=user, password=password, password_file=password_file,
        tls_root_ca=pick(args.zenoh_tls_root_ca, zc.ENV_TLS_ROOT_CA),
        tls_cert=pick(args.zenoh_tls_cert, zc.ENV_TLS_CERT), tls_key=pick(args.zenoh_tls_key, zc.ENV_TLS_KEY),
    )
    if security is None:
        return None
    return security.with_access_control(zc.robot_access_control(args.robot_id))


def local_security(args: argparse.Namespace, connect: list[str], environ=None):
    """On loopback without credentials: the installation's generated ones for this robot id
    (:class:`zenohsec.local.LocalCredentials`), with the robot's access control; None with
    ``--zenoh-open-loopback`` (or ``ABHSMC_ZENOH_OPEN_LOOPBACK=true``), in client mode or off loopback (where
    the start-up check asks for credentials)."""
    import os
    import sys

    from zenohsec import config as zc
    from zenohsec.local import LocalCredentials, default_directory, open_loopback_requested

    env = os.environ if environ is None else environ
    endpoints = [*connect, *(args.zenoh_listen or [])]
    if (getattr(args, "zenoh_open_loopback", False) or open_loopback_requested(env) or args.zenoh_mode != "peer"
            or not all(zc.is_loopback_endpoint(e) for e in endpoints)):
        return None
    creds = LocalCredentials(default_directory(env))
    if creds.ensure([args.robot_id]):
        print(f"robot {args.robot_id}: registered in the local zenoh users ({creds.users_file}); a service "
              "started before does not know it yet: restart abhsmc serve", file=sys.stderr)
    security = zc.load_security(user=args.robot_id, password_file=creds.password_file(args.robot_id))
    return security.with_access_control(zc.robot_access_control(args.robot_id))


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from abhsmc.errors import UserError
    from protocol import keys
    from zenohsec.config import DEFAULT_ENDPOINT, describe, make_config, make_config_dict

    try:
        keys.validate_robot_id(args.robot_id)
    except ValueError as exc:
        raise UserError(f"--id: {exc}") from None
    world_path = Path(args.world)
    if not world_path.is_file():
        raise UserError(f"--world: file {world_path} not found (try examples/worlds/paper_experiment.yaml)")
    from robot.node import run_robot_process

    fleet = journal = None
    try:
        if args.fleet:
            from robot.fleet import open_fleet_file

            fleet = open_fleet_file(args.fleet)
            fleet.check_slot(args.fleet_slot)
        if args.journal:
            from robot.restore import CommandJournal

            journal = CommandJournal.load(args.journal) if args.restart_count > 0 else CommandJournal(args.journal)
            if args.restart_count == 0:
                journal.clear()  # a first start begins afresh
    except (ValueError, OSError) as exc:
        raise UserError(f"--fleet/--journal: {exc}") from None
    from planner.errors import PlannerError

    try:
        nav, home = _simulation(world_path, fleet, args.fleet_slot)
        if args.controller:
            nav.set_controller(args.controller)
    except (ValueError, OSError) as exc:
        msg = str(exc)  # a world file's own errors start with its path already
        raise UserError(msg if msg.startswith(f"{world_path}:") else f"{world_path}: {msg}") from None
    except PlannerError as exc:
        raise UserError(f"{world_path}: cannot plan: {exc}") from None
    # the zenoh settings after the world: a robot that cannot start registers no local zenoh user

    # multicast scouting is off, so a peer with nothing to dial would never find the service: by default
    # dial the endpoint 'abhsmc serve' listens on by default
    connect = args.zenoh_connect or ([DEFAULT_ENDPOINT] if args.zenoh_mode == "peer" else [])
    try:
        security = robot_security(args)
        if security is None:
            security = local_security(args, connect)
        settings = make_config_dict(args.zenoh_mode, args.zenoh_listen or None, connect or None, security=security)
        config = make_config(args.zenoh_mode, listen=args.zenoh_listen or None, connect=connect or None,
                             security=security)
    except ValueError as exc:
        raise UserError(f"zenoh settings: {exc}") from None
    board = _start_board(args, nav) if args.firmware else None
    auto = None
    if args.auto_goals:
        world = home
        if world.goal is None and world.mapping is not None and world.mapping.route:
            # a mapping world: its route, waypoint after waypoint, round and round (the map keeps growing)
            auto = [(float(x), float(y), None) for x, y in world.mapping.route]
            if fleet is not None:  # robots of one world start their rounds at different waypoints
                k = (args.fleet_slot * len(auto)) // len(fleet)
                auto = auto[k:] + auto[:k]
        elif world.goal is None:
            raise UserError(f"--auto-goals: {world_path} has no 'goal:' to drive to (nor a mapping.route); "
                            "add one or drop --auto-goals")
        else:
            # NavSimulation already drives to the world's goal: then back to the start (facing the start
            # heading again: a half turn on the spot, tests/test_nav_worlds.py), and so on.
            start = world.robot.start
            auto = [(float(start[0]), float(start[1]), float(start[2])), tuple(world.goal)]

    def ready(node) -> None:
        if board is not None:
            board.node = node
        if args.restart_count > 0:
            node.announce("restarted", restart=args.restart_count, exit_code=args.last_exit_code)
            if journal:
                from robot.restore import restore_commands

                detail = restore_commands(node, journal)
                print(f"robot {node.robot_id}: restored {', '.join(detail['restored']) or 'nothing'}"
                      + "".join(f"; not restored {r['command']}: {r['reason']}" for r in detail["refused"]),
                      file=sys.stderr, flush=True)
        print(f"robot {node.robot_id}: world {world_path}, speed x{node.speed:g}, zenoh {args.zenoh_mode} "
              f"listen={settings.get('listen/endpoints', [])} connect={connect}; {describe(settings)}",
              file=sys.stderr, flush=True)

    import zenoh

    try:
        node = run_robot_process(nav, args.robot_id, config, speed=args.speed, auto_goals=auto,
                                 ready=ready, journal=journal)
    except zenoh.ZError as exc:
        if board is not None:
            board.close()
        hint = ("is the zenoh router running there, and does it accept this robot's user, password and CA? "
                "(client mode needs it; peer mode retries by itself)"
                if args.zenoh_mode == "client" else "check the --zenoh-listen/--zenoh-connect endpoints")
        raise UserError(f"cannot open the zenoh session: {str(exc).split('  at ')[0]}; {hint}") from None
    print(f"robot {node.robot_id}: stopped at t = {nav.t_s:.2f} s ({node.seq} telemetry samples, "
          f"{node.overruns} real-time overruns)", file=sys.stderr, flush=True)
    if board is not None:
        board.close()
        if board.lost_reason is not None:
            return 1
    return 0


def _simulation(world_path, fleet, slot: int):
    """The robot's simulation of ``world_path`` and the world its automatic goals come from; in a shared
    world (``fleet``, a :class:`nav.simworld.FleetTable`) robot ``slot`` with its own start and goal
    (:func:`nav.simworld.fleet_world`), starting from where it last stood if it wrote its row before."""
    from nav.navsim import NavSimulation

    if fleet is None:
        nav = NavSimulation.from_file(world_path, record=False)
        return nav, nav.world
    from nav.simworld import fleet_world
    from nav.world import load_world, load_world_map

    world = load_world(world_path)
    occ = load_world_map(world)
    home = fleet_world(world, occ, slot, len(fleet))
    last = fleet.read(slot)
    here = home if last is None else fleet_world(world, occ, slot, len(fleet), resume=last[:3])
    nav = NavSimulation(here, controller_id=here.controller, record=False)
    nav.truth.join_fleet(fleet, slot, nav.state_vector)
    return nav, home


class _Board:
    """The simulated Mega 2560 and the ESP32 link of a robot, closed together."""

    def __init__(self, chip, link, robot_id: str):
        self.chip, self.link, self.robot_id = chip, link, robot_id
        self.controllers: list = []
        self.node = None
        #: why the board stopped answering (the robot then stops and exits with status 1), or None
        self.lost_reason: str | None = None

    def lost(self, reason: str) -> None:
        import sys

        if self.lost_reason is None:
            self.lost_reason = reason
            print(f"robot {self.robot_id}: the simulated board stopped answering ({reason}); stopping",
                  file=sys.stderr, flush=True)
        if self.node is not None:
            self.node.stop()

    def close(self) -> None:
        import sys

        ctrl = self.controllers[-1] if self.controllers else None
        self.chip.close()
        status = self.link.close()
        if ctrl is not None:
            st = ctrl.status()
            posted = (status or {}).get("esp32", {}).get("samples_posted")
            print(f"robot {self.robot_id}: the Mega 2560 ran {st['steps']} control steps, worst "
                  f"{st['step_us_max'] / 1e3:.2f} ms ({st['step_us_max'] * 1e-6 / ctrl.control_dt_s:.2f} of the "
                  f"period), {st['overruns']} over their period; the ESP32 got {self.link.transactions} I2C "
                  f"frames and posted {posted} samples as {self.link.robot_id}", file=sys.stderr, flush=True)


def _start_board(args: argparse.Namespace, nav) -> _Board:
    """Build and start the simulated Mega 2560 and its ESP32, and put the law on the board."""
    import os
    import sys

    from abhsmc.errors import UserError

    token = os.environ.get("ABHSMC_INGEST_TOKEN")
    if not token:
        raise UserError("--firmware: the ESP32 posts with the service's ingest token; set ABHSMC_INGEST_TOKEN to "
                        "the token 'abhsmc serve' printed or was given")
    if not 1 <= args.esp32_port <= 65535:
        raise UserError(f"--esp32-port must be 1..65535, got {args.esp32_port}")
    from controller import GainError
    from pil.build import DEFAULT_NEURONS, BuildError, build
    from pil.chip import ChipError, SimulatedMega
    from pil.esp32 import Esp32Link, build_host
    from pil.tracking import ChipController

    neurons = max(DEFAULT_NEURONS, int(nav.current_gains().get("n_neurons", DEFAULT_NEURONS)))
    say = lambda m: print(f"robot {args.robot_id}: {m}", file=sys.stderr, flush=True)  # noqa: E731
    try:
        products = build(neurons=neurons, progress=say)
        say("[3/3] ESP32 link, host build (g++)")
        exe = build_host()
    except BuildError as exc:
        raise UserError(f"--firmware {args.firmware}: {exc}") from None
    chip = SimulatedMega(products.elf, products.runner, own_group=True)
    esp32_id = f"{args.robot_id}-esp32"
    link = Esp32Link(exe, esp32_id, args.esp32_port, token, host=args.esp32_host, api=args.esp32_api)
    board = _Board(chip, link, args.robot_id)

    def factory(controller_id, params, control_dt_s, gains=None, torque_limit_nm=None):
        ctrl = ChipController(chip, controller_id, params, control_dt_s, gains=gains,
                              torque_limit_nm=torque_limit_nm, goal=lambda: nav.navigator.goal,
                              i2c_sink=link.feed, on_board_lost=board.lost)
        board.controllers.append(ctrl)
        del board.controllers[:-1]
        return ctrl

    try:
        nav.use_controller_factory(factory)
    except (ChipError, GainError) as exc:
        board.close()
        raise UserError(f"--firmware {args.firmware}: {exc}") from None
    say(f"the law ({nav.controller_id}) runs on the simulated ATmega2560 at {nav.control_dt_s * 1e3:g} ms; its "
        f"telemetry goes over I2C to the ESP32, which posts to http://{args.esp32_host}:{args.esp32_port} "
        f"as {esp32_id}")
    return board
