"""Message models of the wire contract (pydantic v2, JSON on the wire).

Conventions
-----------
* Every message carries ``schema_version`` (currently :data:`SCHEMA_VERSION`); a receiver rejects a
  version newer than the one it knows, so an incompatible change is never silently misread. Additive
  changes (a new optional field) do not bump the version.
* SI units, REP-103 frames (x forward/east, y left/north, theta counter-clockwise, radians); field
  names carry the unit (``_m``, ``_s``, ``_rad``, ``_mps``, ``_radps``, ``_nm``) except where the ROS
  message has a unit-less name (``Pose2D.x`` is metres, ``LaserScan.ranges`` metres).
* Shapes follow ROS: :class:`Pose2D` (``geometry_msgs/Pose2D``), :class:`Twist`
  (``geometry_msgs/Twist``), :class:`Path` (``nav_msgs/Path``), :class:`OccupancyGrid`
  (``nav_msgs/OccupancyGrid``), :class:`LaserScan` (``sensor_msgs/LaserScan``). The ROS ``header``
  becomes the flat fields ``frame_id`` and ``stamp_s`` (robot time).
* NaN and +/-inf are rejected everywhere (JSON cannot carry them); the validation error names the
  field. Unknown fields are rejected (typos surface instead of being dropped).
"""

from __future__ import annotations

import base64
import binascii
import math
import zlib
from typing import Annotated, Any, ClassVar, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    WithJsonSchema,
    field_validator,
    model_validator,
)

from protocol.keys import ROBOT_ID_PATTERN

SCHEMA_VERSION = 1

#: navigator states
NAV_STATES: tuple[str, ...] = (
    "idle",
    "planning",
    "following",
    "blocked",
    "replanning",
    "recovery",
    "goal_reached",
    "failed",
    "fault",
)
#: ``fault``: a numeric failure (non-finite or out-of-envelope state, reference or torque); the robot
#: brakes and holds, and says why in a ``fault`` event (non-finite values as the strings "nan", "inf")
NavState = Literal["idle", "planning", "following", "blocked", "replanning", "recovery", "goal_reached", "failed",
                   "fault"]

#: controller ids of the paper's three controllers; other ids are accepted on the wire
#: (a real robot may run its own controller) as long as they are short safe identifiers.
CONTROLLER_IDS: tuple[str, ...] = ("abhsmc", "bhsmc", "rbfn_sosmc")
ControllerId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,32}$", examples=["abhsmc"])]
RobotId = Annotated[str, Field(pattern=ROBOT_ID_PATTERN, examples=["robot1"])]
SafeName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.:-]{1,64}$")]
#: a run id: letters, digits and ``_.:-``, 1..64 characters (see :func:`new_run_id`)
RunId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.:-]{1,64}$")]

#: hard limits that protect receivers from absurd payloads
MAX_PATH_POSES = 100_000
MAX_SCAN_RAYS = 100_000
MAX_GRID_CELLS = 16_000_000
MAX_EVENTS = 1_000
MAX_OBSTACLES = 256
MAX_DETAIL_BYTES = 16_384
MAX_GAINS = 64
#: most waypoints one mission may hold
MAX_WAYPOINTS = 100
#: longest wait at one waypoint [s]
MAX_WAIT_S = 3600.0
#: largest integer a receiver stores (SQL INTEGER is a signed 64-bit value)
MAX_INT64 = 2**63 - 1

#: a gain value: a number (most gains), an integer (e.g. ``n_neurons``) or a short option string
#: (e.g. ``rbf_inputs``); floats must be finite
def _check_gain_value(value: Any) -> Any:
    if isinstance(value, bool) or isinstance(value, int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"NaN and infinity are not allowed (got {value})")
        return value
    if isinstance(value, str) and len(value) <= 64:
        return value
    raise ValueError(f"a gain must be a finite number, an integer or an option string of <= 64 characters, "
                     f"got {type(value).__name__}")


GainValue = Annotated[
    Any,
    AfterValidator(_check_gain_value),
    WithJsonSchema({"anyOf": [{"type": "number"}, {"type": "boolean"}, {"type": "string", "maxLength": 64}]}),
]



