"""The drone's onboard navigation software (numpy only): what a flight stack knows and estimates.

Layer: beside ``sensors`` (it reads sensor readings, never the simulator's true state).

* :mod:`simvo.nav.attitude`: a Mahony attitude estimator on the IMU, with a heading aid;
* :mod:`simvo.nav.position_filter`: a Kalman filter of position, velocity and accelerometer
  bias, predicted with the IMU and corrected with a pose measurement (VO);
* :mod:`simvo.nav.onboard`: the two wired together as the flight stack's navigation state.

Frames: MuJoCo z-up world (x north, y west, z up), FLU body; quaternions w, x, y, z body->world.

Layer 1 of the package (README "Layout"): imports only its own layer and the foundation (geometry,
trajectory, errors, config, resources, rates); `tests/test_layers.py` checks it.
"""
