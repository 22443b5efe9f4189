"""The robot's wire messages, made from the simulation's state: pure functions, no zenoh.

Each function reads a :class:`robot.simulation.RobotSimulation` (and what the process adds: robot id,
sequence numbers, wall time) and returns one :mod:`protocol.messages` model, validated; the robot
process (:mod:`robot.node`) only decides when to call them and publishes ``to_bytes()``. Non-finite
numbers become ``None`` (JSON ``null``, :mod:`common.jsonsafe`), as the contract says.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from common.angles import wrap_angle
from common.jsonsafe import finite_or_none, json_safe
from controller.specs import gain_specs
from protocol.messages import (
    MAX_OBSTACLES,
    Event,
    Gains,
    GainSpec,
    LaserScan,
    MissionState,
    ObstacleState,
    OccupancyGrid,
    Path,
    Pose2D,
    Status,
    Telemetry,
)
from robot.simulation import RobotSimulation

_TELEMETRY_KEYS = frozenset(Telemetry.model_fields)


def error_text(exc: BaseException) -> str:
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
    return str(exc).strip() or type(exc).__name__


def gain_values(gains: dict) -> dict[str, Any]:
    """The scalar gains (numbers, integers, booleans, option strings) as plain JSON values.

    Array-valued entries (if a controller exposes any) are not gains a user sets; they are left out.
    """
    out: dict[str, Any] = {}
    for k, v in gains.items():
        v = json_safe(v)
        if isinstance(v, bool | int | str | float):
            out[str(k)] = v
    return out


# ---------------------------------------------------------------------------------------- telemetry

def estimate_and_truth(sim: RobotSimulation, d: dict[str, Any]) -> None:
    """Put the estimated pose in ``x_m, y_m, theta_rad`` of the sample ``d`` and the true one in
    ``x_true_m, ...`` (a simulation whose navigator runs on an estimate; nothing changes in
    ground-truth mode).

    The errors ``e_x_m, e_y_m, e_theta_rad`` and ``distance_to_goal_m`` are recomputed from the
    estimate, so they stay the errors of the pose the sample carries (what the controller tracks).
    """
    if sim.estimator is None:
        return
    x, y, th = (float(v) for v in np.asarray(sim.estimated_pose, dtype=float)[:3])
    tx, ty, tth = (float(v) for v in np.asarray(sim.state_vector, dtype=float)[:3])
    d.update(x_true_m=finite_or_none(tx), y_true_m=finite_or_none(ty), theta_true_rad=finite_or_none(tth),
             x_m=finite_or_none(x), y_m=finite_or_none(y), theta_rad=finite_or_none(th))
    if d.get("x_r_m") is not None and d.get("y_r_m") is not None:
        d["e_x_m"] = finite_or_none(x - d["x_r_m"])
        d["e_y_m"] = finite_or_none(y - d["y_r_m"])
    if d.get("theta_r_rad") is not None:
        d["e_theta_rad"] = finite_or_none(float(wrap_angle(th - d["theta_r_rad"])))
    goal = sim.status().get("goal")
    if goal is not None and d.get("distance_to_goal_m") is not None:
        d["distance_to_goal_m"] = finite_or_none(math.hypot(x - float(goal[0]), y - float(goal[1])))


def telemetry_message(sim: RobotSimulation, robot_id: str, run_id: str, seq: int, t_wall_s: float) -> Telemetry:
    """The telemetry sample of the simulation now (the estimate in ``x_m, ...`` and the truth in
    ``x_true_m, ...`` in a localisation mode; a negative distance becomes None)."""
    d = {k: json_safe(v) for k, v in sim.telemetry().items() if k in _TELEMETRY_KEYS}
    d.update(robot_id=robot_id, run_id=run_id, seq=seq, t_wall_s=t_wall_s)
    if d.get("t_robot_s") is None:
        d["t_robot_s"] = float(sim.t_s)
    estimate_and_truth(sim, d)
    for k in ("distance_to_goal_m", "distance_from_start_m"):
        if d.get(k) is not None and d[k] < 0:
            d[k] = None
    return Telemetry.model_validate(d)


# ---------------------------------------------------------------------------------------- plans, scan

def global_plan_message(sim: RobotSimulation, robot_id: str) -> Path:
    """The global plan (no poses when there is none)."""
    gp = sim.global_path
    poses = np.zeros((0, 3)) if gp is None else np.asarray(gp, dtype=float).reshape(-1, 3)
    return Path.from_array(poses, robot_id=robot_id, kind="global", stamp_s=float(sim.t_s))


def local_plan_message(sim: RobotSimulation, robot_id: str) -> Path | None:
    """The local plan with its time stamps, or None when there is none."""
    lp = sim.local_plan
    if lp is None:
        return None
    poses, times = lp
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    times = None if times is None else np.asarray(times, dtype=float).ravel()
    return Path.from_array(poses, times_s=times, robot_id=robot_id, kind="local", stamp_s=float(sim.t_s))


def scan_message(scan: Any, robot_id: str, stamp_s: float) -> LaserScan:
    """A lidar scan (an object with ``to_dict()`` or a LaserScan-shaped dict) on the wire: ranges that
    are not finite or negative become None; the sensor pose from ``pose`` or ``x_m, y_m, theta_rad``;
    ``stamp_s`` [s] unless the scan has its own."""
    if not isinstance(scan, dict) and hasattr(scan, "to_dict"):
        scan = scan.to_dict()
    d = {k: json_safe(v) for k, v in scan.items() if k in LaserScan.model_fields and k not in ("ranges", "pose")}
    ranges = np.asarray(scan.get("ranges", ()), dtype=float)
    d["ranges"] = [float(r) if math.isfinite(r) and r >= 0 else None for r in ranges]
    pose = scan.get("pose")
    if pose is None and all(k in scan for k in ("x_m", "y_m", "theta_rad")):
        pose = (scan["x_m"], scan["y_m"], scan["theta_rad"])
    if pose is not None and not isinstance(pose, dict):
        pose = [float(v) for v in pose]
    d["pose"] = pose
    d["robot_id"] = robot_id
    d.setdefault("stamp_s", float(stamp_s))
    return LaserScan.model_validate(d)


# ---------------------------------------------------------------------------------------- gains

def gain_spec_table(sim: RobotSimulation, controller_id: str, values: dict[str, Any]) -> dict[str, GainSpec] | None:
    """The announced gain specification of ``controller_id`` (None for one the specification does not
    know): the ranges at this robot's control period, actuator limit and top speed with the other gains
    at ``values`` (:func:`controller.specs.gain_specs`)."""
    model = sim.params.nominal_model()
    try:
        table = gain_specs(controller_id, control_period_s=float(sim.control_dt_s), current=values,
                           b1=model.b1, b2=model.b2, torque_limit_nm=sim.controller_torque_limit_nm,
                           max_speed_m_s=float(sim.cfg.max_speed_mps))
    except ValueError:
        return None
    return {k: GainSpec.model_validate(v) for k, v in table.items()}


class GainSpecCache:
    """:func:`gain_spec_table` for the last ``size`` gain sets announced (the table changes with the gains,
    and making one validates every range)."""

    def __init__(self, size: int = 16) -> None:
        self.size = size
        self._tables: dict[tuple, dict[str, GainSpec] | None] = {}

    def specs(self, sim: RobotSimulation, controller_id: str, values: dict[str, Any]) -> dict[str, GainSpec] | None:
        """The specification of the gains in ``values`` (None for an unknown controller)."""
        key = (controller_id, tuple(sorted((k, repr(v)) for k, v in values.items())))
        if key not in self._tables:
            if len(self._tables) >= self.size:
                self._tables.pop(next(iter(self._tables)))
            self._tables[key] = gain_spec_table(sim, controller_id, values)
        table = self._tables[key]
        return None if table is None else {k: v for k, v in table.items() if k in values}


def gains_message(sim: RobotSimulation, robot_id: str,
                  specs: Callable[[RobotSimulation, str, dict[str, Any]], dict[str, GainSpec] | None]) -> Gains:
    """The active controller's gains with their specification (``specs(sim, controller_id, values)``,
    e.g. :meth:`GainSpecCache.specs`)."""
    values = gain_values(sim.current_gains())
    cid = sim.status().get("controller_id") or "abhsmc"
    return Gains(robot_id=robot_id, t_robot_s=float(sim.t_s), controller_id=cid, values=values,
                 specs=specs(sim, cid, values))


# ---------------------------------------------------------------------------------------- status

def event_record(kind: str, t_s: float, detail: dict | None = None) -> dict[str, Any]:
    """One event as the status carries it (``detail`` JSON-safe)."""
    return {"t_s": float(t_s), "kind": str(kind), "detail": json_safe(dict(detail or {}))}


def simulation_events(events: Iterable[dict], t_s: float) -> tuple[list[dict[str, Any]], bool]:
    """The simulation's drained events as status records (an event without a time gets ``t_s``), and
    whether one of them was a fault that rolled the gains back."""
    out, rolled_back = [], False
    for ev in events:
        detail = dict(ev.get("detail") or {})
        rolled_back |= ev.get("kind") == "fault" and bool(detail.get("gains_rolled_back"))
        out.append(event_record(ev.get("kind", "event"), ev.get("t_s", t_s), detail))
    return out, rolled_back


def obstacle_list(sim: RobotSimulation) -> list[dict[str, Any]]:
    """The world's obstacles as JSON-safe dicts (events and command replies)."""
    return [json_safe(dict(o)) for o in sim.obstacles()]


