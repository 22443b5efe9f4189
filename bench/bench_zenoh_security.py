"""What zenoh's security costs: telemetry throughput and command round trip, secured vs open, in one run.

Usage::

    .venv/bin/python bench/bench_zenoh_security.py                 # about 30 s
    .venv/bin/python bench/bench_zenoh_security.py --samples 200000 --queries 2000 --repeat 3

Two sessions in this process, a "service" that listens and a "robot" that connects, in three settings:

* **open**: ``tcp/127.0.0.1`` without credentials (the zero-config default);
* **tls**: ``tls/127.0.0.1`` with user/password against a users file, no access control;
* **secured**: ``tls/127.0.0.1`` with user/password against a users file, the service's access control
  (:func:`zenohsec.config.service_access_control`) and the robot's own
  (:func:`zenohsec.config.robot_access_control`) — what ``abhsmc serve`` / ``abhsmc robot`` use with
  credentials; certificates from ``examples/zenoh/make_credentials.py`` in a temporary directory.

Measured per setting (best of ``--repeat``): the robot puts ``--samples`` telemetry-sized payloads (a real
:class:`protocol.messages.Telemetry`, ``CongestionControl.BLOCK`` so nothing is dropped) into the service's
subscriber FIFO — samples/s from the first put to the last receipt; and ``--queries`` command queries
service → robot queryable → reply, one at a time — p50 / p99 round trip. Printed: each setting with its
ratio to the open one.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from abhsmc.launcher import free_ports  # noqa: E402

SETTINGS = {"open": "open (tcp, no auth)", "tls": "tls + usrpwd, no ACL", "secured": "tls + usrpwd + ACL"}


def _sessions(setting: str, creds: Path):
    import zenoh

    from zenohsec import config as zc

    if setting == "open":
        endpoint = f"tcp/127.0.0.1:{free_ports(1)[0]}"
        return (zenoh.open(zc.make_config("peer", listen=[endpoint])),
                zenoh.open(zc.make_config("peer", connect=[endpoint])))
    endpoint = f"tls/127.0.0.1:{free_ports(1)[0]}"
    service_sec = zc.load_security(users_file=creds / "users.txt", tls_root_ca=creds / "ca.pem",
                                   tls_cert=creds / "service.pem", tls_key=creds / "service.key")
    robot_sec = zc.load_security(user="robot1", password_file=creds / "robot1.password", tls_root_ca=creds / "ca.pem")
    if setting == "secured":
        service_sec = service_sec.with_access_control(zc.service_access_control(["robot1"]))
        robot_sec = robot_sec.with_access_control(zc.robot_access_control("robot1"))
    return (zenoh.open(zc.make_config("peer", listen=[endpoint], security=service_sec)),
            zenoh.open(zc.make_config("peer", connect=[endpoint], security=robot_sec)))


def _measure(setting: str, creds: Path, samples: int, queries: int) -> tuple[float, float, float]:
    import zenoh

    from protocol import keys
    from protocol.messages import CommandReply, ControllerCommand, Telemetry

    service, robot = _sessions(setting, creds)
    try:
        sub = service.declare_subscriber(keys.ALL, zenoh.handlers.FifoChannel(65_536))
        reply = CommandReply.ok(controller_id="bhsmc").to_bytes()
        qa = robot.declare_queryable(f"{keys.PREFIX}/robot1/cmd/**",
                                     lambda q: q.reply(q.key_expr, reply))
        pub = robot.declare_publisher(keys.telemetry("robot1"), congestion_control=zenoh.CongestionControl.BLOCK)
        deadline = time.monotonic() + 20
        while not list(robot.info.peers_zid()) and time.monotonic() < deadline:
            time.sleep(0.05)
        # routes settle: wait until a probe arrives and a query is answered
        while time.monotonic() < deadline:
            pub.put(b"probe")
            if sub.try_recv() is not None:
                break
            time.sleep(0.05)
        while sub.try_recv() is not None:
            pass
        payload = Telemetry(seq=1, t_robot_s=1.0, t_wall_s=time.time(), x_m=1.0, y_m=2.0, theta_rad=0.1, v_mps=0.25,
                            omega_radps=0.01, x_r_m=1.0, y_r_m=2.0, theta_r_rad=0.1, v_r_mps=0.25, omega_r_radps=0.0,
                            e_x_m=1e-4, e_y_m=-1e-4, e_theta_rad=1e-5, controller_id="abhsmc",
                            nav_state="following").to_bytes()
        got = 0
        t0 = time.perf_counter()
        for _ in range(samples):
            pub.put(payload)
            while sub.try_recv() is not None:
                got += 1
        while got < samples and time.perf_counter() - t0 < 60:
            if sub.recv() is not None:
                got += 1
        rate = got / (time.perf_counter() - t0)
        if got != samples:
            raise SystemExit(f"lost samples: {got} of {samples} received")
        cmd = ControllerCommand(controller_id="bhsmc").to_bytes()
        key = keys.cmd_controller("robot1")
        rtts = []
        for _ in range(queries):
            t = time.perf_counter()
            replies = [r for r in service.get(key, payload=cmd, timeout=2.0) if r.ok is not None]
            rtts.append(time.perf_counter() - t)
            if len(replies) != 1:
                raise SystemExit(f"query got {len(replies)} replies")
        rtts.sort()
        qa.undeclare()
        return rate, rtts[len(rtts) // 2], rtts[min(len(rtts) - 1, int(0.99 * len(rtts)))]
    finally:
        robot.close()
        service.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--queries", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        creds = Path(tmp) / "secrets"
        done = subprocess.run([sys.executable, str(REPO / "examples/zenoh/make_credentials.py"), "--out", str(creds),
                               "--robot", "robot1", "--host", "127.0.0.1"], capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(done.stderr)
        best = {}
        for _ in range(args.repeat):
            for setting in SETTINGS:  # interleaved, so a load change hits all of them
                rate, p50, p99 = _measure(setting, creds, args.samples, args.queries)
                old = best.get(setting)
                best[setting] = (max(rate, old[0]) if old else rate, min(p50, old[1]) if old else p50,
                                 min(p99, old[2]) if old else p99)
    r0, a0, b0 = best["open"]
    for setting, name in SETTINGS.items():
        rate, p50, p99 = best[setting]
        print(f"{name:22s} throughput {rate:9,.0f} samples/s ({rate / r0:4.2f}x open)   command round trip "
              f"p50 {p50 * 1e3:6.3f} ms ({p50 / a0:4.2f}x)  p99 {p99 * 1e3:6.3f} ms ({p99 / b0:4.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
