"""Real-browser fixtures: one ``abhsmc demo`` (2 robots, sped up) and one headless Debian Chromium page
for the whole browser package (closed when it ends, so other Playwright users start clean), so the page's own measurements cover the entire run."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

import pytest
from support import wait_for

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--enable-precise-memory-info"]
ARTIFACTS = Path(__file__).resolve().parents[1] / "_artifacts"
#: robot time runs this many times faster than real time in the browser suite
SPEED = 2.0
#: websocket telemetry rate per robot for the page: the paper monitor's 50 Hz
WS_HZ = 50
#: the query that makes the page load its measurements and ``window.__abhsmc`` (frontend/js/hooks.js)
HOOKS = "?hooks"


def pytest_collection_modifyitems(items):
    for item in items:
        if "tests/browser/" in str(item.fspath).replace(os.sep, "/"):
            item.add_marker(pytest.mark.browser)
            item.add_marker(pytest.mark.slow)


class Demo:
    """A running ``abhsmc demo`` and what it printed."""

    def __init__(self, repo_root: Path, data_dir: Path, robots: int, speed: float = SPEED,
                 ws_hz: float | None = WS_HZ, extra: tuple[str, ...] = ()):
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        if ws_hz is not None:
            env["ABHSMC_WS_TELEMETRY_HZ"] = str(ws_hz)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "abhsmc.cli", "demo", "--port", "0", "--data-dir", str(data_dir),
             "--robots", str(robots), "--speed", str(speed), *extra],
            cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True, env=env,
        )
        self.lines: list[str] = []
        self._banner = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()
        if not self._banner.wait(150):
            self.stop()
            raise RuntimeError("abhsmc demo did not start:\n" + "".join(self.lines))
        text = "".join(self.lines)
        self.url = re.search(r"dashboard:\s+(http://\S+/)", text).group(1)
        self.control_token = re.search(r"control token:\s+(\S+)", text).group(1)
        self.ingest_token = re.search(r"ingest token:\s+(\S+)", text).group(1)
        self.service_pid = int(re.search(r"service pid (\d+)", text).group(1))
        self.wait_robots_moving([f"robot{i + 1}" for i in range(robots)])

    def wait_robots_moving(self, ids, timeout_s: float = 240.0) -> None:
        """Until every robot's robot time advances (the first run compiles the numba kernels, which can
        take a minute on a fresh machine; telemetry stalls meanwhile)."""
        import json
        import urllib.request

        first: dict[str, float] = {}

        def moving() -> bool:
            done = True
            for rid in ids:
                try:
                    with urllib.request.urlopen(f"{self.url}api/robots/{rid}", timeout=5) as resp:
                        t = (json.loads(resp.read()).get("telemetry") or {}).get("t_robot_s")
                except OSError:
                    t = None
                if t is None:
                    done = False
                    continue
                first.setdefault(rid, t)
                if t < first[rid] + 2.0:
                    done = False
            return done

        try:
            wait_for(moving, timeout_s, f"robots {ids} to start moving", interval_s=1.0)
        except AssertionError:
            self.stop()
            raise RuntimeError(f"robots {ids} did not start moving within {timeout_s} s:\n" + self.output()) from None

    def drive(self, robot_id: str, away_from=(), distance_m: float = 3.0) -> tuple[float, float]:
        """Send ``robot_id`` a goal about ``distance_m`` from where it is, on a free cell of its map with room
        around it and at least 1.5 m from each point of ``away_from``, and return it. The robots stop their
        automatic goals once a user (an earlier test) commands them, so a test that needs them moving says so.
        """
        import json
        import urllib.error
        import urllib.request

        import numpy as np
        from scipy import ndimage

        def get(path: str) -> dict:
            with urllib.request.urlopen(f"{self.url}api/robots/{robot_id}{path}", timeout=10) as resp:
                return json.loads(resp.read())

        def pose():
            tel = get("").get("telemetry") or {}
            return (tel["x_m"], tel["y_m"]) if tel.get("x_m") is not None and tel.get("y_m") is not None else None

        x0, y0 = wait_for(pose, 30, f"a position of {robot_id} in its newest telemetry", interval_s=0.2)
        grid = get("/map?encoding=list")
        info = grid["info"]
        cells = np.asarray(grid["data"], dtype=float).reshape(info["height"], info["width"])
        res, ox, oy = info["resolution"], info["origin"]["x"], info["origin"]["y"]
        clearance_m = ndimage.distance_transform_edt(cells == 0) * res
        rows, cols = np.nonzero(clearance_m >= 0.6)
        xs, ys = ox + (cols + 0.5) * res, oy + (rows + 0.5) * res
        score = np.abs(np.hypot(xs - x0, ys - y0) - distance_m)
        for ax, ay in away_from:
            score[np.hypot(xs - ax, ys - ay) < 1.5] = np.inf
        for k in np.argsort(score)[:400:20]:  # nearest to the wanted distance first, spread over the map
            body = json.dumps({"x_m": float(xs[k]), "y_m": float(ys[k])}).encode()
            req = urllib.request.Request(f"{self.url}api/robots/{robot_id}/goal", data=body, method="POST",
                                         headers={"Content-Type": "application/json",
                                                  "Authorization": f"Bearer {self.control_token}"})
            try:
                with urllib.request.urlopen(req, timeout=15):
                    return float(xs[k]), float(ys[k])
            except urllib.error.HTTPError as exc:
                if exc.code != 409:  # the planner refused that one: try the next
                    raise
        raise AssertionError(f"no goal about {distance_m} m from ({x0:.2f}, {y0:.2f}) was accepted by {robot_id}")

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)
            if line.startswith("Press Ctrl-C"):
                self._banner.set()
            m = re.match(r"demo: service restarted \(pid (\d+)\)", line)
            if m:
                self.service_pid = int(m.group(1))

    def output(self) -> str:
        return "".join(self.lines)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout=30)
        finally:
            if self.proc.poll() is None:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


@pytest.fixture(scope="package")
def demo(repo_root, tmp_path_factory):
    if not os.path.exists(CHROMIUM):
        pytest.fail(f"{CHROMIUM} not found: install Debian's chromium (scripts/dev.sh test does it)")
    d = Demo(repo_root, tmp_path_factory.mktemp("demo-data"), robots=2)
    yield d
    code = d.stop()
    assert code == 0, d.output()


@pytest.fixture(scope="package")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


class PageWatch:
    """Console errors, page errors and every request URL of a page."""

    def __init__(self, page):
        self.console_errors: list[str] = []
        self.page_errors: list[str] = []
        self.requests: list[str] = []
        page.on("console", lambda m: m.type == "error" and self.console_errors.append(m.text))
        page.on("pageerror", lambda e: self.page_errors.append(str(e)))
        page.on("request", lambda r: self.requests.append(r.url))
        page.on("websocket", lambda ws: self.requests.append(ws.url))

    def foreign_requests(self) -> list[str]:
        out = []
        for url in self.requests:
            u = urlparse(url)
            if u.scheme in ("data", "blob", "about"):
                continue
            if u.hostname not in ("127.0.0.1", "localhost"):
                out.append(url)
        return out


@pytest.fixture(scope="package")
def dashboard(demo, browser):
    """The dashboard page (token stored), opened once for the whole suite."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    context = browser.new_context(viewport={"width": 1440, "height": 1000})
    # anything not on this machine is refused (and recorded by the watch)
    context.route(re.compile(r"^(?!https?://(127\.0\.0\.1|localhost)[:/]).*"), lambda route: route.abort())
    page = context.new_page()
    watch = PageWatch(page)
    t0 = time.monotonic()
    page.goto(f"{demo.url}{HOOKS}#token={demo.control_token}")
    page.wait_for_function("document.getElementById('conn-status').dataset.state === 'open'", timeout=30_000)
    page.load_s = time.monotonic() - t0
    yield page, watch
    page.screenshot(path=str(ARTIFACTS / "dashboard-final.png"), full_page=True)
    context.close()
