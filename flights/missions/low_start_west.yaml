# Starts heading west (yaw 90 deg, +y): 10 m west past box_b (5.3 m clear), then north-west to
# 4 m up near pillar_b (7 m clear). Frame: MuJoCo z-up world, metres.
name: low_start_west
type: mission
scene: ci_small
description: starts west-bound, 10 m west then 7 m north-west, 3 -> 4 m up
start: {position_m: [6.0, -12.0, 3.0], yaw_deg: 90.0}
waypoints:
  - [6.0, -2.0, 3.0]
  - [12.0, 2.0, 4.0]
goal_radius_m: 1.5
time_limit_s: 20.0
cruise_speed_mps: 2.5
