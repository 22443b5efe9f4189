name: paper_experiment_mega2560
description: >
  The paper's experiment (Dang et al. 2023, section 5) with the paper's control rate for the law on the
  Arduino Mega 2560: 50 Hz (ABHSMC with 30 neurons takes 12.7 ms at most on the 16 MHz chip,
  docs/firmware.md). Otherwise as paper_experiment.yaml: indoor lab map, goal 4.39 m ahead, the robot
  already moving at 0.25 m/s, and an obstacle that appears on the path 3.08 m from the goal.
map: maps/linorobot_lab.yaml
map_crop: [-6.0, 0.0, 4.0, 10.0]
robot:
  start: [-3.275, 4.975, 0.0]
  initial_velocity: [0.25, 0.0]
goal: [1.115, 4.975, 0.0]
controller: abhsmc
navigator: {control_period_s: 0.02}
max_time_s: 40
obstacles:
  - id: sudden_box
    shape: box
    x_m: -0.9
    y_m: 4.975
    width_m: 0.4
    height_m: 0.4
    appear: {when_goal_distance_m: 3.08}
