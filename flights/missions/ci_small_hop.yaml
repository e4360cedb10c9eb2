# A short GPS-free mission in scenes/ci_small for the closed-loop CI test: take off (in the air,
# as the CI training flights start) above the ci_small_short start point and fly about 14 m
# through one waypoint to a goal, 14-15 m above the ground: clear of every obstacle (the scene's
# obstacle ceiling is 12 m) and at the heights the CI checkpoints were trained on
# (flights/ci_explore.yaml). Frame: MuJoCo z-up world, metres.
name: ci_small_hop
type: mission
scene: ci_small
description: two legs of about 8 and 7 m, one left turn, 14-15 m up
start: {position_m: [-14.0, -8.0, 14.0], yaw_deg: 0.0}
waypoints:
  - [-6.0, -9.0, 14.0]
  - [-1.0, -3.0, 15.0]
goal_radius_m: 1.5
time_limit_s: 20.0
cruise_speed_mps: 2.5
