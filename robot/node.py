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

from common.angles import wrap_angle
from controller.specs import gain_specs
from protocol import keys
from protocol.messages import (
    MAX_OBSTACLES,
    CancelCommand,
    CommandReply,
    ControllerCommand,
    Event,
    Gains,
    GainsCommand,
    GainSpec,
    GoalCommand,
    LaserScan,
    ObstacleCommand,
    ObstacleState,
    OccupancyGrid,
    Path,
    Pose2D,
    Status,
    Telemetry,
    new_run_id,
)

TELEMETRY_PERIOD_S = 0.02
LOCAL_PLAN_PERIOD_S = 0.1
HEARTBEAT_PERIOD_S = 1.0
#: if the loop falls further behind real time than this, it stops trying to catch up [s wall]
MAX_LAG_S = 0.25

_TELEMETRY_KEYS = frozenset(Telemetry.model_fields)


def _finite(value: Any) -> Any:
    """Plain Python value with NaN/inf mapped to None (JSON cannot carry them; the contract says None)."""
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _gain_values(gains: dict) -> dict[str, Any]:
    """The scalar gains (numbers, integers, booleans, option strings) as plain JSON values.

    Array-valued entries (if a controller exposes any) are not gains a user sets; they are left out.
    """
    out: dict[str, Any] = {}
    for k, v in gains.items():
        v = _finite(v)
        if isinstance(v, (bool, int, str)) or (isinstance(v, float)):
            out[str(k)] = v
    return out


def _error_text(exc: BaseException) -> str:
    """One readable line for a refusal (pydantic errors listed field by field)."""
    errors = getattr(exc, "errors", None)
    if callable(errors):
        try:
            parts = []
            for e in errors():
                loc = ".".join(str(p) for p in e.get("loc", ()))
                parts.append(f"{loc}: {e.get('msg')}" if loc else str(e.get("msg")))
            if parts:
                return "; ".join(parts)
        except Exception:  # noqa: BLE001 - fall back to str()
            pass
    text = str(exc).strip() or type(exc).__name__
    return text


