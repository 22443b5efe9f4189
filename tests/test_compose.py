"""docker-compose.yml checked against the code (no Docker engine runs here).

Every service's build context, Dockerfile, command, options, ports, endpoints and
healthcheck must agree with what the repository actually provides.
"""

from __future__ import annotations

import importlib.metadata
import json
import re
import shlex
import sys
from pathlib import Path

import pytest
import yaml

from abhsmc import cli

REPO = Path(__file__).resolve().parents[1]
COMPOSE = yaml.safe_load((REPO / "docker-compose.yml").read_text())
SERVICES = COMPOSE["services"]


def _substitute(value: str) -> str:
    """Compose variable interpolation with a stand-in for required variables."""
    return re.sub(r"\$\{(\w+)(:?[-?][^}]*)?\}", lambda m: f"test-{m.group(1).lower()}", value)


def _parse_command(service: dict):
    command = service["command"]
    if isinstance(command, str):
        command = shlex.split(command)
    assert command[0] == "abhsmc", f"command must run the abhsmc console script, got {command[0]!r}"
    parser = cli.build_parser()
    try:
        return parser.parse_args(command[1:])
    except SystemExit as exc:  # argparse refused the options
        pytest.fail(f"{command} is not a valid abhsmc command line (argparse exit {exc.code})")


def _option(command: list[str], name: str) -> str:
    return command[command.index(name) + 1]


def test_services_are_the_documented_three():
    assert set(SERVICES) == {"zenoh", "backend", "robot"}


@pytest.mark.parametrize("name", ["backend", "robot"])
def test_build_context_and_dockerfile_exist(name):
    build = SERVICES[name]["build"]
    context = (REPO / build["context"]).resolve()
    assert context == REPO
    dockerfile = context / build.get("dockerfile", "Dockerfile")
    assert dockerfile.is_file()
    workdir = None
    for line in dockerfile.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "WORKDIR":
            workdir = parts[1]
        if parts[0] == "COPY" and not parts[1].startswith("--"):
            for src in parts[1:-1]:
                assert (context / src).exists(), f"Dockerfile copies {src}, which is not in the repository"
    assert workdir == "/app", "commands use paths relative to /app, the repository root in the image"


def test_the_image_has_every_package_and_installs_through_the_constraints():
    """Every package pyproject.toml installs is copied into the image (the service imports interop/, for
    one), and the image's dependencies are pinned by constraints.txt like every other install."""
    import tomllib

    include = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]["include"]
    packages = {pattern.rstrip("*") for pattern in include}
    copied, installs = set(), []
    for line in (REPO / "Dockerfile").read_text().splitlines():
        parts = line.split()
        if parts[:1] == ["COPY"] and not parts[1].startswith("--"):
            copied |= {src.split("/")[0] for src in parts[1:-1]}
        if parts[:2] == ["RUN", "pip"] and "install" in parts:
            installs.append(line)
    assert packages - copied == set(), f"packages not copied into the image: {sorted(packages - copied)}"
    assert "constraints.txt" in copied
    pulls = [line for line in installs if "--no-deps" not in line]
    assert pulls and all("-c constraints.txt" in line for line in pulls), pulls
    # the image runs `abhsmc serve` and `abhsmc robot`: the core plus their extras (pyproject.toml)
    extras = {e for line in pulls for m in re.finditer(r'"\.\[([\w,]+)\]"', line) for e in m.group(1).split(",")}
    assert {"service", "robot"} <= extras, pulls


def test_backend_command_port_and_healthcheck_agree_with_the_app(tmp_path):
    backend = SERVICES["backend"]
    args = _parse_command(backend)
    assert args.command == "serve"
    port = int(_option(backend["command"], "--port"))
    assert f"{port}:{port}" in backend["ports"]
    assert _option(backend["command"], "--host") == "0.0.0.0"  # reachable from the host through the port
    health = " ".join(backend["healthcheck"]["test"])
    url = re.search(r"http://127\.0\.0\.1:(\d+)(/[\w/]*)", health)
    assert url and int(url.group(1)) == port

    from backend.app import create_app
    from backend.core.settings import Settings

    env = {k.lower().removeprefix("abhsmc_"): _substitute(str(v)) for k, v in backend["environment"].items()}
    settings = Settings(**env, data_dir=tmp_path, zenoh_enabled=False)
    assert settings.zenoh_mode == "client"
    from fastapi.testclient import TestClient

    with TestClient(create_app(settings), base_url="http://localhost") as client:
        response = client.get(url.group(2))
    assert response.status_code == 200, f"healthcheck {url.group(2)} answered {response.status_code}"


