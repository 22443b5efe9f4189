"""One valid example of every wire message (used by docs/protocol.md and the tests).

``python -m protocol.examples`` prints them as the JSON that travels on the wire.
"""

from __future__ import annotations

from protocol.messages import (
    CancelCommand,
    CommandReply,
    ControllerCommand,
    Event,
    Gains,
    GainsCommand,
    GainSpec,
    Goal,
    GoalCommand,
    LaserScan,
    Message,
    MissionCommand,
    MissionState,
    ObstacleCommand,
    ObstacleState,
    OccupancyGrid,
    Path,
    Pose2D,
    Status,
    Telemetry,
    Twist,
    Waypoint,
)


def examples() -> dict[str, Message]:
    """Name -> example message, in documentation order."""
    cells = [[0, 0, 0, 0], [0, 100, 100, 0], [-1, -1, 0, 0]]  # 3 rows (row 0 = lowest y) x 4 columns
    return {
        "Telemetry": Telemetry(
            robot_id="robot1", seq=1520, t_robot_s=30.4, t_wall_s=1765540000.25,
            x_m=2.013, y_m=1.498, theta_rad=0.7861, v_mps=0.301, omega_radps=0.012,
            x_r_m=2.02, y_r_m=1.5, theta_r_rad=0.7854, v_r_mps=0.3, omega_r_radps=0.0,
            e_x_m=-0.007, e_y_m=-0.002, e_theta_rad=0.0007, e_v_mps=0.001, e_omega_radps=0.012,
            torque_right_nm=0.153, torque_left_nm=0.149, distance_to_goal_m=3.2, distance_from_start_m=4.87,
            controller_id="abhsmc", nav_state="following", run_id="20251212T114640Z-3fa9c1",
        ),
        "Telemetry (estimated and true pose)": Telemetry(
            robot_id="robot1", seq=2210, t_robot_s=44.2, t_wall_s=1765540014.05,
            x_m=-0.512, y_m=2.497, theta_rad=0.0121, x_r_m=-0.505, y_r_m=2.5, theta_r_rad=0.0,
            e_x_m=-0.007, e_y_m=-0.003, e_theta_rad=0.0121, x_true_m=-0.498, y_true_m=2.511,
            theta_true_rad=0.0093, controller_id="abhsmc", nav_state="following",
            run_id="20251212T114640Z-3fa9c1",
        ),
        "Twist": Twist.planar(0.3, -0.1),
        "Path (global)": Path(
            robot_id="robot1", kind="global", stamp_s=12.0,
            poses=[Pose2D(x=0.5, y=0.5, theta=0.0), Pose2D(x=1.0, y=0.5, theta=0.7854),
                   Pose2D(x=1.5, y=1.0, theta=0.7854)],
        ),
        "Path (local, timed)": Path(
            robot_id="robot1", kind="local", stamp_s=30.4,
            poses=[Pose2D(x=2.01, y=1.5, theta=0.785), Pose2D(x=2.08, y=1.57, theta=0.79),
                   Pose2D(x=2.15, y=1.64, theta=0.80)],
            times_s=[0.0, 0.33, 0.66],
        ),
        "OccupancyGrid (plain)": OccupancyGrid.from_cells(cells, 0.05, Pose2D(x=-1.0, y=-1.0), compress=False,
                                                          robot_id="robot1"),
        "OccupancyGrid (compressed)": OccupancyGrid.from_cells(cells, 0.05, Pose2D(x=-1.0, y=-1.0),
                                                               robot_id="robot1"),
        "OccupancyGrid (built while driving)": OccupancyGrid.from_cells(
            [[0, 0, -1, -1], [0, 100, -1, -1], [-1, -1, -1, -1]], 0.05, Pose2D(x=-1.0, y=-1.0), robot_id="robot1",
            stamp_s=44.2, revision=43, robot_radius_m=0.2, inflation_radius_m=0.35),
        "LaserScan": LaserScan(
            robot_id="robot1", stamp_s=30.4, angle_min=-0.5236, angle_max=0.5236, angle_increment=0.5236,
            time_increment=0.0, scan_time=0.1, range_min=0.15, range_max=12.0, ranges=[1.92, None, 2.4],
            pose=Pose2D(x=2.013, y=1.498, theta=0.7861),
        ),
        "Status": Status(
            robot_id="robot1", seq=41, t_robot_s=30.4, t_wall_s=1765540000.25, nav_state="following",
            goal=Goal(x_m=4.0, y_m=3.5, theta_rad=None), controller_id="abhsmc", kind="sim",
            events=[Event(t_s=30.38, kind="nav_state", detail={"from": "planning", "to": "following"})],
            heartbeat=False, map_revision=43,
            obstacles=[ObstacleState(id="sudden_box", shape="box", x_m=2.5, y_m=1.0, width_m=0.4, height_m=0.3,
                                     yaw_rad=0.0, moving=False),
                       ObstacleState(id="obs1", shape="circle", x_m=1.2, y_m=3.0, radius_m=0.25, moving=True)],
            mission=MissionState(mission_id="patrol-a", index=1, count=2, loop=True, lap=0, phase="driving",
                                 waypoints=[Waypoint(x_m=2.0, y_m=1.5, wait_s=2.0),
                                            Waypoint(x_m=4.0, y_m=3.5, theta_rad=1.5708)]),
        ),
        "Gains": Gains(robot_id="robot1", controller_id="abhsmc",
                       values={"c1": 50.0, "steer_max_rad": 1.0472, "n_neurons": 30, "rbf_inputs": "auto"},
                       specs={
                           "c1": GainSpec(name="c1", type="number", unit="1/s", default=50.0,
                                          description="slope of the sliding surface S₁ = c₁e₁ + e₂ (eq. 18)",
                                          minimum=0.0, exclusive_minimum=True, paper=50.0, symbol="c₁"),
                           "steer_max_rad": GainSpec(name="steer_max_rad", type="number", unit="rad",
                                                     default=1.0472, description="largest heading correction [rad]",
                                                     minimum=0.0, exclusive_minimum=True, maximum=1.466077,
                                                     exclusive_maximum=True),
                           "n_neurons": GainSpec(name="n_neurons", type="integer", default=30,
                                                 description="hidden neurons of the RBF network", minimum=1,
                                                 maximum=64, paper=30),
                           "rbf_inputs": GainSpec(name="rbf_inputs", type="string", default="auto",
                                                  description="inputs of the RBF network",
                                                  choices=["auto", "paper", "heading_velocity"]),
                       }),
        "GoalCommand": GoalCommand(x_m=4.0, y_m=3.5, theta_rad=1.5708),
        "MissionCommand": MissionCommand(mission_id="patrol-a", loop=True, waypoints=[
            Waypoint(x_m=2.0, y_m=1.5, wait_s=2.0), Waypoint(x_m=4.0, y_m=3.5, theta_rad=1.5708)]),
        "GainsCommand": GainsCommand(controller_id="abhsmc", values={"c1": 40.0, "k2": 20.0}),
        "ControllerCommand": ControllerCommand(controller_id="bhsmc"),
        "CancelCommand": CancelCommand(),
        "ObstacleCommand (add circle)": ObstacleCommand(action="add", shape="circle", x_m=2.5, y_m=2.0,
                                                        radius_m=0.2),
        "ObstacleCommand (add box)": ObstacleCommand(action="add", shape="box", x_m=3.0, y_m=1.0, width_m=0.4,
                                                     height_m=0.3, yaw_rad=0.5),
        "ObstacleCommand (move)": ObstacleCommand(action="move", obstacle_id="obs1", x_m=2.7, y_m=2.1),
        "ObstacleCommand (remove)": ObstacleCommand(action="remove", obstacle_id="obs1"),
        "CommandReply (accepted)": CommandReply.ok(obstacle_id="obs1"),
        "CommandReply (refused)": CommandReply.refuse("goal (9.0, 9.0) is outside the map"),
    }