class Message(BaseModel):
    """Base of every wire message: versioned, strict about unknown fields, finite floats only."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=False, validate_default=False)

    #: the topic (key suffix) a message of this class travels on, if it has exactly one
    TOPIC: ClassVar[str | None] = None

    schema_version: int = Field(
        SCHEMA_VERSION,
        ge=1,
        le=SCHEMA_VERSION,
        description=f"wire-format version; this implementation speaks {SCHEMA_VERSION}",
    )

    def to_json(self) -> str:
        """Compact JSON text (``None`` fields omitted)."""
        return self.model_dump_json(exclude_none=True)

    def to_bytes(self) -> bytes:
        """UTF-8 JSON payload as sent over zenoh."""
        return self.to_json().encode()

    @classmethod
    def from_bytes(cls, payload: bytes | bytearray | memoryview | str):
        """Validate a JSON payload (raises :class:`pydantic.ValidationError` naming the bad field)."""
        if isinstance(payload, memoryview):
            payload = bytes(payload)
        return cls.model_validate_json(payload)


def _check_json_value(value: Any, where: str, depth: int = 0) -> None:
    """Reject non-finite floats and absurd nesting inside free-form JSON (``detail`` dicts)."""
    if depth > 16:
        raise ValueError(f"{where}: nested deeper than 16 levels")
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where}: NaN and infinity are not allowed (got {value})")
    elif isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise ValueError(f"{where}: keys must be strings")
            _check_json_value(v, f"{where}.{k}", depth + 1)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_json_value(v, f"{where}[{i}]", depth + 1)
    elif value is not None and not isinstance(value, (str, int, bool)):
        raise ValueError(f"{where}: {type(value).__name__} is not a JSON value")


def _check_detail(value: dict[str, Any] | None, where: str) -> dict[str, Any] | None:
    if value is None:
        return None
    _check_json_value(value, where)
    import json

    if len(json.dumps(value, separators=(",", ":"))) > MAX_DETAIL_BYTES:
        raise ValueError(f"{where}: larger than {MAX_DETAIL_BYTES} bytes of JSON")
    return value


# --------------------------------------------------------------------------- geometry (ROS shaped)


class Pose2D(BaseModel):
    """Planar pose, ``geometry_msgs/Pose2D``: ``x``, ``y`` [m], ``theta`` [rad] (CCW from x)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    x: float = Field(description="position x [m]")
    y: float = Field(description="position y [m]")
    theta: float = Field(0.0, description="heading, counter-clockwise from the x axis [rad]")

    @model_validator(mode="before")
    @classmethod
    def _from_sequence(cls, data: Any) -> Any:
        # [x, y] or [x, y, theta] is accepted as a convenience (numpy rows, the simulator's tuples)
        if isinstance(data, (list, tuple)):
            if len(data) not in (2, 3):
                raise ValueError("a pose given as a list must be [x_m, y_m] or [x_m, y_m, theta_rad]")
            return dict(zip(("x", "y", "theta"), data, strict=False))
        return data


