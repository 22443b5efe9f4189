"""Scenario files: one closed-loop tracking run described in YAML, parsed into a typed config.

A scenario file looks like (every section optional, defaults shown in ``examples/scenarios/``)::

    name: line_nominal_abhsmc
    trajectory:            # line | sine | waypoints | timed_waypoints | expression | circle | lemniscate | spin
      kind: line           # (the fields of each kind: TrajectoryConfig)
    initial_state:         # [x, y, theta, v, omega]; relative_to: world | reference
      x_m: -0.3
      y_m: 0.0
      theta_rad: 0.0
    controller:
      id: abhsmc           # abhsmc | bhsmc | rbfn_sosmc
      variant: corrected   # literal | corrected
      gains: {a1: 1.0, c1: 50.0}     # overrides of the paper's Table 2
    plant:
      mode: paper          # paper | realistic
      true_params: {mass_kg: 15.0}   # overrides of Table 1 (RobotParams fields); J scales with mass
      nominal_params: {}             # ... and for the controller's model
    disturbance:
      enabled: true
      params: {scale: 1.0}           # fields of sim.disturbance.DisturbanceSpec (seed = simulation.seed)
    simulation:
      duration_s: 20.0
      plant_dt_s: 0.001
      control_dt_s: null   # null = the mode's default (1 kHz paper, 100 Hz realistic)
      record_every: 10     # record every n-th control step
      seed: 0              # disturbance and sensor-noise seed
    metrics:
      within_m: 0.01       # band of time_to_within_s [m]
      settling_fraction: 0.02  # settling band of settling_time_s: max(fraction * e(0), floor)
      settling_floor_m: 0.005
      divergence_m: 10.0   # position error that counts as diverged [m]

Unknown keys anywhere are refused with a "did you mean" hint; every problem is reported with its
location (``controller.gains.c1``), one line each, and raised as :class:`ScenarioError` by
:func:`load_scenario` (the file style of :mod:`common.config`).
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from common.config import ConfigError, Number, PositiveNumber, StrictModel, parse, report, unknown_key_line
from common.yamlio import YAML12_FLOAT, read_yaml_file
from sim.world import ControllerId, PlantMode

TrajectoryKind = Literal["line", "sine", "waypoints", "expression", "timed_waypoints", "circle", "lemniscate",
                         "spin"]
Variant = Literal["literal", "corrected"]
Mode = PlantMode


class ScenarioError(ConfigError):
    """A scenario file that cannot be used; the message names the field and how to fix it."""




#: the fields each trajectory kind takes (besides ``kind``)
KIND_FIELDS: dict[str, tuple[str, ...]] = {
    "line": ("start", "heading_rad", "speed_m_s"),
    "sine": (),
    "waypoints": ("waypoints_m", "speed_mps"),
    "expression": ("x", "y", "theta", "params"),
    "timed_waypoints": ("csv", "after_end"),
    "circle": ("center", "radius_m", "speed_m_s", "start_angle_rad"),
    "lemniscate": ("center", "size_m", "period_s"),
    "spin": ("start", "theta0_rad", "omega_rad_s"),
}


class TrajectoryConfig(StrictModel):
    """The reference trajectory.

    * ``line``: the paper's q_r1 (§6.1) by default; ``start`` [x_m, y_m], ``heading_rad`` and the signed
      ``speed_m_s`` (negative = reversing, the heading kept) make any line;
    * ``sine``: the paper's q_r2 (§6.1);
    * ``waypoints``: a smooth spline through ``waypoints_m`` ([[x, y], ...], at least 2 points) travelled
      at ``speed_mps``;
    * ``timed_waypoints``: a C2 cubic spline through the rows ``t,x,y[,theta]`` of the CSV file ``csv``
      (a relative path is taken from the scenario file's directory), passing each point at its time; a run
      longer than the file's last time is refused unless ``after_end: hold`` (the reference then stays at
      the last point, its speed stepping to 0);
    * ``expression``: ``x``, ``y`` (and optionally ``theta``) as expressions in ``t`` with the constants
      ``params``; without ``theta`` the heading is that of the velocity;
    * ``circle``: ``center``, ``radius_m``, signed ``speed_m_s``, ``start_angle_rad``;
    * ``lemniscate``: a figure-eight of half-width ``size_m`` about ``center``, one loop in ``period_s``;
    * ``spin``: turning on the spot at ``start`` from ``theta0_rad`` at ``omega_rad_s``.
    """

    kind: TrajectoryKind = "line"
    waypoints_m: list[tuple[Number, Number]] | None = None
    speed_mps: PositiveNumber | None = None
    start: tuple[Number, Number] | None = None
    heading_rad: Number | None = None
    speed_m_s: Number | None = None
    x: str | Number | None = None
    y: str | Number | None = None
    theta: str | Number | None = None
    params: dict[str, Number] | None = None
    csv: str | None = None
    after_end: Literal["refuse", "hold"] | None = None
    center: tuple[Number, Number] | None = None
    radius_m: PositiveNumber | None = None
    start_angle_rad: Number | None = None
    size_m: PositiveNumber | None = None
    period_s: PositiveNumber | None = None
    theta0_rad: Number | None = None
    omega_rad_s: Number | None = None

    @model_validator(mode="after")
    def _check_kind_fields(self) -> TrajectoryConfig:
        allowed = KIND_FIELDS[self.kind]
        extra = [f for fs in KIND_FIELDS.values() for f in fs if f not in allowed and getattr(self, f) is not None]
        if extra:
            owners = sorted({k for k, fs in KIND_FIELDS.items() for f in extra if f in fs})
            raise ValueError(f"{', '.join(sorted(set(extra)))} do not apply to kind '{self.kind}' (they belong to "
                             f"{', '.join(owners)}); kind '{self.kind}' takes {', '.join(allowed) or 'no fields'}")
        if self.kind == "waypoints":
            if not self.waypoints_m or len(self.waypoints_m) < 2:
                raise ValueError("kind 'waypoints' needs waypoints_m: a list of at least 2 [x_m, y_m] pairs")
        if self.kind == "expression" and (self.x is None or self.y is None):
            raise ValueError("kind 'expression' needs x and y: expressions in t such as \"1.5*sin(0.2*t)\"")
        if self.kind == "timed_waypoints" and not self.csv:
            raise ValueError("kind 'timed_waypoints' needs csv: the path of a file with columns t,x,y[,theta]")
        if self.kind == "line" and self.speed_m_s == 0:
            raise ValueError("line speed_m_s must be non-zero (negative = reversing); to turn on the spot use "
                             "kind 'spin'")
        if self.kind == "circle" and self.speed_m_s == 0:
            raise ValueError("circle speed_m_s must be non-zero (negative = reversing)")
        if self.kind == "spin" and self.omega_rad_s == 0:
            raise ValueError("spin omega_rad_s must be non-zero")
        return self


class InitialStateConfig(StrictModel):
    """Initial plant state ``[x, y, theta, v, omega]``.

    With ``relative_to: reference`` the pose entries are offsets from the reference pose at t = 0 and
    ``v_mps``/``omega_radps`` are offsets from the reference speeds at t = 0.
    """

    relative_to: Literal["world", "reference"] = "world"
    x_m: Number = 0.0
    y_m: Number = 0.0
    theta_rad: Number = 0.0
    v_mps: Number = 0.0
    omega_radps: Number = 0.0


class ControllerConfig(StrictModel):
    """Controller id, law variant, and gain overrides of the paper's Table 2 (by gain name)."""

    id: ControllerId = "abhsmc"
    variant: Variant = "corrected"
    gains: dict[str, float | int | str] = Field(default_factory=dict)


