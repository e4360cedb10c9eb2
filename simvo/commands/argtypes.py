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


def _comma_list(text: str, kind: type, what: str, example: str) -> tuple:
    """The one reader of a comma-separated list (spaces around commas and empty items ignored): values of
    ``kind``, at least one, none twice (a value given twice is a typo: it would train, fly or count twice)."""
    parts = [v.strip() for v in text.split(",") if v.strip()]
    if not parts:
        raise argparse.ArgumentTypeError(f"expected comma-separated {what} (e.g. {example}), got {text!r}")
    try:
        vals = tuple(kind(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated {what} (e.g. {example}), got {text!r}") from None
    twice = sorted({str(v) for v in vals if vals.count(v) > 1})
    if twice:
        raise argparse.ArgumentTypeError(f"{', '.join(twice)} given twice in {text!r}")
    return vals


def lengths_m(text: str) -> tuple[float, ...]:
    """Comma-separated positive lengths in metres (KITTI drift segments)."""
    vals = _comma_list(text, float, "metres", "100,200,300")
    if any(not (v > 0 and math.isfinite(v)) for v in vals):
        raise argparse.ArgumentTypeError(f"segment lengths must be positive metres, got {text!r}")
    return vals


def widths_px(text: str) -> tuple[int, ...]:
    """Comma-separated image widths in pixels, each >= 1 (``64,128``)."""
    vals = _comma_list(text, int, "widths in pixels", "64,128")
    if any(v < 1 for v in vals):
        raise argparse.ArgumentTypeError(f"expected comma-separated widths in pixels, each >= 1, got {text!r}")
    return vals


def name_list(text: str) -> tuple[str, ...]:
    """Comma-separated names (models, missions): at least one, none twice."""
    return _comma_list(text, str, "names", "a,b")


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
    """Comma-separated seeds (``0,1,2``): one or more whole numbers >= 0, none twice. The one parser
    of every ``--seeds``."""
    vals = _comma_list(text, int, "whole numbers", "0,1,2")
    if any(s < 0 for s in vals):
        raise argparse.ArgumentTypeError(f"seeds must be whole numbers >= 0, got {text!r}")
    return vals


#: What every ``--device`` accepts; ``auto`` is CUDA when available, else the CPU
#: (:func:`simvo.models.devices.resolve_device`, the one place it is resolved).
DEVICE_CHOICES = ("auto", "cpu", "cuda", "cuda:N")
DEFAULT_DEVICE = "auto"


def device_name(text: str) -> str:
    """A torch device name: auto, cpu, cuda or cuda:N (N a GPU index)."""
    import re

    name = text.strip().lower()
    if name in ("auto", "cpu", "cuda") or re.fullmatch(r"cuda:\d+", name):
        return name
    raise argparse.ArgumentTypeError(f"expected one of auto, cpu, cuda, cuda:N, got {text!r}")


def device_option(parser, help: str = "torch device") -> None:
    """The ``--device`` of every command that runs a model: :func:`device_name`, default ``auto``."""
    parser.add_argument("--device", type=device_name, default=DEFAULT_DEVICE, metavar="{auto,cpu,cuda,cuda:N}",
                        help=f"{help}: auto (CUDA when available, else CPU), cpu, cuda or cuda:N")


class PathList(argparse.Action):
    """Several paths (or other values that may hold commas) of one option: space-separated after it
    (``--data a b``), and repeating the option adds more (``--data a --data b``); the first use
    replaces the default."""

    def __init__(self, option_strings, dest, nargs="+", **kwargs):
        super().__init__(option_strings, dest, nargs=nargs, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        current = getattr(namespace, self.dest, None)
        if current is self.default or not isinstance(current, list):
            current = []
        setattr(namespace, self.dest, [*current, *values])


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


from simvo.io.output_policy import OUTPUT_ATTR, output_option  # noqa: E402,F401  (re-exported for the commands)


#: Threads a command may ask for, per CPU this process may use (a little oversubscription can help I/O).
MAX_THREADS_PER_CPU = 4


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask), at least 1."""
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_threads(value: int | None, what: str) -> None:
    """A thread or process count is at most :data:`MAX_THREADS_PER_CPU` x the usable CPUs.

    Raises:
        ConfigError: above it (the message names the limit).
    """
    from simvo.errors import ConfigError

    if value is None:
        return
    limit = MAX_THREADS_PER_CPU * usable_cpus()
    if value > limit:
        raise ConfigError(f"{what} {value} is above the limit of {limit} ({MAX_THREADS_PER_CPU} x the "
                          f"{usable_cpus()} CPUs this process may use)")


#: Image sizes a command renders or reads at, pixels (both ends: a 1-pixel camera sees nothing, and
#: MuJoCo's offscreen framebuffer and memory end well below 100,000 pixels a side).
MIN_RESOLUTION_PX = 16
MAX_RESOLUTION_PX = 4096


def resolution_px(text: str) -> int:
    """A square image size in pixels, :data:`MIN_RESOLUTION_PX` .. :data:`MAX_RESOLUTION_PX`."""
    value = _number(text, int)
    if not MIN_RESOLUTION_PX <= value <= MAX_RESOLUTION_PX:
        raise argparse.ArgumentTypeError(f"{value} px is outside the limits {MIN_RESOLUTION_PX}..{MAX_RESOLUTION_PX} px")
    return value


#: Highest frame rate accepted, Hz (drift segments step round(rate) frames; cameras here run at 25 Hz).
MAX_RATE_HZ = 10_000.0


def rate_hz(text: str) -> float:
    """A frame rate in Hz: > 0 and at most :data:`MAX_RATE_HZ`."""
    value = positive_float(text)
    if value > MAX_RATE_HZ:
        raise argparse.ArgumentTypeError(f"{value:g} Hz is above the limit of {MAX_RATE_HZ:g} Hz")
    return value