class Vector3(BaseModel):
    """``geometry_msgs/Vector3`` (units given by the containing field)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class Twist(Message):
    """Velocity, ``geometry_msgs/Twist``: ``linear`` [m/s], ``angular`` [rad/s], body frame.

    A differential-drive robot uses ``linear.x`` (= v [m/s]) and ``angular.z`` (= omega [rad/s]).
    """

    linear: Vector3 = Field(default_factory=Vector3, description="linear velocity [m/s]")
    angular: Vector3 = Field(default_factory=Vector3, description="angular velocity [rad/s]")

    @classmethod
    def planar(cls, v_mps: float, omega_radps: float) -> Twist:
        return cls(linear=Vector3(x=v_mps), angular=Vector3(z=omega_radps))


# --------------------------------------------------------------------------- telemetry

_OptF = float | None

#: physical range of each kind of telemetry quantity: a value outside it is no measurement (an overflow, a
#: unit mistake, a hostile client) and is refused at ingest, so no reader or plot meets 1e308
MAX_TIME_S = 1e10
"""robot and wall-clock times [s] (unix time up to the year 2286)"""
MAX_POSITION_M = 1e6
"""|x|, |y| of poses, references, errors and true poses [m] (1,000 km)"""
MAX_HEADING_RAD = 1e7
"""|theta| of headings [rad]; a heading may be unwrapped (about 1.6 million turns)"""
MAX_SPEED_MPS = 100.0
"""|v| of velocities and their references [m/s]; errors up to twice that"""
MAX_TURN_RATE_RADPS = 1000.0
"""|omega| of angular velocities and their references [rad/s]; errors up to twice that"""
MAX_TORQUE_NM = 1e4
"""|torque| of a wheel [N m]"""
MAX_DISTANCE_M = 1e9
"""distances to the goal and travelled [m]"""


def _within(limit: float, description: str, lower: float | None = None) -> Any:
    """An optional finite float field ``lower`` (default ``-limit``) .. ``limit``, stated in its description."""
    lo = -limit if lower is None else lower
    return Field(None, ge=lo, le=limit, description=f"{description}; within [{lo:g}, {limit:g}]")


class Telemetry(Message):
    """One telemetry sample, ``robots/<id>/telemetry`` (about 50 Hz). Flat, SI units in the names.

    The pose ``x_m, y_m, theta_rad`` is the robot's own: what its navigator and controller use (a real
    robot only has its estimate; a simulated robot in a localisation mode other than ground truth sends
    its estimate there too). A simulated robot that estimates its pose also sends the simulation's
    ground truth in ``x_true_m, y_true_m, theta_true_rad``; they are absent otherwise.

    Error convention: ``e_x = x - x_r``, ``e_y = y - y_r``, ``e_theta = wrap(theta - theta_r)``
    (world frame, of the pose in ``x_m, y_m, theta_rad``), ``e_v = v - v_r``, ``e_omega = omega -
    omega_r``. Every numeric field is optional except the robot time ``t_robot_s``.
    """

    TOPIC: ClassVar[str | None] = "telemetry"

    robot_id: RobotId | None = Field(None, description="robot id (the key's <robot_id>; filled in by receivers)")
    seq: int | None = Field(None, ge=0, le=MAX_INT64, description="sample counter, increments by one per sample")
    t_robot_s: float = Field(ge=0.0, le=MAX_TIME_S, description=f"robot (simulation) time [s]; within [0, {MAX_TIME_S:g}]")
    t_wall_s: float | None = Field(None, gt=0.0, le=MAX_TIME_S,
                                   description=f"wall-clock time, unix epoch [s]; within (0, {MAX_TIME_S:g}]")
    x_m: _OptF = _within(MAX_POSITION_M, "pose x [m]")
    y_m: _OptF = _within(MAX_POSITION_M, "pose y [m]")
    theta_rad: _OptF = _within(MAX_HEADING_RAD, "heading [rad]")
    v_mps: _OptF = _within(MAX_SPEED_MPS, "linear velocity v [m/s]")
    omega_radps: _OptF = _within(MAX_TURN_RATE_RADPS, "angular velocity omega [rad/s]")
    x_r_m: _OptF = _within(MAX_POSITION_M, "reference x_r [m]")
    y_r_m: _OptF = _within(MAX_POSITION_M, "reference y_r [m]")
    theta_r_rad: _OptF = _within(MAX_HEADING_RAD, "reference heading theta_r [rad]")
    v_r_mps: _OptF = _within(MAX_SPEED_MPS, "reference linear velocity v_r [m/s]")
    omega_r_radps: _OptF = _within(MAX_TURN_RATE_RADPS, "reference angular velocity omega_r [rad/s]")
    e_x_m: _OptF = _within(2 * MAX_POSITION_M, "x - x_r [m]")
    e_y_m: _OptF = _within(2 * MAX_POSITION_M, "y - y_r [m]")
    e_theta_rad: _OptF = _within(MAX_HEADING_RAD, "wrap(theta - theta_r) [rad]")
    e_v_mps: _OptF = _within(2 * MAX_SPEED_MPS, "v - v_r [m/s]")
    e_omega_radps: _OptF = _within(2 * MAX_TURN_RATE_RADPS, "omega - omega_r [rad/s]")
    torque_right_nm: _OptF = _within(MAX_TORQUE_NM, "right wheel torque [N m]")
    torque_left_nm: _OptF = _within(MAX_TORQUE_NM, "left wheel torque [N m]")
    distance_to_goal_m: float | None = _within(MAX_DISTANCE_M, "remaining distance to the goal [m]", lower=0.0)
    distance_from_start_m: float | None = _within(MAX_DISTANCE_M, "distance travelled [m]", lower=0.0)
    controller_id: ControllerId | None = Field(None, description="'abhsmc' | 'bhsmc' | 'rbfn_sosmc'")
    nav_state: NavState | None = Field(None, description="navigator state")
    run_id: RunId | None = Field(
        None, description="one start of the robot process, e.g. '20261216T193542Z-3fa9c1' (None: not told)")
    x_true_m: _OptF = _within(MAX_POSITION_M, "true pose x of a simulated robot that estimates its pose [m]")
    y_true_m: _OptF = _within(MAX_POSITION_M, "true pose y of a simulated robot that estimates its pose [m]")
    theta_true_rad: _OptF = _within(MAX_HEADING_RAD, "true heading of a simulated robot that estimates its pose [rad]")


def new_run_id(now_s: float | None = None) -> str:
    """A run id for a robot process starting now: its UTC start time and a random suffix
    (``YYYYMMDDTHHMMSSZ-xxxxxx``), so ids sort by start time and two starts in one second differ."""
    import secrets
    import time as _time

    stamp = _time.strftime("%Y%m%dT%H%M%SZ", _time.gmtime(_time.time() if now_s is None else now_s))
    return f"{stamp}-{secrets.token_hex(3)}"


#: telemetry fields in contract order (also the storage columns)
TELEMETRY_FIELDS: tuple[str, ...] = tuple(Telemetry.model_fields)
#: numeric series a client can plot / select (everything but ids, version and state strings)
TELEMETRY_NUMERIC_FIELDS: tuple[str, ...] = tuple(
    f for f in TELEMETRY_FIELDS if f not in ("schema_version", "robot_id", "controller_id", "nav_state", "run_id")
)
#: ESP32 short aliases (HTTP ingest) -> contract field names
TELEMETRY_ALIASES: dict[str, str] = {
    "v": "v_mps",
    "vr": "v_r_mps",
    "w": "omega_radps",
    "wr": "omega_r_radps",
    "ex": "e_x_m",
    "ey": "e_y_m",
    "etheta": "e_theta_rad",
    "dist": "distance_to_goal_m",
    "t": "t_robot_s",
    "x": "x_m",
    "y": "y_m",
    "theta": "theta_rad",
}


def expand_telemetry_aliases(sample: dict[str, Any]) -> dict[str, Any]:
    """Rename ESP32 short aliases to contract names.

    Raises
    ------
    ValueError
        If a sample gives both an alias and its full name (ambiguous), naming both.
    """
    out: dict[str, Any] = {}
    for k, v in sample.items():
        full = TELEMETRY_ALIASES.get(k, k)
        if full in out:
            raise ValueError(f"field {full!r} given twice (as {k!r} and {full!r}); send only one")
        out[full] = v
    return out


# --------------------------------------------------------------------------- plans, map, scan


class Path(Message):
    """A planned path, ``nav_msgs/Path`` with planar poses (``robots/<id>/plan/global|local``).

    ``times_s`` (local plans from TEB) gives the time of each pose relative to ``stamp_s`` [s]; it has
    the length of ``poses`` and does not decrease.
    """

    robot_id: RobotId | None = None
    frame_id: SafeName = Field("map", description="frame of the poses")
    stamp_s: float | None = Field(None, ge=0.0, description="robot time the plan was made [s]")
    kind: Literal["global", "local"] | None = Field(None, description="which plan this is")
    poses: list[Pose2D] = Field(max_length=MAX_PATH_POSES, description="poses in frame_id")
    times_s: list[float] | None = Field(
        None, max_length=MAX_PATH_POSES, description="time of each pose from stamp_s [s] (local plans)"
    )

    @model_validator(mode="after")
    def _times_match(self) -> Path:
        if self.times_s is not None:
            if len(self.times_s) != len(self.poses):
                raise ValueError(
                    f"times_s has {len(self.times_s)} entries but poses has {len(self.poses)}; they must match"
                )
            for i in range(1, len(self.times_s)):
                if self.times_s[i] < self.times_s[i - 1]:
                    raise ValueError(f"times_s must not decrease (times_s[{i}] < times_s[{i - 1}])")
        return self

    @classmethod
    def from_array(cls, poses, times_s=None, **kw) -> Path:
        """Build from an (N, 3) array-like of ``[x_m, y_m, theta_rad]`` rows."""
        ps = [Pose2D(x=float(p[0]), y=float(p[1]), theta=float(p[2]) if len(p) > 2 else 0.0) for p in poses]
        ts = None if times_s is None else [float(t) for t in times_s]
        return cls(poses=ps, times_s=ts, **kw)


class MapMetaData(BaseModel):
    """``nav_msgs/MapMetaData``: grid geometry."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    resolution: float = Field(gt=0.0, description="cell edge [m/cell]")
    width: int = Field(ge=1, le=65_536, description="cells along x")
    height: int = Field(ge=1, le=65_536, description="cells along y")
    origin: Pose2D = Field(description="world pose of the lower-left corner of cell (0, 0)")


