"""The robot process: a :class:`nav.navsim.NavSimulation` run in real time (or faster) behind zenoh.

It publishes the wire contract's topics (:mod:`protocol.keys`) and answers the map queryable and the
command queries. Commands arrive on zenoh *FIFO handler* queryables that the control loop polls between
two control steps, so every command (new goal, new gains, controller switch, obstacle edit) is applied
atomically between ``sim.step()`` calls, on the loop's own thread, and answered with exactly one
:class:`protocol.messages.CommandReply`.

Rates (robot time; at ``speed`` K the wall-clock rates are K times higher):

=================  ===========================================================
telemetry          every 0.02 s (50 Hz)
plan/local         every 0.1 s (10 Hz) while a local plan exists
plan/global        when the path changes
scan               each new scan (the lidar rate of the world file)
status             on every change (state, goal, controller, failure, events) and a 1 Hz
                   (wall clock) heartbeat; in a mapping world it carries ``map_revision``, the
                   revision the ``map`` queryable serves now (the notice that the map changed)
gains              on change, and re-sent every ``latch_period_s`` (wall) with the global plan so a
                   service that (re)started later still learns them; with the active controller's
                   gain specification (:func:`controller.specs.gain_specs`)
=================  ===========================================================

The ``map`` queryable answers the world's map, or, in a mapping world, the map built so far
(``OccupancyGrid.revision`` = :attr:`nav.navsim.NavSimulation.map_revision`, made once per revision).
In a localisation mode other than ground truth the telemetry pose ``x_m, y_m, theta_rad`` (and the
errors and the distance to the goal computed from it) is the robot's estimate, what its navigator
uses, as a real robot would send; the simulation's true pose goes in ``x_true_m, y_true_m,
theta_true_rad``.

The robot never exits on its own numbers: the navigator turns a non-finite or out-of-envelope state,
reference or torque into its ``fault`` state (brake, hold, gains rolled back; docs/navigation.md), and
the loop guards each step, so an exception of one becomes a ``step_error`` fault and the loop goes on;
after a fault that rolled the gains back the gains are published again.

The node is the scheduler only: the messages are pure functions of the simulation's state
(:mod:`robot.messages`), the commands a table of handlers (:data:`robot.commands.COMMANDS`), and the
simulation is typed by what the node uses of it (:class:`robot.simulation.RobotSimulation`).

The zenoh session is configured once (peer on explicit loopback endpoints, or client of a router);
zenoh itself retries the connect endpoints, so the robot keeps running while the service is down and
reconnects when it comes back.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from protocol import keys
from protocol.messages import CommandReply, OccupancyGrid, Telemetry, new_run_id
from robot import messages as wire
from robot.commands import COMMANDS, Outcome
from robot.simulation import RobotSimulation

TELEMETRY_PERIOD_S = 0.02
LOCAL_PLAN_PERIOD_S = 0.1
HEARTBEAT_PERIOD_S = 1.0
#: if the loop falls further behind real time than this, it stops trying to catch up [s wall]
MAX_LAG_S = 0.25

#: publishers that drop samples under congestion (a newer one follows) and those that block (latched state)
_DROPPING = (keys.TELEMETRY, keys.PLAN_LOCAL, keys.SCAN)
_BLOCKING = (keys.PLAN_GLOBAL, keys.STATUS, keys.GAINS)


class RobotNode:
    """Couple a navigation simulation to a zenoh session.

    Parameters
    ----------
    sim : RobotSimulation
        The simulation (e.g. :class:`nav.navsim.NavSimulation`).
    robot_id : str
        The ``<robot_id>`` of the key expressions (validated by :func:`protocol.keys.validate_robot_id`).
    session : zenoh.Session
        An open session; the node declares its publishers/queryables on it and undeclares them in
        :meth:`close` (the session itself stays the caller's).
    speed : float
        Simulated seconds per wall-clock second (1 = real time). ``math.inf`` runs as fast as possible.
    auto_goals : list of (x_m, y_m, theta_rad | None), optional
        Goals to cycle through on their own (the demo): the next one is sent ``auto_goal_pause_s`` of
        robot time after the previous one was reached (or failed). The first user command stops it.
    log : callable, optional
        ``log(str)`` for diagnostics (default: stderr).
    run_id : str, optional
        This start of the robot process, sent in every telemetry sample (default: a new one from
        :func:`protocol.messages.new_run_id`, the UTC start time plus a random suffix).
    journal : robot.restore.CommandJournal, optional
        Keeps the accepted commands, which a restarted process applies again (:mod:`robot.restore`).
    """

    def __init__(
        self,
        sim: RobotSimulation,
        robot_id: str,
        session,
        speed: float = 1.0,
        auto_goals: list[tuple[float, float, float | None]] | None = None,
        auto_goal_pause_s: float = 3.0,
        latch_period_s: float = 5.0,
        log: Callable[[str], None] | None = None,
        run_id: str | None = None,
        journal=None,
    ):
        import zenoh

        if not (speed > 0):
            raise ValueError(f"speed must be > 0 (simulated seconds per wall second), got {speed!r}")
        self.sim = sim
        self.robot_id = keys.validate_robot_id(robot_id)
        #: this start of the robot process, carried in every telemetry sample
        self.run_id = run_id or new_run_id()
        self.session = session
        self.speed = float(speed)
        self.auto_goals = list(auto_goals or [])
        self.auto_goal_pause_s = float(auto_goal_pause_s)
        self.latch_period_s = float(latch_period_s)
        self.log = log or (lambda msg: print(f"[robot {robot_id}] {msg}", file=sys.stderr, flush=True))
        self._stop = threading.Event()
        self.seq = 0
        self.status_seq = 0
        self.commands_applied = 0
        self.overruns = 0
        #: control steps that raised (each put the robot into fault) and publishing rounds that raised
        self.step_failures = 0
        self.publish_failures = 0
        self._auto_index = 0
        self._auto_next_t: float | None = 0.0 if self.auto_goals else None
        self._user_took_over = False
        self._specs = wire.GainSpecCache()
        self.journal = journal

        rid = self.robot_id
        congestion = {**dict.fromkeys(_DROPPING, zenoh.CongestionControl.DROP),
                      **dict.fromkeys(_BLOCKING, zenoh.CongestionControl.BLOCK)}
        self._pub = {topic: session.declare_publisher(keys.key(rid, topic), congestion_control=cc)
                     for topic, cc in congestion.items()}
        # FIFO-channel queryables: polled by the control loop between steps (atomic application)
        self._queryables = {topic: session.declare_queryable(keys.key(rid, topic))
                            for topic in (keys.MAP, *COMMANDS)}
        self._map_bytes: bytes | None = None
        self._map_bytes_revision: int | None = None
        self._last_status_key: tuple | None = None
        self._pending_events: list[dict] = []
        self._announced: list[dict] = []
        # held until the service links, like a restart: published before that, it would be lost
        self.announce("run_started", run_id=self.run_id)
        self._last_global: np.ndarray | None = None
        self._last_scan_id: int | None = None
        self._last_obstacle_ids: tuple | None = None
        self._next_telemetry_t = -math.inf
        self._next_local_t = -math.inf
        self._next_heartbeat_wall = -math.inf
        self._next_latch_wall = -math.inf
        self._closed = False

    # ------------------------------------------------------------------ lifecycle

    def stop(self) -> None:
        """Ask :meth:`run` to return after the current step (safe from signal handlers/threads)."""
        self._stop.set()

    def close(self) -> None:
        """Undeclare every publisher and queryable (the session stays open)."""
        if self._closed:
            return
        self._closed = True
        for ent in [*self._queryables.values(), *self._pub.values()]:
            try:
                ent.undeclare()
            except Exception:  # noqa: BLE001 - session may already be closed
                pass

    def run(self, duration_s: float | None = None) -> None:
        """Run until :meth:`stop` (or ``duration_s`` of robot time has passed).

        Real-time pacing: robot time ``t`` is due at wall time ``wall0 + (t - t0) / speed``; the loop
        sleeps until then. If it falls more than :data:`MAX_LAG_S` behind (a slow step), it re-anchors
        instead of racing to catch up, and counts an overrun.
        """
        sim = self.sim
        dt = float(sim.control_dt_s)
        t0 = float(sim.t_s)
        wall0 = time.monotonic()
        t_end = None if duration_s is None else t0 + float(duration_s)
        self._publish_all_latched(force_status=True)
        while not self._stop.is_set():
            self.poll_commands()
            self._auto_goal()
            stepped = self._guarded_step()
            self._guarded_publish()
            if not stepped:
                # the step failed before robot time advanced: pause one control period (no busy loop) and
                # pace on from here
                self._stop.wait(dt / self.speed if math.isfinite(self.speed) else dt)
                if math.isfinite(self.speed):
                    wall0 = time.monotonic() - (sim.t_s - t0) / self.speed
                continue
            if t_end is not None and sim.t_s >= t_end - 1e-9:
                break
            if math.isinf(self.speed):
                continue
            due = wall0 + (sim.t_s - t0) / self.speed
            now = time.monotonic()
            lag = now - due
            if lag > MAX_LAG_S:
                self.overruns += 1
                wall0 += lag  # give up on the backlog: keep pacing from here
            elif due > now:
                # sleep in short slices so commands and stop requests are served promptly
                self._stop.wait(min(due - now, max(dt / self.speed, 0.001)))
        self._publish_status(force=True)

    def _guarded_step(self) -> bool:
        """One ``sim.step()``; an exception puts the robot into ``fault`` (brake, hold, gains rolled back)
        instead of ending the process. Returns whether the step completed."""
        try:
            self.sim.step()
        except Exception as exc:  # noqa: BLE001 - a numeric or planning failure must not kill the robot
            self.step_failures += 1
            text = f"{type(exc).__name__}: {exc}"[:500]
            if self.step_failures <= 3 or self.step_failures % 1000 == 0:
                self.log(f"step failed ({self.step_failures} so far), robot put into fault: {text}")
            try:
                self.sim.fault("step_error", f"the control step failed: {text}", error=type(exc).__name__)
            except Exception as inner:  # noqa: BLE001
                self.log(f"could not enter fault after a failed step: {inner!r}")
            return False
        return True

    def _guarded_publish(self) -> None:
        try:
            self.publish_due()
        except Exception as exc:  # noqa: BLE001 - a publishing failure must not kill the robot
            self.publish_failures += 1
            if self.publish_failures <= 3 or self.publish_failures % 1000 == 0:
                self.log(f"publishing failed ({self.publish_failures} so far): {type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ publishing

    def _put(self, topic: str, payload: bytes) -> None:
        try:
            self._pub[topic].put(payload)
        except Exception as exc:  # noqa: BLE001 - a publish failure must not stop the robot
            self.log(f"publish on {topic} failed: {exc}")

    def _put_message(self, topic: str, what: str, make: Callable[[], Any]) -> bool:
        """Publish ``make()`` on ``topic``; a message that does not validate is logged and skipped."""
        try:
            msg = make()
        except Exception as exc:  # noqa: BLE001
            self.log(f"{what} not valid, skipped: {wire.error_text(exc)}")
            return False
        if msg is not None:
            self._put(topic, msg.to_bytes())
        return True

    def telemetry_message(self) -> Telemetry:
        """The telemetry sample of now (:func:`robot.messages.telemetry_message`)."""
        return wire.telemetry_message(self.sim, self.robot_id, self.run_id, self.seq, time.time())

    def map_message(self) -> OccupancyGrid:
        """The map the ``map`` queryable serves now (:func:`robot.messages.map_message`)."""
        return wire.map_message(self.sim, self.robot_id)

    def publish_due(self) -> None:
        """Publish whatever is due after a step."""
        sim = self.sim
        t = float(sim.t_s)
        if t >= self._next_telemetry_t - 1e-9:
            if self._put_message(keys.TELEMETRY, "telemetry sample", self.telemetry_message):
                self.seq += 1
            self._next_telemetry_t = max(self._next_telemetry_t + TELEMETRY_PERIOD_S, t + TELEMETRY_PERIOD_S / 2)
        if t >= self._next_local_t - 1e-9:
            self._next_local_t = max(self._next_local_t + LOCAL_PLAN_PERIOD_S, t + LOCAL_PLAN_PERIOD_S / 2)
            self._put_message(keys.PLAN_LOCAL, "local plan", lambda: wire.local_plan_message(sim, self.robot_id))
        if self._global_path_changed():
            self._publish_global_plan()
        scan = sim.last_scan
        if scan is not None and id(scan) != self._last_scan_id:
            self._last_scan_id = id(scan)
            self._put_message(keys.SCAN, "scan", lambda: wire.scan_message(scan, self.robot_id, float(sim.t_s)))
        self._collect_events()
        self._publish_status()
        now = time.monotonic()
        if now >= self._next_latch_wall:
            self._next_latch_wall = now + self.latch_period_s
            self._publish_gains()
            self._publish_global_plan()

    def _publish_all_latched(self, force_status: bool = False) -> None:
        self._publish_gains()
        self._publish_global_plan()
        self._collect_events()
        self._publish_status(force=force_status)

    def _global_path_changed(self) -> bool:
        gp = self.sim.global_path  # NavSimulation returns a copy: compare contents, not identity
        last = self._last_global
        if gp is None or last is None:
            return (gp is None) != (last is None)
        gp = np.asarray(gp)
        return gp.shape != last.shape or not np.array_equal(gp, last)

    def _publish_global_plan(self) -> None:
        gp = self.sim.global_path
        self._last_global = None if gp is None else np.array(gp, dtype=float, copy=True)
        self._put_message(keys.PLAN_GLOBAL, "global plan", lambda: wire.global_plan_message(self.sim, self.robot_id))

    def _publish_gains(self) -> None:
        self._put_message(keys.GAINS, "gains", lambda: wire.gains_message(self.sim, self.robot_id, self._specs.specs))

    def _publish(self, topic: str) -> None:
        """Publish the latched ``topic`` (``plan/global``, ``gains`` or ``status``) again now. A status
        carries the events the command caused (a goal's ``nav_state`` transition rides with the state it
        shows, not a step later)."""
        if topic == keys.STATUS:
            self._collect_events()
        {keys.PLAN_GLOBAL: self._publish_global_plan, keys.GAINS: self._publish_gains,
         keys.STATUS: self._publish_status}[topic]()

    def _event(self, kind: str, **detail: Any) -> None:
        self._pending_events.append(wire.event_record(kind, self.sim.t_s, detail))

    def announce(self, kind: str, **detail: Any) -> None:
        """Report an event that happened to the process itself (e.g. ``restarted``, told by the supervisor
        that started it again). Unlike the navigator's events it is held until a subscriber of the status
        key is matched, so a robot that starts before the service has linked does not lose it."""
        self._announced.append({"t_s": float(self.sim.t_s), "kind": kind, "detail": detail})

    def _release_announced(self) -> None:
        if self._announced and self._pub[keys.STATUS].matching_status.matching:
            self._pending_events.extend(self._announced)
            self._announced = []
            self._next_latch_wall = -math.inf  # just linked: the plan and gains follow this status at once

    def _collect_events(self) -> None:
        records, rolled_back = wire.simulation_events(self.sim.drain_events(), self.sim.t_s)
        self._pending_events.extend(records)
        if rolled_back:  # the page shows the gains in force: the rolled-back set
            self._publish_gains()
        obstacles = wire.obstacle_list(self.sim)
        ids = wire.obstacle_ids(obstacles)
        if ids != self._last_obstacle_ids:
            self._last_obstacle_ids = ids
            self._event("obstacles", obstacles=obstacles)

    def _publish_status(self, force: bool = False) -> None:
        self._release_announced()
        key = wire.status_key(self.sim.status(), self.sim.mission.state())
        now = time.monotonic()
        changed = key != self._last_status_key or bool(self._pending_events)
        heartbeat = now >= self._next_heartbeat_wall
        if not (changed or heartbeat or force):
            return
        events = wire.valid_events(self._pending_events, self.log)
        self._pending_events = []
        try:
            msg = wire.status_message(self.sim, self.robot_id, self.status_seq, time.time(), events,
                                      heartbeat=not changed and not force, log=self.log)
        except Exception as exc:  # noqa: BLE001
            self.log(f"status not valid, skipped: {wire.error_text(exc)}")
            return
        self._last_status_key = key
        self._next_heartbeat_wall = now + HEARTBEAT_PERIOD_S
        self.status_seq += 1
        self._put(keys.STATUS, msg.to_bytes())

    # ------------------------------------------------------------------ commands

    def poll_commands(self) -> int:
        """Answer every query waiting on the queryables; return how many were served."""
        served = 0
        for topic, qa in self._queryables.items():
            while True:
                try:
                    query = qa.try_recv()
                except Exception:  # noqa: BLE001 - channel closed
                    query = None
                if query is None:
                    break
                served += 1
                self._serve(topic, query)
        return served

    def _serve(self, topic: str, query) -> None:
        try:
            if topic == keys.MAP:
                payload = self._answer_map()
            else:
                raw = query.payload
                data = bytes(raw.to_bytes()) if raw is not None else b""
                outcome = COMMANDS[topic](self.sim, data)
                self._carry_out(topic, outcome)
                if outcome.reply.accepted and self.journal is not None:
                    self.journal.keep(topic, data, outcome.user_command, self.log)
                payload = outcome.reply.to_bytes()
        except Exception as exc:  # noqa: BLE001 - a command must never kill the robot
            self.log(f"{topic}: unexpected error: {exc!r}")
            payload = CommandReply.refuse(f"internal error while applying {topic}: {exc}").to_bytes()
        try:
            query.reply(query.key_expr, payload)
        except Exception as exc:  # noqa: BLE001 - the querier may have gone away
            self.log(f"{topic}: could not reply: {exc}")
        finally:
            try:
                query.drop()
            except Exception:  # noqa: BLE001
                pass

    def _carry_out(self, topic: str, outcome: Outcome) -> None:
        """Report and publish what applying a command did (before its reply goes out)."""
        if not outcome.reply.accepted:
            self._event("command_refused", command=topic, reason=outcome.reply.reason)
            self._publish_status()
            return
        self.commands_applied += 1
        if outcome.user_command:
            self._user_command()
        if outcome.obstacles is not None:
            self._last_obstacle_ids = wire.obstacle_ids(outcome.obstacles)
        for kind, detail in outcome.events:
            self._event(kind, **detail)
        for latched in outcome.publish:
            self._publish(latched)

    def _answer_map(self) -> bytes:
        revision = wire.map_revision(self.sim)
        if self._map_bytes is None or revision != self._map_bytes_revision:
            self._map_bytes = self.map_message().to_bytes()  # made once per revision
            self._map_bytes_revision = revision
        return self._map_bytes

    def _user_command(self) -> None:
        if self.auto_goals and not self._user_took_over:
            self._user_took_over = True
            self._auto_next_t = None
            self.log("user command received: automatic goal cycling stopped")

    # ------------------------------------------------------------------ automatic goals (demo)

    def _auto_goal(self) -> None:
        if not self.auto_goals or self._user_took_over:
            return
        state = self.sim.status().get("nav_state")
        t = float(self.sim.t_s)
        if state in ("goal_reached", "failed", "idle", "fault"):
            if self._auto_next_t is None:
                self._auto_next_t = t + self.auto_goal_pause_s
            elif t >= self._auto_next_t:
                goal = self.auto_goals[self._auto_index % len(self.auto_goals)]
                self._auto_index += 1
                self._auto_next_t = None
                try:
                    if self.sim.mapping:
                        self.sim.refresh_costmap()  # plan the next leg on everything mapped so far
                    self.sim.set_goal(*goal)
                except Exception as exc:  # noqa: BLE001
                    self.log(f"automatic goal {goal} refused: {wire.error_text(exc)}")
                    self._auto_next_t = t + self.auto_goal_pause_s
                    return
                self._event("goal", x_m=goal[0], y_m=goal[1], theta_rad=goal[2], source="auto")
        else:
            self._auto_next_t = None


def run_robot_process(
    sim,
    robot_id: str,
    zenoh_config,
    speed: float = 1.0,
    auto_goals=None,
    install_signal_handlers: bool = True,
    ready: Callable[[RobotNode], None] | None = None,
    log: Callable[[str], None] | None = None,
    journal=None,
) -> RobotNode:
    """Open a zenoh session, run a :class:`RobotNode` until SIGINT/SIGTERM, close everything."""
    import signal

    import zenoh

    session = zenoh.open(zenoh_config)
    node = RobotNode(sim, robot_id, session, speed=speed, auto_goals=auto_goals, log=log, journal=journal)
    previous = {}
    if install_signal_handlers:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: node.stop())
    try:
        if ready is not None:
            ready(node)
        node.run()
    finally:
        node.close()
        session.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return node


__all__ = ["RobotNode", "run_robot_process", "TELEMETRY_PERIOD_S", "LOCAL_PLAN_PERIOD_S"]