_WHERE = {
    "Telemetry": "robots/<id>/telemetry (put, ~50 Hz)",
    "Telemetry (estimated and true pose)": "robots/<id>/telemetry of a simulated robot that estimates its pose",
    "Twist": "(embedded type; not published on its own)",
    "Path (global)": "robots/<id>/plan/global (put, on change)",
    "Path (local, timed)": "robots/<id>/plan/local (put, ~10 Hz)",
    "OccupancyGrid (plain)": "reply of the robots/<id>/map queryable",
    "OccupancyGrid (compressed)": "reply of the robots/<id>/map queryable (preferred for real maps)",
    "OccupancyGrid (built while driving)": "reply of the robots/<id>/map queryable in a mapping world",
    "LaserScan": "robots/<id>/scan (put)",
    "Status": "robots/<id>/status (put, on change + 1 Hz heartbeat)",
    "Gains": "robots/<id>/gains (put, on change)",
    "GoalCommand": "query payload on robots/<id>/cmd/goal",
    "MissionCommand": "query payload on robots/<id>/cmd/mission",
    "GainsCommand": "query payload on robots/<id>/cmd/gains",
    "ControllerCommand": "query payload on robots/<id>/cmd/controller",
    "CancelCommand": "query payload on robots/<id>/cmd/cancel",
}


def markdown() -> str:
    """The examples section of docs/protocol.md."""
    import json

    out = []
    for name, msg in examples().items():
        if name.startswith("ObstacleCommand"):
            where = "query payload on robots/<id>/cmd/obstacle (simulated robots only)"
        elif name.startswith("CommandReply"):
            where = "the reply to every cmd/* query"
        else:
            where = _WHERE[name]
        body = json.dumps(json.loads(msg.to_json()), indent=2)
        out.append(f"### {name}\n\n{where}\n\n<!-- model: {type(msg).__name__} -->\n```json\n{body}\n```\n")
    return "\n".join(out)


if __name__ == "__main__":  # pragma: no cover
    import sys

    if "--markdown" in sys.argv:
        print(markdown(), end="")
    else:
        for name, msg in examples().items():
            print(f"{name}: {msg.to_json()}")