class OccupancyGrid(Message):
    """Map, ``nav_msgs/OccupancyGrid`` (answer of the ``robots/<id>/map`` queryable).

    A robot that builds its map while driving serves the map built so far and numbers it with
    ``revision`` (one more each time the map changes; :attr:`Status.map_revision` announces it); a
    static map has no ``revision``. ``stamp_s`` is the robot time the map was taken [s].

    Cells are row-major starting at the lower-left cell (row 0 = lowest y), like ROS: cell (row r,
    column c) is ``data[r * width + c]``. Values: -1 unknown, 0 free .. 100 occupied.

    Exactly one of ``data`` (a JSON list) or ``data_zlib_b64`` (the same cells as int8 bytes, zlib
    compressed, base64 encoded; about 50x smaller for typical maps) is present. Use
    :meth:`from_cells` / :meth:`cells` rather than either field directly.
    """

    TOPIC: ClassVar[str | None] = "map"

    robot_id: RobotId | None = None
    frame_id: SafeName = "map"
    stamp_s: float | None = Field(None, ge=0.0)
    info: MapMetaData
    data: list[int] | None = Field(None, description="cells, row-major from the lower-left, -1..100")
    data_zlib_b64: str | None = Field(None, description="base64(zlib(int8 cells)), alternative to data")
    robot_radius_m: float | None = Field(
        None, gt=0.0, le=100.0, description="footprint radius the robot's costmap uses [m] (optional, for display)")
    inflation_radius_m: float | None = Field(
        None, gt=0.0, le=100.0, description="inflation radius of the robot's costmap [m] (optional, for display)")
    revision: int | None = Field(
        None, ge=0, le=MAX_INT64,
        description="number of the map built so far, one more per change (None: a static map)")

    @model_validator(mode="after")
    def _check_cells(self) -> OccupancyGrid:
        n = self.info.width * self.info.height
        if n > MAX_GRID_CELLS:
            raise ValueError(f"map has {n} cells; at most {MAX_GRID_CELLS} are supported")
        if (self.data is None) == (self.data_zlib_b64 is None):
            raise ValueError("give exactly one of 'data' or 'data_zlib_b64'")
        if self.data is not None:
            if len(self.data) != n:
                raise ValueError(f"data has {len(self.data)} cells but info.width*info.height = {n}")
            lo, hi = (min(self.data), max(self.data)) if self.data else (0, 0)
            if lo < -1 or hi > 100:
                raise ValueError("data values must be -1 (unknown) or 0..100 (occupancy probability %)")
        else:
            raw = self._decode_compressed(n)
            import numpy as np

            arr = np.frombuffer(raw, dtype=np.int8)
            if arr.size and (arr.min() < -1 or arr.max() > 100):
                raise ValueError("data_zlib_b64 values must be -1 (unknown) or 0..100")
        return self

    def _decode_compressed(self, n: int) -> bytes:
        try:
            comp = base64.b64decode(self.data_zlib_b64 or "", validate=True)
        except (binascii.Error, ValueError) as exc:
            raise ValueError(f"data_zlib_b64 is not valid base64: {exc}") from None
        try:
            d = zlib.decompressobj()
            raw = d.decompress(comp, n + 1)
        except zlib.error as exc:
            raise ValueError(f"data_zlib_b64 is not valid zlib data: {exc}") from None
        if len(raw) != n:
            raise ValueError(f"data_zlib_b64 holds {len(raw)} cells but info.width*info.height = {n}")
        return raw

    def cells(self):
        """The grid as an int8 numpy array of shape (height, width); row 0 is the lowest y."""
        import numpy as np

        h, w = self.info.height, self.info.width
        if self.data is not None:
            return np.asarray(self.data, dtype=np.int8).reshape(h, w)
        return np.frombuffer(self._decode_compressed(h * w), dtype=np.int8).reshape(h, w).copy()

    @classmethod
    def from_cells(
        cls, cells, resolution: float, origin: Pose2D | tuple | list, compress: bool = True, **kw
    ) -> OccupancyGrid:
        """Build from a (height, width) array of -1..100 (row 0 = lowest y, as ROS)."""
        import numpy as np

        arr = np.asarray(cells)
        if arr.ndim != 2:
            raise ValueError(f"cells must be a 2-D (height, width) array, got shape {arr.shape}")
        h, w = arr.shape
        info = MapMetaData(resolution=resolution, width=w, height=h, origin=origin)
        if compress:
            b = zlib.compress(np.ascontiguousarray(arr, dtype=np.int8).tobytes(), 6)
            return cls(info=info, data_zlib_b64=base64.b64encode(b).decode(), **kw)
        return cls(info=info, data=[int(v) for v in arr.ravel()], **kw)

    def compressed(self) -> OccupancyGrid:
        """A copy using ``data_zlib_b64``."""
        if self.data_zlib_b64 is not None:
            return self
        return OccupancyGrid.from_cells(
            self.cells(), self.info.resolution, self.info.origin, robot_id=self.robot_id,
            frame_id=self.frame_id, stamp_s=self.stamp_s, robot_radius_m=self.robot_radius_m,
            inflation_radius_m=self.inflation_radius_m, revision=self.revision,
        )


