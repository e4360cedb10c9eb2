"""Subcommands of the ``simvo`` CLI, one module each.

Each module defines ``NAME`` (the subcommand), ``HELP`` (one line), ``add_arguments(parser)``
and ``run(args) -> int``. Command modules import heavy libraries (torch, mujoco, cv2) inside
``run`` only, so that building the parser for ``simvo --help`` stays fast.

Layer 6 of the package (README "Layout"): imports only its own layer and every layer below;
`tests/test_layers.py` checks it.
"""

#: Modules under ``simvo.commands``, in the order ``simvo --help`` lists them (each must exist).
COMMAND_MODULES: tuple[str, ...] = (
    "generate",
    "merge",
    "consolidate",
    "view",
    "stats",
    "train",
    "study",
    "evaluate",
    "metrics",
    "stream",
    "fly",
    "dagger",
    "bench",
    "regression",
    "motion_breakdown",
    "info",
)
