# A survey loop of about 750 m over scenes/outdoor: out of the clearing north, a wide turn to
# the west over the forest and back towards the spawn, 25-40 m above the ground (altitude: agl;
# nothing in outdoor stands higher than 16 m), 6-10 m/s, facing the direction of travel, with one
# leg looking at the take-off pad. Works for any scene seed: heights follow the terrain.
# Frame: MuJoCo z-up world (x north, y west, z up), metres.
name: outdoor_survey
type: waypoints
scene: outdoor
description: survey loop of about 750 m, 25-40 m above the terrain
altitude: agl
max_accel_mps2: 3.0
yaw: {mode: velocity}
waypoints:
  - {position_m: [0.0, 0.0, 20.0]}
  - {position_m: [150.0, 0.0, 30.0], speed_mps: 8.0}
  - {position_m: [250.0, 80.0, 40.0], speed_mps: 10.0}
  - {position_m: [150.0, 200.0, 35.0], speed_mps: 10.0}
  - {position_m: [-50.0, 180.0, 30.0], speed_mps: 9.0}
  - {position_m: [-60.0, 40.0, 25.0], speed_mps: 6.0, yaw: {mode: lookat, target_m: [0.0, 0.0]}}
