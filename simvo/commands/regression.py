"""``simvo regression``: the VO regression on the CI scene (``python -m simvo.jobs.regression`` too)."""

from __future__ import annotations

NAME = "regression"
HELP = "render the CI test flights, evaluate the committed checkpoints and compare with model/ci/goldens.json"
DESCRIPTION = (HELP + ". Every check that needs no rendering (the recipe and its test split, the checkpoints, the "
               "goldens) runs first. The rendered data and evaluation go to a temporary folder removed at the end, "
               "on an error and on SIGTERM/SIGINT, or with --out to a folder that is kept. Exit 1 when a figure "
               "moved past its tolerance. --update rewrites the goldens on purpose.")


def add_arguments(p) -> None:
    from simvo.jobs.regression import add_arguments as job_arguments  # the one definition of the options

    job_arguments(p)


def run(args) -> int:
    from simvo.jobs.regression import run as job_run

    return job_run(args)
