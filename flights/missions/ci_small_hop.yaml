# A short GPS-free mission in scenes/ci_small for the closed-loop CI test: take off at the
# flight start used by ci_small_short, fly about 16 m through one waypoint to a goal, 2.5-3 m
# above the ground and clear of every obstacle. Frame: MuJoCo z-up world, metres.
name: ci_small_hop
type: mission
scene: ci_small
description: two legs of about 8 m each, one left turn
start: {position_m: [-14.0, -8.0, 2.5], yaw_deg: 0.0}
waypoints:
  - [-6.0, -9.0, 2.5]
  - [-1.0, -3.0, 3.0]
goal_radius_m: 1.5
time_limit_s: 20.0
cruise_speed_mps: 2.5
