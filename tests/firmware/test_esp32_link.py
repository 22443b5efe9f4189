"""The ESP32 telemetry link (``firmware/esp32``), host build, against a live ``abhsmc serve``.

The portable link (``telemetry_link.cpp``) is compiled with g++ together with the host board (I2C
transactions from stdin, HTTP/1.1 over a socket). Frames encoded by the Python codec are fed to it at a
steady rate, as the Mega writes them; the samples it posts must appear in the service's history (the CSV
export) with the values sent, exactly as float32; bad frames are counted and never posted; a service that
goes away and comes back loses nothing within the link's buffer bound, and beyond it exactly the oldest
samples, counted.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import random
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from support import free_port, terminate, wait_for

from firmware.common import i2c_frame as F

REPO = Path(__file__).resolve().parents[2]
ESP32 = REPO / "firmware" / "esp32"
TOKEN = "esp32-link-token"
FIELDS = F.MOTION_FIELDS + F.ERROR_FIELDS
SAMPLE_PERIOD_S = 0.04  # 25 Hz, faster than the Mega's 10 Hz


@pytest.fixture(scope="module")
def link_exe(tmp_path_factory) -> Path:
    cxx = shutil.which("g++")
    if cxx is None:
        pytest.fail("g++ is needed for the ESP32 host build: apt-get install g++")
    exe = tmp_path_factory.mktemp("esp32") / "abhsmc_esp32_host"
    src = [ESP32 / "abhsmc_esp32" / "telemetry_link.cpp", ESP32 / "abhsmc_esp32" / "map_upload.cpp",
           ESP32 / "host" / "board_host.cpp", ESP32 / "host" / "host_main.cpp"]
    subprocess.run([cxx, "-std=c++11", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic",
                    f"-I{ESP32 / 'abhsmc_esp32'}", f"-I{ESP32 / 'host'}", f"-I{REPO / 'firmware' / 'common'}",
                    *map(str, src), "-o", str(exe), "-pthread"], check=True)
    return exe


class Service:
    """``abhsmc serve`` as a child process on a fixed loopback port and data directory (restartable)."""

    def __init__(self, data_dir: Path, port: int) -> None:
        self.data_dir, self.port, self.proc = data_dir, port, None
        self.env_extra: dict[str, str] = {}  # settings of this service (ABHSMC_*)
        self.url = f"http://127.0.0.1:{port}"

    def start(self) -> Service:
        env = {**os.environ, "ABHSMC_INGEST_TOKEN": TOKEN, "ABHSMC_CONTROL_TOKEN": "control",
               "ABHSMC_ZENOH_ENABLED": "false", "ABHSMC_RETENTION_DAYS": "0", **self.env_extra}
        self.proc = subprocess.Popen([sys.executable, "-m", "abhsmc.cli", "serve", "--host", "127.0.0.1",
                                      "--port", str(self.port), "--data-dir", str(self.data_dir)],
                                     cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)

        def up() -> bool:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {self.proc.stderr.read().decode(errors='replace')}")
            try:
                return httpx.get(f"{self.url}/probe.json", timeout=0.5).status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(up, 60, "the service to answer", interval_s=0.05)
        return self

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            terminate(self.proc)
        self.proc = None

    def rows(self, robot: str) -> list[dict[str, str]]:
        r = httpx.get(f"{self.url}/api/robots/{robot}/telemetry.csv", timeout=10,
                      params={"last_s": 86400, "fields": ",".join(("t_robot_s", "seq", *FIELDS, "controller_id"))})
        if r.status_code == 404:
            return []
        r.raise_for_status()
        return list(csv.DictReader(io.StringIO(r.text)))


@pytest.fixture
def service(tmp_path):
    svc = Service(tmp_path / "data", free_port())
    yield svc
    svc.stop()


class Link:
    """The host build as a child: I2C transactions go to its stdin, its final counters come on stdout."""

    def __init__(self, exe: Path, port: int, robot: str, *args: str) -> None:
        self.proc = subprocess.Popen([str(exe), "--port", str(port), "--robot", robot, *args],
                                     env={**os.environ, "ABHSMC_INGEST_TOKEN": TOKEN}, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)

    def send(self, *transactions: bytes) -> None:
        self.proc.stdin.write(F.host_records(transactions))
        self.proc.stdin.flush()

    def finish(self, timeout_s: float = 60) -> dict:
        try:  # closes stdin: the end of the Mega's frames
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
        assert self.proc.returncode == 0, f"link exited {self.proc.returncode}: {err.decode(errors='replace')[-3000:]}"
        return json.loads(out)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def make_samples(n: int, seed: int, first_seq: int = 0) -> list[tuple[int, int, dict[str, float]]]:
    """(seq, t_ms, values) of n samples at the Mega's 100 ms spacing, random values of the robot's range."""
    rng = random.Random(seed)
    out = []
    for i in range(n):
        seq = first_seq + i
        values = {k: rng.uniform(-1.5, 1.5) for k in FIELDS}
        values["e_theta_rad"] = rng.uniform(-math.pi, math.pi)
        values["distance_to_goal_m"] = rng.uniform(0.0, 12.0)
        out.append((seq % 65536, 5000 + 100 * seq, values))
    return out


def feed(link: Link, samples, bad: dict[int, bytes] | None = None, lost: dict[int, int] | None = None) -> None:
    """Each sample's three frames, one sample per SAMPLE_PERIOD_S; ``bad[i]`` is sent before sample i,
    and frame ``lost[i]`` (0 motion, 1 errors, 2 status) of sample i never reaches the ESP32."""
    for i, (seq, t_ms, values) in enumerate(samples):
        if bad and i in bad:
            link.send(bad[i])
        frames = F.encode_sample(seq, t_ms, values, controller=2, neurons=30, load_permille=400 + i,
                                 step_us_max=8000 + i, serial_ok=10 * i, serial_bad=3, overruns=0)
        if lost and i in lost:
            del frames[lost[i]]
        link.send(*frames)
        time.sleep(SAMPLE_PERIOD_S)


def feed_all(link: Link, samples) -> dict:
    """:func:`feed` the samples, end the input and return the link's final counters (the link killed if it
    is still running)."""
    try:
        feed(link, samples)
        return link.finish()
    finally:
        link.kill()


def assert_stored_exactly(rows: list[dict[str, str]], samples, missing: dict[int, tuple[str, ...]] | None = None):
    """The stored rows are these samples, every value the float32 that was sent, the 16-bit counter
    unwrapped; ``missing[i]`` are the fields sample i was posted without (its frame was lost)."""
    by_seq = {int(r["seq"]): r for r in rows}
    assert len(rows) == len(by_seq) == len(samples), (len(rows), len(by_seq), len(samples))
    for i, (seq16, t_ms, values) in enumerate(samples):
        seq = (t_ms - 5000) // 100  # make_samples' unwrapped counter
        assert seq % 65536 == seq16
        row = by_seq[seq]
        assert float(row["t_robot_s"]) == t_ms / 1000
        for k, v in values.items():
            if missing and k in missing.get(i, ()):
                assert row[k] == "", (seq, k, row[k])
            else:
                assert f32(float(row[k])) == f32(v), (seq, k, row[k], v)
        assert row["controller_id"] == "abhsmc"


@pytest.mark.slow
def test_samples_reach_the_service_history_and_bad_frames_are_counted_not_posted(link_exe, service):
    service.start()
    samples = make_samples(60, seed=1)
    good = F.encode_values(F.KIND_MOTION, 999, 1, [9.0, 9.0, 9.0, 9.0])

    def recrc(b: bytes) -> bytes:
        return b[:25] + struct.pack("<H", F.crc16(b[:25]))

    rng = random.Random(3)
    bad = {
        3: b"\x01" + bytes(rng.randrange(256) for _ in range(26)),          # noise after a version byte: CRC
        7: good[:19],                                                       # truncated transaction
        11: good[:-1] + bytes([good[-1] ^ 0x80]),                           # CRC
        13: recrc(b"\x02" + good[1:]),                                      # version 2
        17: recrc(good[:9] + struct.pack("<f", math.nan) + good[13:]),     # NaN
        19: recrc(good[:13] + struct.pack("<f", math.inf) + good[17:]),    # infinity
        23: F.encode_values(F.KIND_ERRORS, 999, 1, [0, 0, 0, -1.0]),        # negative distance
        29: recrc(good[:1] + b"\x09" + good[2:]),                           # unknown kind
        31: bytes(40),                                                      # longer than any frame
    }
    for frame in bad.values():  # the Python codec refuses each of them too
        with pytest.raises(F.FrameError):
            F.decode(frame)
    link = Link(link_exe, service.port, "esp32-live", "--batch", "5", "--status-period-ms", "300")
    try:
        feed(link, samples, bad, lost={41: 1, 47: 0, 53: 2})  # errors, motion, status frames lost
        counters = link.finish()
    finally:
        link.kill()
    esp = counters["esp32"]
    assert esp["frames_bad"] == len(bad)
    assert (esp["bad_length"], esp["bad_version"], esp["bad_kind"], esp["bad_crc"], esp["bad_value"]) == (2, 1, 1, 2, 3)
    assert esp["frames_ok"] == 3 * len(samples) - 3 and esp["i2c_overflow"] == 0
    assert esp["samples"] == esp["samples_posted"] == len(samples)
    assert esp["samples_partial"] == 2  # a missing status frame leaves the sample whole
    assert esp["samples_dropped"] == esp["samples_rejected"] == 0
    assert esp["posts_ok"] >= len(samples) // 5  # batches: up to 5 samples per post
    assert_stored_exactly(service.rows("esp32-live"), samples, missing={41: F.ERROR_FIELDS, 47: F.MOTION_FIELDS})

    # the Mega's status and the link's counters, in the firmware node of the Firebase-compatible tree
    node = httpx.get(f"{service.url}/robots/esp32-live/firmware.json", timeout=10).json()
    assert node["esp32"]["frames_bad"] == len(bad) and node["esp32"]["samples_posted"] == len(samples)
    n = len(samples) - 1
    assert node["mega"] == {"seq": samples[-1][0], "t_ms": samples[-1][1], "braking": False, "link_lost": False,
                            "overrun": False, "goal": False, "controller": "abhsmc", "neurons": 30,
                            "load": (400 + n) / 1000, "step_us_max": 8000 + n, "serial_ok": 10 * n,
                            "serial_bad": 3, "overruns": 0, "link_losses": 0, "i2c_failed": 0}


@pytest.mark.slow
def test_firebase_path_pushes_every_sample(link_exe, service):
    service.start()
    samples = make_samples(15, seed=2, first_seq=65530)  # the Mega's 16-bit counter wraps
    link = Link(link_exe, service.port, "esp32-fb", "--api", "firebase", "--status-period-ms", "0")
    counters = feed_all(link, samples)
    assert counters["esp32"]["samples_posted"] == len(samples) == counters["esp32"]["posts_ok"]
    assert_stored_exactly(service.rows("esp32-fb"), samples)
    pushes = httpx.get(f"{service.url}/robots/esp32-fb/telemetry.json", timeout=10).json()
    assert sorted(p["seq"] for p in pushes.values()) == list(range(65530, 65545))


@pytest.mark.slow
def test_a_service_that_goes_down_and_comes_back_loses_nothing_within_the_buffer(link_exe, service):
    service.start()
    before, during = make_samples(5, seed=4), make_samples(25, seed=5, first_seq=5)
    link = Link(link_exe, service.port, "esp32-outage", "--buffer", "30", "--batch", "5", "--batch-wait-ms", "100",
                "--backoff-min-ms", "50", "--backoff-max-ms", "400", "--status-period-ms", "0")
    try:
        feed(link, before)
        wait_for(lambda: len(service.rows("esp32-outage")) == 5, 20, "the first samples to be stored")
        service.stop()
        feed(link, during)  # 25 samples into a buffer of 30 while nothing answers
        service.start()
        counters = link.finish()
    finally:
        link.kill()
    esp = counters["esp32"]
    assert esp["posts_failed"] > 0, "the outage was not seen"
    assert esp["samples_dropped"] == 0 and esp["samples_posted"] == 30
    assert_stored_exactly(service.rows("esp32-outage"), before + during)


@pytest.mark.parametrize("clock_start_ms", [2**31 - 600, 2**32 - 600], ids=["24.9 days up", "49.7 days up"])
def test_a_board_up_for_weeks_keeps_posting_across_its_clock_sign_and_wrap(link_exe, service, clock_start_ms):
    """millis() passes 2^31 after 24.9 days and wraps to 0 after 49.7: the link's waits are differences
    of readings, so posting goes on through both (a comparison with a never-set deadline of 0 stopped every
    post from day 24.9 on, while the status kept coming)."""
    service.start()
    samples = make_samples(30, seed=9)
    link = Link(link_exe, service.port, "esp32-weeks", "--batch", "5", "--batch-wait-ms", "100",
                "--status-period-ms", "200", "--clock-start-ms", str(clock_start_ms))
    esp = feed_all(link, samples)["esp32"]  # 30 samples over 1.2 s: the clock crosses the boundary half-way
    assert esp["samples_posted"] == 30 and esp["samples_dropped"] == 0 and esp["posts_failed"] == 0, esp
    assert_stored_exactly(service.rows("esp32-weeks"), samples)


def test_a_batch_larger_than_the_services_burst_is_sent_in_halves_and_nothing_is_lost(link_exe, tmp_path):
    """A service whose ingest burst is 3 answers 413 to a post of 5 (no wait can admit it): the link halves
    its batch and keeps the size that fits, instead of dropping each batch as refused."""
    svc = Service(tmp_path / "data", free_port())
    svc.env_extra = {"ABHSMC_INGEST_BURST": "3"}
    svc.start()
    try:
        samples = make_samples(20, seed=10)
        # batches wait to be full (5), each one more than the burst
        link = Link(link_exe, svc.port, "esp32-burst", "--batch", "5", "--batch-wait-ms", "5000",
                    "--status-period-ms", "0")
        esp = feed_all(link, samples)["esp32"]
        assert esp["samples_posted"] == 20 and esp["samples_rejected"] == 0 and esp["samples_dropped"] == 0, esp
        assert_stored_exactly(svc.rows("esp32-burst"), samples)
    finally:
        svc.stop()


class SlowService:
    """A real HTTP server that takes ``delay_s`` to answer every request (a service on a slow network), and
    keeps the samples posted to it."""

    def __init__(self, delay_s: float) -> None:
        import http.server
        import threading

        self.samples: list[dict] = []
        outer = self

        class Handler(http.server.BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"  # as the service answers (the link closes each connection)

            def _answer(self) -> None:
                body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
                time.sleep(delay_s)
                if self.command == "POST" and self.path.endswith("/telemetry"):
                    batch = json.loads(body)
                    outer.samples.extend(batch)
                    out = json.dumps({"stored": len(batch)}).encode()
                else:
                    out = body
                self.send_response(200)
                self.send_header("Content-Length", str(len(out)))
                self.end_headers()
                self.wfile.write(out)

            do_POST = do_PUT = _answer

            def log_message(self, *args) -> None:
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = self.server.server_address[1]
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def test_a_service_slow_to_answer_loses_no_i2c_frame_and_the_backlog_catches_up(link_exe):
    """Every request takes 0.5 s: one poll() makes one request at most (a sample post or the status, not both),
    the I2C queue holds the frames that arrive meanwhile, and the samples buffered behind go in the largest
    batches (ABHSMC_LINK_BATCH_MAX): 100 samples at 25 Hz all posted, none dropped, no I2C transaction lost
    (with a post and a status PUT per poll and 64 queue slots, transactions were lost and the buffer only grew)."""
    slow = SlowService(0.5)
    samples = make_samples(100, seed=11)
    link = Link(link_exe, slow.port, "esp32-slow", "--batch", "5", "--status-period-ms", "200")
    try:
        esp = feed_all(link, samples)["esp32"]
    finally:
        slow.close()
    assert esp["i2c_overflow"] == 0 and esp["samples_dropped"] == 0, esp
    assert esp["samples_posted"] == 100 and sorted(s["seq"] for s in slow.samples) == list(range(100)), esp
    assert esp["posts_ok"] < 100 / 5  # the backlog went in batches larger than --batch


@pytest.mark.slow
def test_beyond_the_buffer_bound_the_oldest_samples_are_dropped_and_counted(link_exe, service):
    samples = make_samples(25, seed=6)
    link = Link(link_exe, service.port, "esp32-full", "--buffer", "10", "--batch", "5", "--backoff-min-ms", "50",
                "--backoff-max-ms", "200", "--status-period-ms", "0")
    try:
        feed(link, samples)  # no service yet: everything waits in a FIFO of 10
        service.start()
        counters = link.finish()
    finally:
        link.kill()
    esp = counters["esp32"]
    assert esp["samples"] == 25 and esp["samples_dropped"] == 15 and esp["samples_posted"] == 10
    assert_stored_exactly(service.rows("esp32-full"), samples[15:])


def test_usage_errors_say_what_is_wrong(link_exe):
    def run(*args: str, token: str | None = TOKEN) -> subprocess.CompletedProcess:
        env = {k: v for k, v in os.environ.items() if k != "ABHSMC_INGEST_TOKEN"}
        if token is not None:
            env["ABHSMC_INGEST_TOKEN"] = token
        return subprocess.run([str(link_exe), *args], env=env, input=b"", capture_output=True, timeout=30)

    r = run("--port", "8000", token=None)
    assert r.returncode == 2 and b"set ABHSMC_INGEST_TOKEN" in r.stderr
    r = run("--port", "99999")
    assert r.returncode == 2 and b"--port wants a whole number in 1..65535, got: 99999" in r.stderr
    r = run("--port", "8000", "--api", "mqtt")
    assert r.returncode == 2 and b"--api is 'rest' or 'firebase'" in r.stderr
    r = run("--port", "8000", "--bogus", "1")
    assert r.returncode == 2 and b"unknown option: --bogus" in r.stderr
    # what would go into the request line or be cut from the header silently
    for robot in ("bad/id", "r?x=1", "-r", "r" * 65, "r\r\nX: y"):
        r = run("--port", "8000", "--robot", robot)
        assert r.returncode == 2 and b"the robot id " in r.stderr, (robot, r.stderr)
    r = run("--port", "8000", token="t" * 151)
    assert r.returncode == 2 and b"longer than the 150 characters" in r.stderr
    r = run("--port", "8000", "--robot", "esp32-ok", "--drain-timeout-s", "0", token="t" * 150)
    assert r.returncode == 0, r.stderr


@pytest.mark.slow
def test_refused_samples_are_dropped_and_counted_but_a_wrong_token_keeps_them(link_exe, service):
    service.start()
    samples = make_samples(7, seed=7)
    # a speed the frame codec passes (finite) but the service refuses (beyond its physical range of 100
    # m/s): 422 for every post, which resending cannot change; the batch is retried one sample at a time,
    # then each is dropped as rejected
    too_fast = [(seq, t_ms, {**values, "v_mps": 500.0}) for seq, t_ms, values in samples]
    link = Link(link_exe, service.port, "esp32-refused", "--batch", "5", "--status-period-ms", "0")
    esp = feed_all(link, too_fast)["esp32"]
    assert esp["samples_rejected"] == 7 and esp["samples_posted"] == 0 and esp["samples_dropped"] == 0

    # a wrong token (401) is the operator's to fix: the samples stay buffered, nothing is dropped
    proc = subprocess.Popen([str(link_exe), "--port", str(service.port), "--robot", "esp32-token",
                             "--backoff-max-ms", "200", "--drain-timeout-s", "2", "--status-period-ms", "0"],
                            env={**os.environ, "ABHSMC_INGEST_TOKEN": "not-the-token"}, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    frames = F.host_records(f for s in samples for f in F.encode_sample(*s))
    out, err = proc.communicate(frames, timeout=60)
    assert proc.returncode == 3, err.decode(errors="replace")  # 3: samples still buffered at the end
    esp = json.loads(out)["esp32"]
    assert esp["buffered"] == 7 and esp["samples_rejected"] == 0 and esp["posts_failed"] >= 2
    assert b"HTTP 401" in err
    assert service.rows("esp32-token") == []
