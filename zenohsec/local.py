"""Credentials generated per installation, so zenoh on loopback is closed by default too.

Without them any process on the machine could dial ``tcp/127.0.0.1:7447``, command a robot and store
forged telemetry. ``abhsmc serve``, ``abhsmc robot`` (and ``abhsmc demo``, with a directory of its own per
run) therefore use the user/password authentication and the access control of a network deployment on
loopback as well, with credentials kept in one directory of the user's (:func:`default_directory`):

* ``users.txt`` — ``user:password`` lines: the service (``abhsmc-service``) and every robot id registered so
  far (the service's users file; its access control gives robot ``R`` the keys ``robots/R/**`` only);
* ``<user>.password`` — each one's password (32 random URL-safe characters);

the directory mode 0700, the files 0600. A robot id is registered when it is first used (``abhsmc robot
--id R`` adds it); a service started before that does not know it yet and must be restarted (zenoh reads
its users file when the session opens), which the robot says in one line. An open loopback is a choice:
``ABHSMC_ZENOH_OPEN_LOOPBACK=true`` (``--zenoh-open-loopback`` of ``abhsmc robot``), printed at start-up.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import secrets
from collections.abc import Iterable, Iterator
from pathlib import Path

from zenohsec.config import DEFAULT_SERVICE_USER, read_secret_file, read_users_file, validate_user

#: environment variable naming the directory of the local credentials
ENV_LOCAL_DIR = "ABHSMC_ZENOH_LOCAL_DIR"
#: environment variable that opens zenoh on loopback to every local process
ENV_OPEN_LOOPBACK = "ABHSMC_ZENOH_OPEN_LOOPBACK"
#: robot ids registered whenever the directory is created: the default id of ``abhsmc robot``
DEFAULT_ROBOTS = ("robot1",)


def default_directory(environ: dict | os._Environ | None = None) -> Path:
    """``$ABHSMC_ZENOH_LOCAL_DIR``, else ``$XDG_DATA_HOME/abhsmc/zenoh-local`` (``~/.local/share/...``)."""
    env = os.environ if environ is None else environ
    if env.get(ENV_LOCAL_DIR):
        return Path(env[ENV_LOCAL_DIR]).expanduser()
    base = Path(env.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    return base / "abhsmc" / "zenoh-local"


def open_loopback_requested(environ: dict | os._Environ | None = None) -> bool:
    """True when ``ABHSMC_ZENOH_OPEN_LOOPBACK`` is ``true``/``1``/``yes``."""
    env = os.environ if environ is None else environ
    return str(env.get(ENV_OPEN_LOOPBACK, "")).strip().lower() in ("1", "true", "yes", "on")


class LocalCredentials:
    """The directory of one installation's (or one demo run's) zenoh credentials.

    Parameters
    ----------
    directory : path
        Created on first use (mode 0700; an existing one is tightened to 0700).
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory).expanduser()

    @property
    def users_file(self) -> Path:
        return self.directory / "users.txt"

    def password_file(self, user: str) -> Path:
        return self.directory / f"{validate_user(user)}.password"

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        try:
            self.directory.mkdir(parents=True, exist_ok=True, mode=0o700)
            os.chmod(self.directory, 0o700)
            lock = open(self.directory / ".lock", "a+")  # noqa: SIM115 - held for the block
        except OSError as exc:
            raise ValueError(f"cannot create the local zenoh credentials in {self.directory}: "
                             f"{exc.strerror or exc}; set {ENV_LOCAL_DIR} to a directory of yours") from None
        try:
            fcntl.flock(lock, fcntl.LOCK_EX)  # the service and robots may start at the same moment
            yield
        finally:
            lock.close()

    def _write_private(self, path: Path, text: str) -> None:
        tmp = path.with_name(path.name + ".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)

    def users(self) -> dict[str, str]:
        """The registered users and passwords (empty before the first use)."""
        return read_users_file(self.users_file) if self.users_file.is_file() else {}

    def ensure(self, robot_ids: Iterable[str] = ()) -> list[str]:
        """Create what is missing: the service's and each robot's password, the users file.

        Returns
        -------
        list of str
            The robot ids that were not registered before this call.
        """
        robot_ids = list(robot_ids)
        with self._locked():
            users = self.users()
            wanted = [DEFAULT_SERVICE_USER, *DEFAULT_ROBOTS, *robot_ids] if not users else \
                [DEFAULT_SERVICE_USER, *robot_ids]
            added = []
            for user in wanted:
                validate_user(user)
                if user not in users:
                    users[user] = secrets.token_urlsafe(24)
                    if user != DEFAULT_SERVICE_USER:
                        added.append(user)
                pw = self.password_file(user)
                if not pw.is_file() or read_secret_file(pw) != users[user]:
                    self._write_private(pw, users[user] + "\n")
            if added or not self.users_file.is_file():
                self._write_private(self.users_file, "".join(f"{u}:{p}\n" for u, p in users.items()))
            return [a for a in added if a in robot_ids]