class LaserScan(Message):
    """Planar laser scan, ``sensor_msgs/LaserScan`` (``robots/<id>/scan``), plus the sensor pose.

    ``ranges[i]`` is the range [m] at angle ``angle_min + i * angle_increment`` in the sensor frame;
    ``null`` means no valid return (ROS uses +inf/NaN, which JSON cannot carry).
    ``angle_max`` should equal ``angle_min + (len(ranges) - 1) * angle_increment`` (one ray of
    tolerance). ``pose`` is the sensor pose in ``pose_frame_id`` (map) at scan time.
    """

    TOPIC: ClassVar[str | None] = "scan"

    robot_id: RobotId | None = None
    frame_id: SafeName = Field("laser", description="sensor frame of the rays")
    stamp_s: float | None = Field(None, ge=0.0, description="robot time of the scan [s]")
    angle_min: float = Field(description="angle of the first ray [rad]")
    angle_max: float = Field(description="angle of the last ray [rad]")
    angle_increment: float = Field(gt=0.0, description="angle between rays [rad]")
    time_increment: float = Field(0.0, ge=0.0, description="time between rays [s]")
    scan_time: float = Field(0.0, ge=0.0, description="time between scans [s]")
    range_min: float = Field(ge=0.0, description="minimum valid range [m]")
    range_max: float = Field(gt=0.0, description="maximum valid range [m]")
    ranges: list[Annotated[float, Field(ge=0.0)] | None] = Field(max_length=MAX_SCAN_RAYS)
    intensities: list[float] | None = Field(None, max_length=MAX_SCAN_RAYS)
    pose: Pose2D | None = Field(None, description="sensor pose in pose_frame_id at scan time")
    pose_frame_id: SafeName = "map"

    @model_validator(mode="after")
    def _consistent(self) -> LaserScan:
        if self.angle_max < self.angle_min:
            raise ValueError("angle_max must be >= angle_min")
        if self.range_max < self.range_min:
            raise ValueError("range_max must be >= range_min")
        expected = (self.angle_max - self.angle_min) / self.angle_increment + 1.0
        if self.ranges and abs(len(self.ranges) - expected) > 1.0 + 1e-6:
            raise ValueError(
                f"ranges has {len(self.ranges)} rays but angle_min..angle_max at angle_increment gives "
                f"{expected:.1f}"
            )
        if self.intensities is not None and len(self.intensities) != len(self.ranges):
            raise ValueError("intensities must have the length of ranges")
        return self


# --------------------------------------------------------------------------- status, events, gains


class Goal(BaseModel):
    """A navigation goal in the map frame; ``theta_rad`` None = any final heading."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    x_m: float
    y_m: float
    theta_rad: float | None = None

    @model_validator(mode="before")
    @classmethod
    def _from_sequence(cls, data: Any) -> Any:
        if isinstance(data, (list, tuple)):  # the simulator's [x, y, theta | None]
            if len(data) not in (2, 3):
                raise ValueError("a goal given as a list must be [x_m, y_m] or [x_m, y_m, theta_rad|null]")
            return dict(zip(("x_m", "y_m", "theta_rad"), data, strict=False))
        return data


class Event(BaseModel):
    """Something that happened on the robot: goal set, gains changed, controller switched, navigator
    transition, command refused, obstacle added... ``kind`` is a short identifier, ``detail`` free JSON."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    t_s: float = Field(ge=0.0, description="robot time of the event [s]")
    kind: SafeName = Field(examples=["nav_state"])
    detail: dict[str, Any] = Field(default_factory=dict)

    @field_validator("detail")
    @classmethod
    def _finite_detail(cls, v: dict[str, Any]) -> dict[str, Any]:
        return _check_detail(v, "detail") or {}