class RobotNode:
    """Couple a navigation simulation to a zenoh session.

    Parameters
    ----------
    sim : nav.navsim.NavSimulation
        The simulation (or anything with the :class:`nav.navsim.NavSimulation` API).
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
    """

    def __init__(
        self,
        sim,
        robot_id: str,
        session,
        speed: float = 1.0,
        auto_goals: list[tuple[float, float, float | None]] | None = None,
        auto_goal_pause_s: float = 3.0,
        latch_period_s: float = 5.0,
        log: Callable[[str], None] | None = None,
        run_id: str | None = None,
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
        self._spec_cache: dict[tuple, dict[str, GainSpec] | None] = {}

        drop = zenoh.CongestionControl.DROP
        block = zenoh.CongestionControl.BLOCK
        rid = self.robot_id
        self._pub = {
            keys.TELEMETRY: session.declare_publisher(keys.telemetry(rid), congestion_control=drop),
            keys.PLAN_LOCAL: session.declare_publisher(keys.plan_local(rid), congestion_control=drop),
            keys.SCAN: session.declare_publisher(keys.scan(rid), congestion_control=drop),
            keys.PLAN_GLOBAL: session.declare_publisher(keys.plan_global(rid), congestion_control=block),
            keys.STATUS: session.declare_publisher(keys.status(rid), congestion_control=block),
            keys.GAINS: session.declare_publisher(keys.gains(rid), congestion_control=block),
        }
        # FIFO-channel queryables: polled by the control loop between steps (atomic application)
        self._queryables = {
            keys.MAP: session.declare_queryable(keys.map(rid)),
            keys.CMD_GOAL: session.declare_queryable(keys.cmd_goal(rid)),
            keys.CMD_GAINS: session.declare_queryable(keys.cmd_gains(rid)),
            keys.CMD_CONTROLLER: session.declare_queryable(keys.cmd_controller(rid)),
            keys.CMD_CANCEL: session.declare_queryable(keys.cmd_cancel(rid)),
            keys.CMD_OBSTACLE: session.declare_queryable(keys.cmd_obstacle(rid)),
        }
        self._handlers = {
            keys.MAP: self._answer_map,
            keys.CMD_GOAL: self._cmd_goal,
            keys.CMD_GAINS: self._cmd_gains,
            keys.CMD_CONTROLLER: self._cmd_controller,
            keys.CMD_CANCEL: self._cmd_cancel,
            keys.CMD_OBSTACLE: self._cmd_obstacle,
        }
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

    def telemetry_message(self) -> Telemetry:
        d = {k: _finite(v) for k, v in self.sim.telemetry().items() if k in _TELEMETRY_KEYS}
        d["robot_id"] = self.robot_id
        d["run_id"] = self.run_id
        d["seq"] = self.seq
        d["t_wall_s"] = time.time()
        if d.get("t_robot_s") is None:
            d["t_robot_s"] = float(self.sim.t_s)
        self._estimate_and_truth(d)
        for k in ("distance_to_goal_m", "distance_from_start_m"):
            if d.get(k) is not None and d[k] < 0:
                d[k] = None
        return Telemetry.model_validate(d)

    def _estimate_and_truth(self, d: dict[str, Any]) -> None:
        """Put the estimated pose in ``x_m, y_m, theta_rad`` and the true one in ``x_true_m, ...`` (a
        simulation whose navigator runs on an estimate; nothing changes in ground-truth mode).

        The errors ``e_x_m, e_y_m, e_theta_rad`` and ``distance_to_goal_m`` are recomputed from the
        estimate, so they stay the errors of the pose the sample carries (what the controller tracks).
        """
        if getattr(self.sim, "estimator", None) is None:
            return
        x, y, th = (float(v) for v in np.asarray(self.sim.estimated_pose, dtype=float)[:3])
        tx, ty, tth = (float(v) for v in np.asarray(self.sim.state_vector, dtype=float)[:3])
        d.update(x_true_m=_finite(tx), y_true_m=_finite(ty), theta_true_rad=_finite(tth),
                 x_m=_finite(x), y_m=_finite(y), theta_rad=_finite(th))
        if d.get("x_r_m") is not None and d.get("y_r_m") is not None:
            d["e_x_m"] = _finite(x - d["x_r_m"])
            d["e_y_m"] = _finite(y - d["y_r_m"])
        if d.get("theta_r_rad") is not None:
            e = th - d["theta_r_rad"]
            d["e_theta_rad"] = _finite(float(wrap_angle(e)))
        goal = self.sim.status().get("goal")
        if goal is not None and d.get("distance_to_goal_m") is not None:
            d["distance_to_goal_m"] = _finite(math.hypot(x - float(goal[0]), y - float(goal[1])))

    def publish_due(self) -> None:
        """Publish whatever is due after a step."""
        sim = self.sim
        t = float(sim.t_s)
        if t >= self._next_telemetry_t - 1e-9:
            try:
                msg = self.telemetry_message()
            except Exception as exc:  # noqa: BLE001
                self.log(f"telemetry sample not valid, skipped: {_error_text(exc)}")
            else:
                self._put(keys.TELEMETRY, msg.to_bytes())
                self.seq += 1
            self._next_telemetry_t = max(self._next_telemetry_t + TELEMETRY_PERIOD_S, t + TELEMETRY_PERIOD_S / 2)
        if t >= self._next_local_t - 1e-9:
            self._next_local_t = max(self._next_local_t + LOCAL_PLAN_PERIOD_S, t + LOCAL_PLAN_PERIOD_S / 2)
            self._publish_local_plan()
        if self._global_path_changed():
            self._publish_global_plan()
        scan = sim.last_scan
        if scan is not None and id(scan) != self._last_scan_id:
            self._last_scan_id = id(scan)
            self._publish_scan(scan)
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
        poses = np.zeros((0, 3)) if gp is None else np.asarray(gp, dtype=float).reshape(-1, 3)
        try:
            msg = Path.from_array(poses, robot_id=self.robot_id, kind="global", stamp_s=float(self.sim.t_s))
        except Exception as exc:  # noqa: BLE001
            self.log(f"global plan not valid, skipped: {_error_text(exc)}")
            return
        self._put(keys.PLAN_GLOBAL, msg.to_bytes())

    def _publish_local_plan(self) -> None:
        lp = self.sim.local_plan
        if lp is None:
            return
        poses, times = lp
        try:
            poses = np.asarray(poses, dtype=float).reshape(-1, 3)
            times = None if times is None else np.asarray(times, dtype=float).ravel()
            msg = Path.from_array(
                poses, times_s=times, robot_id=self.robot_id, kind="local", stamp_s=float(self.sim.t_s)
            )
        except Exception as exc:  # noqa: BLE001
            self.log(f"local plan not valid, skipped: {_error_text(exc)}")
            return
        self._put(keys.PLAN_LOCAL, msg.to_bytes())

    def _publish_scan(self, scan) -> None:
        if not isinstance(scan, dict) and hasattr(scan, "to_dict"):
            scan = scan.to_dict()
        d = {k: _finite(v) for k, v in scan.items() if k in LaserScan.model_fields and k != "ranges"}
        ranges = np.asarray(scan.get("ranges", ()), dtype=float)
        d["ranges"] = [float(r) if math.isfinite(r) and r >= 0 else None for r in ranges]
        pose = scan.get("pose")
        if pose is None and all(k in scan for k in ("x_m", "y_m", "theta_rad")):
            pose = (scan["x_m"], scan["y_m"], scan["theta_rad"])
        if pose is not None and not isinstance(pose, dict):
            pose = [float(v) for v in pose]
        d["pose"] = pose
        d["robot_id"] = self.robot_id
        d.setdefault("stamp_s", float(self.sim.t_s))
        try:
            msg = LaserScan.model_validate(d)
        except Exception as exc:  # noqa: BLE001
            self.log(f"scan not valid, skipped: {_error_text(exc)}")
            return
        self._put(keys.SCAN, msg.to_bytes())

    def _specs(self, controller_id: str, values: dict[str, Any]) -> dict[str, GainSpec] | None:
        """The announced gain specification of the active controller (None for one we do not know).

        The ranges are those at this robot's control period, actuator limit and top speed with the other
        gains as they are now (:func:`controller.specs.gain_specs`), so they change with the gains."""
        key = (controller_id, tuple(sorted((k, repr(v)) for k, v in values.items())))
        if key not in self._spec_cache:
            sim = self.sim
            model = sim.params.nominal_model()
            try:
                table = gain_specs(controller_id, control_period_s=float(sim.control_dt_s), current=values,
                                   b1=model.b1, b2=model.b2, torque_limit_nm=sim.controller_torque_limit_nm,
                                   max_speed_m_s=float(sim.cfg.max_speed_mps))
            except ValueError:
                table = None
            if len(self._spec_cache) >= 16:  # one entry per gain set announced; keep the last few
                self._spec_cache.pop(next(iter(self._spec_cache)))
            self._spec_cache[key] = (
                None if table is None else {k: GainSpec.model_validate(v) for k, v in table.items()})
        specs = self._spec_cache[key]
        return None if specs is None else {k: v for k, v in specs.items() if k in values}

    def _publish_gains(self) -> None:
        try:
            values = _gain_values(self.sim.current_gains())
            cid = self.sim.status().get("controller_id") or "abhsmc"
            msg = Gains(
                robot_id=self.robot_id,
                t_robot_s=float(self.sim.t_s),
                controller_id=cid,
                values=values,
                specs=self._specs(cid, values),
            )
        except Exception as exc:  # noqa: BLE001
            self.log(f"gains not valid, skipped: {_error_text(exc)}")
            return
        self._put(keys.GAINS, msg.to_bytes())

    def _event(self, kind: str, **detail: Any) -> None:
        self._pending_events.append({"t_s": float(self.sim.t_s), "kind": kind, "detail": detail})

    def announce(self, kind: str, **detail: Any) -> None:
        """Report an event that happened to the process itself (e.g. ``restarted``, told by the supervisor
        that started it again). Unlike the navigator's events it is held until a subscriber of the status
        key is matched, so a robot that starts before the service has linked does not lose it."""
        self._announced.append({"t_s": float(self.sim.t_s), "kind": kind, "detail": detail})

    def _release_announced(self) -> None:
        if self._announced and self._pub[keys.STATUS].matching_status.matching:
            self._pending_events.extend(self._announced)
            self._announced = []

    def _collect_events(self) -> None:
        rolled_back = False
        for ev in self.sim.drain_events():
            detail = dict(ev.get("detail") or {})
            rolled_back |= ev.get("kind") == "fault" and bool(detail.get("gains_rolled_back"))
            self._pending_events.append(
                {"t_s": float(ev.get("t_s", self.sim.t_s)), "kind": str(ev.get("kind", "event")),
                 "detail": {k: _finite(v) for k, v in detail.items()}}
            )
        if rolled_back:  # the page shows the gains in force: the rolled-back set
            self._publish_gains()
        ids = tuple(sorted(str(o.get("id")) for o in self.sim.obstacles()))
        if ids != self._last_obstacle_ids:
            self._last_obstacle_ids = ids
            self._event("obstacles", obstacles=self._obstacle_list())

    def _obstacle_list(self) -> list[dict]:
        return [{k: _finite(v) for k, v in o.items()} for o in self.sim.obstacles()]

    def _obstacle_states(self) -> list[ObstacleState] | None:
        """The world's current obstacles for the status (at most MAX_OBSTACLES; one that does not
        validate is left out and logged)."""
        out = []
        for o in self.sim.obstacles()[:MAX_OBSTACLES]:
            fields = {k: _finite(o.get(k)) for k in ObstacleState.model_fields if o.get(k) is not None}
            try:
                out.append(ObstacleState.model_validate(fields))
            except Exception as exc:  # noqa: BLE001
                self.log(f"obstacle {o.get('id')!r} not valid, left out of the status: {_error_text(exc)}")
        return out

    def _publish_status(self, force: bool = False) -> None:
        self._release_announced()
        st = self.sim.status()
        key = (st.get("nav_state"), tuple(st.get("goal") or ()), st.get("failure_reason"), st.get("controller_id"))
        now = time.monotonic()
        changed = key != self._last_status_key or bool(self._pending_events)
        heartbeat = now >= self._next_heartbeat_wall
        if not (changed or heartbeat or force):
            return
        goal = st.get("goal")
        events = []
        for ev in self._pending_events:
            try:
                events.append(Event.model_validate(ev))
            except Exception as exc:  # noqa: BLE001
                self.log(f"event {ev.get('kind')!r} not valid, dropped: {_error_text(exc)}")
        try:
            msg = Status(
                robot_id=self.robot_id,
                seq=self.status_seq,
                t_robot_s=float(self.sim.t_s),
                t_wall_s=time.time(),
                nav_state=st.get("nav_state", "idle"),
                goal=None if goal is None else [_finite(v) for v in goal],
                failure_reason=st.get("failure_reason"),
                controller_id=st.get("controller_id"),
                kind="sim",
                events=events,
                heartbeat=not changed and not force,
                obstacles=self._obstacle_states(),
                map_revision=self._map_revision(),
            )
        except Exception as exc:  # noqa: BLE001
            self.log(f"status not valid, skipped: {_error_text(exc)}")
            self._pending_events = []
            return
        self._pending_events = []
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
        handler = self._handlers[topic]
        try:
            if topic == keys.MAP:
                payload = handler()
            else:
                raw = query.payload
                data = bytes(raw.to_bytes()) if raw is not None else b""
                reply = handler(data)
                payload = reply.to_bytes()
                self.commands_applied += int(reply.accepted)
                if not reply.accepted:
                    self._event("command_refused", command=topic, reason=reply.reason)
                    self._publish_status()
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

    def _map_revision(self) -> int | None:
        """The revision of the map built so far (a mapping world), None for a static map."""
        if not getattr(self.sim, "mapping", False):
            return None
        return int(self.sim.map_revision)

    def map_message(self) -> OccupancyGrid:
        """The map the ``map`` queryable serves now: the world's map, or the map built so far with its
        revision and the robot time it was taken."""
        revision = self._map_revision()
        occ = self.sim.occupancy_map if revision is None else self.sim.built_map
        extra: dict[str, Any] = {} if revision is None else {"revision": revision, "stamp_s": float(self.sim.t_s)}
        # the costmap's radii let the page shade the inflation the planner actually uses
        costmap = getattr(self.sim, "costmap", None)
        if costmap is not None:
            extra.update(robot_radius_m=float(costmap.robot_radius_m),
                         inflation_radius_m=float(costmap.inflation_radius_m))
        return OccupancyGrid.from_cells(
            occ.grid, occ.resolution_m, Pose2D(x=occ.origin[0], y=occ.origin[1], theta=occ.origin[2]),
            compress=True, robot_id=self.robot_id, **extra,
        )

    def _answer_map(self) -> bytes:
        revision = self._map_revision()
        if self._map_bytes is None or revision != self._map_bytes_revision:
            self._map_bytes = self.map_message().to_bytes()  # made once per revision
            self._map_bytes_revision = revision
        return self._map_bytes

    @staticmethod
    def _parse(model, data: bytes):
        if not data:
            raise ValueError(f"empty payload: send the {model.__name__} JSON (see docs/protocol.md)")
        return model.from_bytes(data)

    def _user_command(self) -> None:
        if self.auto_goals and not self._user_took_over:
            self._user_took_over = True
            self._auto_next_t = None
            self.log("user command received: automatic goal cycling stopped")

    def _cmd_goal(self, data: bytes) -> CommandReply:
        try:
            cmd = self._parse(GoalCommand, data)
            self.sim.set_goal(cmd.x_m, cmd.y_m, cmd.theta_rad)
        except Exception as exc:  # noqa: BLE001 - planner errors, ValueError, validation
            return CommandReply.refuse(_error_text(exc), error=type(exc).__name__)
        self._user_command()
        self._event("goal", x_m=cmd.x_m, y_m=cmd.y_m, theta_rad=cmd.theta_rad, source="command")
        self._publish_global_plan()
        self._publish_status()
        return CommandReply.ok(goal=[cmd.x_m, cmd.y_m, cmd.theta_rad])

    def _cmd_gains(self, data: bytes) -> CommandReply:
        try:
            cmd = self._parse(GainsCommand, data)
        except Exception as exc:  # noqa: BLE001
            return CommandReply.refuse(_error_text(exc), error=type(exc).__name__)
        active = self.sim.status().get("controller_id")
        if cmd.controller_id is not None and cmd.controller_id != active:
            return CommandReply.refuse(
                f"these gains are for controller {cmd.controller_id!r} but the active controller is "
                f"{active!r}; switch the controller first (cmd/controller) or omit controller_id",
                error="ControllerMismatch",
            )
        before = _gain_values(self.sim.current_gains())
        try:
            self.sim.set_gains(dict(cmd.values))  # atomic: all applied or none (NavSimulation contract)
        except Exception as exc:  # noqa: BLE001
            return CommandReply.refuse(_error_text(exc), error=type(exc).__name__)
        after = _gain_values(self.sim.current_gains())
        self._event("gains_changed", controller_id=active, values=dict(cmd.values),
                    previous={k: before[k] for k in cmd.values if k in before})
        self._publish_gains()
        self._publish_status()
        return CommandReply.ok(controller_id=active, values=after)

    def _cmd_controller(self, data: bytes) -> CommandReply:
        try:
            cmd = self._parse(ControllerCommand, data)
            previous = self.sim.status().get("controller_id")
            self.sim.set_controller(cmd.controller_id)
        except Exception as exc:  # noqa: BLE001
            return CommandReply.refuse(_error_text(exc), error=type(exc).__name__)
        self._event("controller_switched", controller_id=cmd.controller_id, previous=previous)
        self._publish_gains()
        self._publish_status()
        return CommandReply.ok(controller_id=cmd.controller_id, values=_gain_values(self.sim.current_gains()))

    def _cmd_cancel(self, data: bytes) -> CommandReply:
        try:
            if data:
                self._parse(CancelCommand, data)
            self.sim.cancel()
        except Exception as exc:  # noqa: BLE001
            return CommandReply.refuse(_error_text(exc), error=type(exc).__name__)
        self._user_command()
        self._event("cancel")
        self._publish_status()
        return CommandReply.ok()

    def _cmd_obstacle(self, data: bytes) -> CommandReply:
        try:
            cmd = self._parse(ObstacleCommand, data)
            if cmd.action == "add":
                oid = self.sim.add_obstacle(cmd.spec())
            elif cmd.action == "move":
                oid = cmd.obstacle_id
                self.sim.move_obstacle(oid, cmd.x_m, cmd.y_m)
            else:
                oid = cmd.obstacle_id
                self.sim.remove_obstacle(oid)
        except KeyError as exc:
            return CommandReply.refuse(f"no obstacle with id {exc.args[0]!r}" if exc.args else str(exc),
                                       error="KeyError")
        except Exception as exc:  # noqa: BLE001
            return CommandReply.refuse(_error_text(exc), error=type(exc).__name__)
        obstacles = self._obstacle_list()
        self._last_obstacle_ids = tuple(sorted(str(o.get("id")) for o in obstacles))
        self._event("obstacles", action=cmd.action, obstacle_id=oid, obstacles=obstacles)
        self._publish_status()
        return CommandReply.ok(obstacle_id=oid, obstacles=obstacles)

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
                    if getattr(self.sim, "mapping", False):
                        self.sim.refresh_costmap()  # plan the next leg on everything mapped so far
                    self.sim.set_goal(*goal)
                except Exception as exc:  # noqa: BLE001
                    self.log(f"automatic goal {goal} refused: {_error_text(exc)}")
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
) -> RobotNode:
    """Open a zenoh session, run a :class:`RobotNode` until SIGINT/SIGTERM, close everything."""
    import signal

    import zenoh

    session = zenoh.open(zenoh_config)
    node = RobotNode(sim, robot_id, session, speed=speed, auto_goals=auto_goals, log=log)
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
