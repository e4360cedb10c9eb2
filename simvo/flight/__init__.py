"""The drone's flight software (numpy only): what runs on board, fed by sensors, never by the truth.

* :mod:`simvo.flight.stack`: :class:`~simvo.flight.stack.FlightStack`, everything below wired;
* :mod:`simvo.flight.attitude`: a Mahony attitude estimator on the IMU;
* :mod:`simvo.flight.filter`: the inertial Kalman filter (position, velocity, accelerometer bias,
  a position clone) with gated, delay-compensated motion, direction and position updates;
* :mod:`simvo.flight.sources`: navigation sources (learned VO, classical VIO front end, simulated
  odometry) and the measurements they report with their covariances;
* :mod:`simvo.flight.calibration`: a learned VO's measurement noise from validation flights;
* :mod:`simvo.flight.faults`: fault injection on any source;
* :mod:`simvo.flight.reference`: acceleration- and jerk-limited velocity references;
* :mod:`simvo.flight.controller`: the cascaded position/velocity/attitude/rate controller;
* :mod:`simvo.flight.estimate`: the estimate type every loop reads.

Frames: MuJoCo z-up world (x north, y west, z up), FLU body, OpenCV camera axes for camera
quantities; quaternions w, x, y, z body->world. Layer 1 of the package (README "Layout"):
``tests/test_layers.py`` checks its imports.
"""
