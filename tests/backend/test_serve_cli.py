"""``abhsmc serve`` as a user runs it: a real process on a free port; tokens from the environment or
generated and printed once; config-file errors with hints; the backend never imports the simulator."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys

import httpx
import pytest
from support import free_port, wait_for

pytestmark = pytest.mark.slow


def _start(args, env_extra, cwd):
    env = {k: v for k, v in os.environ.items() if not k.startswith("ABHSMC_")}
    env.update(env_extra)
    return subprocess.Popen([sys.executable, "-m", "abhsmc.cli", "serve", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_health(port, proc, timeout=30):
    def healthy():
        if proc.poll() is not None:
            raise AssertionError(f"serve exited: {proc.stderr.read()}")
        try:
            r = httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=1)
        except httpx.HTTPError:
            return None
        return r if r.status_code == 200 else None

    return wait_for(healthy, timeout, "serve to come up", interval_s=0.1)


def _stop(proc):
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return out, err


def test_serve_with_env_tokens_and_default_data_dir(tmp_path, repo_root):
    port, zport = free_port(), free_port()
    proc = _start(["--port", str(port)], {"ABHSMC_INGEST_TOKEN": "ing", "ABHSMC_CONTROL_TOKEN": "ctl",
                                          "ABHSMC_ZENOH_LISTEN": f"tcp/127.0.0.1:{zport}",
                                          "PYTHONPATH": str(repo_root)}, tmp_path)
    try:
        r = _wait_health(port, proc)
        assert r.json()["zenoh"] is True
        assert r.headers.get("content-type")  # served (Title-Case header names on the wire: test_http11.py)
        r = httpx.post(f"http://127.0.0.1:{port}/api/robots/x/goal", json={"x_m": 1, "y_m": 1}, timeout=5)
        assert r.status_code == 401
        r = httpx.post(f"http://127.0.0.1:{port}/api/robots/x/goal", json={"x_m": 1, "y_m": 1}, timeout=5,
                       headers={"Authorization": "Bearer ctl"})
        assert r.status_code == 404  # authorised; robot unknown
    finally:
        out, err = _stop(proc)
    assert (tmp_path / "abhsmc-data" / "abhsmc.sqlite3").is_file()  # ./abhsmc-data in the working directory
    assert "generated" not in err and "ing" not in out


def test_serve_generates_tokens_once(tmp_path, repo_root):
    port = free_port()
    proc = _start(["--port", str(port), "--data-dir", str(tmp_path / "d")],
                  {"ABHSMC_ZENOH_ENABLED": "false", "PYTHONPATH": str(repo_root)}, tmp_path)
    printed = []
    try:
        _wait_health(port, proc)
        # the tokens are printed before the server starts listening: read them while it runs
        while len([ln for ln in printed if "generated" in ln]) < 2:
            line = proc.stderr.readline()
            assert line, f"serve printed no generated tokens: {printed}"
            printed.append(line)
        gen = dict(ln.split("generated ", 1)[1].split()[0].split("=", 1) for ln in printed if "generated" in ln)
        assert set(gen) == {"ABHSMC_INGEST_TOKEN", "ABHSMC_CONTROL_TOKEN"}
        assert all(len(t) >= 24 for t in gen.values()) and len(set(gen.values())) == 2
        goal = {"x_m": 1, "y_m": 1}
        url = f"http://127.0.0.1:{port}/api/robots/x/goal"
        assert httpx.post(url, json=goal, timeout=5).status_code == 401
        assert httpx.post(url, json=goal, timeout=5,
                          headers={"Authorization": f"Bearer {gen['ABHSMC_INGEST_TOKEN']}"}).status_code == 401
        r = httpx.post(url, json=goal, timeout=5, headers={"Authorization": f"Bearer {gen['ABHSMC_CONTROL_TOKEN']}"})
        assert r.status_code == 404  # the generated control token is the one in force; robot unknown
        r = httpx.post(f"http://127.0.0.1:{port}/api/robots/esp/telemetry", content=b'{"t": 1.0}', timeout=5,
                       params={"auth": gen["ABHSMC_INGEST_TOKEN"]})
        assert r.status_code in (200, 201), r.text
    finally:
        out, err = _stop(proc)
    err = "".join(printed) + err
    assert len([ln for ln in err.splitlines() if "generated" in ln]) == 2, "printed once"
    assert (tmp_path / "d" / "abhsmc.sqlite3").is_file()


def test_serve_user_errors(tmp_path, repo_root):
    env = {"PYTHONPATH": str(repo_root), "ABHSMC_ZENOH_ENABLED": "false"}
    cfg = tmp_path / "c.yaml"
    cfg.write_text("zenoh_mdoe: client\n")
    p = _start(["--config", str(cfg)], env, tmp_path)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 2 and "did you mean 'zenoh_mode'" in err and "Traceback" not in err
    cfg.write_bytes(bytes(range(128, 256)) * 8)  # not text: a binary file given by mistake
    p = _start(["--config", str(cfg)], env, tmp_path)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 2 and f"config file {cfg} is not UTF-8 text" in err and "Traceback" not in err, err
    cfg.write_text("zenoh_mode: client\n")  # client mode without a router endpoint
    p = _start(["--config", str(cfg)], {"PYTHONPATH": str(repo_root)}, tmp_path)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 2 and "client mode needs" in err and "Traceback" not in err
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        p = _start(["--port", str(port)], env, tmp_path)
        out, err = p.communicate(timeout=30)
    assert p.returncode == 2 and f"cannot listen on 127.0.0.1:{port}" in err and "Traceback" not in err


def test_backend_does_not_import_the_simulator(repo_root):
    code = ("import sys, backend.app, backend.core.bridge, backend.core.routers.commands; "
            "assert not any(m == 'sim' or m.startswith('sim.') for m in sys.modules), 'sim imported'")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=repo_root, timeout=60)
