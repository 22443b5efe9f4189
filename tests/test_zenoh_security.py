"""No stranger on the network can drive a robot over zenoh (docs/zenoh.md).

Real zenoh sessions on loopback with a throw-away CA, certificates and passwords made by
``examples/zenoh/make_credentials.py`` (the ``openssl`` command line tool):

* peer mode: a real ``abhsmc serve`` (TLS listener, users file, access control) and a real
  ``abhsmc robot`` process; three strangers — no credentials, robot1's user with a wrong password,
  and robot2's valid credentials — try to command robot1, to publish telemetry the service stores and to
  answer commands in a robot's place. None succeeds; the configured pair still works.
* client mode: the committed router configuration (``examples/zenoh/router.json5``) on a router session,
  the service's bridge and a robot session configured by the commands' own code.
* start-up refusals: non-loopback endpoints without credentials or without TLS, one line, no traceback.
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

zenoh = pytest.importorskip("zenoh")

from support import free_port, wait_for  # noqa: E402

from protocol import keys  # noqa: E402
from protocol.messages import CommandReply, ControllerCommand, Status, Telemetry  # noqa: E402
from zenohsec import config as zc  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
WORLD = "examples/worlds/paper_experiment.yaml"
CONTROL = "control-token-for-tests"
INGEST = "ingest-token-for-tests"
ROBOTS = ("robot1", "robot2", "robot3")  # robot3 is in the users file but never runs
#: x_m of every sample a stranger sends; no stored row may have it
FORGED_X_M = 777.0
#: x_m of robot2's samples under its own key: the positive control of the ACL test
OWN_X_M = 555.0


def _run_credentials(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(REPO / "examples/zenoh/make_credentials.py"), "--out", str(out),
         *(a for r in ROBOTS for a in ("--robot", r)), "--host", "localhost", "--host", "127.0.0.1", *extra],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )


@pytest.fixture(scope="module")
def creds(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("zenoh") / "secrets"
    done = _run_credentials(out)
    assert done.returncode == 0, done.stderr
    return out


def _password(creds: Path, user: str) -> str:
    return (creds / f"{user}.password").read_text().strip()


def _telemetry(x_m: float, seq: int) -> bytes:
    return Telemetry(seq=seq, t_robot_s=float(seq), t_wall_s=time.time(), x_m=x_m, y_m=0.0, theta_rad=0.0).to_bytes()


def _ok_replies(session, key: str, payload: bytes, timeout_s: float = 1.5) -> list[bytes]:
    return [r.ok.payload.to_bytes() for r in session.get(key, payload=payload, timeout=timeout_s) if r.ok is not None]


def _fake_reply(query) -> None:
    query.reply(query.key_expr, CommandReply.ok(fake=True).to_bytes())


# ------------------------------------------------------------------------------------------- credentials


def test_credentials_script_writes_private_files_that_verify(creds):
    from zenohsec.config import DEFAULT_SERVICE_USER

    names = sorted(p.name for p in creds.iterdir())
    sys.path.insert(0, str(REPO / "examples/zenoh"))
    try:
        import make_credentials
    finally:
        sys.path.pop(0)
    assert names == sorted([".gitignore", *make_credentials.output_files(ROBOTS, DEFAULT_SERVICE_USER)])
    assert (creds.stat().st_mode & 0o777) == 0o700
    for name in names:
        if name != ".gitignore":
            mode = 0o644 if name.endswith(".pem") else 0o600  # certificates are public, the rest is not
            assert ((creds / name).stat().st_mode & 0o777) == mode, name
    users = zc.read_users_file(creds / "users.txt")
    assert list(users) == [DEFAULT_SERVICE_USER, *ROBOTS]
    assert len(set(users.values())) == len(users) and all(len(p) == 32 for p in users.values())
    assert all(users[u] == _password(creds, u) for u in users)
    for cert in ("router", "service", "robot1"):
        done = subprocess.run(["openssl", "verify", "-CAfile", str(creds / "ca.pem"), str(creds / f"{cert}.pem")],
                              capture_output=True, text=True)
        assert done.returncode == 0 and done.stdout.strip().endswith(": OK"), done.stdout + done.stderr
    again = _run_credentials(creds)
    assert again.returncode != 0 and "already holds files" in again.stderr
    assert zc.read_users_file(creds / "users.txt") == users, "a refused run changes nothing"


# ------------------------------------------------------------------------------------------- peer mode


class Deployment:
    """A real `abhsmc serve` (TLS + users file + ACL) and a real `abhsmc robot` on a loopback TLS endpoint."""

    def __init__(self, tmp: Path, creds: Path):
        self.creds = creds
        self.endpoint = f"tls/127.0.0.1:{free_port()}"
        self.http_port = free_port()
        self.db = tmp / "abhsmc.sqlite3"
        env = {k: v for k, v in os.environ.items() if not k.startswith("ABHSMC_")}
        env.update(PYTHONUNBUFFERED="1", ABHSMC_CONTROL_TOKEN=CONTROL, ABHSMC_INGEST_TOKEN=INGEST,
                   ABHSMC_COMMAND_TIMEOUT_S="2")
        service_env = {**env, "ABHSMC_ZENOH_LISTEN": self.endpoint,
                       "ABHSMC_ZENOH_USERS_FILE": str(creds / "users.txt"),
                       "ABHSMC_ZENOH_TLS_ROOT_CA": str(creds / "ca.pem"),
                       "ABHSMC_ZENOH_TLS_CERT": str(creds / "service.pem"),
                       "ABHSMC_ZENOH_TLS_KEY": str(creds / "service.key")}
        self.service = subprocess.Popen(
            [sys.executable, "-m", "abhsmc.cli", "serve", "--port", str(self.http_port), "--data-dir", str(tmp)],
            cwd=REPO, env=service_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        # the robot's password from a file named by an option, its CA from the environment
        robot_env = {**env, "ABHSMC_ZENOH_TLS_ROOT_CA": str(creds / "ca.pem")}
        self.robot = subprocess.Popen(
            [sys.executable, "-m", "abhsmc.cli", "robot", "--world", WORLD, "--id", "robot1", "--speed", "1",
             "--zenoh-connect", self.endpoint, "--zenoh-password-file", str(creds / "robot1.password")],
            cwd=REPO, env=robot_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        self.http = httpx.Client(base_url=f"http://127.0.0.1:{self.http_port}", timeout=10.0)
        self.output: dict[str, list[str]] = {"service": [], "robot": []}
        for name, proc in (("service", self.service), ("robot", self.robot)):
            threading.Thread(target=self._read, args=(proc, self.output[name]), daemon=True).start()

    @staticmethod
    def _read(proc: subprocess.Popen, lines: list[str]) -> None:
        for raw in proc.stdout:
            lines.append(raw.decode(errors="replace").rstrip("\n"))

    def robot_status(self) -> dict | None:
        try:
            r = self.http.get("/api/robots/robot1")
        except httpx.TransportError:
            return None
        return r.json().get("status") if r.status_code == 200 else None

    def rows(self, where: str, *params) -> int:
        with sqlite3.connect(f"file:{self.db}?mode=ro", uri=True) as db:
            return db.execute(f"SELECT count(*) FROM telemetry WHERE {where}", params).fetchone()[0]

    def command(self, robot_id: str, controller_id: str) -> httpx.Response:
        return self.http.post(f"/api/robots/{robot_id}/controller", json={"controller_id": controller_id},
                              headers={"Authorization": f"Bearer {CONTROL}"})

    def close(self) -> str:
        self.http.close()
        for proc in (self.robot, self.service):
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return "\n".join(f"{name}: {line}" for name, lines in self.output.items() for line in lines)


@pytest.fixture(scope="module")
def deployment(tmp_path_factory, creds):
    d = Deployment(tmp_path_factory.mktemp("svc"), creds)
    try:
        wait_for(lambda: (d.robot_status() or {}).get("controller_id") == "abhsmc", 90,
                 "the service to receive robot1's status over TLS with credentials", interval_s=0.25)
        # the first control steps compile the navigation kernels (numba) unless they are cached
        wait_for(lambda: d.rows("robot_id = 'robot1' AND source = 'zenoh'") > 0, 180,
                 "robot1's telemetry to be stored", interval_s=0.5)
    except AssertionError:
        raise AssertionError(d.close()) from None
    yield d
    d.close()


def _stranger(endpoint: str, creds: Path, user: str | None, password: str | None):
    """A peer that knows the endpoint and the (public) CA certificate; it restrains itself in nothing."""
    security = zc.ZenohSecurity(user=user, password=password, tls_root_ca=str(creds / "ca.pem"))
    return zenoh.open(zc.make_config("peer", connect=[endpoint], security=security))


STRANGERS = {
    "no credentials": (None, None),
    "robot1 with a wrong password": ("robot1", "not-the-password"),
    "robot2's valid credentials": ("robot2", None),  # the real password of robot2, read from its file
}


def test_strangers_cannot_command_forge_telemetry_or_answer_commands(deployment):
    d = deployment
    sessions = {}
    try:
        for name, (user, password) in STRANGERS.items():
            if user == "robot2":
                password = _password(d.creds, "robot2")
            sessions[name] = _stranger(d.endpoint, d.creds, user, password)
        robot2 = sessions["robot2's valid credentials"]
        wait_for(lambda: len(robot2.info.peers_zid()) == 1, 10, "robot2 to be connected to the service")

        fakes = []
        for seq, (name, session) in enumerate(sessions.items()):
            # 1. command robot1 directly: nothing answers, robot1 does not switch
            replies = _ok_replies(session, keys.cmd_controller("robot1"),
                                  ControllerCommand(controller_id="bhsmc").to_bytes())
            assert replies == [], f"{name}: got replies from robot1: {replies}"
            # 2. publish telemetry as robot1 and as a robot nobody configured
            session.put(keys.telemetry("robot1"), _telemetry(FORGED_X_M, seq))
            session.put(keys.telemetry("intruder"), _telemetry(FORGED_X_M, seq))
            session.put(keys.status("intruder"), Status(nav_state="idle", heartbeat=True).to_bytes())
            # 3. offer to answer robot1's and robot3's commands
            fakes += [session.declare_queryable(f"{keys.PREFIX}/robot1/cmd/**", _fake_reply),
                      session.declare_queryable(f"{keys.PREFIX}/robot3/cmd/**", _fake_reply),
                      session.declare_queryable(f"{keys.PREFIX}/**", _fake_reply)]
        robot2.put(keys.telemetry("robot2"), _telemetry(OWN_X_M, 1))  # allowed: its own key

        # the positive control: robot2's own sample, sent after its forged ones, is stored ...
        wait_for(lambda: d.rows("robot_id = 'robot2' AND x_m = ?", OWN_X_M) == 1, 10, "robot2's own sample")
        # the others, opened before robot2, have tried for longer than robot2 took to connect and be stored
        for name in ("no credentials", "robot1 with a wrong password"):
            assert list(sessions[name].info.peers_zid()) == [], f"{name}: the service let it connect"
        # ... while nothing forged is, and the robot nobody configured is unknown
        assert d.rows("x_m = ?", FORGED_X_M) == 0
        assert d.rows("robot_id = 'intruder'") == 0
        assert d.http.get("/api/robots/intruder").status_code == 404
        assert d.rows("robot_id = 'robot1' AND source = 'zenoh'") > 0, "robot1's real telemetry is stored"

        # robot1 did not act on any stranger's command (its status, re-sent every second, says so)
        since = time.time()
        wait_for(lambda: (d.robot_status() or {}).get("t_wall_s", 0) > since + 0.5, 10, "a fresh status")
        assert d.robot_status()["controller_id"] == "abhsmc"

        # robot3 (configured, not running): known from one sample it sent over zenoh with its own credentials
        # (a robot known from HTTP is commanded through its mailbox, not over zenoh), then gone: the
        # service's command gets no fake reply but a timeout
        robot3 = _stranger(d.endpoint, d.creds, "robot3", _password(d.creds, "robot3"))
        try:
            wait_for(lambda: len(robot3.info.peers_zid()) == 1, 10, "robot3 to be connected to the service")
            robot3.put(keys.telemetry("robot3"), _telemetry(OWN_X_M, 1))
            wait_for(lambda: d.rows("robot_id = 'robot3' AND source = 'zenoh'") == 1, 10, "robot3's sample")
        finally:
            robot3.close()
        r = d.command("robot3", "bhsmc")
        assert r.status_code == 504, r.text

        # the configured pair still works, with the strangers' queryables still declared
        r = d.command("robot1", "bhsmc")
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["accepted"] is True and body["detail"]["controller_id"] == "bhsmc", body
        assert "fake" not in body["detail"]
        wait_for(lambda: (d.robot_status() or {}).get("controller_id") == "bhsmc", 10, "robot1 to switch")
        for q in fakes:
            q.undeclare()
    finally:
        for s in sessions.values():
            s.close()


def test_service_and_robot_start_lines_say_how_zenoh_is_protected(deployment):
    (service,) = [ln for ln in deployment.output["service"] if ln.startswith("abhsmc serve: zenoh ")]
    assert service == f"abhsmc serve: zenoh peer {deployment.endpoint}; users file, TLS, access control (9 rules)"
    (robot,) = [ln for ln in deployment.output["robot"] if ln.startswith("robot robot1: world")]
    assert robot.endswith(f"listen=[] connect=['{deployment.endpoint}']; user robot1, TLS, access control (3 rules)")


# ------------------------------------------------------------------------------------------ client mode


def _router_file_config(creds: Path, endpoint: str):
    """The committed router.json5 with the test's endpoint and files in place of the container's."""
    text = (REPO / "examples/zenoh/router.json5").read_text()
    conf = zenoh.Config.from_json5(text)
    for key, value in {"listen/endpoints": [endpoint],
                       "transport/auth/usrpwd/dictionary_file": str(creds / "users.txt"),
                       "transport/link/tls/root_ca_certificate": str(creds / "ca.pem"),
                       "transport/link/tls/listen_certificate": str(creds / "router.pem"),
                       "transport/link/tls/listen_private_key": str(creds / "router.key")}.items():
        conf.insert_json5(key, json.dumps(value))
    return conf


def test_router_config_enforces_the_acl_in_client_mode(creds, tmp_path):
    import argparse

    from abhsmc.commands.robot import robot_security
    from backend.core.bridge import ZenohBridge
    from backend.core.settings import Settings

    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = zenoh.open(_router_file_config(creds, endpoint))
    opened = [router]
    try:
        received: list[tuple[str, bytes]] = []
        settings = Settings(data_dir=tmp_path, zenoh_mode="client", zenoh_connect=[endpoint],
                            zenoh_password_file=creds / "abhsmc-service.password",
                            zenoh_tls_root_ca=creds / "ca.pem", command_timeout_s=1.5)
        bridge = ZenohBridge(settings, lambda batch, source: received.extend(batch))
        bridge.start()
        opened.append(bridge)
        # robot1 as `abhsmc robot --id robot1` configures itself: password file, CA, its own ACL
        args = argparse.Namespace(robot_id="robot1", zenoh_user=None, zenoh_tls_cert=None, zenoh_tls_key=None,
                                  zenoh_password_file=str(creds / "robot1.password"),
                                  zenoh_tls_root_ca=str(creds / "ca.pem"))
        robot = zenoh.open(zc.make_config("client", connect=[endpoint], security=robot_security(args, environ={})))
        opened.append(robot)
        commands: list[bytes] = []

        def answer(query):
            commands.append(query.payload.to_bytes())
            query.reply(query.key_expr, CommandReply.ok(controller_id="bhsmc").to_bytes())

        robot_q = robot.declare_queryable(f"{keys.PREFIX}/robot1/cmd/**", answer)

        # strangers: without credentials the router refuses the connection; robot2 is in the users file
        # but the committed router configuration has no rules for it (default deny)
        for user in (None, "robot1"):
            sec = zc.ZenohSecurity(user=user, password=None if user is None else "wrong",
                                   tls_root_ca=str(creds / "ca.pem"))
            with pytest.raises(zenoh.ZError):
                zenoh.open(zc.make_config("client", connect=[endpoint], security=sec))
        robot2 = zenoh.open(zc.make_config("client", connect=[endpoint], security=zc.ZenohSecurity(
            user="robot2", password=_password(creds, "robot2"), tls_root_ca=str(creds / "ca.pem"))))
        opened.append(robot2)
        fake = robot2.declare_queryable(f"{keys.PREFIX}/robot3/cmd/**", _fake_reply)

        wait_for(lambda: (robot.put(keys.telemetry("robot1"), _telemetry(1.0, 1)), received)[1], 10,
                 "robot1's sample through the router")
        robot2.put(keys.telemetry("robot1"), _telemetry(FORGED_X_M, 2))
        robot2.put(keys.telemetry("robot2"), _telemetry(FORGED_X_M, 3))
        assert _ok_replies(robot2, keys.cmd_controller("robot1"), b'{"controller_id":"bhsmc"}') == []
        reply = bridge.command("robot1", keys.CMD_CONTROLLER, ControllerCommand(controller_id="bhsmc"), 2.0)
        assert reply.accepted and reply.detail == {"controller_id": "bhsmc"}
        assert len(commands) == 1, "only the service's command reached robot1"
        from backend.core.errors import RobotTimeout

        with pytest.raises(RobotTimeout):
            bridge.command("robot3", keys.CMD_CONTROLLER, ControllerCommand(controller_id="bhsmc"), 1.0)
        robot.put(keys.telemetry("robot1"), _telemetry(2.0, 4))  # a marker after robot2's forgeries
        wait_for(lambda: any(Telemetry.from_bytes(p).x_m == 2.0 for _, p in received), 10, "the marker")
        assert [Telemetry.from_bytes(p).x_m for k, p in received if k.endswith("/telemetry")].count(FORGED_X_M) == 0
        fake.undeclare()
        robot_q.undeclare()
    finally:
        for item in reversed(opened):
            item.close()


def test_committed_router_config_is_the_generated_one():
    sys.path.insert(0, str(REPO / "examples/zenoh"))
    try:
        import make_credentials
    finally:
        sys.path.pop(0)
    committed = (REPO / "examples/zenoh/router.json5").read_text()
    assert committed == make_credentials.router_config_text(["robot1"], zc.DEFAULT_SERVICE_USER)


# ---------------------------------------------------------------------------------- start-up refusals


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--zenoh-mode", "client", "--zenoh-connect", "tcp/10.0.0.2:7447"],
         "plain tcp there can be read and forged by anybody on the network; use tls/10.0.0.2:7447 with "
         "ABHSMC_ZENOH_TLS_ROOT_CA"),
        (["--zenoh-mode", "client", "--zenoh-connect", "tls/router.lan:7447"],
         "is not on loopback and no zenoh credentials are set: set ABHSMC_ZENOH_USER and ABHSMC_ZENOH_PASSWORD_FILE"),
        (["--zenoh-listen", "tcp/0.0.0.0:7448"], "tcp/0.0.0.0:7448 (listen) is not on loopback"),
        (["--zenoh-user", "robot2"], "zenoh user 'robot2' is not the robot id 'robot1'"),
        (["--zenoh-password-file", "/nonexistent/robot1.password"], "cannot read the zenoh password file"),
    ],
)
def test_robot_refuses_unsafe_zenoh_settings_in_one_line(argv, expected, capsys, monkeypatch):
    from abhsmc import cli

    for name in list(os.environ):
        if name.startswith("ABHSMC_"):
            monkeypatch.delenv(name)
    monkeypatch.chdir(REPO)
    code = cli.main(["robot", "--world", WORLD, "--id", "robot1", *argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("abhsmc robot: error: zenoh settings: ") and expected in err, err


def test_robot_with_credentials_on_a_tls_endpoint_is_accepted_and_does_not_listen(creds):
    import argparse

    from abhsmc.commands.robot import robot_security

    args = argparse.Namespace(robot_id="robot1", zenoh_user=None, zenoh_password_file=None, zenoh_tls_cert=None,
                              zenoh_tls_key=None, zenoh_tls_root_ca=None)
    env = {"ABHSMC_ZENOH_PASSWORD": "secret-from-env", "ABHSMC_ZENOH_TLS_ROOT_CA": str(creds / "ca.pem")}
    security = robot_security(args, environ=env)
    assert security.user == "robot1" and security.password == "secret-from-env"
    assert "secret-from-env" not in repr(security)
    d = zc.make_config_dict("client", connect=["tls/router.lan:7447"], security=security)
    assert d["transport/auth/usrpwd/user"] == "robot1"
    assert d["transport/link/tls/root_ca_certificate"] == str((creds / "ca.pem").resolve())
    assert d["scouting/gossip/enabled"] is False
    assert d["access_control"] == zc.robot_access_control("robot1")
    peer = zc.make_config_dict("peer", connect=["tls/192.168.1.5:7447"], security=security)
    assert peer["listen/endpoints"] == [], "a robot with credentials accepts no connection"


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({"ABHSMC_ZENOH_LISTEN": "tcp/0.0.0.0:7447"},
         "zenoh endpoint tcp/0.0.0.0:7447 (listen) is not on loopback: plain tcp there can be read and forged"),
        ({"ABHSMC_ZENOH_LISTEN": "tls/0.0.0.0:7447"},
         "no zenoh users file says who may connect: set ABHSMC_ZENOH_USERS_FILE"),
        ({"ABHSMC_ZENOH_MODE": "client", "ABHSMC_ZENOH_CONNECT": "tls/zenoh:7447"},
         "no zenoh credentials are set: set ABHSMC_ZENOH_USER and ABHSMC_ZENOH_PASSWORD_FILE"),
        ({"ABHSMC_ZENOH_PASSWORD": "x", "ABHSMC_ZENOH_PASSWORD_FILE": "/etc/hostname"},
         "the zenoh password is given twice"),
    ],
)
def test_service_refuses_unsafe_zenoh_settings_in_one_line(env, expected, capsys, monkeypatch, tmp_path):
    from abhsmc import cli

    for name in list(os.environ):
        if name.startswith("ABHSMC_"):
            monkeypatch.delenv(name)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    code = cli.main(["serve", "--port", "0", "--data-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("abhsmc serve: error: invalid settings: ") and expected in err, err


def test_users_file_errors_name_the_line(tmp_path):
    users = tmp_path / "users.txt"
    users.write_text("abhsmc-service:pw\n\nrobot1:pw1\nrobot1:again\n")
    with pytest.raises(ValueError, match=r"line 4: user 'robot1' is listed twice"):
        zc.read_users_file(users)
    users.write_text("robot1 pw1\n")
    with pytest.raises(ValueError, match=r"line 1: expected 'user:password'"):
        zc.read_users_file(users)
    users.write_text("abhsmc-service:pw\nbad/robot:pw\n")
    with pytest.raises(ValueError, match=r"line 2: invalid zenoh user 'bad/robot'"):
        zc.read_users_file(users)
    users.write_text("abhsmc-service:pw\nrobot.one:pw\n")
    with pytest.raises(ValueError, match=r"'robot.one' is neither the service"):
        zc.robot_ids_of_users(list(zc.read_users_file(users)), zc.DEFAULT_SERVICE_USER)


@pytest.mark.parametrize(
    ("endpoint", "loopback"),
    [("tcp/127.0.0.1:7447", True), ("tcp/127.3.2.1:1", True), ("tcp/[::1]:7447", True),
     ("tls/localhost:7447", True), ("unixsock-stream//tmp/zenoh.sock", True),
     ("tcp/0.0.0.0:7447", False), ("tcp/[::]:7447", False), ("tls/zenoh:7447", False),
     ("tcp/192.168.1.10:7447#iface=eth0", False), ("tcp/127.0.0.1.evil.example:7447", False)],
)
def test_loopback_endpoints(endpoint, loopback):
    assert zc.is_loopback_endpoint(endpoint) is loopback


def test_loopback_without_credentials_stays_the_zero_config_default():
    d = zc.make_config_dict("peer", connect=[zc.DEFAULT_ENDPOINT])
    assert d == {"mode": "peer", "connect/endpoints": [zc.DEFAULT_ENDPOINT], "scouting/multicast/enabled": False,
                 "listen/endpoints": ["tcp/127.0.0.1:0"]}
    assert zc.describe(d) == "no authentication (loopback only)"


def test_mutual_tls_listener_refuses_a_robot_without_a_client_certificate(creds):
    """With ABHSMC_ZENOH_TLS_MTLS the service's listener also wants a certificate signed by the CA."""
    endpoint = f"tls/127.0.0.1:{free_port()}"
    ca = str(creds / "ca.pem")
    service = zenoh.open(zc.make_config("peer", listen=[endpoint], security=zc.load_security(
        users_file=creds / "users.txt", tls_root_ca=ca, tls_cert=creds / "service.pem",
        tls_key=creds / "service.key", mtls=True)))
    opened = [service]
    try:
        got: list[str] = []
        sub = service.declare_subscriber(keys.ALL, lambda s: got.append(str(s.key_expr)))
        password = _password(creds, "robot1")
        without = zenoh.open(zc.make_config("peer", connect=[endpoint], security=zc.ZenohSecurity(
            user="robot1", password=password, tls_root_ca=ca)))
        opened.append(without)
        with_cert = zenoh.open(zc.make_config("peer", connect=[endpoint], security=zc.load_security(
            user="robot1", password=password, tls_root_ca=ca, tls_cert=creds / "robot1.pem",
            tls_key=creds / "robot1.key")))
        opened.append(with_cert)
        wait_for(lambda: len(with_cert.info.peers_zid()) == 1, 10, "the robot with its certificate to connect")
        wait_for(lambda: (with_cert.put(keys.status("robot1"), b"{}"), got)[1], 10, "its sample")
        assert list(without.info.peers_zid()) == [], "a robot without a client certificate got in"
        sub.undeclare()
    finally:
        for s in reversed(opened):
            s.close()


