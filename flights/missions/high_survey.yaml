# High above every obstacle (15-16 m, the obstacle ceiling is 12 m): 27 m north-east then 24 m
# west. Here the 64 px flow of a forward camera is mostly sub-pixel (issue notes): the contrast
# case for the low missions. Frame: MuJoCo z-up world, metres.
name: high_survey
type: mission
scene: ci_small
description: two long legs 15-16 m up, a left turn
start: {position_m: [-15.0, -15.0, 15.0], yaw_deg: 10.0}
waypoints:
  - [12.0, -12.0, 15.0]
  - [12.0, 12.0, 16.0]
goal_radius_m: 1.5
time_limit_s: 35.0
cruise_speed_mps: 2.5