class ScenarioPlantConfig(StrictModel):
    """Plant mode and parameter overrides (field names of :class:`sim.dynamics.RobotParams`) of the
    simulated robot and of the controller's model (a world's plant is :class:`sim.world.PlantConfig`)."""

    mode: Mode = "paper"
    true_params: dict[str, Number] = Field(default_factory=dict)
    nominal_params: dict[str, Number] = Field(default_factory=dict)


class DisturbanceConfig(StrictModel):
    """External wheel-torque disturbance; ``enabled: false`` (default) means none.

    ``params`` override fields of :class:`sim.disturbance.DisturbanceSpec` (checked against it when the
    run is built); its seed is ``simulation.seed`` unless ``params`` sets one.
    """

    enabled: bool = False
    params: dict[str, Number | list[Number]] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _params_need_enabled(self) -> DisturbanceConfig:
        if self.params and not self.enabled:
            raise ValueError("params are given but enabled is false; set enabled: true or remove params")
        return self


#: plant steps of one run at most (duration_s / plant_dt_s): a tiny plant_dt_s ran for hours, and one below
#: about 1e-16 s overflowed the step counter of the batch loop
MAX_PLANT_STEPS = 100_000_000


class SimulationConfig(StrictModel):
    """Time settings of the run: length [s], RK4 plant step [s], control period [s] (zero-order held; a
    whole multiple of the plant step; None = the mode's default), recording every ``record_every``-th
    control step, and the seed of the disturbance and the sensor noise."""

    duration_s: float = Field(default=20.0, gt=0.0, le=3600.0)
    plant_dt_s: float = Field(default=0.001, gt=0.0, le=0.1)
    control_dt_s: Annotated[Number, Field(gt=0.0, le=1.0)] | None = None
    record_every: int = Field(default=10, ge=1)
    seed: int = 0

    @field_validator("seed")
    @classmethod
    def _check_seed(cls, seed: int) -> int:
        if seed < 0:
            raise ValueError(f"must be a whole number >= 0 (it seeds the disturbance and the sensor noise), got {seed}")
        return seed

    @model_validator(mode="after")
    def _check_steps(self) -> SimulationConfig:
        steps = self.duration_s / self.plant_dt_s
        if steps > MAX_PLANT_STEPS:
            raise ValueError(
                f"duration_s / plant_dt_s is {steps:.3g} plant steps, more than {MAX_PLANT_STEPS:,} (about a "
                f"minute of computing a run); use plant_dt_s >= {self.duration_s / MAX_PLANT_STEPS:.3g} s for "
                f"this duration_s (the default is 0.001 s), or a shorter duration_s"
            )
        if self.control_dt_s is not None:
            ratio = self.control_dt_s / self.plant_dt_s
            if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
                raise ValueError(
                    f"control_dt_s ({self.control_dt_s}) must be a whole multiple of plant_dt_s "
                    f"({self.plant_dt_s}); e.g. plant_dt_s 0.001 with control_dt_s 0.01"
                )
        return self