def test_service_with_a_wrong_password_keeps_serving_http_and_says_why_zenoh_is_down(creds, tmp_path):
    import asyncio

    from backend.core.gateway import CommandGateway
    from backend.core.settings import Settings

    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = zenoh.open(_router_file_config(creds, endpoint))
    try:
        wrong = tmp_path / "wrong.password"
        wrong.write_text("not-the-service-password\n")
        settings = Settings(data_dir=tmp_path, zenoh_mode="client", zenoh_connect=[endpoint],
                            zenoh_password_file=wrong, zenoh_tls_root_ca=creds / "ca.pem")
        gateway = CommandGateway(settings, events=None)
        asyncio.run(gateway.start(lambda batch, source: None))
        assert not gateway.running
        assert gateway.error.startswith("zenoh bridge failed to start: ")
        assert gateway.error.endswith("does it accept this service's zenoh user, password and CA "
                                      "(ABHSMC_ZENOH_USER, ABHSMC_ZENOH_PASSWORD_FILE, ABHSMC_ZENOH_TLS_ROOT_CA)?")
        assert ".cargo" not in gateway.error and "\n" not in gateway.error
    finally:
        router.close()


def test_robot_session_confines_itself_to_its_own_keys():
    """robot_access_control on the robot's side: even over an open loopback link to a peer with no rules, the
    robot sends and answers only under robots/<id>/** and receives queries only on its command and map keys."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    other = zenoh.open(zc.make_config("peer", listen=[endpoint]))
    robot = zenoh.open(zc.make_config("peer", connect=[endpoint], security=zc.ZenohSecurity(
        access_control=zc.robot_access_control("robot1"))))
    try:
        got: list[str] = []
        sub = other.declare_subscriber(keys.ALL, lambda s: got.append(str(s.key_expr)))
        asked: list[str] = []

        def answer(query):
            asked.append(str(query.key_expr))
            query.reply(query.key_expr, CommandReply.ok().to_bytes())

        broad = robot.declare_queryable(keys.ALL, answer)  # wider than the robot should ever declare
        wait_for(lambda: (robot.put(keys.status("robot1"), b"{}"), got)[1], 10, "robot1's own sample")
        robot.put(keys.status("robot2"), b"{}")
        robot.put(keys.status("robot1"), b"{}")  # a marker after the one that must not pass
        wait_for(lambda: len(got) >= 2 and got[-1] == keys.status("robot1"), 10, "the marker")
        assert keys.status("robot2") not in got
        # the robot's queryable on robots/** is not declared to the other peer: it is wider than robots/robot1/**
        assert _ok_replies(other, keys.cmd_goal("robot1"), b"{}") == []
        assert asked == []
        broad.undeclare()
        own = robot.declare_queryable(f"{keys.PREFIX}/robot1/**", answer)
        wait_for(lambda: _ok_replies(other, keys.cmd_goal("robot1"), b"{}", 0.5), 10, "an answer on its command key")
        assert _ok_replies(other, keys.status("robot1"), b"") == [], "queries off its command and map keys stay out"
        assert set(asked) == {keys.cmd_goal("robot1")}
        own.undeclare()
        sub.undeclare()
    finally:
        robot.close()
        other.close()