class ObstacleState(BaseModel):
    """One current obstacle of the robot's world, in the map frame: a circle (``radius_m``) or a box
    (``width_m`` × ``height_m`` turned by ``yaw_rad`` about its centre)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    id: SafeName
    shape: Literal["circle", "box"]
    x_m: float = Field(description="centre x [m]")
    y_m: float = Field(description="centre y [m]")
    radius_m: float | None = Field(None, gt=0.0, le=1e6)
    width_m: float | None = Field(None, gt=0.0, le=1e6)
    height_m: float | None = Field(None, gt=0.0, le=1e6)
    yaw_rad: float | None = None
    moving: bool | None = Field(None, description="True while the obstacle follows its motion")

    @model_validator(mode="after")
    def _size_for_shape(self) -> ObstacleState:
        if self.shape == "circle" and self.radius_m is None:
            raise ValueError("a circle obstacle needs radius_m")
        if self.shape == "box" and (self.width_m is None or self.height_m is None):
            raise ValueError("a box obstacle needs width_m and height_m")
        return self


class Waypoint(BaseModel):
    """One waypoint of a mission, in the map frame: reach ``(x_m, y_m)`` [m], face ``theta_rad`` [rad]
    there (None: any heading), then wait ``wait_s`` [s] before the next one."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    x_m: float = Field(ge=-1e6, le=1e6, description="x in the map frame [m]")
    y_m: float = Field(ge=-1e6, le=1e6, description="y in the map frame [m]")
    theta_rad: float | None = Field(None, ge=-2 * math.pi, le=2 * math.pi,
                                    description="final heading [rad] (None: any)")
    wait_s: float = Field(0.0, ge=0.0, le=MAX_WAIT_S, description="wait at the waypoint before the next [s]")


#: what a mission is doing: driving to a waypoint, waiting at one, or ended (how)
MissionPhase = Literal["driving", "waiting", "completed", "cancelled", "failed"]