class MetricsConfig(StrictModel):
    """Bands of the run's metrics: ``within_m`` [m] of ``time_to_within_s`` (the first time after which the
    position error stays below it); the settling band ``max(settling_fraction * e_p(0), settling_floor_m)``
    [m] of ``settling_time_s`` and of the metrics after settling; ``divergence_m`` [m], the position error
    beyond which a run counts as diverged and is stopped; ``final_window_s`` [s], the final window of
    ``final_window_rms_m``."""

    within_m: PositiveNumber = 0.01
    final_window_s: PositiveNumber = 10.0
    settling_fraction: Annotated[Number, Field(ge=0.0, le=1.0)] = 0.02
    settling_floor_m: PositiveNumber = 0.005
    divergence_m: PositiveNumber = 10.0


class ScenarioConfig(StrictModel):
    """One tracking run (the whole scenario file)."""

    name: str = "scenario"
    trajectory: TrajectoryConfig = Field(default_factory=TrajectoryConfig)
    initial_state: InitialStateConfig = Field(default_factory=InitialStateConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    plant: ScenarioPlantConfig = Field(default_factory=ScenarioPlantConfig)
    disturbance: DisturbanceConfig = Field(default_factory=DisturbanceConfig)
    simulation: SimulationConfig = Field(default_factory=SimulationConfig)
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)


def check_dataclass_overrides(cls: type, values: dict[str, Any], loc: str) -> list[str]:
    """Problems with overriding fields of dataclass ``cls`` by ``values`` (unknown names, with a hint)."""
    names = [f.name for f in dataclasses.fields(cls)]
    return [unknown_key_line(f"{loc}.{k}", k, names, what="name") for k in values if k not in names]


def parse_scenario(data: Any, source: str = "scenario") -> ScenarioConfig:
    """Validate a loaded YAML mapping into a :class:`ScenarioConfig` (``None``, an empty file: defaults).

    Raises
    ------
    ScenarioError
        Listing every problem, each with its location and a hint.
    """
    data = yaml12_numbers(data)
    extra = _expression_problems(data)
    try:
        cfg = parse(ScenarioConfig, data, ScenarioError, source, "scenario")
    except ScenarioError as exc:
        text = _ROBOT_PARAM_IN_PLANT.sub(_robot_param_hint, str(exc))
        raise ScenarioError(text + "".join(f"\n  {line}" for line in extra if line not in text)) from None
    if extra:
        raise ScenarioError(report(source, "scenario", extra))
    return cfg


