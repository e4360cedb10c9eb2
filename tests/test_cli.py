"""The ``simvo`` entry point itself: commands listed, no command is an error."""

from __future__ import annotations

import importlib

from simvo.cli import build_parser, main
from simvo.commands import COMMAND_MODULES


def test_no_command_exits_2_with_the_command_list(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err
    assert "a command is required" in err
    for name in ("generate", "evaluate", "fly", "stream"):
        assert name in err


def test_every_listed_command_module_exists_and_parses_its_help():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == {importlib.import_module(f"simvo.commands.{n}").NAME for n in COMMAND_MODULES}
    for name, p in sub.choices.items():
        assert p.format_help().startswith("usage: ")
