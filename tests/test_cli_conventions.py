"""One convention per CLI idea, checked on every command's parser (README "CLI conventions").

Each test walks the parsers ``simvo.cli.build_parser`` builds, so a new command or option is held
to the same conventions without being listed here: an option shared by several commands parses
the same way in each (or its entry in :data:`ALLOWED_DIFFERENCES` says why not), ``--device``,
``--seeds``, ``--rerun`` and every-N-th-frame options are spelt one way, lists are either
space-separated paths (repeatable) or comma-separated names/numbers through one parser each, old
spellings are hidden aliases that warn once and store where the new option does, and no help text
states its default twice.
"""

from __future__ import annotations

import argparse
import re
import shlex
from pathlib import Path

import pytest

from simvo.cli import build_parser
from simvo.commands import argtypes

ROOT = Path(__file__).resolve().parents[1]

#: (option, attribute) -> why the commands that have the option differ in that attribute. An entry
#: whose difference is gone fails the test (the list never holds more than is true).
ALLOWED_DIFFERENCES = {
    ("--out", "default"): "each command's own output (data, runs/train, fly_out, -, BENCHMARKS.md ...)",
    ("--out", "type"): "evaluate hands its library a Path; the others a str (both accept any path text)",
    ("--out", "required"): "evaluate has no default output folder",
    ("--data", "default"): "train reads ./data by default (as generate writes it); study, evaluate, dagger need one",
    ("--data", "type"): "evaluate hands its library a Path; the others a str",
    ("--data", "nargs"): "train and dagger pool several roots (space-separated); the others read one",
    ("--data", "action"): "train and dagger pool several roots (space-separated); the others read one",
    ("--data", "required"): "study, evaluate and dagger have no default data",
    ("--val", "required"): "train splits validation trajectories off --data when --val is unset",
    ("--checkpoint", "default"): "evaluate/stream: none given means baselines only / is required; fly, dagger: the "
                                 "shipped CI model; bench: its own flow models",
    ("--checkpoint", "type"): "evaluate and stream hand their library a Path; the others a str",
    ("--checkpoint", "nargs"): "evaluate and bench take several checkpoints (space-separated); the others one",
    ("--checkpoint", "action"): "evaluate and bench take several checkpoints (space-separated); the others one",
    ("--checkpoint", "required"): "stream has no model without one",
    ("--json", "nargs"): "metrics --json prints its figures as JSON on stdout; stats and motion-breakdown write a "
                         "JSON FILE beside their text report",
    ("--json", "action"): "as above: metrics' --json is a flag",
    ("--json", "default"): "as above: metrics' --json is a flag",
    ("--format", "choices"): "metrics --format is the pose format read, stream --format the pose format written",
    ("--format", "default"): "metrics --format is the pose format read, stream --format the pose format written",
    ("--format", "dest"): "stream's is pose_format (its --out is already the destination)",
    ("--align", "choices"): "evaluate's report always aligns before ATE/RPE; metrics can also print unaligned ones",
    ("--rate", "default"): "metrics reads the rate from the pose files (times.txt, TUM times); stream's image "
                           "folders carry none, so Mid-Air's 25 Hz",
    ("--threads", "default"): "stats: image decoding threads (4); stream: torch threads, one fewer than the CPUs",
    ("--resolution", "default"): "generate renders datasets (256 px); fly and dagger the onboard camera (128 px, "
                                 "the CI model's)",
    ("--epochs", "default"): "train: 100 for vo, 20 for flow (None picks); study: 100 per run; dagger: 3 of "
                             "fine-tuning per round",
    ("--lr", "default"): "train: 0.0005 for vo, 0.001 for flow (None picks); study the paper's 0.0005; dagger "
                         "fine-tunes at 1e-4",
    ("--batch-size", "default"): "train: 15 segments for vo, 16 pairs for flow (None picks); dagger 15",
    ("--optimizer", "default"): "dagger fine-tunes the shipped CI models, trained with Adam (its help says why)",
    ("--loader-workers", "default"): "train 2; study and dagger 0, since they share the cores (their help says so)",
    ("--lengths", "default"): "study's test flights are tens of metres (its help says so); evaluate and metrics "
                              "default to the KITTI devkit's 100..800",
    ("--jitter", "default"): "fly: 0 for one mission, 0.5 with --suite (None picks); dagger flies the suite",
    ("--max-stride", "default"): "train: off unless --motion-augment (None picks); dagger fine-tunes with it on",
    ("--reverse-prob", "default"): "train: 0 unless --motion-augment (None picks); dagger fine-tunes with it on",
    ("--static-prob", "default"): "train: 0 unless --motion-augment (None picks); dagger fine-tunes with it on",
}

