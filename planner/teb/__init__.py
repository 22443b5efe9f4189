"""Timed Elastic Band local planner (after rst-tu-dortmund/teb_local_planner, without ROS).

Public API::

    from planner.teb import TebConfig, TebLocalPlanner, TrajectorySampler
    teb = TebLocalPlanner(TebConfig())
    traj = teb.compute_trajectory(pose, (v, w), global_path, obstacles, cost_at=cost_at)
    v_cmd, w_cmd = teb.compute_command(pose, (v, w), traj)
    q, dq, ddq = TrajectorySampler(traj).sample(t_since_plan_s)
    plan = teb.compute_plan(pose, (v, w), global_path, obstacles)   # the LocalPlanner protocol: a LocalPlan
    q, dq, ddq = plan.reference.sample(t_since_plan_s)
"""

from planner.teb.band import TimedElasticBand, init_band
from planner.teb.config import TebConfig
from planner.teb.feasibility import check_feasibility, first_infeasible
from planner.teb.local_goal import LocalGoal, select_local_goal
from planner.teb.obstacles import costmap_lookup, make_obstacles, obstacle_points_from_costmap, thin_points
from planner.teb.optimal_planner import optimize_band
from planner.teb.planner import TebLocalPlanner
from planner.teb.problem import ObstacleSet
from planner.teb.trajectory import TebReference, TebTrajectory, TrajectorySampler

__all__ = [
    "LocalGoal",
    "ObstacleSet",
    "TebConfig",
    "TebLocalPlanner",
    "TebReference",
    "TebTrajectory",
    "TimedElasticBand",
    "TrajectorySampler",
    "check_feasibility",
    "costmap_lookup",
    "first_infeasible",
    "init_band",
    "make_obstacles",
    "obstacle_points_from_costmap",
    "optimize_band",
    "select_local_goal",
    "thin_points",
]