def test_backend_port_volume_and_tokens_from_the_environment():
    backend = SERVICES["backend"]
    assert int(_option(backend["command"], "--port")) == 8000
    # the database lives on a named volume mounted at the --data-dir
    data_dir = _option(backend["command"], "--data-dir")
    mounts = [v.split(":") for v in backend["volumes"]]
    assert [m[1] for m in mounts if len(m) >= 2] == [data_dir]
    (volume,) = [m[0] for m in mounts]
    assert volume in (COMPOSE.get("volumes") or {}), f"{volume} must be a named volume, not a bind mount"
    # tokens are taken from the caller's environment (compose interpolation), never written in the file
    env = backend["environment"]
    for name in ("ABHSMC_INGEST_TOKEN", "ABHSMC_CONTROL_TOKEN"):
        assert re.fullmatch(r"\$\{" + name + r"(:?[-?][^}]*)?\}", str(env[name])), (name, env[name])

def test_robot_command_and_world_exist():
    robot = SERVICES["robot"]
    args = _parse_command(robot)
    assert args.command == "robot"
    assert (REPO / args.world).is_file(), f"the robot's world {args.world} is not in the image"
    assert args.zenoh_mode == "client"


def _router_config() -> dict:
    """The router's configuration file, as mounted into the zenoh service (JSON with // comment lines)."""
    zenoh = SERVICES["zenoh"]
    config_path = _option(zenoh["command"], "--config")
    (source,) = [v.split(":")[0] for v in zenoh["volumes"] if v.split(":")[1] == config_path]
    text = (REPO / source).read_text()
    return json.loads("\n".join(line for line in text.splitlines() if not line.lstrip().startswith("//")))


def _router_port() -> int:
    (listen,) = _router_config()["listen"]["endpoints"]
    assert listen.startswith("tls/0.0.0.0:"), "the router is reached from other hosts: TLS on every interface"
    return int(listen.rsplit(":", 1)[1])


def test_zenoh_endpoints_point_at_the_router_port():
    zenoh = SERVICES["zenoh"]
    image, tag = zenoh["image"].split(":")
    assert image == "eclipse/zenoh"
    installed = importlib.metadata.version("eclipse-zenoh")
    assert tag.split(".")[:2] == installed.split(".")[:2], "router and Python zenoh should be one release line"
    router_port = _router_port()
    assert router_port == 7447, "zenoh's standard router port"
    assert f"{router_port}:{router_port}" in zenoh["ports"]
    endpoints = [SERVICES["backend"]["environment"]["ABHSMC_ZENOH_CONNECT"],
                 _option(SERVICES["robot"]["command"], "--zenoh-connect")]
    for endpoint in endpoints:
        assert endpoint == f"tls/zenoh:{router_port}", endpoint
    for name in ("backend", "robot"):
        assert "zenoh" in SERVICES[name]["depends_on"]


def _credentials_script():
    sys.path.insert(0, str(REPO / "examples/zenoh"))
    try:
        import make_credentials
    finally:
        sys.path.pop(0)
    return make_credentials


def test_every_mounted_file_is_in_the_repository_or_made_by_the_credentials_script():
    """Bind mounts come from the repository; secrets are the files examples/zenoh/make_credentials.py writes
    (the set-up step of docs/zenoh.md), in the directory it is told to write, which git ignores."""
    script = _credentials_script()
    robots = [_option(SERVICES["robot"]["command"], "--id")]
    made = set(script.output_files(robots, SERVICES["backend"]["environment"]["ABHSMC_ZENOH_USER"]))
    secrets_dirs = set()
    for name, secret in COMPOSE["secrets"].items():
        path = Path(secret["file"])
        assert path.name in made, f"secret {name}: {path} is not a file make_credentials.py writes"
        secrets_dirs.add(path.parent)
    assert len(secrets_dirs) == 1
    (secrets_dir,) = secrets_dirs
    docs = (REPO / "docs/zenoh.md").read_text()
    assert f"--out {secrets_dir}" in docs, "docs/zenoh.md must show the command that creates the secrets"
    for service in SERVICES.values():
        for volume in service.get("volumes", []):
            source = volume.split(":")[0]
            if source.startswith("."):
                assert (REPO / source).is_file(), f"{source} is mounted but not in the repository"
        for secret in service.get("secrets", []):
            assert secret in COMPOSE["secrets"], secret


