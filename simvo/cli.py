"""The ``simvo`` command line: a thin argparse layer over library functions.

Any :class:`~simvo.errors.SimvoError` is printed as one line (``simvo: error: ...``) with exit
code 2; other exceptions are bugs and keep their traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from simvo import __version__
from simvo.commands import COMMAND_MODULES
from simvo.errors import SimvoError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="simvo",
        description="Synthetic drone flights, deep monocular VO models, evaluation and closed-loop tests.",
    )
    parser.add_argument("--version", action="version", version=f"simvo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        mod = importlib.import_module(f"simvo.commands.{name}")  # a missing module is a broken install: raise
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:  # no command: say what there is, and fail like argparse does
        parser.print_help(sys.stderr)
        print("simvo: error: a command is required (see the list above)", file=sys.stderr)
        return 2
    try:
        return int(args._run(args) or 0)
    except SimvoError as exc:
        # a path that is not valid UTF-8 (surrogate escapes) is shown escaped rather than crash the print
        print(f"simvo: error: {exc}".encode("utf-8", "backslashreplace").decode("utf-8"), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("simvo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
