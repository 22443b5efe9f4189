"""``abhsmc demo``: the service and N simulated robots on this machine, zenoh peer-to-peer on loopback.

Everything runs as child processes of this command (``abhsmc serve`` and ``abhsmc robot`` each), on
explicit loopback endpoints chosen free at start; Ctrl-C (or SIGTERM) stops them all and waits for
them (SIGKILL after a timeout): the robots first, so their final status and the samples an ESP32 still
buffers reach a service that is still running, then the service. Each child is also told to stop if
this process dies.

The robots share one simulated world (``--fleet``, :mod:`robot.fleet`): each is a moving obstacle of
its footprint in the others' lidar and costmap; robot ``k`` starts beside the world's start and drives
to a goal beside the world's goal (:func:`nav.simworld.fleet_world`).

A child that exits on its own is started again after 1, 2, 4, ... s (at most 30 s; back to 1 s after
a run of 30 s), with one console line naming it, its exit code and the next attempt. A restarted robot
is told so (``--restart-count``, ``--last-exit-code``) and reports a ``restarted`` event, stored and
streamed like every robot event; it starts from where it stood and applies again the user's commands
its previous process had accepted (``--journal``, :mod:`robot.restore`: controller, gains, obstacles,
the last goal), reported in one ``restored`` event. The database is checked before anything starts: an unusable one ends
the demo with one line and exit status 3, as ``abhsmc serve`` does; so does a service that exits with 3.
"""

from __future__ import annotations

import argparse
import math

DEFAULT_WORLD = "examples/worlds/paper_experiment.yaml"
#: the world of --firmware mega2560: the paper's experiment at the board's 50 Hz
FIRMWARE_WORLD = "examples/worlds/paper_experiment_mega2560.yaml"


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0) or math.isinf(v):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return v


def _robots(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--robots takes a whole number, got {text!r}") from None
    if not 1 <= n <= 20:
        raise argparse.ArgumentTypeError(f"--robots must be between 1 and 20, got {n}")
    return n


def _port(text: str) -> int:
    try:
        p = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--port takes a port number, got {text!r}") from None
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"--port must be 0..65535 (0 = any free port), got {p}")
    return p


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = ("exit status: 0 stopped, 1 the service kept failing, 2 bad option, 3 the data store is "
                     "unusable (database corrupt or read-only, data directory not writable)")
    parser.add_argument("--host", default="127.0.0.1", help="HTTP bind address of the service (default 127.0.0.1)")
    parser.add_argument("--port", type=_port, default=8000, help="HTTP port of the dashboard (default 8000; 0 = any free)")
    parser.add_argument("--data-dir", default="abhsmc-data",
                        help="directory of the SQLite database (default ./abhsmc-data, created if missing)")
    parser.add_argument("--robots", type=_robots, default=1, metavar="N", help="number of simulated robots (default 1)")
    parser.add_argument("--speed", type=_positive_float, default=1.0, metavar="K",
                        help="simulate K times faster than real time (default 1)")
    parser.add_argument("--world", default=None, metavar="WORLD.yaml",
                        help=f"world file of every robot (default {DEFAULT_WORLD} of the repository)")
    parser.add_argument("--no-auto-goals", action="store_true",
                        help="robots wait for a goal from the page instead of driving to the world's goal and back "
                             "(in a mapping world: round its mapping.route, the map growing on the page)")
    parser.add_argument("--ros2-router", default=None, metavar="EP",
                        help="also watch the ROS 2 robots of an rmw_zenoh system: the service dials its zenoh "
                             "router at this endpoint (e.g. tcp/127.0.0.1:7447) and runs its ROS 2 bridge "
                             "(ABHSMC_ROS2_* settings apply; docs/ecosystem.md)")
    parser.add_argument("--firmware", choices=("mega2560",), default=None,
                        help="the robots' law runs in the Mega 2560 firmware on a simulated ATmega2560, and its "
                             "telemetry goes over I2C to the ESP32 link, which posts it as robot<N>-esp32 "
                             f"(abhsmc robot --firmware; default world {FIRMWARE_WORLD}, docs/firmware.md)")
    parser.add_argument("--stop-timeout", type=_positive_float, default=10.0, metavar="S",
                        help="on exit, wait this long for the robots, then as long for the service, before killing "
                             "them (default 10 s)")


