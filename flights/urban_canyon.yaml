# Street-canyon flight through scenes/urban: along the streets of the grid (centre lines every
# 88 m) at 14-18 m above the ground, between the facades, around two blocks (about 600 m).
# Streets are at least 20 m wide between buildings; intersections leave room for the turns.
# Frame: MuJoCo z-up world (x north, y west, z up), metres.
name: urban_canyon
type: waypoints
scene: urban
description: around two city blocks along the streets at 14-18 m
max_accel_mps2: 3.0
yaw: {mode: velocity}
waypoints:
  - {position_m: [0.0, 0.0, 15.0]}
  - {position_m: [88.0, 0.0, 15.0], speed_mps: 6.0}
  - {position_m: [176.0, 0.0, 16.0], speed_mps: 7.0}
  - {position_m: [176.0, 88.0, 18.0], speed_mps: 6.0}
  - {position_m: [88.0, 88.0, 16.0], speed_mps: 7.0}
  - {position_m: [0.0, 88.0, 14.0], speed_mps: 7.0}
  - {position_m: [0.0, 20.0, 15.0], speed_mps: 5.0}
