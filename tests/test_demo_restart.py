"""Supervision: a child that exits is started again after 1, 2, 4, ... s (capped, back to the first pause
after a stable run), with one line per restart; ``abhsmc demo`` does it for its robots too, and a robot
killed with SIGKILL comes back and reports a ``restarted`` event, stored and streamed like any other."""

from __future__ import annotations

import json
import os
import re
import signal
import sys
import time

import pytest
from support import wait_for
from test_demo import _alive, get_json, start_demo, stop_demo

from abhsmc.launcher import Launcher, RestartInfo, describe_exit


def _run_until(launcher: Launcher, predicate, timeout_s: float) -> None:
    def step():
        launcher.poll()
        return predicate()

    wait_for(step, timeout_s, "the launcher", interval_s=0.01)


def test_backoff_doubles_to_the_cap_and_tells_the_restarted_child():
    lines: list[str] = []
    seen: list[RestartInfo] = []

    def extra(info: RestartInfo) -> list[str]:
        seen.append(info)
        return [str(info.restart)]

    launcher = Launcher(log=lines.append, backoff_first_s=0.05, backoff_max_s=0.2, stable_s=60.0)
    child = launcher.start("crasher", [sys.executable, "-c", "import sys; sys.exit(7)"], restart=True,
                           give_up_after=None, restart_args=extra)
    try:
        _run_until(launcher, lambda: len(seen) >= 5, 30)
    finally:
        launcher.stop_all(timeout_s=2)
    pauses = [float(re.search(r"next attempt in ([\d.]+) s", ln).group(1)) for ln in lines]
    assert pauses[:5] == [0.05, 0.1, 0.2, 0.2, 0.2]
    assert [i.restart for i in seen[:5]] == [1, 2, 3, 4, 5] and {i.exit_code for i in seen} == {7}
    assert child.argv[-1] == "import sys; sys.exit(7)", "the base command line is kept; extras are per start"
    assert re.fullmatch(r"crasher exited with code 7 after [\d.]+ s; next attempt in 0\.05 s \(restart 1\)",
                        lines[0])


def test_backoff_starts_again_after_a_stable_run():
    lines: list[str] = []
    launcher = Launcher(log=lines.append, backoff_first_s=0.05, backoff_max_s=10.0, stable_s=0.6)
    # crashes at once twice (pauses 0.05, 0.1), then runs 1 s (stable) before crashing: pause 0.05 again
    script = ("import os, sys, time\n"
              "n = int(sys.argv[1]) if len(sys.argv) > 1 else 0\n"
              "time.sleep(1.0 if n == 2 else 0)\n"
              "sys.exit(1)\n")
    launcher.start("flaky", [sys.executable, "-c", script], restart=True, give_up_after=None,
                   restart_args=lambda info: [str(info.restart)])
    try:
        _run_until(launcher, lambda: len(lines) >= 4, 30)
    finally:
        launcher.stop_all(timeout_s=2)
    pauses = [float(re.search(r"next attempt in ([\d.]+) s", ln).group(1)) for ln in lines[:4]]
    assert pauses == [0.05, 0.1, 0.05, 0.1]


def test_a_final_exit_code_is_not_restarted():
    lines: list[str] = []
    launcher = Launcher(log=lines.append, backoff_first_s=0.05)
    child = launcher.start("svc", [sys.executable, "-c", "import sys; sys.exit(3)"], restart=True,
                           final_codes=(3,))
    try:
        _run_until(launcher, lambda: child.last_exit is not None, 10)
        time.sleep(0.2)
        launcher.poll()
    finally:
        launcher.stop_all(timeout_s=2)
    assert child.proc is None and len(child.starts) == 1 and not child.restart
    assert lines == ["svc exited with code 3; not restarting it (a restart cannot help: see its message above)"]


def test_exit_descriptions():
    assert describe_exit(0) == "code 0"
    assert describe_exit(-9) == "code -9 (killed by SIGKILL)"
    assert describe_exit(-15) == "code -15 (killed by SIGTERM)"


