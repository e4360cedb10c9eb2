"""simvo: a testbed for deep monocular visual odometry on simulated and real drone flights."""

__version__ = "0.1.0"
