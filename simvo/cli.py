"""The ``simvo`` command line: a thin argparse layer over library functions.

Every error reaches the user as one line and a non-zero exit, never as a traceback: a
:class:`~simvo.errors.SimvoError` (bad input, a failed external step) as ``simvo: error: ...`` with
exit code 2; an ``OSError`` of a path the user named as the same line with exit code 2; anything
else (a bug) as one ``simvo: error: unexpected ...`` line with exit code 1. ``--debug`` (before or
after the command) or ``SIMVO_DEBUG=1`` prints the traceback as well. SIGTERM (what ``timeout`` and
batch schedulers send) and SIGINT stop a command like Ctrl-C: ``finally`` blocks run, so temporary
work is removed, and the exit code is 128 + the signal's number.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from simvo import __version__
from simvo.commands import COMMAND_MODULES
from simvo.errors import DEBUG_ENV, debug_requested, run_reporting


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="simvo",
        description="Synthetic drone flights, deep monocular VO models, evaluation and closed-loop tests.",
    )
    parser.add_argument("--version", action="version", version=f"simvo {__version__}")
    parser.add_argument("--debug", action="store_true", help=f"show the traceback of an error (or {DEBUG_ENV}=1)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        mod = importlib.import_module(f"simvo.commands.{name}")  # a missing module is a broken install: raise
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           formatter_class=HelpFormatter)
        mod.add_arguments(p)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help=f"show the traceback of an error (or {DEBUG_ENV}=1)")
        p.set_defaults(_run=mod.run)
    return parser


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults formatter, without a second default when the help text gives one already
    ("(default: ...)", "default ...") and without "(default: None)" / "(default: False)" (a default
    of 0 is shown: it is a value). ``tests/test_cli_conventions.py`` checks every command's help."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "%(default)" in text or "default" in text.lower():
            return text
        if action.default is None or action.default is False or action.default is argparse.SUPPRESS \
                or action.nargs == 0:
            return text
        return super()._get_help_string(action)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:  # no command: say what there is, and fail like argparse does
        parser.print_help(sys.stderr)
        print("simvo: error: a command is required (see the list above)", file=sys.stderr)
        return 2
    return run_reporting(lambda: args._run(args), debug=debug_requested(getattr(args, "debug", False)))


if __name__ == "__main__":
    sys.exit(main())
