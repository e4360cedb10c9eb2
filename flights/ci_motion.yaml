# Low flights among the obstacles of scenes/ci_small with the motions closed-loop missions produce
# (issue 14): from rest, hovers, yaw in place, climbs and descents, forward, backward and sideways
# legs and turning legs, each from rest to rest (stop and go), at peak speeds drawn up to the
# missions' limits (5 m/s horizontal, 2 m/s vertical, 1 rad/s = 57.3 deg/s yaw), 2-6 m above the
# ground, every planned point at least 1.5 m from every scene geom. 20 s at 25 Hz = 501 frames.
# Weighted towards translation (forward and turning legs as the missions fly, short hovers): with
# hovers 1/10 of the draws and 0.5-2.5 s long the flights' median translational flow was below the
# high explorations' (0.24 vs 0.28 px at 128 px), which starves the network of the signal it must read.
# The path depends on the seed (simvo/sim/motion_flight.py). Frame: MuJoCo z-up world, metres.
name: ci_motion
type: motions
scene: ci_small
description: 20 s of low stop-and-go motions 2-6 m up among the CI scene's obstacles
duration_s: 20.0
altitude_agl_m: [2.0, 6.0]
speed_mps: [1.0, 5.0]
climb_rate_mps: [0.5, 2.0]
yaw_rate_deg_s: [15.0, 57.2]
yaw_angle_deg: [30.0, 180.0]
turn_angle_deg: [15.0, 60.0]
hover_s: [0.3, 1.5]
leg_m: [3.0, 15.0]
max_accel_mps2: 2.5
max_yaw_accel_deg_s2: 115.0
clearance_m: 1.5
boundary_margin_m: 3.0
primitives: {hover: 0.5, yaw: 0.75, climb: 1.0, descend: 1.0, forward: 2.5, backward: 1.0, sideways: 1.5, turn: 2.0}
