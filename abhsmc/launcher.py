"""Start, watch and stop a set of child processes without leaving orphans (used by ``abhsmc demo``).

* Every child is started with ``PR_SET_PDEATHSIG = SIGTERM`` (Linux), so it is told to stop even if
  the launcher itself is killed with SIGKILL.
* :meth:`Launcher.stop_all` sends SIGTERM to every child (in reverse start order), waits up to a
  timeout, then SIGKILLs what is left and reaps everything. The children passed as ``first`` are
  stopped (and waited for) before the others are told: the demo's robots say their last words (a final
  status, the samples an ESP32 still buffers) to a service that is still there.
* A child may be marked ``restart=True``: if it exits on its own it is started again after a back-off
  pause of 1, 2, 4, ... s (``backoff_first_s`` doubling up to ``backoff_max_s``), which starts again from
  the first pause once the child had run ``stable_s`` before exiting. Each restart is logged on one line
  (name, exit code, next attempt in N s). ``give_up_after`` stops restarting a child that exited that
  many times within a minute; ``final_codes`` are exit codes after which it is never restarted (the
  service's "data store unusable"). ``restart_args(info)`` adds options to the restarted command line
  (the demo tells a robot it was restarted, so it reports the event).
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal

PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except OSError:
        pass


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago (bind to port 0, read it back)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def free_ports(n: int, host: str = "127.0.0.1") -> list[int]:
    """``n`` distinct free ports (all sockets held open until every port is chosen)."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind((host, 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def port_is_free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
        return True


def describe_exit(code: int) -> str:
    """``"code 1"``, or ``"code -9 (killed by SIGKILL)"`` for a child ended by a signal."""
    if code < 0:
        try:
            return f"code {code} (killed by {signal.Signals(-code).name})"
        except ValueError:
            return f"code {code} (killed by signal {-code})"
    return f"code {code}"


@dataclass(frozen=True)
class RestartInfo:
    """Why and when a child is started again.

    Attributes
    ----------
    restart : int
        How many times the child has been restarted, this time included (1 = first restart).
    exit_code : int
        The previous process's exit code (negative: killed by that signal).
    delay_s : float
        Pause before this start [s].
    ran_s : float
        How long the previous process ran [s].
    """

    restart: int
    exit_code: int
    delay_s: float
    ran_s: float


@dataclass
class Child:
    name: str
    argv: list[str]
    env: dict[str, str]
    restart: bool = False
    proc: subprocess.Popen | None = None
    starts: list[float] = field(default_factory=list)
    next_start: float | None = None
    #: restarts after a crash since the last stable run (sets the back-off pause)
    streak: int = 0
    #: restarts in all (what a restarted process is told)
    restarts: int = 0
    give_up_after: int | None = None
    final_codes: frozenset[int] = frozenset()
    restart_args: Callable[[RestartInfo], list[str]] | None = None
    #: the pending restart (set when the child exited and is waiting out its pause)
    pending: RestartInfo | None = None
    #: the last exit code seen, None while it runs
    last_exit: int | None = None

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid


class Launcher:
    """A supervised group of child processes.

    Parameters
    ----------
    log : callable
        ``log(str)`` for one-line notices (default: stderr).
    max_restarts : int or None
        Default ``give_up_after`` of :meth:`start`: a ``restart=True`` child that exited more than this
        many times within 60 s is not restarted again (None = never give up).
    backoff_first_s, backoff_max_s : float
        The first pause before a restart [s], doubled after every further crash up to the cap [s].
    stable_s : float
        A child that ran at least this long before exiting starts its back-off again from the first
        pause [s].
    """

    def __init__(self, log: Callable[[str], None] | None = None, max_restarts: int | None = 5,
                 backoff_first_s: float = 1.0, backoff_max_s: float = 30.0, stable_s: float = 30.0):
        if not (0 < backoff_first_s <= backoff_max_s):
            raise ValueError(f"need 0 < backoff_first_s <= backoff_max_s, got {backoff_first_s}, {backoff_max_s}")
        self.children: list[Child] = []
        self.log = log or (lambda m: print(m, file=sys.stderr, flush=True))
        self.max_restarts = max_restarts
        self.backoff_first_s = float(backoff_first_s)
        self.backoff_max_s = float(backoff_max_s)
        self.stable_s = float(stable_s)

    def start(self, name: str, argv: Sequence[str], env: dict[str, str] | None = None,
              restart: bool = False, give_up_after: int | None | Literal["default"] = "default",
              final_codes: Iterable[int] = (),
              restart_args: Callable[[RestartInfo], list[str]] | None = None) -> Child:
        """Start ``argv`` as child ``name``; see the module doc for ``restart`` and the other options."""
        child = Child(name=name, argv=list(argv), env=dict(os.environ if env is None else env), restart=restart,
                      give_up_after=self.max_restarts if give_up_after == "default" else give_up_after,
                      final_codes=frozenset(final_codes), restart_args=restart_args)
        self.children.append(child)
        self._spawn(child, [])
        return child

    def _spawn(self, child: Child, extra: list[str]) -> None:
        # each child in a process group of its own: a Ctrl-C at the terminal (SIGINT to the whole foreground
        # group) reaches the launcher only, which stops the robots before the service (stop_all's ``first``);
        # the service, interrupted at the same moment, lost what a robot's ESP32 still buffered
        child.proc = subprocess.Popen([*child.argv, *extra], env=child.env, preexec_fn=_die_with_parent,
                                      stdin=subprocess.DEVNULL, process_group=0)
        child.starts.append(time.monotonic())
        child.next_start = None
        child.last_exit = None

    def backoff_s(self, streak: int) -> float:
        """Pause before the ``streak``-th restart in a row [s]: first, 2 first, 4 first, ... capped."""
        return min(self.backoff_max_s, self.backoff_first_s * 2.0 ** max(0, streak - 1))

    def poll(self) -> list[tuple[Child, int]]:
        """Reap children that exited; restart those marked ``restart`` when their pause is over.
        Returns ``[(child, code)]`` of the children that exited since the last call."""
        exited = []
        now = time.monotonic()
        for child in self.children:
            if child.proc is None:
                if child.next_start is not None and now >= child.next_start:
                    info = child.pending
                    extra = child.restart_args(info) if (child.restart_args and info) else []
                    self._spawn(child, extra)
                    child.pending = None
                continue
            code = child.proc.poll()
            if code is None:
                continue
            exited.append((child, code))
            child.proc = None
            child.last_exit = code
            ran_s = now - child.starts[-1]
            if not child.restart:
                continue
            if code in child.final_codes:
                self.log(f"{child.name} exited with {describe_exit(code)}; not restarting it (a restart "
                         "cannot help: see its message above)")
                child.restart = False
                continue
            recent = [t for t in child.starts if now - t < 60.0]
            if child.give_up_after is not None and len(recent) > child.give_up_after:
                self.log(f"{child.name} exited with {describe_exit(code)}, {len(recent)} times within a "
                         "minute; not restarting it")
                child.restart = False
                continue
            child.streak = 1 if ran_s >= self.stable_s else child.streak + 1
            child.restarts += 1
            delay = self.backoff_s(child.streak)
            child.pending = RestartInfo(restart=child.restarts, exit_code=code, delay_s=delay, ran_s=ran_s)
            child.next_start = now + delay
            self.log(f"{child.name} exited with {describe_exit(code)} after {ran_s:.1f} s; next attempt in "
                     f"{delay:g} s (restart {child.restarts})")
        return exited

    def running(self) -> list[Child]:
        return [c for c in self.children if c.proc is not None and c.proc.poll() is None]

    def stop_all(self, timeout_s: float = 10.0, first: Iterable[Child] = ()) -> None:
        """SIGTERM every child (last started first), wait up to ``timeout_s``, SIGKILL the rest, reap all.

        The children in ``first`` go through all of that (each group with its own ``timeout_s``) before
        the others are signalled."""
        for child in self.children:
            child.restart = False
            child.next_start = None
            child.pending = None
        early = [c for c in reversed(self.children) if any(c is f for f in first)]
        late = [c for c in reversed(self.children) if not any(c is f for f in early)]
        for group in (early, late):
            self._stop_group(group, timeout_s)

    def _stop_group(self, group: list[Child], timeout_s: float) -> None:
        for child in group:
            if child.proc is not None and child.proc.poll() is None:
                try:
                    child.proc.send_signal(signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout_s
        for child in group:
            if child.proc is None:
                continue
            try:
                child.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.log(f"{child.name} (pid {child.proc.pid}) did not stop within {timeout_s:.0f} s; killing it")
                child.proc.kill()
                child.proc.wait()
            child.proc = None