class MissionState(BaseModel):
    """The mission a robot runs, in its :class:`Status`: which waypoint it is on and what it does there.

    ``index`` is the waypoint the robot drives to or waits at (0-based); ``lap`` counts the passes over
    the list (0 on the first; a looping mission starts lap 1 after the last waypoint).
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    mission_id: SafeName
    index: int = Field(ge=0, lt=MAX_WAYPOINTS, description="the current waypoint (0-based)")
    count: int = Field(ge=1, le=MAX_WAYPOINTS, description="how many waypoints the mission has")
    loop: bool = Field(False, description="True: after the last waypoint it starts again at the first (patrol)")
    lap: int = Field(0, ge=0, le=MAX_INT64, description="completed passes over the waypoints")
    phase: MissionPhase
    waypoints: list[Waypoint] = Field(default_factory=list, max_length=MAX_WAYPOINTS)
    reason: str | None = Field(None, max_length=1000, description="why the mission failed or was cancelled")

    @model_validator(mode="after")
    def _index_in_range(self) -> MissionState:
        if self.index >= self.count:
            raise ValueError(f"mission index {self.index} is past its {self.count} waypoints")
        if self.waypoints and len(self.waypoints) != self.count:
            raise ValueError(f"mission count {self.count} but {len(self.waypoints)} waypoints")
        return self


class Status(Message):
    """Navigator status, ``robots/<id>/status`` (on every change and as a 1 Hz heartbeat).

    ``events`` holds what happened since the previous status message (empty in a plain heartbeat);
    ``obstacles``, when present, lists every current obstacle (so a receiver that just started knows
    the world's obstacles without having seen them appear). ``map_revision``, when present, is the
    :attr:`OccupancyGrid.revision` the ``map`` queryable answers now: the notice that the map built
    while driving has changed.
    """

    TOPIC: ClassVar[str | None] = "status"

    robot_id: RobotId | None = None
    seq: int | None = Field(None, ge=0, le=MAX_INT64)
    t_robot_s: float | None = Field(None, ge=0.0)
    t_wall_s: float | None = Field(None, gt=0.0)
    nav_state: NavState
    goal: Goal | None = None
    failure_reason: str | None = Field(None, max_length=1000)
    controller_id: ControllerId | None = None
    kind: Literal["sim", "real"] | None = Field(None, description="simulated or real robot")
    events: list[Event] = Field(default_factory=list, max_length=MAX_EVENTS)
    heartbeat: bool = Field(False, description="True for the periodic 1 Hz message, False on a change")
    obstacles: list[ObstacleState] | None = Field(
        None, max_length=MAX_OBSTACLES,
        description="every current obstacle of the robot's world (None: the robot does not say)")
    map_revision: int | None = Field(
        None, ge=0, le=MAX_INT64,
        description="revision of the map the robot's map queryable serves now (a map built while driving); "
                    "a receiver holding another revision fetches it again (None: a static map)")
    mission: MissionState | None = Field(
        None, description="the mission the robot runs or last ran (None: no mission since its start)")


class GainSpec(BaseModel):
    """What one gain of a controller may be: its type, unit, meaning, default and admissible range.

    The robot announces one per gain with its :class:`Gains`, so a receiver (the service, a page) can
    check a value and show the range, the paper's value and the symbol without knowing the control law. ``minimum`` / ``maximum`` are
    inclusive unless ``exclusive_minimum`` / ``exclusive_maximum`` say otherwise (JSON Schema's
    convention); a ``string`` gain takes one of ``choices``. Conditions that tie several gains
    together (e.g. ``b_min <= width0 <= b_max``) are not expressed here; the robot still enforces them.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: SafeName
    type: Literal["number", "integer", "string"] = Field(description="JSON type of the value")
    unit: str | None = Field(None, max_length=32, description="SI unit, e.g. '1/s', 'rad'; None = dimensionless")
    description: str = Field("", max_length=2000)
    default: GainValue = Field(description="the controller's default value")
    minimum: float | None = Field(None, description="lower bound (see exclusive_minimum)")
    maximum: float | None = Field(None, description="upper bound (see exclusive_maximum)")
    exclusive_minimum: bool = Field(False, description="True: the value must be > minimum (not >=)")
    exclusive_maximum: bool = Field(False, description="True: the value must be < maximum (not <=)")
    choices: list[Annotated[str, Field(max_length=64)]] | None = Field(
        None, max_length=64, description="the admissible values of a string gain")
    paper: float | None = Field(
        None, description="the gain's value in the paper's Table 2 (None: the paper does not give it)")
    symbol: str | None = Field(None, max_length=16, description="the gain's symbol in the paper, e.g. 'c₁', 'η₂'")

    @model_validator(mode="after")
    def _consistent(self) -> GainSpec:
        if self.minimum is not None and self.maximum is not None and self.minimum > self.maximum:
            raise ValueError(f"gain {self.name}: minimum {self.minimum} > maximum {self.maximum}")
        if (self.choices is None) != (self.type != "string"):
            raise ValueError(f"gain {self.name}: a string gain needs choices, other gains take none")
        return self

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is not admissible for this gain, or None when it is (type, finite, range)."""
        if self.type == "string":
            if not isinstance(value, str) or value not in (self.choices or ()):
                return f"gain {self.name} must be one of {', '.join(self.choices or ())}, got {value!r}"
            return None
        integer = self.type == "integer"
        ok_type = isinstance(value, int) if integer else isinstance(value, int | float)
        if isinstance(value, bool) or not ok_type:
            return f"gain {self.name} must be {'an integer' if integer else 'a number'}, got {value!r}"
        if isinstance(value, float) and not math.isfinite(value):
            return f"gain {self.name} must be finite, got {value!r}"
        unit = f" {self.unit}" if self.unit else ""
        low = high = False
        if self.minimum is not None:
            low = value <= self.minimum if self.exclusive_minimum else value < self.minimum
        if self.maximum is not None:
            high = value >= self.maximum if self.exclusive_maximum else value > self.maximum
        if not (low or high):
            return None
        if low:
            op, bound = (">" if self.exclusive_minimum else ">="), self.minimum
        else:
            op, bound = ("<" if self.exclusive_maximum else "<="), self.maximum
        return f"gain {self.name} = {value!r} must be {op} {bound:g}{unit} (safe range {self.range_text()})"

    def range_text(self) -> str:
        """The admissible interval in interval notation with the unit, e.g. ``(0, 146.8] 1/s``."""
        lo = "-inf" if self.minimum is None else f"{self.minimum:g}"
        hi = "inf" if self.maximum is None else f"{self.maximum:g}"
        left = "(" if self.minimum is None or self.exclusive_minimum else "["
        right = ")" if self.maximum is None or self.exclusive_maximum else "]"
        return f"{left}{lo}, {hi}{right}" + (f" {self.unit}" if self.unit else "")


class Gains(Message):
    """Current controller gains, ``robots/<id>/gains`` (on change). Gain names are the controller's.

    ``specs`` (optional) is the controller's gain specification, one :class:`GainSpec` per gain, keyed
    by name; a robot that sends it lets the service refuse an out-of-range value before forwarding it.
    """

    TOPIC: ClassVar[str | None] = "gains"

    robot_id: RobotId | None = None
    t_robot_s: float | None = Field(None, ge=0.0)
    controller_id: ControllerId
    values: dict[SafeName, GainValue] = Field(max_length=MAX_GAINS)
    specs: dict[SafeName, GainSpec] | None = Field(None, max_length=MAX_GAINS)

    @model_validator(mode="after")
    def _specs_named(self) -> Gains:
        for key, spec in (self.specs or {}).items():
            if spec.name != key:
                raise ValueError(f"specs[{key!r}] describes gain {spec.name!r}; the key must be its name")
        return self


# --------------------------------------------------------------------------- commands (queries)


class GoalCommand(Message):
    """``robots/<id>/cmd/goal``: navigate to (x_m, y_m) [m], final heading theta_rad [rad] or any."""

    TOPIC: ClassVar[str | None] = "cmd/goal"

    x_m: float
    y_m: float
    theta_rad: float | None = None


class MissionCommand(Message):
    """``robots/<id>/cmd/mission``: drive through ``waypoints`` in order (Nav2's NavigateThroughPoses,
    with a heading and a wait per waypoint), and with ``loop`` start again at the first after the last
    (a patrol) until cancelled. It replaces any goal or mission; ``cmd/cancel`` stops it.
    """

    TOPIC: ClassVar[str | None] = "cmd/mission"

    mission_id: SafeName | None = Field(None, description="the sender's name for the mission (default: the robot "
                                                          "makes one)")
    waypoints: list[Waypoint] = Field(min_length=1, max_length=MAX_WAYPOINTS)
    loop: bool = Field(False, description="True: repeat the waypoints until cancelled (patrol)")

    @field_validator("waypoints", mode="before")
    @classmethod
    def _count(cls, v: Any) -> Any:
        if isinstance(v, list) and not v:
            raise ValueError("a mission needs at least one waypoint: give waypoints=[{x_m, y_m}, ...]")
        if isinstance(v, list) and len(v) > MAX_WAYPOINTS:
            raise ValueError(f"a mission holds at most {MAX_WAYPOINTS} waypoints, got {len(v)}: split it into "
                             "several missions")
        return v

    @model_validator(mode="after")
    def _loop_moves(self) -> MissionCommand:
        if self.loop and len(self.waypoints) < 2:
            raise ValueError("a looping mission needs at least 2 waypoints (one waypoint would be reached once "
                             "and then stood on)")
        return self


class GainsCommand(Message):
    """``robots/<id>/cmd/gains``: set gains of ``controller_id`` (default: the active controller).

    Only the gains named are changed; the robot applies the whole set atomically or refuses it.
    """

    TOPIC: ClassVar[str | None] = "cmd/gains"

    controller_id: ControllerId | None = None
    values: dict[SafeName, GainValue] = Field(min_length=1, max_length=MAX_GAINS)


class ControllerCommand(Message):
    """``robots/<id>/cmd/controller``: switch the tracking controller."""

    TOPIC: ClassVar[str | None] = "cmd/controller"

    controller_id: ControllerId


class CancelCommand(Message):
    """``robots/<id>/cmd/cancel``: drop the current goal and stop."""

    TOPIC: ClassVar[str | None] = "cmd/cancel"


class ObstacleCommand(Message):
    """``robots/<id>/cmd/obstacle`` (simulated robots only): add, move or remove a dynamic obstacle.

    * ``add`` + ``shape="circle"`` needs ``x_m, y_m, radius_m``;
      ``add`` + ``shape="box"`` needs ``x_m, y_m, width_m, height_m`` (``yaw_rad`` default 0).
      The reply's ``detail.obstacle_id`` names the new obstacle.
    * ``move`` needs ``obstacle_id, x_m, y_m``; ``remove`` needs ``obstacle_id``.
    """

    TOPIC: ClassVar[str | None] = "cmd/obstacle"

    action: Literal["add", "move", "remove"]
    shape: Literal["circle", "box"] | None = None
    obstacle_id: SafeName | None = None
    x_m: float | None = None
    y_m: float | None = None
    radius_m: float | None = Field(None, gt=0.0)
    width_m: float | None = Field(None, gt=0.0)
    height_m: float | None = Field(None, gt=0.0)
    yaw_rad: float | None = None

    @model_validator(mode="after")
    def _fields_for_action(self) -> ObstacleCommand:
        def need(*names: str) -> None:
            missing = [n for n in names if getattr(self, n) is None]
            if missing:
                raise ValueError(f"action {self.action!r} needs {', '.join(missing)}")

        if self.action == "add":
            need("shape", "x_m", "y_m")
            if self.shape == "circle":
                need("radius_m")
            else:
                need("width_m", "height_m")
        elif self.action == "move":
            need("obstacle_id", "x_m", "y_m")
        else:
            need("obstacle_id")
        return self

    def spec(self) -> dict[str, Any]:
        """The ``NavSimulation.add_obstacle`` spec dict for an ``add``."""
        if self.shape == "circle":
            return {"shape": "circle", "x_m": self.x_m, "y_m": self.y_m, "radius_m": self.radius_m}
        return {
            "shape": "box", "x_m": self.x_m, "y_m": self.y_m, "width_m": self.width_m,
            "height_m": self.height_m, "yaw_rad": self.yaw_rad or 0.0,
        }


class CommandReply(Message):
    """The robot's answer to every command query: accepted, or refused with a human-readable reason."""

    accepted: bool
    reason: str | None = Field(None, max_length=2000, description="why it was refused (None if accepted)")
    detail: dict[str, Any] | None = Field(None, description="extra result, e.g. {'obstacle_id': 'obs1'}")

    @field_validator("detail")
    @classmethod
    def _finite_detail(cls, v: dict[str, Any] | None) -> dict[str, Any] | None:
        return _check_detail(v, "detail")

    @model_validator(mode="after")
    def _reason_if_refused(self) -> CommandReply:
        if not self.accepted and not self.reason:
            raise ValueError("a refused command needs a reason")
        return self

    @classmethod
    def ok(cls, **detail: Any) -> CommandReply:
        return cls(accepted=True, detail=detail or None)

    @classmethod
    def refuse(cls, reason: str, **detail: Any) -> CommandReply:
        return cls(accepted=False, reason=reason, detail=detail or None)


#: topic -> model of the payload
TOPIC_MODELS: dict[str, type[Message]] = {
    "telemetry": Telemetry,
    "plan/global": Path,
    "plan/local": Path,
    "scan": LaserScan,
    "status": Status,
    "gains": Gains,
    "map": OccupancyGrid,
    "cmd/goal": GoalCommand,
    "cmd/gains": GainsCommand,
    "cmd/controller": ControllerCommand,
    "cmd/cancel": CancelCommand,
    "cmd/obstacle": ObstacleCommand,
    "cmd/mission": MissionCommand,
}


def decode(topic: str, payload: bytes | bytearray | memoryview | str) -> Message:
    """Validate ``payload`` as the model of ``topic`` (see :data:`TOPIC_MODELS`)."""
    try:
        model = TOPIC_MODELS[topic]
    except KeyError:
        raise ValueError(f"unknown topic {topic!r}; known topics: {', '.join(TOPIC_MODELS)}") from None
    return model.from_bytes(payload)
