"""Navigator settings: rates, tolerances and recovery thresholds, each with its unit."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationInfo, field_validator, model_validator

from common.config import strict_dataclass

#: settings that must be > 0 (every other number must be >= 0)
POSITIVE_FIELDS = ("local_plan_period_s", "control_period_s", "plant_dt_s", "robot_radius_m", "lookahead_m",
                   "xy_goal_tolerance_m", "yaw_goal_tolerance_rad", "max_speed_mps", "approach_decel_mps2",
                   "fault_max_torque_nm", "fault_max_speed_mps", "fault_max_yaw_rate_radps",
                   "fault_brake_rate_per_s")


@strict_dataclass
class NavigatorConfig:
    """Navigator settings (rates, tolerances, recovery); the defaults are those used in the docs.

    The ``navigator:`` section of a world file. Every setting is a finite number >= 0 (a whole number
    where the default is one); those in :data:`POSITIVE_FIELDS` are > 0, and ``control_period_s`` is a
    whole multiple of ``plant_dt_s``.
    """

    xy_goal_tolerance_m: float = 0.05
    """The goal counts as reached when the robot stands within this distance [m] ..."""
    yaw_goal_tolerance_rad: float = 0.1
    """... and its heading within this angle of the goal heading [rad], with the robot stopped."""
    stopped_speed_mps: float = 0.02
    """Below this speed (and |ω| below ``stopped_yaw_rate_radps``) the robot counts as stopped."""
    stopped_yaw_rate_radps: float = 0.05
    global_replan_period_s: float = 1.0
    """Periodic A* replanning [s] (Nav2's "replan at 1 Hz" behaviour tree); 0 disables it."""
    replan_min_gain: float = 0.0
    """If > 0, a periodic replan replaces a still-valid global path only if it is this fraction shorter
    (route hysteresis); 0 (default, Nav2's behaviour) always takes the new path."""
    local_plan_period_s: float = 0.1
    """TEB cycle [s] (10 Hz)."""
    control_period_s: float = 0.01
    """Tracking-controller period [s] (100 Hz)."""
    plant_dt_s: float = 0.001
    """Plant integration step [s] (1 kHz)."""
    lookahead_m: float = 3.0
    """Local goal: the global path point this far ahead along the path [m] (TEB's max_global_plan_lookahead_dist)."""
    path_check_distance_m: float = 2.5
    """How far ahead along the global path the costmap is checked for blocking [m]."""
    approach_distance_m: float = 0.6
    """Within this distance of the goal, and with a clear straight segment, the navigator replaces the
    TEB reference by its own stopping profile (decelerate at ``approach_decel_mps2`` and align yaw)."""
    approach_decel_mps2: float = 0.15
    max_speed_mps: float = 0.4
    max_yaw_rate_radps: float = 0.6
    max_yaw_accel_radps2: float = 0.6
    blocked_timeout_s: float = 2.0
    """Time the robot may stay blocked (no feasible local plan, path blocked) before a recovery [s]."""
    recovery_backup_distance_m: float = 0.3
    recovery_backup_speed_mps: float = 0.13
    """Back-up speed during recovery [m/s]: the paper's robot backs up at 0.13 m/s."""
    max_recoveries: int = 3
    progress_timeout_s: float = 4.0
    """No-progress watchdog [s]: if the remaining global-path length has not shrunk by 0.1 m
    (``progress_min_gain_m``) and the robot has not turned 0.5 rad (``progress_min_turn_rad``) closer to
    the path ahead for this long, the navigator follows the global path itself (the fallback planner) for ``fallback_hold_s``."""
    fallback_hold_s: float = 3.0
    """How long the fallback planner keeps control once the local planner failed or stalled [s]."""
    robot_radius_m: float = 0.22
    """Footprint circle radius [m] (planner.costmap.DEFAULT_ROBOT_RADIUS_M: half wheel track L = 0.19 m
    plus 0.03 m for the wheels); also the costmap's inscribed radius."""
    inflation_radius_m: float = 0.55
    cost_scaling_factor: float = 10.0
    astar_alpha: float = 2.0
    # -- state-machine and path-follower thresholds (the values the navigator always used)
    retry_period_s: float = 0.5
    """While blocked or replanning, A* is retried at most once per this period [s]."""
    recovery_settle_s: float = 0.3
    """After the recovery back-up profile has ended, wait this long before replanning [s]."""
    unblock_distance_m: float = 0.3
    """The blocked timer is cleared once the robot has moved this far from where it got stuck [m]."""
    free_start_search_radius_m: float = 0.3
    """A start inside the inscribed zone is replaced by the nearest free cell within this radius [m]
    (the path then joins it from the robot position)."""
    obstacle_thinning_cell_m: float = 0.1
    """Lidar hit points passed to the local planner are thinned to one per square cell of this side [m]."""
    approach_min_distance_m: float = 0.01
    """Final approach: closer than this to the goal there is no translation, only the turn to the goal
    heading [m]."""
    approach_bezier_max_heading_err_rad: float = 1.2
    """The final approach starts with a cubic Bezier curve from the robot's pose (no step in theta_r) when
    the robot moves and its heading is within this of the chord to the goal [rad]; beyond, a straight line
    (the controller turns the robot first). 0.6 rad was too tight: arriving off a curving TEB path at
    0.7 rad, the straight line's heading step left 7 cm of lateral error at the goal (re-approaches, 41 s
    instead of 24 s; tests/test_nav_worlds.py::test_return_trip_with_a_final_heading_needs_one_approach)."""
    approach_bezier_min_speed_mps: float = 0.02
    """The Bezier approach is used only when the robot moves forward faster than this [m/s]."""
    approach_bezier_spacing_m: float = 0.02
    """Sample spacing of the Bezier approach curve [m] ..."""
    approach_bezier_min_samples: int = 8
    """... with at least this many samples."""
    approach_min_turn_rad: float = 1e-3
    """A final turn to the goal heading smaller than this is skipped [rad]."""
    approach_grace_s: float = 1.0
    """The approach profile may end this long before the robot must be within tolerance; after that it
    approaches again from where it stands [s]."""
    max_approach_tries: int = 5
    """Re-approaches after the first; one more and navigation fails with ``goal_tolerance_not_met``."""
    cancel_decel_factor: float = 2.0
    """On cancel the robot brakes at this multiple of ``approach_decel_mps2`` (dimensionless)."""
    progress_min_gain_m: float = 0.1
    """No-progress watchdog: the remaining global-path length must shrink by this much within
    ``progress_timeout_s`` [m] ..."""
    progress_min_turn_rad: float = 0.5
    """... or the robot's heading error to the path ahead (``lookahead_m`` on) by this much [rad] (a robot
    turning in place towards a path behind it makes progress)."""
    fallback_check_distance_m: float = 1.0
    """Before the fallback planner takes over, its first metres (this many) are checked against fresh
    lidar hits [m] ..."""
    fallback_clearance_margin_m: float = 0.1
    """... which must stay farther than ``robot_radius_m`` plus this margin from them [m]."""
    follower_rotate_threshold_rad: float = 0.8
    """Path follower: a robot facing more than this away from the path ahead turns in place first (or
    brakes first if it is moving) [rad]."""
    follower_rotate_max_speed_mps: float = 0.05
    """Path follower: below this speed a robot facing away turns in place; above it, it brakes [m/s]."""
    follower_goal_tolerance_m: float = 0.02
    """Path follower: holds the pose when less than this of the path is left and the path end is this
    close [m]."""
    follower_sample_spacing_m: float = 0.05
    """Path follower: sample spacing of the time-parameterised path [m]."""
    follower_join_distance_m: float = 0.4
    """Path follower: the Bezier join from the robot pose meets the path this far ahead of the robot's
    projection on it [m]."""
    follower_min_speed_mps: float = 0.05
    """Path follower: floor of the curvature speed limit [m/s]."""
    follower_start_speed_mps: float = 1e-3
    """Path follower: a profile that starts at rest gets this speed at its second node, so it moves [m/s]."""
    min_obstacle_dist_m: float = 0.3
    """TEB's min_obstacle_dist [m] (distance of the robot centre to point obstacles)."""
    obstacle_range_m: float = 3.0
    """Lidar hits and map cells closer than this to the robot are passed to TEB as point obstacles [m]."""
    max_vel_x_mps: float = 0.4
    max_vel_x_backwards_mps: float = 0.2
    max_vel_theta_radps: float = 0.5
    acc_lim_x_mps2: float = 0.5
    acc_lim_theta_radps2: float = 0.5
    # -- fault envelope: beyond it the navigator enters ``fault``, brakes and rolls the gains back
    fault_max_torque_nm: float = 50.0
    """A commanded wheel torque beyond this magnitude is a fault [N m] (ten times the robot's 5 N m
    actuator limit: a law that asks for it has diverged; normal drives stay below 2 N m)."""
    fault_max_speed_mps: float = 2.0
    """A measured or reference forward speed beyond this magnitude is a fault [m/s] (five times
    ``max_vel_x_mps``)."""
    fault_max_yaw_rate_radps: float = 6.0
    """A measured or reference yaw rate beyond this magnitude is a fault [rad/s] (twelve times
    ``max_vel_theta_radps``)."""
    fault_map_margin_m: float = 1.0
    """A measured or reference position farther than this outside the planning map is a fault [m]."""
    fault_brake_rate_per_s: float = 4.0
    """In ``fault`` the brake law drives v and ω to rest as ``v' = -rate v``, ``ω' = -rate ω`` [1/s]
    (time constant 0.25 s), its torques scaled into the robot's limit."""
    fault_gains_trust_s: float = 3.0
    """A gain set becomes the one a fault rolls back to after it has driven the robot (a goal pursued:
    planning, following, blocked, replanning or recovery) this long without a fault [s]."""

    @field_validator("*")
    @classmethod
    def _not_negative(cls, value: Any, info: ValidationInfo) -> Any:
        if isinstance(value, bool):
            return value
        if info.field_name in POSITIVE_FIELDS and value <= 0:
            raise ValueError(f"must be > 0, got {value}")
        if value < 0:
            raise ValueError(f"must be >= 0, got {value}")
        return value

    @model_validator(mode="after")
    def _whole_control_period(self) -> NavigatorConfig:
        ratio = self.control_period_s / self.plant_dt_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"control_period_s ({self.control_period_s}) must be a whole multiple of "
                             f"plant_dt_s ({self.plant_dt_s})")
        return self
