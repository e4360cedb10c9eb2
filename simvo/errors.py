"""The project's exceptions: one base class, a few specific subclasses.

The CLI prints any :class:`SimvoError` as one line and exits non-zero; other exceptions keep
their traceback because they are bugs.
"""

from __future__ import annotations


class SimvoError(Exception):
    """Base of every error simvo raises on bad input or a failed external step."""


class FormatError(SimvoError):
    """A file does not follow the format it claims (missing dataset, wrong shape, bad row)."""


class TrajectoryError(SimvoError):
    """A trajectory is malformed (shapes disagree, NaN, non-increasing timestamps)."""


class ConfigError(SimvoError):
    """A spec or preset (YAML, command-line option) is invalid."""


class SimulationError(SimvoError):
    """The physics flight failed (collision, divergence, unreachable setpoint)."""


class StreamError(SimvoError):
    """A video stream could not be opened, stalled or ended unexpectedly."""
