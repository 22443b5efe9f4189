"""What many tests need: free loopback ports, waiting for a condition with a time-out, stopping a child
process, and an ASGI app served by uvicorn on a free loopback port."""

from __future__ import annotations

import itertools
import os
import random
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

#: the ports tests hand to servers they start: below Linux's ephemeral range (32768-60999), so no outgoing
#: connection and no ``bind(port 0)`` of any process takes one between the check and the server's bind
PORT_RANGE = (20000, 32000)


def worker_port_range(worker: str | None = None, workers: int | None = None) -> range:
    """The ports of this test process: ``PORT_RANGE`` cut into one slice per pytest-xdist worker (``gw0``,
    ``gw1``, ... from ``PYTEST_XDIST_WORKER``) plus one for a run without workers, so two workers of one
    run never offer the same port."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "") if worker is None else worker
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")) if workers is None else workers
    slot = int(worker[2:]) + 1 if worker.startswith("gw") else 0
    size = (PORT_RANGE[1] - PORT_RANGE[0]) // (workers + 1)
    return range(PORT_RANGE[0] + slot * size, PORT_RANGE[0] + (slot + 1) * size)


_PORTS = worker_port_range()
# a random start, so test runs of other checkouts on the same machine rarely walk the same ports in step
_NEXT = itertools.cycle(range(len(_PORTS)))
for _ in range(random.randrange(len(_PORTS))):
    next(_NEXT)
_LOCK = threading.Lock()


def _bindable(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:  # no SO_REUSEADDR: a TIME_WAIT port is skipped
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_ports(n: int) -> list[int]:
    """``n`` distinct ports of this worker's slice (:func:`worker_port_range`) that are free on 127.0.0.1 now;
    each port is offered once per cycle through the slice."""
    out: list[int] = []
    with _LOCK:
        for _ in range(len(_PORTS)):
            port = _PORTS[next(_NEXT)]
            if port not in out and _bindable(port):
                out.append(port)
                if len(out) == n:
                    return out
    raise RuntimeError(f"fewer than {n} free ports in {_PORTS}")


def free_port() -> int:
    """One free TCP port on 127.0.0.1 from this worker's slice (:func:`free_ports`)."""
    return free_ports(1)[0]


def terminate(proc: subprocess.Popen, timeout_s: float = 15.0) -> None:
    """Ask a child process to stop (SIGTERM); kill it if it has not exited within ``timeout_s``."""
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def wait_for(predicate: Callable[[], T], timeout_s: float = 10.0, what: str = "condition",
             interval_s: float = 0.02) -> T:
    """Call ``predicate`` until it returns something truthy and return that; AssertionError after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(interval_s)


async def wait_for_async(predicate: Callable[[], T], timeout_s: float = 10.0, what: str = "condition",
                         interval_s: float = 0.02) -> T:
    """:func:`wait_for` inside a coroutine: the event loop keeps running between the calls of ``predicate``."""
    import asyncio

    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        await asyncio.sleep(interval_s)


class AppServer:
    """Run an ASGI app with :func:`backend.http11.build_config` (the service's Title-Case HTTP protocol) on a free 127.0.0.1 port
    in a thread; a context manager."""

    def __init__(self, app, **kwargs) -> None:
        import uvicorn

        from backend.http11 import build_config

        self.app = app
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        kwargs.setdefault("log_level", "warning")
        self.server = uvicorn.Server(build_config(app, "127.0.0.1", self.port, **kwargs))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> AppServer:
        self.thread.start()
        wait_for(lambda: self.server.started or not self.thread.is_alive(), 20, "uvicorn to start")
        if not self.server.started:
            raise RuntimeError("uvicorn did not start")
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(15)
        self.sock.close()

    def __enter__(self) -> AppServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def local_zenoh(directory, robot_ids):
    """The installation's zenoh credentials in ``directory`` (zenohsec.local) with ``robot_ids`` registered:
    the :class:`zenohsec.config.ZenohSecurity` of a session standing in for the service (its users file and
    access control), and the environment that makes ``abhsmc robot`` use them."""
    from zenohsec import config as zc
    from zenohsec.local import ENV_LOCAL_DIR, LocalCredentials

    creds = LocalCredentials(directory)
    creds.ensure(list(robot_ids))
    robots = zc.robot_ids_of_users(list(creds.users()), zc.DEFAULT_SERVICE_USER)
    security = zc.load_security(user=zc.DEFAULT_SERVICE_USER, password_file=creds.password_file(zc.DEFAULT_SERVICE_USER),
                                users_file=creds.users_file).with_access_control(zc.service_access_control(robots))
    return security, {ENV_LOCAL_DIR: str(directory)}


__all__ = ["AppServer", "free_port", "free_ports", "local_zenoh", "terminate", "wait_for", "wait_for_async",
           "worker_port_range"]
