"""The backend tests' servers and clients, in one place (imported by the tests as ``service_support``; their
fixtures are in this folder's conftest.py): an ASGI app under uvicorn on a free loopback
port (:class:`support.AppServer`, shared with the interop tests), the whole service with a real zenoh peer and a temporary SQLite file
(:class:`LiveServer`), a raw-socket client that reads responses like the Firebase-ESP-Client library
(:class:`EspClient`) and a synthetic robot (publisher + command queryables) standing in for the robot
process (:class:`FakeRobot`)."""

from __future__ import annotations

import socket
from collections.abc import Callable
from pathlib import Path

import httpx
from support import AppServer, free_port, wait_for

from protocol import keys
from protocol.messages import CommandReply, Gains, GainSpec, Message, OccupancyGrid, Pose2D

HOLD = object()
INGEST = "ingest-secret"
CONTROL = "control-secret"


class LiveServer(AppServer):
    """``create_app(Settings(...))`` with its zenoh bridge on a free loopback endpoint, started at once."""

    def __init__(self, tmp: Path, **overrides):
        from backend.app import create_app
        from backend.core.settings import Settings

        self.zenoh_endpoint = f"tcp/127.0.0.1:{free_port()}"
        # writer_queue_delay_s: the tests count every sample they publish, and on a loaded machine a commit
        # can wait longer than the default freshness bound, past which new zenoh samples are dropped (that
        # bound has its own test, in test_floods); a test that wants it passes it
        values = dict(data_dir=tmp, ingest_token=INGEST, control_token=CONTROL,
                      zenoh_listen=[self.zenoh_endpoint], command_timeout_s=2.0, retention_days=0,
                      writer_queue_delay_s=30.0)
        values.update(overrides)
        self.settings = Settings(**values)
        super().__init__(create_app(self.settings))
        self.start()
        self.ws_url = f"ws://127.0.0.1:{self.port}/ws"
        self.http = httpx.Client(base_url=self.url, timeout=10.0)

    @property
    def parts(self):
        """The app's :class:`backend.core.components.Components`."""
        return self.app.state.components

    def control(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {CONTROL}"}

    def stop(self) -> None:
        self.http.close()
        super().stop()


class EspClient:
    """A raw-socket HTTP/1.1 client that behaves like Firebase-ESP-Client.

    It sends requests without a ``Content-Type`` header and with ``Connection: keep-alive``, and it
    reads the response header block the way the library does: status from ``"HTTP/1.1 "``, then a
    *case-sensitive* search for ``"Content-Length: "``, ``"Content-Type: "``,
    ``"Transfer-Encoding: chunked"`` and ``"Connection: "``.  A response whose length cannot be found
    that way is an error (the library would wait for the read timeout and fail).
    """

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.host = host
        self.port = port
        self.sock = socket.create_connection((host, port), timeout=10)
        self.buf = b""

    def close(self) -> None:
        self.sock.close()

    def _fill(self) -> None:
        chunk = self.sock.recv(65536)
        if not chunk:
            raise ConnectionError("server closed the connection")
        self.buf += chunk

    def request(self, method: str, target: str, body: bytes | None = None, headers: dict | None = None):
        lines = [f"{method} {target} HTTP/1.1", f"Host: {self.host}:{self.port}", "Connection: keep-alive"]
        for k, v in (headers or {}).items():
            lines.append(f"{k}: {v}")
        if body is not None:
            lines.append(f"Content-Length: {len(body)}")
        raw = ("\r\n".join(lines) + "\r\n\r\n").encode() + (body or b"")
        self.sock.sendall(raw)
        while b"\r\n\r\n" not in self.buf:
            self._fill()
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        header_text = head.decode("latin-1") + "\r\n"
        assert header_text.startswith("HTTP/1.1 "), header_text
        status = int(header_text[9:12])
        result = {"status": status, "header_text": header_text}
        for token, key in (("Content-Type: ", "content_type"), ("Connection: ", "connection")):
            pos = header_text.find(token)  # case-sensitive, as in the library
            result[key] = header_text[pos + len(token): header_text.find("\r\n", pos)] if pos >= 0 else None
        if status in (204, 304):  # the library finishes a 204 response at the end of the headers
            result["body"] = b""
        elif header_text.find("Transfer-Encoding: chunked") >= 0:
            result["body"] = self._read_chunked()
        else:
            pos = header_text.find("Content-Length: ")
            if pos < 0:
                raise AssertionError(f"no case-sensitive 'Content-Length: ' in response headers:\n{header_text}")
            length = int(header_text[pos + 16: header_text.find("\r\n", pos)])
            while len(self.buf) < length:
                self._fill()
            result["body"], self.buf = self.buf[:length], self.buf[length:]
        return result

    def _read_chunked(self) -> bytes:
        out = b""
        while True:
            while b"\r\n" not in self.buf:
                self._fill()
            size_line, self.buf = self.buf.split(b"\r\n", 1)
            size = int(size_line.split(b";")[0], 16)
            while len(self.buf) < size + 2:
                self._fill()
            out += self.buf[:size]
            self.buf = self.buf[size + 2:]
            if size == 0:
                return out


class FakeRobot:
    """A zenoh peer connected to the service that publishes like a robot and answers commands.

    ``handlers[topic](payload_bytes)`` returns a CommandReply (sent), raw ``bytes`` (sent as is), ``None``
    (the query is dropped unanswered) or ``HOLD`` (the query is kept open, unanswered: a hung robot).
    """

    def __init__(self, endpoint: str, robot_id: str = "r1", grid: OccupancyGrid | None = None):
        import zenoh

        from zenohsec.config import make_config

        self.robot_id = robot_id
        self.session = zenoh.open(make_config("peer", connect=[endpoint]))
        self.requests: list[tuple[str, bytes]] = []
        self.held: list = []
        self.grid = grid
        self.handlers: dict[str, Callable[[bytes], CommandReply | None]] = {
            t: (lambda p: CommandReply.ok()) for t in keys.COMMAND_TOPICS
        }
        self._qs = [self.session.declare_queryable(keys.key(robot_id, t), self._make_handler(t))
                    for t in keys.COMMAND_TOPICS]
        self._qs.append(self.session.declare_queryable(keys.map(robot_id), self._on_map))

    def _make_handler(self, topic: str):
        def handle(query):
            payload = query.payload.to_bytes() if query.payload is not None else b""
            self.requests.append((topic, payload))
            reply = self.handlers[topic](payload)
            if reply is HOLD:
                self.held.append(query)
            elif isinstance(reply, bytes):
                query.reply(query.key_expr, reply)
            elif reply is not None:
                query.reply(query.key_expr, reply.to_bytes())
        return handle

    def _on_map(self, query):
        if self.grid is not None:
            query.reply(query.key_expr, self.grid.to_bytes())

    def put(self, topic: str, msg: Message | bytes) -> None:
        self.session.put(keys.key(self.robot_id, topic), msg if isinstance(msg, bytes) else msg.to_bytes())

    def close(self) -> None:
        self.held.clear()
        for q in self._qs:
            try:
                q.undeclare()
            except Exception:
                pass
        self.session.close()


def small_grid() -> OccupancyGrid:
    cells = [[0] * 8 for _ in range(6)]
    cells[2][3] = 100
    return OccupancyGrid.from_cells(cells, 0.25, Pose2D(x=-1.0, y=-1.0))


def abhsmc_gains() -> Gains:
    """The gains message a robot running ABHSMC sends: values and specification (Table 2 defaults)."""
    from controller.specs import gain_specs

    specs = {k: GainSpec.model_validate(v) for k, v in gain_specs("abhsmc").items()}
    return Gains(controller_id="abhsmc", values={k: s.default for k, s in specs.items()}, specs=specs)


def connect_robot(server: LiveServer, robot_id: str, grid: OccupancyGrid | None = None) -> FakeRobot:
    """A FakeRobot whose status and gains (with their specification) the service has received (zenoh routes
    are established)."""
    from protocol.messages import Status

    robot = FakeRobot(server.zenoh_endpoint, robot_id, grid)
    gains = abhsmc_gains()

    def seen():
        robot.put("status", Status(nav_state="idle", controller_id="abhsmc", kind="sim", heartbeat=True))
        robot.put("gains", gains)
        latest = server.parts.latest
        return (server.parts.registry.known(robot_id) and latest.get(robot_id, "status") is not None
                and latest.get(robot_id, "gains") is not None)

    wait_for(seen, 10, f"the service to see robot {robot_id}", interval_s=0.1)
    return robot


__all__ = ["CONTROL", "HOLD", "INGEST", "AppServer", "EspClient", "FakeRobot", "LiveServer", "abhsmc_gains",
           "connect_robot", "small_grid"]
