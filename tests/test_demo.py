"""``abhsmc demo`` and its process launcher: everything starts, answers, and stops with no orphan."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from support import wait_for

from abhsmc import cli
from abhsmc.launcher import Launcher, free_ports

REPO = Path(__file__).resolve().parents[1]


def _alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _wait_dead(pid: int, timeout: float) -> bool:
    try:
        return wait_for(lambda: not _alive(pid), timeout, f"process {pid} to end", interval_s=0.05)
    except AssertionError:
        return False


def test_free_ports_are_distinct_and_bindable():
    import socket

    ports = free_ports(5)
    assert len(set(ports)) == 5
    for p in ports:
        with socket.socket() as s:
            s.bind(("127.0.0.1", p))


def test_stop_all_kills_a_child_that_ignores_sigterm():
    launcher = Launcher(log=lambda m: None)
    stubborn = launcher.start("stubborn", [sys.executable, "-c",
                                           "import signal,time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
                                           "print('ready', flush=True); time.sleep(60)"])
    polite = launcher.start("polite", [sys.executable, "-c", "import time; time.sleep(60)"])
    time.sleep(0.5)
    t0 = time.monotonic()
    launcher.stop_all(timeout_s=1.0)
    took = time.monotonic() - t0
    assert 0.9 < took < 5.0, "waited the timeout for the stubborn child, then killed it"
    assert not _alive(stubborn.pid) and not _alive(polite.pid)
    assert launcher.running() == []


def test_stop_all_stops_the_first_group_before_it_signals_the_others(tmp_path):
    """The demo's robots are stopped (and reaped) while the service still runs: the service is told
    only after the last robot exited."""
    def child(name: str, linger_s: float) -> list[str]:
        # on SIGTERM: note the time, linger (a robot's last words), note the time, exit
        return [sys.executable, "-c",
                "import signal, sys, time\n"
                f"def stop(*_):\n open({str(tmp_path / name)!r} + '.term', 'w').write(repr(time.time()))\n"
                f" time.sleep({linger_s})\n open({str(tmp_path / name)!r} + '.exit', 'w').write(repr(time.time()))\n"
                " sys.exit(0)\n"
                "signal.signal(signal.SIGTERM, stop)\n"
                f"open({str(tmp_path / name)!r} + '.ready', 'w').close()\n"
                "time.sleep(60)\n"]

    launcher = Launcher(log=lambda m: None)
    service = launcher.start("service", child("service", 0.0))
    robots = [launcher.start(f"robot{i}", child(f"robot{i}", 0.3)) for i in range(2)]
    wait_for(lambda: all((tmp_path / f"{n}.ready").exists() for n in ("service", "robot0", "robot1")), 30,
             "the children to install their handlers")
    pids = [c.pid for c in (service, *robots)]
    launcher.stop_all(timeout_s=10.0, first=robots)
    stamp = {p.name: float(p.read_text()) for p in tmp_path.glob("*.*") if p.suffix in (".term", ".exit")}
    assert set(stamp) == {f"{n}.{w}" for n in ("service", "robot0", "robot1") for w in ("term", "exit")}, stamp
    assert stamp["service.term"] >= max(stamp["robot0.exit"], stamp["robot1.exit"]), stamp
    assert not any(_alive(pid) for pid in pids) and launcher.running() == []


def test_a_terminals_ctrl_c_reaches_the_launcher_only(tmp_path):
    """A terminal sends SIGINT to its whole foreground process group: the children are in groups of their
    own, so only the launcher (the demo) hears it and stops them in order, robots first (a service that
    heard the Ctrl-C too stopped while a robot's ESP32 still had samples to post)."""
    (tmp_path / "child.py").write_text(
        "import signal, sys, time\n"
        "signal.signal(signal.SIGINT, lambda *_: open(sys.argv[1] + '/child-int', 'w').close())\n"
        "open(sys.argv[1] + '/ready', 'w').close()\n"
        "time.sleep(60)\n")
    script = tmp_path / "parent.py"
    script.write_text(
        "import signal, sys, time\n"
        "log = open(sys.argv[1] + '/parent-log', 'a', buffering=1)\n"
        "log.write(f'SIGINT {signal.getsignal(signal.SIGINT)}, blocked {signal.pthread_sigmask(signal.SIG_BLOCK, [])}\\n')\n"
        # as a program started from a terminal: the test runner's worker can hand its children SIGINT
        # ignored (seen once in a whole-suite run), which a terminal's shell never does
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "from abhsmc.launcher import Launcher\n"
        "launcher = Launcher(log=log.write)\n"
        "try:\n"
        "    launcher.start('service', [sys.executable, sys.argv[1] + '/child.py', sys.argv[1]])\n"
        "    log.write('child started\\n')\n"
        "    time.sleep(60)\n"
        "except KeyboardInterrupt:\n"
        "    log.write('interrupted\\n')\n"
        "    launcher.stop_all(timeout_s=10.0)\n"
        "    log.write('children stopped\\n')\n"
        "    open(sys.argv[1] + '/parent-int', 'w').close()\n")
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path)], start_new_session=True, cwd=REPO,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    log = tmp_path / "parent-log"
    try:
        wait_for(lambda: (tmp_path / "ready").exists(), 30, "the child to start")
        os.killpg(proc.pid, signal.SIGINT)  # what the terminal's Ctrl-C does
        try:
            code = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"the launcher did not stop: {log.read_text() if log.exists() else ''}") from None
        assert code == 0, log.read_text()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert (tmp_path / "parent-int").exists() and not (tmp_path / "child-int").exists()


