# North for 16 m along y = 10 (3 m clear of tree_in_a's crown), then a right turn (towards -y,
# east) for 14 m past box_b (4.3 m clear), 3 m up. Frame: MuJoCo z-up world, metres.
name: low_right_turn
type: mission
scene: ci_small
description: 16 m north, right turn, 14 m east, 3 m up
start: {position_m: [-8.0, 10.0, 3.0], yaw_deg: 0.0}
waypoints:
  - [8.0, 10.0, 3.0]
  - [8.0, -4.0, 3.0]
goal_radius_m: 1.5
time_limit_s: 25.0
cruise_speed_mps: 2.5
