"""The rates simvo agrees with Mid-Air on (FACTS section 1), defined once.

Mid-Air records ground truth and the IMU at 100 Hz, the cameras at 25 Hz (frame j is
ground-truth row 4j) and GPS at 1 Hz. Simulation rates (physics, control) are the flight spec's.
"""

MIDAIR_GT_RATE_HZ = 100.0
MIDAIR_CAMERA_RATE_HZ = 25.0
MIDAIR_GPS_RATE_HZ = 1.0
