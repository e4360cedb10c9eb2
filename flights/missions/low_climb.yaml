# A climb from 2 m to 5 m over a 14 m leg, then on to 6 m over 9 m with a right turn; pillar_a is
# 4.2 m from the first waypoint. Frame: MuJoCo z-up world, metres.
name: low_climb
type: mission
scene: ci_small
description: climbs 2 -> 5 -> 6 m over two legs, a right turn
start: {position_m: [-14.0, -12.0, 2.0], yaw_deg: 0.0}
waypoints:
  - [0.0, -12.0, 5.0]
  - [8.0, -8.0, 6.0]
goal_radius_m: 1.5
time_limit_s: 25.0
cruise_speed_mps: 2.5