FOXGLOVE_HINT = "Foxglove app: Open connection > Foxglove WebSocket; layout examples/foxglove/abhsmc-layout.json"


def foxglove_line(info: dict | None, why_unknown: str = "") -> str:
    """The demo's ``foxglove:`` line from the service's ``GET /api/foxglove`` answer (``info``): the address
    the server really listens on, or why there is none (disabled, refused to start, not asked).

    The service knows the bound port (with ``ABHSMC_FOXGLOVE_PORT=0`` the system picks one) and why a start
    failed (port in use, a viewer token without ``ABHSMC_FOXGLOVE_ALLOW_UNAUTHENTICATED``); the demo only
    repeats it. ``info`` None: the service could not be asked (``why_unknown`` says why).
    """
    if info is None:
        return f"unknown ({why_unknown or 'the service did not say'}; GET /api/foxglove tells)"
    if info.get("running") and info.get("url"):
        return f"{info['url']}  ({FOXGLOVE_HINT})"
    error = info.get("error")
    if error:
        return f"not running: {error}"
    return "disabled (ABHSMC_FOXGLOVE_ENABLED=false; set it to true to serve live data to the Foxglove app)"


def foxglove_status(base_url: str, token: str, timeout_s: float = 5.0) -> str:
    """:func:`foxglove_line` of the service at ``base_url`` (asked with ``token``, which may read)."""
    import json
    import urllib.error
    import urllib.request

    req = urllib.request.Request(base_url.rstrip("/") + "/api/foxglove",
                                 headers={"Authorization": f"Bearer {token}"})
    try:
        with urllib.request.urlopen(req, timeout=timeout_s) as resp:
            info = json.loads(resp.read())
    except urllib.error.HTTPError as exc:
        if exc.code == 404:  # the service runs without its Foxglove adapter
            return foxglove_line({"running": False, "error": None})
        return foxglove_line(None, f"GET /api/foxglove answered {exc.code}")
    except (urllib.error.URLError, OSError, ValueError) as exc:
        return foxglove_line(None, f"GET /api/foxglove failed: {exc}")
    return foxglove_line(info if isinstance(info, dict) else None, "GET /api/foxglove answered no object")


def _wait_http(url: str, launcher, service, timeout_s: float) -> None:
    import time
    import urllib.error
    import urllib.request

    from abhsmc.errors import EXIT_DATA_STORE, UserError

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        code = service.last_exit if service.proc is None else service.proc.poll()
        if service.proc is None or code is not None:
            raise UserError("the service (abhsmc serve) exited during start-up; its messages are above",
                            exit_code=EXIT_DATA_STORE if code == EXIT_DATA_STORE else 2)
        try:
            with urllib.request.urlopen(url, timeout=1.0) as resp:
                if resp.status < 500:
                    return
        except urllib.error.HTTPError as exc:
            if exc.code < 500:
                return
        except (urllib.error.URLError, OSError):
            pass
        time.sleep(0.2)
    raise UserError(f"the service did not answer on {url} within {timeout_s:.0f} s")


def _check_data_store(data_dir) -> None:
    """Open and close the service's database once (with the quick integrity check the service runs too), so an
    unusable one is one line and exit status 3 before any process starts
    (:class:`backend.core.storage.StorageUnusable`)."""
    from abhsmc.errors import EXIT_DATA_STORE, UserError
    from backend.core.settings import DB_FILENAME
    from backend.core.storage import SqliteStorage, StorageUnusable

    try:
        SqliteStorage(data_dir / DB_FILENAME, integrity_check="quick").close()
    except StorageUnusable as exc:
        raise UserError(str(exc), exit_code=EXIT_DATA_STORE) from None


def _build_boards() -> None:
    """Build the firmware, the simavr runner and the ESP32 host build once, before the robots start (each
    robot's own build then finds them done); a missing toolchain is named with its install line."""
    import sys

    from abhsmc.errors import UserError
    from pil.build import BuildError, build
    from pil.esp32 import build_host

    try:
        build(progress=lambda m: print(f"demo: {m}", file=sys.stderr, flush=True))
        build_host()
    except BuildError as exc:
        raise UserError(f"--firmware: {exc}") from None


def _check_room(world, n: int) -> None:
    """Refuse, before anything starts, a world without room for ``n`` robots side by side
    (:func:`nav.simworld.fleet_world`), which every robot process would otherwise refuse on its own."""
    from abhsmc.errors import UserError
    from nav.simworld import fleet_world
    from nav.world import load_world, load_world_map

    try:
        w = load_world(world)
        fleet_world(w, load_world_map(w), n - 1, n)
    except (ValueError, OSError) as exc:
        raise UserError(f"--robots {n} in {world}: {exc}") from None