def obstacle_ids(obstacles: Iterable[dict]) -> tuple[str, ...]:
    """The sorted ids of ``obstacles`` (what tells that the set of obstacles changed)."""
    return tuple(sorted(str(o.get("id")) for o in obstacles))


def obstacle_states(sim: RobotSimulation, log: Callable[[str], None]) -> list[ObstacleState]:
    """The world's current obstacles for the status (at most ``MAX_OBSTACLES``; one that does not
    validate is left out and logged)."""
    out = []
    for o in sim.obstacles()[:MAX_OBSTACLES]:
        fields = {k: json_safe(o.get(k)) for k in ObstacleState.model_fields if o.get(k) is not None}
        try:
            out.append(ObstacleState.model_validate(fields))
        except Exception as exc:  # noqa: BLE001
            log(f"obstacle {o.get('id')!r} not valid, left out of the status: {error_text(exc)}")
    return out


def status_key(status: dict[str, Any], mission: dict[str, Any] | None = None) -> tuple:
    """What makes a status a change worth publishing: state, goal, failure, controller, and the mission's
    (:meth:`nav.mission.MissionRunner.state`) waypoint and phase."""
    mission = mission or {}
    return (status.get("nav_state"), tuple(status.get("goal") or ()), status.get("failure_reason"),
            status.get("controller_id"),
            (mission.get("mission_id"), mission.get("index"), mission.get("lap"), mission.get("phase")))


