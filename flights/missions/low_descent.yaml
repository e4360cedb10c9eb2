# Starts heading south-west (yaw 160 deg: towards -x, a little +y) and descends from 6 m to 2.5 m
# over two legs, passing 5.6 m from tree_in_a and 6 m from box_d and the ball. Frame: MuJoCo z-up world.
name: low_descent
type: mission
scene: ci_small
description: descends 6 -> 4 -> 2.5 m over two legs, starting south-bound
start: {position_m: [10.0, 6.0, 6.0], yaw_deg: 160.0}
waypoints:
  - [0.0, 10.0, 4.0]
  - [-10.0, 12.0, 2.5]
goal_radius_m: 1.5
time_limit_s: 25.0
cruise_speed_mps: 2.5