def _restart_args(info) -> list[str]:
    """What a restarted robot is told, so it reports the ``restarted`` event."""
    return ["--restart-count", str(info.restart), "--last-exit-code", str(info.exit_code)]


def run(args: argparse.Namespace) -> int:
    import os
    import secrets
    import shutil
    import signal
    import sys
    import tempfile
    import threading
    from pathlib import Path

    from abhsmc.errors import EXIT_DATA_STORE, UserError
    from abhsmc.launcher import Launcher, free_ports, port_is_free

    repo = Path(__file__).resolve().parents[2]
    world = Path(args.world) if args.world else repo / (FIRMWARE_WORLD if args.firmware else DEFAULT_WORLD)
    if not world.is_file():
        raise UserError(f"--world: file {world} not found (e.g. {DEFAULT_WORLD})")
    world = world.resolve()
    if args.robots > 1:
        _check_room(world, args.robots)
    data_dir = Path(args.data_dir).expanduser().resolve()
    _check_data_store(data_dir)
    if args.firmware:
        _build_boards()

    probe_host = "127.0.0.1" if args.host in ("0.0.0.0", "::", "") else args.host
    n = args.robots
    zports = free_ports(n + 1)
    http_port = args.port
    if http_port == 0:
        http_port = free_ports(1)[0]
    elif not port_is_free(args.host, http_port):
        raise UserError(f"--port {http_port}: the port is in use on {args.host}; choose another (--port 0 = any free)")

    svc_ep = f"tcp/127.0.0.1:{zports[0]}"
    robot_eps = [f"tcp/127.0.0.1:{p}" for p in zports[1:]]
    ros2_eps = []
    if args.ros2_router:
        from zenohsec.config import validate_endpoint

        try:
            ros2_eps = [validate_endpoint(args.ros2_router.strip())]
        except ValueError as exc:
            raise UserError(f"--ros2-router: {exc}") from None
    control_token = os.environ.get("ABHSMC_CONTROL_TOKEN") or secrets.token_urlsafe(18)
    ingest_token = os.environ.get("ABHSMC_INGEST_TOKEN") or secrets.token_urlsafe(18)

    from zenohsec.local import ENV_LOCAL_DIR, ENV_OPEN_LOOPBACK, LocalCredentials

    rids = [f"robot{i + 1}" for i in range(n)]
    # zenoh closed on loopback too: credentials of this run only, the service's users file lists its robots.
    # rmw_zenoh nodes carry no credentials, so watching a ROS 2 system needs an open loopback (said below)
    open_loopback = bool(ros2_eps)
    secrets_dir = None
    if not open_loopback:
        secrets_dir = Path(tempfile.mkdtemp(prefix="abhsmc-demo-zenoh-"))
        LocalCredentials(secrets_dir).ensure(rids)
    env = dict(os.environ)
    env.update(
        ABHSMC_CONTROL_TOKEN=control_token,
        ABHSMC_INGEST_TOKEN=ingest_token,
        ABHSMC_ZENOH_MODE="peer",
        ABHSMC_ZENOH_LISTEN=svc_ep,
        PYTHONUNBUFFERED="1",
    )
    for name in ("ABHSMC_ZENOH_USER", "ABHSMC_ZENOH_PASSWORD", "ABHSMC_ZENOH_PASSWORD_FILE", "ABHSMC_ZENOH_USERS_FILE"):
        env.pop(name, None)
    if open_loopback:
        # the service also dials every robot: whichever side comes back first re-links the pair
        env.update(ABHSMC_ZENOH_CONNECT=",".join(robot_eps + ros2_eps), ABHSMC_ROS2_ENABLED="true")
        env[ENV_OPEN_LOOPBACK] = "true"
    else:
        env[ENV_LOCAL_DIR] = str(secrets_dir)
        env.pop("ABHSMC_ZENOH_CONNECT", None)
    py = [sys.executable, "-m", "abhsmc.cli"]
    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    launcher = Launcher(log=lambda m: print(f"demo: {m}", file=sys.stderr, flush=True))
    state_dir = None
    robots: list = []
    try:
        service = launcher.start(
            "service",
            [*py, "serve", "--host", args.host, "--port", str(http_port), "--data-dir", str(data_dir)],
            env=env, restart=True, final_codes=(EXIT_DATA_STORE,),
        )
        robot_env = {k: v for k, v in env.items() if not k.startswith("ABHSMC_ZENOH_")}
        if open_loopback:
            robot_env[ENV_OPEN_LOOPBACK] = "true"
        else:
            robot_env[ENV_LOCAL_DIR] = str(secrets_dir)
        # one simulated world for all robots (each an obstacle in the others' lidar), and each robot's
        # accepted commands, which a restarted robot gets back
        from robot.fleet import create_fleet_file

        state_dir = Path(tempfile.mkdtemp(prefix="abhsmc-demo-world-"))
        fleet_file = create_fleet_file(state_dir / "fleet.bin", n)
        for i, rid in enumerate(rids):
            # a robot with credentials listens nowhere: it dials the service (and dials again after a restart)
            listen = ["--zenoh-listen", robot_eps[i]] if open_loopback else []
            argv = [*py, "robot", "--world", str(world), "--id", rid, "--speed", f"{args.speed:g}",
                    "--seed", str(i), *listen, "--zenoh-connect", svc_ep,
                    "--fleet", str(fleet_file), "--fleet-slot", str(i), "--journal", str(state_dir / f"{rid}.json")]
            if not args.no_auto_goals:
                argv.append("--auto-goals")
            if args.firmware:
                argv += ["--firmware", args.firmware, "--esp32-host", probe_host, "--esp32-port", str(http_port)]
            # exit status 2 is a bad option or file: the same command line would fail the same way
            robots.append(launcher.start(rid, argv, env=robot_env, restart=True, give_up_after=None,
                                         final_codes=(2,), restart_args=_restart_args))
        url = f"http://{probe_host}:{http_port}/"
        _wait_http(url, launcher, service, timeout_s=90.0)
        foxglove = foxglove_status(url, control_token)
        print(
            "\nABHSMC demo is running\n"
            f"  dashboard:      {url}\n"
            f"  (token set):    {url}#token={control_token}\n"
            f"  control token:  {control_token}   (goal, gains, controller, obstacles: paste it under 'Control token')\n"
            f"  ingest token:   {ingest_token}   (robots/ESP32 posting telemetry over HTTP)\n"
            f"  foxglove:       {foxglove}\n"
            f"  data directory: {data_dir}\n"
            f"  world:          {world} x{n} ({', '.join(r.name for r in robots)}), speed x{args.speed:g}\n"
            f"  zenoh (peer):   service {svc_ep}; "
            + (f"robots {', '.join(robot_eps)}; ROS 2 router {ros2_eps[0]} (ROS 2 bridge on); OPEN to every local "
               "process (rmw_zenoh nodes carry no credentials)" if open_loopback else
               f"closed: user/password and access control, credentials of this run in {secrets_dir}") + "\n"
            f"  processes:      service pid {service.pid}; "
            + ", ".join(f"{r.name} pid {r.pid}" for r in robots)
            + "\nPress Ctrl-C to stop.\n",
            flush=True,
        )
        announced = {c.name: 1 for c in launcher.children}
        while not stop.wait(0.2):
            launcher.poll()  # logs every exit and restart on one line
            if service.proc is None and not service.restart and service.next_start is None:
                if service.last_exit == EXIT_DATA_STORE:
                    print("demo: the service cannot use its data store (its message is above); stopping",
                          file=sys.stderr, flush=True)
                    return EXIT_DATA_STORE
                print("demo: the service keeps failing; stopping", file=sys.stderr, flush=True)
                return 1
            for child in launcher.children:
                if child.proc is not None and announced.get(child.name) != len(child.starts):
                    announced[child.name] = len(child.starts)
                    print(f"demo: {child.name} restarted (pid {child.pid})", flush=True)
        print("demo: stopping…", file=sys.stderr, flush=True)
        return 0
    finally:
        # the robots first, while the service still takes their final status (and an ESP32's buffer)
        launcher.stop_all(timeout_s=args.stop_timeout, first=robots)
        for s, h in old.items():
            signal.signal(s, h)
        if secrets_dir is not None:
            shutil.rmtree(secrets_dir, ignore_errors=True)
        if state_dir is not None:
            shutil.rmtree(state_dir, ignore_errors=True)
