"""argparse ``type=`` converters shared by the subcommands: each turns bad text into one clear line.

Messages are part of the CLI's behaviour (tests match them); every converter raises
``argparse.ArgumentTypeError``, which argparse prints as ``simvo CMD: error: argument --X: ...``.
"""

from __future__ import annotations

import argparse
import math


def _number(text: str, kind: type):
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected {'a whole number' if kind is int else 'a number'}, got {text!r}") from None


def positive_int(text: str) -> int:
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {value}")
    return value


def nonnegative_int(text: str) -> int:
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {value}")
    return value


def positive_float(text: str) -> float:
    value = _number(text, float)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def nonnegative_float(text: str) -> float:
    value = _number(text, float)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def lengths_m(text: str) -> tuple[float, ...]:
    """Comma-separated positive lengths in metres (KITTI drift segments)."""
    try:
        vals = tuple(float(v) for v in text.replace(" ", "").split(",") if v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated metres, got {text!r}") from None
    if not vals or any(not (v > 0 and math.isfinite(v)) for v in vals):
        raise argparse.ArgumentTypeError(f"segment lengths must be positive metres, got {text!r}")
    return vals


def probability(text: str) -> float:
    """A number in [0, 1]."""
    value = _number(text, float)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability in [0, 1], got {text!r}")
    return value


def seed(text: str) -> int:
    """A random seed: a whole number >= 0 (numpy's generators take no negative seeds)."""
    return nonnegative_int(text)


def seed_list(text: str) -> tuple[int, ...]:
    """Comma-separated seeds (``0,1,2``): one or more whole numbers >= 0."""
    try:
        seeds = tuple(int(v) for v in text.replace(" ", "").split(",") if v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers, got {text!r}") from None
    if not seeds or any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"seeds must be whole numbers >= 0, got {text!r}")
    return seeds


class _DeprecatedAlias(argparse.Action):
    """An old spelling of an option: stores like the new one and says once, on stderr, to use that."""

    def __init__(self, option_strings, dest, replacement: str, **kwargs):
        self.replacement = replacement
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        import sys

        print(f"simvo {parser.prog.split()[-1]}: warning: {option_string} is deprecated and goes in the next "
              f"release; use {self.replacement}", file=sys.stderr)
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)


def deprecated_alias(parser, old: str, replacement: str, *, dest: str, flag: bool = False, **kwargs) -> None:
    """Accept ``old`` as a hidden, warned spelling of ``replacement`` (stored in ``dest``) for one release.

    ``flag=True`` for a ``store_true`` option; otherwise ``kwargs`` (``type=``, ``metavar=``) as the new one's.
    """
    if flag:
        kwargs.update(nargs=0, const=True)
    parser.add_argument(old, dest=dest, action=_DeprecatedAlias, replacement=replacement, help=argparse.SUPPRESS,
                        default=argparse.SUPPRESS, **kwargs)
