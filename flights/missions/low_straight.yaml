# A straight 20 m leg 3 m above the ground, between box_a (3.5 m to the north-west side) and
# pillar_a / box_e to the south: low among the obstacles, where a forward camera sees translation.
# Frame: MuJoCo z-up world (x north, y west, z up), metres; yaw in degrees CCW from north.
name: low_straight
type: mission
scene: ci_small
description: one straight 20 m leg north, 3 m up
start: {position_m: [-14.0, -10.0, 3.0], yaw_deg: 0.0}
waypoints:
  - [6.0, -10.0, 3.0]
goal_radius_m: 1.5
time_limit_s: 20.0
cruise_speed_mps: 2.5
