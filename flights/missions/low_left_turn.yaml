# North for 11 m, then a left turn (towards +y, west) for 8 m, 3 m up; the goal stands 4.5 m east
# of box_a and 4.9 m from box_b. Frame: MuJoCo z-up world, metres.
name: low_left_turn
type: mission
scene: ci_small
description: 11 m north, left turn, 8 m west, 3 m up
start: {position_m: [-14.0, -8.0, 3.0], yaw_deg: 0.0}
waypoints:
  - [-3.0, -9.0, 3.0]
  - [-2.0, -1.0, 3.0]
goal_radius_m: 1.5
time_limit_s: 20.0
cruise_speed_mps: 2.5
