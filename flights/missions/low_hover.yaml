# The first legs of the CI flight (flights/ci_small_short.yaml) with a 3 s hover at the first
# waypoint: the drone must hold still on its estimate, then go on. Frame: MuJoCo z-up world.
name: low_hover
type: mission
scene: ci_small
description: 8 m, a 3 s hover, then 10 m, 3-3.5 m up
start: {position_m: [-14.0, -8.0, 3.0], yaw_deg: 0.0}
waypoints:
  - {position_m: [-6.0, -10.0, 3.0], hold_s: 3.0}
  - [4.0, -7.0, 3.5]
goal_radius_m: 1.5
time_limit_s: 25.0
cruise_speed_mps: 2.5