def test_router_reads_the_secrets_mounted_into_it_and_its_acl_knows_the_robot():
    from zenohsec import config as zc

    script = _credentials_script()
    config = _router_config()
    mounted = {f"/run/secrets/{name}" for name in SERVICES["zenoh"]["secrets"]}
    assert set(script.ROUTER_SECRET_PATHS.values()) == mounted
    assert config["transport"]["auth"]["usrpwd"]["dictionary_file"] == script.ROUTER_SECRET_PATHS["users_file"]
    tls = config["transport"]["link"]["tls"]
    assert [tls["root_ca_certificate"], tls["listen_certificate"], tls["listen_private_key"]] == [
        script.ROUTER_SECRET_PATHS[k] for k in ("tls_root_ca", "tls_cert", "tls_key")]
    robot_id = _option(SERVICES["robot"]["command"], "--id")
    service_user = SERVICES["backend"]["environment"]["ABHSMC_ZENOH_USER"]
    assert config["access_control"] == zc.router_access_control([robot_id], service_user)
    # the robots and the service verify the router's certificate against the name they dial
    assert zc.endpoint_host(SERVICES["backend"]["environment"]["ABHSMC_ZENOH_CONNECT"]) in script.DEFAULT_HOSTS


def test_backend_and_robot_zenoh_settings_pass_the_codes_own_checks(tmp_path):
    """With the secrets the script makes standing in for /run/secrets/, the service's settings and the robot's
    options are accepted by the same checks that refuse a non-loopback endpoint without credentials or TLS."""
    from abhsmc.commands.robot import robot_security
    from backend.core.settings import Settings
    from zenohsec import config as zc

    script = _credentials_script()
    robot_id = _option(SERVICES["robot"]["command"], "--id")
    out = tmp_path / "secrets"
    script.create(out, [robot_id], service_user=SERVICES["backend"]["environment"]["ABHSMC_ZENOH_USER"],
                  hosts=script.DEFAULT_HOSTS)
    files = {f"/run/secrets/{name}": str(out / Path(s["file"]).name) for name, s in COMPOSE["secrets"].items()}

    def local(value: str) -> str:
        return files.get(value, value)

    backend = SERVICES["backend"]
    assert set(backend["secrets"]) == {"zenoh_service_password", "zenoh_ca"}
    env = {k.lower().removeprefix("abhsmc_"): local(_substitute(str(v))) for k, v in backend["environment"].items()}
    settings = Settings(**env, data_dir=tmp_path)
    security = settings.zenoh_security()
    assert security.user == "abhsmc-service" and security.password == (out / "abhsmc-service.password").read_text().strip()
    assert zc.make_config_dict("client", [], settings.zenoh_connect, security=security)["mode"] == "client"

    robot = SERVICES["robot"]
    assert set(robot["secrets"]) == {f"zenoh_{robot_id}_password", "zenoh_ca"}
    args = _parse_command({"command": [local(part) for part in robot["command"]]})
    security = robot_security(args, environ={})
    assert security.user == robot_id and security.access_control == zc.robot_access_control(robot_id)
    zc.make_config_dict(args.zenoh_mode, args.zenoh_listen, args.zenoh_connect, security=security)
    # and without the secrets both are refused: the endpoint is not on loopback
    with pytest.raises(ValueError, match="not on loopback and no zenoh credentials"):
        zc.make_config_dict(args.zenoh_mode, args.zenoh_listen, args.zenoh_connect,
                            security=zc.ZenohSecurity(tls_root_ca=security.tls_root_ca))


def test_every_service_has_a_healthcheck():
    for name in ("zenoh", "backend", "robot"):
        assert SERVICES[name]["healthcheck"]["test"][0] == "CMD", name
    # the router's check probes the port it listens on (BusyBox nc in the Alpine-based image)
    zenoh = SERVICES["zenoh"]
    test = zenoh["healthcheck"]["test"]
    assert test[1:3] == ["nc", "-z"]
    assert int(test[-1]) == _router_port()


def test_backend_restart_policy_does_not_loop_on_an_unusable_data_store():
    """The service exits with status 3 when its database is unusable (tests/backend/test_startup_db.py);
    restarting cannot fix that, so the policy is on-failure with a small retry limit, never one that
    restarts without end (always, unless-stopped, on-failure without a limit)."""
    from abhsmc.commands.serve import EXIT_STATUS_HELP
    from abhsmc.errors import EXIT_DATA_STORE

    policy = str(SERVICES["backend"]["restart"])
    m = re.fullmatch(r"on-failure:(\d+)", policy)
    assert m, f"backend restart policy {policy!r} would restart an unusable data store forever"
    assert 1 <= int(m.group(1)) <= 5
    assert EXIT_DATA_STORE != 0, "a non-zero status counts as a failure, so the retries are bounded"
    assert f"{EXIT_DATA_STORE} the data store is unusable" in EXIT_STATUS_HELP
    assert "docs/security.md" in (REPO / "docker-compose.yml").read_text()

