# The CI flight and default of `simvo generate`: about 12 s in scenes/ci_small at 3-6 m/s, an S
# of left and right turns climbing from 2 m to about 4.4 m and back down to 3 m, facing the
# direction of travel, then a final leg that keeps looking at the blue-yellow box (box_b).
# The drone stays more than 4 m from every obstacle (tests/test_controller.py flies it).
# Turning waypoints are rounded (passed within 1 m); see flights/README.md.
# Frame: MuJoCo z-up world (x north, y west, z up), metres; yaw in degrees CCW from north.
name: ci_small_short
type: waypoints
scene: ci_small
description: short S-shaped flight with climbs and turns through the CI scene
rates: {physics_hz: 500, control_hz: 250, groundtruth_hz: 100, camera_hz: 25}
max_accel_mps2: 5.0
yaw: {mode: velocity}
waypoints:
  - {position_m: [-14.0, -8.0, 2.0]}
  - {position_m: [-6.0, -10.0, 2.5], speed_mps: 5.0}
  - {position_m: [4.0, -7.0, 3.5], speed_mps: 6.0}
  - {position_m: [10.0, 1.0, 4.5], speed_mps: 6.0}
  - {position_m: [6.0, 9.0, 4.0], speed_mps: 6.0}
  - {position_m: [-4.0, 12.0, 3.0], speed_mps: 5.0, yaw: {mode: lookat, target_m: [2.0, 1.5]}}