#: Where a default differs between commands, the help of the odd one says why (command, option) -> words.
HELP_SAYS_WHY = {
    ("study", "--lengths"): "devkit",
    ("dagger", "--optimizer"): "unlike train",
    ("study", "--loader-workers"): "unlike train",
    ("dagger", "--loader-workers"): "unlike train",
}

ATTRIBUTES = ("type", "choices", "default", "nargs", "action", "dest", "required")


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _deprecated(action) -> bool:
    return isinstance(action, argtypes._DeprecatedAlias)


def _visible_options(parser):
    """(option string, action) of every documented option of ``parser`` (no -h, no hidden alias)."""
    for action in parser._actions:
        if action.option_strings and action.help != argparse.SUPPRESS and not isinstance(action, argparse._HelpAction):
            for opt in action.option_strings:
                yield opt, action


def _parsed_default(action):
    """The value an option has when not given (string defaults go through ``type=``, as argparse does)."""
    d = action.default
    if isinstance(d, str) and d != argparse.SUPPRESS and action.type is not None:
        return action.type(d)
    return d


def _attribute(action, name):
    if name == "type":
        return getattr(action.type, "__name__", action.type)
    if name == "default":
        return _parsed_default(action)
    if name == "action":
        return type(action).__name__
    if name == "choices":
        return tuple(action.choices) if action.choices is not None else None
    return getattr(action, name)


def _shared_options() -> dict[str, dict[str, argparse.Action]]:
    shared: dict[str, dict[str, argparse.Action]] = {}
    for cmd, parser in _commands().items():
        for opt, action in _visible_options(parser):
            shared.setdefault(opt, {})[cmd] = action
    return {opt: by_cmd for opt, by_cmd in shared.items() if len(by_cmd) > 1}


def test_an_option_shared_by_commands_parses_the_same_in_each_or_says_why_not():
    differences = set()
    problems = []
    for opt, by_cmd in sorted(_shared_options().items()):
        if opt == "--debug":
            continue
        for attr in ATTRIBUTES:
            values = {cmd: _attribute(action, attr) for cmd, action in by_cmd.items()}
            if len({repr(v) for v in values.values()}) > 1:
                differences.add((opt, attr))
                if (opt, attr) not in ALLOWED_DIFFERENCES:
                    problems.append(f"{opt} {attr} differs: {values}")
    assert not problems, "\n".join(problems)
    stale = set(ALLOWED_DIFFERENCES) - differences
    assert not stale, f"allowed differences that no longer exist (remove them): {sorted(stale)}"
    assert all(ALLOWED_DIFFERENCES.values()), "every allowed difference says why"


def test_where_a_default_differs_the_help_says_why():
    commands = _commands()
    for (cmd, opt), words in HELP_SAYS_WHY.items():
        action = next(a for o, a in _visible_options(commands[cmd]) if o == opt)
        assert words in action.help, (cmd, opt, action.help)


def test_every_device_option_takes_the_same_names_and_defaults_to_auto(capsys):
    commands = _commands()
    with_device = {cmd for cmd, p in commands.items() for opt, _ in _visible_options(p) if opt == "--device"}
    assert with_device >= {"train", "evaluate", "stream"}  # every command that runs a model it is given
    for cmd in with_device:
        action = next(a for o, a in _visible_options(commands[cmd]) if o == "--device")
        assert action.type is argtypes.device_name and action.default == "auto" and action.choices is None, cmd
        assert action.metavar == "{auto,cpu,cuda,cuda:N}", cmd
    assert [argtypes.device_name(t) for t in ("auto", "CPU", "cuda", "cuda:1")] == ["auto", "cpu", "cuda", "cuda:1"]
    for bad in ("gpu", "cuda:", "cuda:x", ""):
        with pytest.raises(argparse.ArgumentTypeError, match="auto, cpu, cuda, cuda:N"):
            argtypes.device_name(bad)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--device", "gpu"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == "simvo train: error: argument --device: expected one of auto, cpu, cuda, cuda:N, got 'gpu'"


def test_auto_device_is_resolved_in_one_place_for_every_command(monkeypatch):
    torch = pytest.importorskip("torch")
    from simvo.errors import ConfigError
    from simvo.models.devices import resolve_device
    from simvo.training.distributed import init_distributed

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto").type == "cpu" and init_distributed("auto").device.type == "cpu"
    assert init_distributed(None).device.type == "cpu" and init_distributed("cpu").device.type == "cpu"
    for fn in (resolve_device, init_distributed):
        with pytest.raises(ConfigError, match="CUDA is not available"):
            fn("cuda")