def test_restart_child_is_restarted_after_it_dies():
    launcher = Launcher(log=lambda m: None)
    child = launcher.start("svc", [sys.executable, "-c", "import time; time.sleep(60)"], restart=True)
    first = child.pid
    os.kill(first, signal.SIGKILL)
    def restarted() -> bool:
        launcher.poll()
        return child.pid not in (None, first)

    wait_for(restarted, 10, "the launcher to restart the child", interval_s=0.05)
    assert _alive(child.pid)
    launcher.stop_all(timeout_s=2)
    assert not _alive(child.pid or first)


def test_children_die_with_a_killed_launcher(tmp_path):
    script = (
        "import sys, time\n"
        "from abhsmc.launcher import Launcher\n"
        "l = Launcher()\n"
        "c = l.start('sleeper', [sys.executable, '-c', 'import time; time.sleep(60)'])\n"
        "print(c.pid, flush=True)\n"
        "time.sleep(60)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    child_pid = int(parent.stdout.readline())
    assert _alive(child_pid)
    parent.kill()  # SIGKILL: the launcher gets no chance to clean up...
    parent.wait()
    assert _wait_dead(child_pid, 5.0), "...yet its child was told to stop (PR_SET_PDEATHSIG)"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--robots", "0"], "between 1 and 20"),
        (["--speed", "-2"], "> 0"),
        (["--port", "70000"], "0..65535"),
    ],
)
def test_bad_options_are_refused(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["demo", *argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_missing_world_is_a_user_error(tmp_path, capsys):
    code = cli.main(["demo", "--world", str(tmp_path / "nope.yaml"), "--data-dir", str(tmp_path)])
    assert code == 2
    assert "not found" in capsys.readouterr().err


def test_a_world_without_room_for_the_robots_is_refused_before_anything_starts(repo_root, tmp_path, capsys):
    world = repo_root / "examples" / "worlds" / "narrow_corridor.yaml"
    code = cli.main(["demo", "--robots", "20", "--world", str(world), "--data-dir", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err
    assert "--robots 20" in err and "only 9 free poses 0.74 m apart" in err and "use fewer robots" in err
    assert not (tmp_path / "abhsmc.sqlite3").exists(), "refused before the data store was opened"


def start_demo(repo_root: Path, data_dir: Path, robots: int = 1, speed: float = 4.0, extra=()):
    """Start ``abhsmc demo`` on free ports; return (proc, info) once it printed its banner."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "abhsmc.cli", "demo", "--port", "0", "--data-dir", str(data_dir),
         "--robots", str(robots), "--speed", str(speed), *extra],
        cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    lines: list[str] = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if line.startswith("Press Ctrl-C"):
            break
    text = "".join(lines)
    m = re.search(r"dashboard:\s+(http://\S+/)", text)
    if not m:
        proc.kill()
        raise AssertionError(f"demo did not start:\n{text}")
    info = {
        "url": m.group(1),
        "control_token": re.search(r"control token:\s+(\S+)", text).group(1),
        "ingest_token": re.search(r"ingest token:\s+(\S+)", text).group(1),
        "service_pid": int(re.search(r"service pid (\d+)", text).group(1)),
        "robot_pids": [int(p) for p in re.findall(r"robot\d+ pid (\d+)", text)],
        "text": text,
    }
    # keep draining the output so the children never block on a full pipe
    import threading

    def drain():
        for line in proc.stdout:
            info.setdefault("more", []).append(line)

    threading.Thread(target=drain, daemon=True).start()
    return proc, info


def stop_demo(proc, info, timeout: float = 30.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        code = proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return code


def get_json(url: str, token: str | None = None):
    req = urllib.request.Request(url, headers={"Authorization": f"Bearer {token}"} if token else {})
    with urllib.request.urlopen(req, timeout=5) as resp:
        return json.loads(resp.read())


@pytest.mark.slow
def test_demo_runs_service_and_two_robots_and_stops_without_orphans(repo_root, tmp_path):
    proc, info = start_demo(repo_root, tmp_path / "data", robots=2, speed=4.0)
    try:
        assert len(info["robot_pids"]) == 2
        assert info["control_token"] != info["ingest_token"]
        base = info["url"]
        with urllib.request.urlopen(base, timeout=5) as resp:
            page = resp.read().decode()
        assert "ABHSMC robot monitor" in page, "the dashboard is served at /"
        def both_robots() -> bool:
            return {r["robot_id"] for r in get_json(base + "api/robots")["robots"]} == {"robot1", "robot2"}

        wait_for(both_robots, 60, "both robots to reach the service over zenoh", interval_s=0.5)
        assert (tmp_path / "data" / "abhsmc.sqlite3").is_file(), "SQLite database in the data directory"
    finally:
        code = stop_demo(proc, info)
    assert code == 0, "".join(info.get("more", []))
    for pid in [info["service_pid"], *info["robot_pids"]]:
        assert _wait_dead(pid, 5.0), f"child {pid} left running"


def test_a_bad_ros2_router_endpoint_is_refused(tmp_path, capsys):
    code = cli.main(["demo", "--port", "0", "--ros2-router", "router.lan", "--data-dir", str(tmp_path)])
    assert code == 2
    assert "--ros2-router" in capsys.readouterr().err


@pytest.mark.slow
def test_demo_with_a_ros2_router_shows_the_ros2_robots_beside_its_own(repo_root, tmp_path):
    """``--ros2-router``: the demo's service dials an rmw_zenoh router and a ROS 2 node behind it appears
    with source ros2, next to the demo's simulated robot."""
    import zenoh
    from support import free_port
    from test_ros2_bridge import FakeRmwNode, _drive

    ep = f"tcp/127.0.0.1:{free_port()}"
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([ep]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    router = zenoh.open(conf)  # stands in for rmw_zenoh's zenohd
    node = None
    proc, info = start_demo(repo_root, tmp_path / "data", robots=1, speed=4.0, extra=["--ros2-router", ep])
    try:
        assert f"ROS 2 router {ep} (ROS 2 bridge on)" in info["text"]
        node = FakeRmwNode(ep)
        base = info["url"]

        def sources():
            _drive(node, 2)
            return {r["robot_id"]: r["source"] for r in get_json(base + "api/robots")["robots"]}

        got = wait_for(lambda: (s := sources()).get("tb3_0") == "ros2" and "robot1" in s and s, 60,
                       "the ROS 2 robot beside the simulated one", interval_s=0.5)
        assert got["robot1"] == "zenoh"
    finally:
        stop_demo(proc, info)
        if node is not None:
            node.close()
        router.close()