def _expression_problems(data: Any) -> list[str]:
    """The problems of an expression trajectory's ``x``, ``y``, ``theta`` texts (each checked on its own,
    so one bad text does not hide another, nor a problem elsewhere in the file hide them)."""
    tr = data.get("trajectory") if isinstance(data, dict) else None
    if not isinstance(tr, dict) or tr.get("kind") != "expression":
        return []
    from sim.trajectories import ExpressionError, parse_expression

    params = tr.get("params") if isinstance(tr.get("params"), dict) else {}
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in params.values()):
        return []  # the params themselves are reported by the schema
    out = []
    for key in ("x", "y", "theta"):
        text = tr.get(key)
        if text is None or not isinstance(text, str | int | float) or isinstance(text, bool):
            continue
        try:
            parse_expression(str(text), {k: float(v) for k, v in params.items()}, key)
        except ExpressionError as exc:
            msg = str(exc)
            out.append(f"trajectory.{key}: {msg[len(key) + 2:] if msg.startswith(key + ': ') else msg}")
    return out


_ROBOT_PARAM_IN_PLANT = re.compile(r"^(\s*)plant\.(\w+): unknown key;.*$", re.M)


def _robot_param_hint(m: re.Match) -> str:
    """The line of an unknown key ``plant.<name>`` that is a robot parameter: where such a parameter goes."""
    from sim.dynamics import RobotParams

    name = m.group(2)
    if name not in {f.name for f in dataclasses.fields(RobotParams)} | {"m"}:
        return m.group(0)
    return (f"{m.group(1)}plant.{name}: unknown key; a parameter of the simulated robot goes under true_params "
            f"(plant.true_params.{name}), of the controller's model under nominal_params "
            f"(plant.nominal_params.{name})")


def load_scenario(path: str | Path) -> ScenarioConfig:
    """Read and validate a scenario YAML file (see the module docstring for the format)."""
    data = load_scenario_data(path)
    return scenario_from_data(data, source=str(path), base_dir=Path(path).parent)


def load_scenario_data(path: str | Path) -> Any:
    """The raw mapping of a scenario YAML file (refused if empty), for callers that change keys before parsing."""
    data = read_yaml_file(path, ScenarioError, "give the path of a scenario YAML (see examples/scenarios/)")
    if data is None or data == {}:
        raise ScenarioError(f"{path}: the scenario file is empty (or only comments); write at least one section, "
                            "e.g. 'trajectory: {kind: line}' (see examples/scenarios/)")
    return data


def scenario_from_data(data: Any, source: str = "scenario", base_dir: str | Path | None = None) -> ScenarioConfig:
    """Validate a scenario mapping; a relative ``trajectory.csv`` is taken from ``base_dir`` (the file's
    directory; None: the working directory)."""
    cfg = parse_scenario(data, source=source)
    csv = cfg.trajectory.csv
    if csv is not None and base_dir is not None and not Path(csv).is_absolute():
        tc = cfg.trajectory.model_copy(update={"csv": str(Path(base_dir) / csv)})
        cfg = cfg.model_copy(update={"trajectory": tc})
    return cfg


#: keys whose text values stay text (names, ids, expressions, paths)
_TEXT_KEYS = frozenset({"name", "kind", "id", "variant", "mode", "relative_to", "x", "y", "theta", "csv"})


def yaml12_numbers(data: Any, key: str | None = None) -> Any:
    """``data`` with the texts YAML 1.1 leaves unparsed but YAML 1.2 reads as numbers (``5e1``, ``1e-3``) made
    floats, outside the text keys (:data:`_TEXT_KEYS`)."""
    if isinstance(data, dict):
        return {k: yaml12_numbers(v, k) for k, v in data.items()}
    if isinstance(data, list):
        return [yaml12_numbers(v, key) for v in data]
    if isinstance(data, str) and key not in _TEXT_KEYS and YAML12_FLOAT.match(data.strip()):
        return float(data)
    return data
