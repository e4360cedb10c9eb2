# Mid-Air-style random exploration of scenes/outdoor (one minute): like Mid-Air's recordings it
# starts in the air, above the spawn at a random height in altitude_agl_m, then chains random
# manoeuvres of 3-8 s, each with a speed, a turn rate and a height above ground drawn uniformly
# from these ranges, turning back before it comes within boundary_margin_m of the scene's edge,
# and stops at the end. altitude_agl_m must start above the scene's obstacle ceiling (16 m here).
# The path depends on the seed given to `simvo generate` / simulate_flight (same seed, same flight).
name: random_explore
type: random
scene: outdoor
description: one minute of random exploration 22-45 m above the forest
duration_s: 60.0
speed_mps: [4.0, 10.0]
altitude_agl_m: [22.0, 45.0]
turn_rate_deg_s: [-25.0, 25.0]
maneuver_s: [3.0, 8.0]
climb_rate_mps: 2.0
max_accel_mps2: 2.5
boundary_margin_m: 40.0
waypoint_interval_s: 1.0
yaw: {mode: velocity}