def test_train_refuses_a_gpu_index_in_one_line(capsys):
    from simvo.cli import main

    assert main(["train", "--device", "cuda:1", "--data", "nowhere"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "LOCAL_RANK" in err[0] and "CUDA_VISIBLE_DEVICES" in err[0]


def test_every_seeds_option_goes_through_the_one_seed_parser(capsys):
    commands = _commands()
    seeds = {cmd: a for cmd, p in commands.items() for o, a in _visible_options(p) if o == "--seeds"}
    assert set(seeds) >= {"study", "fly", "dagger"}
    for cmd, action in seeds.items():
        assert action.type is argtypes.seed_list and _parsed_default(action) == (0, 1, 2), cmd
    parser = build_parser()
    assert parser.parse_args(["fly", "--seeds", "3, 1,2"]).seeds == (3, 1, 2)
    for text, says in (("-1", "seeds must be whole numbers >= 0"), ("0,0", "0 given twice"),
                       ("a", "expected comma-separated whole numbers"), ("", "expected comma-separated"),
                       ("1.5", "expected comma-separated whole numbers")):
        with pytest.raises(SystemExit):
            parser.parse_args(["study", "--data", "d", "--val", "v", "--seeds", text])
        err = capsys.readouterr().err.strip().splitlines()
        assert err[-1].startswith("simvo study: error: argument --seeds: ") and says in err[-1], (text, err)


#: Comma-separated list types: names and numbers (one parser each, in argtypes).
COMMA_LIST_TYPES = {"seed_list", "lengths_m", "widths_px", "name_list", "_baselines"}


def test_lists_are_space_separated_paths_or_comma_separated_names_and_numbers():
    for cmd, parser in _commands().items():
        for opt, action in _visible_options(parser):
            assert not isinstance(action, argparse._AppendAction), f"{cmd} {opt}: use argtypes.PathList, not append"
            if action.nargs in ("+", "*"):
                assert isinstance(action, argtypes.PathList), f"{cmd} {opt}: several values go through PathList"
            if "comma-separated" in (action.help or "") or (action.metavar or "").endswith(",..."):
                name = getattr(action.type, "__name__", None)
                assert name in COMMA_LIST_TYPES, f"{cmd} {opt}: a comma-separated list parsed by {name}"
    parser = build_parser()
    # several paths: after one option, or the option repeated; the default is replaced, never extended
    assert parser.parse_args(["train"]).data == ["data"]
    assert parser.parse_args(["train", "--data", "a", "b", "--data", "c"]).data == ["a", "b", "c"]
    assert parser.parse_args(["train"]).data == ["data"]  # the default list was not changed by the parse above
    ev = parser.parse_args(["evaluate", "--data", "d", "--out", "o", "--checkpoint", "a", "b", "--checkpoint", "c"])
    assert [str(p) for p in ev.checkpoint] == ["a", "b", "c"]
    assert parser.parse_args(["generate", "--flight", "x.yaml", "--flight", "y"]).flights == ["x.yaml", "y"]
    assert parser.parse_args(["study", "--data", "d", "--val", "v", "--models", "deepvo"]).models == ("deepvo",)


@pytest.mark.parametrize("argv, says", [
    (["study", "--data", "d", "--val", "v", "--models", "deepvo,deepvo"], "deepvo given twice"),
    (["fly", "--suite", "--missions", ","], "expected comma-separated names"),
    (["evaluate", "--data", "d", "--out", "o", "--lengths", "10,10"], "10.0 given twice"),
    (["stats", "--input-size", "64,x"], "widths in pixels"),
])
def test_a_bad_list_is_one_error_line(capsys, argv, says):
    with pytest.raises(SystemExit):
        build_parser().parse_args(argv)
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"simvo {argv[0]}: error: argument ") and says in err, err


def test_every_nth_frame_is_spelt_every():
    old = {"--step", "--stride", "--flow-stride"}
    for cmd, parser in _commands().items():
        for opt, action in _visible_options(parser):
            assert opt not in old, f"{cmd} {opt}: an every-N-th-frame option is --every or --<what>-every"
            if re.search(r"every (N|n)-th", action.help or ""):
                assert opt == "--every" or opt.endswith("-every"), f"{cmd} {opt}: {action.help}"
                assert action.type is argtypes.positive_int and action.metavar == "N", (cmd, opt)


def test_every_rerun_option_names_one_recording_file():
    from simvo.io.output_policy import OUTPUT_ATTR

    found = []
    for cmd, parser in _commands().items():
        for opt, action in _visible_options(parser):
            if opt == "--rerun":
                found.append(cmd)
                assert action.nargs is None and action.metavar == "FILE.rrd" and action.default is None, cmd
                assert getattr(action, OUTPUT_ATTR)["folder"] is False, cmd
    assert set(found) >= {"stream", "fly"}


#: Values to give an option of this type in the alias test.
SAMPLE = {"positive_int": "2", "nonnegative_int": "1", "rate_hz": "10", "name_list": "sunny,foggy", None: "x"}


def _minimal_argv(cmd: str, parser) -> list[str]:
    """``cmd`` with a value for every positional and required option, so that one option can be added."""
    argv = [cmd]
    for action in parser._actions:
        if not action.option_strings:
            argv += [action.choices[0] if action.choices else "x"] if action.nargs != "+" else ["x"]
        elif action.required:
            argv += [action.option_strings[0], "x"]
    return argv


def test_old_spellings_are_hidden_aliases_that_warn_once_and_store_where_the_new_option_does(capsys):
    parser = build_parser()
    aliases = []
    for cmd, sub in _commands().items():
        for action in sub._actions:
            if not _deprecated(action):
                continue
            aliases.append((cmd, action.option_strings[0]))
            assert action.help == argparse.SUPPRESS
            new = next(a for o, a in _visible_options(sub) if o == action.replacement)
            assert new.dest == action.dest, (cmd, action.option_strings, new.dest)
            base = _minimal_argv(cmd, sub)
            value = [] if action.nargs == 0 else [SAMPLE[getattr(action.type, "__name__", None)]]
            old_args = parser.parse_args(base + [action.option_strings[0], *value])
            err = capsys.readouterr().err.strip().splitlines()
            assert err == [f"simvo {cmd}: warning: {action.option_strings[0]} is deprecated and goes in the next "
                           f"release; use {action.replacement}"], err
            new_args = parser.parse_args(base + [action.replacement, *value])
            assert capsys.readouterr().err == ""
            assert getattr(old_args, action.dest) == getattr(new_args, action.dest), (cmd, action.option_strings)
    # the spellings this release replaced, each still accepted
    assert {("evaluate", "--step"), ("metrics", "--step"), ("evaluate", "--rerun"), ("generate", "--workers"),
            ("stats", "--workers"), ("train", "--workers"), ("study", "--workers")} <= set(aliases)


def test_every_command_parses_with_its_minimal_arguments():
    parser = build_parser()
    for cmd, sub in _commands().items():
        parser.parse_args(_minimal_argv(cmd, sub))


def _help_lines(parser):
    formatter = parser._get_formatter()
    for opt, action in _visible_options(parser):
        if opt == action.option_strings[0]:
            yield opt, formatter._expand_help(action) if action.help else ""


def test_no_help_text_states_its_default_twice_or_a_meaningless_one():
    for cmd, parser in _commands().items():
        for opt, text in _help_lines(parser):
            assert text.lower().count("default") <= 1, f"simvo {cmd} {opt}: {text}"
            for junk in ("(default: None)", "(default: False)", "(default: ==SUPPRESS==)", "(default: (",
                         "(default: ["):
                assert junk not in text, f"simvo {cmd} {opt}: {text}"
        page = parser.format_help()
        assert "(default: None)" not in page and "SUPPRESS" not in page, cmd
    # and a default that is a value, even 0, is shown
    evaluate = _commands()["evaluate"]
    assert "(default: 0)" in dict(_help_lines(evaluate))["--seed"]


def test_regression_and_motion_breakdown_are_subcommands():
    commands = _commands()
    assert {"regression", "motion-breakdown"} <= set(commands)
    assert "--update" in commands["regression"].format_help()


def _readme_commands(path: Path):
    """Every ``simvo CMD ...`` line in the bash blocks of a README (continuation lines joined)."""
    text, lines, in_bash = path.read_text(encoding="utf-8"), [], False
    for line in text.replace("\\\n", " ").splitlines():
        stripped = line.strip()
        if stripped.startswith("```"):
            in_bash = stripped in ("```bash", "```sh")
            continue
        if in_bash:
            cmd = stripped.split("  #")[0].split(" # ")[0]
            m = re.search(r"(?:^|\s|/)simvo (\w[\w-]*)(.*)", cmd)
            if m and not cmd.startswith("#"):
                lines.append((m.group(1), m.group(2)))
    return lines


@pytest.mark.parametrize("readme", ["README.md", "model/ci/README.md"])
def test_the_readmes_use_only_current_spellings(readme):
    commands = _commands()
    seen = 0
    for cmd, rest in _readme_commands(ROOT / readme):
        assert cmd in commands, f"{readme}: simvo {cmd} is no command"
        options = {o for o, _ in _visible_options(commands[cmd])}
        for token in shlex.split(rest, comments=True):
            if token.startswith("--"):
                assert token.split("=")[0] in options, f"{readme}: simvo {cmd} {token} is not a current option"
        seen += 1
    assert seen > 5
    text = (ROOT / readme).read_text(encoding="utf-8")
    assert "python -m simvo.jobs.regression" not in text and "python -m simvo.jobs.motion_breakdown" not in text
