"""``simvo motion-breakdown``: which motions a VO model gets right, on motion flights
(``python -m simvo.jobs.motion_breakdown`` too)."""

from __future__ import annotations

NAME = "motion-breakdown"
HELP = "per-motion figures (hover, yaw, climb, forward, turn, ...) of a `simvo evaluate` folder on motion flights"


def add_arguments(p) -> None:
    from simvo.jobs.motion_breakdown import add_arguments as job_arguments  # the one definition of the options

    job_arguments(p)


def run(args) -> int:
    from simvo.jobs.motion_breakdown import run as job_run

    return job_run(args)
