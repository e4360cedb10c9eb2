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


def test_old_option_spellings_still_work_with_a_warning(capsys):
    """One name per idea (--jobs processes, --loader-workers DataLoader workers, --threads threads,
    --every frame stride, --quiet, --rate); the old spellings stay for one release, warned."""
    from simvo.cli import build_parser

    parser = build_parser()
    cases = [(["generate", "--workers", "3"], "jobs", 3), (["train", "--data", "d", "--workers", "0"], "loader_workers", 0),
             (["train", "--data", "d", "--no-progress"], "quiet", True), (["stats", "--stride", "2"], "every", 2),
             (["stats", "--workers", "2"], "threads", 2), (["stream", "x", "--checkpoint", "c.pt", "--fps", "10"], "rate", 10.0),
             (["study", "--data", "d", "--val", "v", "--workers", "1"], "loader_workers", 1)]
    for argv, dest, value in cases:
        args = parser.parse_args(argv)
        assert getattr(args, dest) == value, argv
        assert "is deprecated" in capsys.readouterr().err, argv
    new = parser.parse_args(["generate", "--jobs", "2"])
    assert new.jobs == 2 and capsys.readouterr().err == ""