def valid_events(records: Iterable[dict], log: Callable[[str], None]) -> list[Event]:
    """The event records that validate as :class:`protocol.messages.Event` (the others are logged and dropped)."""
    events = []
    for ev in records:
        try:
            events.append(Event.model_validate(ev))
        except Exception as exc:  # noqa: BLE001
            log(f"event {ev.get('kind')!r} not valid, dropped: {error_text(exc)}")
    return events


def status_message(sim: RobotSimulation, robot_id: str, seq: int, t_wall_s: float, events: list[Event],
                   heartbeat: bool, log: Callable[[str], None]) -> Status:
    """The status of the simulation now, with ``events`` and the obstacles (``heartbeat``: nothing
    changed since the last one)."""
    st = sim.status()
    goal = st.get("goal")
    return Status(
        robot_id=robot_id,
        seq=seq,
        t_robot_s=float(sim.t_s),
        t_wall_s=t_wall_s,
        nav_state=st.get("nav_state", "idle"),
        goal=None if goal is None else [json_safe(v) for v in goal],
        failure_reason=st.get("failure_reason"),
        controller_id=st.get("controller_id"),
        kind="sim",
        events=events,
        heartbeat=heartbeat,
        obstacles=obstacle_states(sim, log),
        map_revision=map_revision(sim),
        mission=mission_state(sim.mission.state()),
    )


def mission_state(mission: dict[str, Any] | None) -> MissionState | None:
    """The simulation's mission (:meth:`nav.mission.MissionRunner.state`) as the status carries it."""
    if not mission:
        return None
    return MissionState.model_validate(json_safe(mission))


# ---------------------------------------------------------------------------------------- map

def map_revision(sim: RobotSimulation) -> int | None:
    """The revision of the map built so far (a mapping world), None for a static map."""
    if not sim.mapping:
        return None
    return int(sim.map_revision)


def map_message(sim: RobotSimulation, robot_id: str) -> OccupancyGrid:
    """The map the ``map`` queryable serves now: the world's map, or the map built so far with its
    revision and the robot time it was taken; with the costmap's radii, so the page shades the
    inflation the planner actually uses."""
    revision = map_revision(sim)
    occ = sim.occupancy_map if revision is None else sim.built_map
    extra: dict[str, Any] = {} if revision is None else {"revision": revision, "stamp_s": float(sim.t_s)}
    costmap = sim.costmap
    if costmap is not None:
        extra.update(robot_radius_m=float(costmap.robot_radius_m), inflation_radius_m=float(costmap.inflation_radius_m))
    return OccupancyGrid.from_cells(
        occ.grid, occ.resolution_m, Pose2D(x=occ.origin[0], y=occ.origin[1], theta=occ.origin[2]),
        compress=True, robot_id=robot_id, **extra,
    )


__all__ = ["GainSpecCache", "error_text", "estimate_and_truth", "event_record", "gain_spec_table", "gain_values",
           "gains_message", "global_plan_message", "local_plan_message", "map_message", "map_revision",
           "obstacle_ids", "obstacle_list", "obstacle_states", "scan_message", "simulation_events", "status_key",
           "status_message", "telemetry_message", "valid_events"]
