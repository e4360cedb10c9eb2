# Mid-Air-style random exploration of scenes/ci_small for the CI dataset (model/ci/recipe.yaml):
# as in Mid-Air the drone starts in the air above the spawn, at a random height in altitude_agl_m
# (above the scene's 12 m obstacle ceiling), then chains random manoeuvres of 2-5 s (speed, turn
# rate and height drawn from these ranges), turning back before the scene's edge.
# 16 s at 25 Hz = 401 frames. The path depends on the seed.
name: ci_explore
type: random
scene: ci_small
description: 16 s of random exploration 13-17 m above the CI scene
duration_s: 16.0
speed_mps: [2.0, 4.5]
altitude_agl_m: [13.0, 17.0]
turn_rate_deg_s: [-30.0, 30.0]
maneuver_s: [2.0, 5.0]
climb_rate_mps: 4.0
max_accel_mps2: 3.0
boundary_margin_m: 6.0
waypoint_interval_s: 1.0
yaw: {mode: velocity}