@pytest.mark.slow
def test_demo_restarts_a_killed_robot_and_the_event_is_stored_and_streamed(repo_root, tmp_path):
    from websockets.sync.client import connect

    proc, info = start_demo(repo_root, tmp_path / "data", robots=1, speed=4.0)
    try:
        base = info["url"]
        (old_pid,) = info["robot_pids"]
        wait_for(lambda: any(r["robot_id"] == "robot1" for r in get_json(base + "api/robots")["robots"]), 60,
                 "robot1 to reach the service", interval_s=0.5)
        ws_url = base.replace("http://", "ws://") + "ws?robots=robot1"
        with connect(ws_url, open_timeout=10) as ws:
            os.kill(old_pid, signal.SIGKILL)
            streamed = None
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and streamed is None:
                try:
                    msg = json.loads(ws.recv(timeout=1))
                except TimeoutError:
                    continue
                if msg.get("type") == "event" and msg["event"]["kind"] == "restarted":
                    streamed = msg
        assert streamed is not None, "the restarted event was streamed to the websocket"
        assert streamed["robot_id"] == "robot1"
        assert streamed["event"]["detail"] == {"restart": 1, "exit_code": -9}
        assert streamed["event"]["source"] == "robot"

        out = "".join(info.get("more", []))
        assert re.search(r"demo: robot1 exited with code -9 \(killed by SIGKILL\) after [\d.]+ s; "
                         r"next attempt in 1 s \(restart 1\)", out), out
        new_pid = int(re.search(r"demo: robot1 restarted \(pid (\d+)\)", out).group(1))
        assert new_pid != old_pid and _alive(new_pid)
        # stored a moment after it was streamed (events are committed in the writer's next batch)
        stored = wait_for(lambda: get_json(base + "api/robots/robot1/events?kind=restarted")["events"], 10,
                          "the restarted event in the history", interval_s=0.2)
        assert [e["detail"] for e in stored] == [{"restart": 1, "exit_code": -9}]
    finally:
        code = stop_demo(proc, info)
    assert code == 0, "".join(info.get("more", []))


def _post(url: str, body: dict, token: str) -> dict:
    import urllib.request

    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST",
                                 headers={"Authorization": f"Bearer {token}", "Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=15) as resp:
        return json.loads(resp.read())


@pytest.mark.slow
def test_a_robot_restarted_by_the_demo_gets_the_users_goal_gains_and_obstacles_back(repo_root, tmp_path):
    proc, info = start_demo(repo_root, tmp_path / "data", robots=2, speed=4.0)
    try:
        base, token = info["url"], info["control_token"]
        old_pid = info["robot_pids"][0]
        wait_for(lambda: {r["robot_id"] for r in get_json(base + "api/robots")["robots"]} == {"robot1", "robot2"},
                 90, "both robots to reach the service", interval_s=0.5)
        api = base + "api/robots/robot1/"
        def gains():
            try:
                return get_json(api + "gains").get("values")
            except OSError:  # 404 until the robot's gains arrived
                return None

        wait_for(gains, 30, "robot1's gains", interval_s=0.5)
        assert _post(api + "gains", {"values": {"k2": 31.5}}, token)["accepted"]
        added = _post(api + "obstacles", {"action": "add", "shape": "circle", "x_m": 0.0, "y_m": 3.0,
                                          "radius_m": 0.2}, token)
        oid = added["detail"]["obstacle_id"]
        assert _post(api + "goal", {"x_m": -1.0, "y_m": 3.5, "theta_rad": 0.5}, token)["accepted"]
        old_plan = wait_for(lambda: (lambda p: p if p and p["poses"] else None)(get_json(api + "plans")["global"]),
                            20, "the plan to the user's goal", interval_s=0.2)
        os.kill(old_pid, signal.SIGKILL)
        killed_wall_s = time.time()

        def restored():
            ev = get_json(api + "events?kind=restored")["events"]
            return ev[0] if ev else None

        event = wait_for(restored, 90, "the restarted robot1 to report what it restored", interval_s=0.2)
        # the new process's plan (its robot time starts again at 0) follows its first status at once, so the
        # page does not draw the dead process's plan beside the restored goal for a latch period
        plan = get_json(api + "plans")["global"]
        assert plan["stamp_s"] < old_plan["stamp_s"], (plan["stamp_s"], old_plan["stamp_s"])
        assert (plan["poses"][-1]["x"], plan["poses"][-1]["y"]) == pytest.approx((-1.0, 3.5), abs=0.05)
        assert event["detail"] == {"restored": ["cmd/gains", "cmd/obstacle", "cmd/goal"], "refused": []}
        goal = {"x_m": -1.0, "y_m": 3.5, "theta_rad": 0.5}
        # the restarted process's status (the new run's) carries the user's goal, not the automatic one
        def new_status():
            st = get_json(api.rstrip("/"))["status"]
            return st if st["t_wall_s"] > killed_wall_s + 0.5 else None

        status = wait_for(new_status, 20, "a status of the restarted robot1", interval_s=0.5)
        assert status["goal"] == goal
        assert [o["id"] for o in status["obstacles"] if o["id"] == oid] == [oid]
        assert get_json(api + "gains")["values"]["k2"] == 31.5
        # it came back where it stood, not at its start (where it started 0.74 m beside robot2)
        out = "".join(info.get("more", []))
        assert re.search(r"robot robot1: restored cmd/gains, cmd/obstacle, cmd/goal", out), out
        new_pid = int(re.search(r"demo: robot1 restarted \(pid (\d+)\)", out).group(1))
        assert new_pid != old_pid and _alive(new_pid)
    finally:
        code = stop_demo(proc, info)
    assert code == 0, "".join(info.get("more", []))
