"""The project's exceptions: one base class, a few specific subclasses.

The CLI prints any :class:`SimvoError` as one line and exits non-zero; other exceptions keep
their traceback because they are bugs.
"""

from __future__ import annotations


class SimvoError(Exception):
    """Base of every error simvo raises on bad input or a failed external step."""


class FormatError(SimvoError):
    """A file does not follow the format it claims (missing dataset, wrong shape, bad row)."""


class TrajectoryError(SimvoError):
    """A trajectory is malformed (shapes disagree, NaN, non-increasing timestamps)."""


class ConfigError(SimvoError):
    """A spec or preset (YAML, command-line option) is invalid."""


class SimulationError(SimvoError):
    """The physics flight failed (collision, divergence, unreachable setpoint)."""


class StreamError(SimvoError):
    """A video stream could not be opened, stalled or ended unexpectedly."""


#: Environment variable that shows tracebacks (like ``--debug``).
DEBUG_ENV = "SIMVO_DEBUG"
#: Longest error line printed (a message quoting a huge input is cut, not printed whole).
MAX_MESSAGE_CHARS = 2000


class Interrupted(KeyboardInterrupt):
    """Raised in the main thread by SIGTERM / SIGINT (see :func:`run_reporting`), so clean-up runs."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def debug_requested(flag: bool = False) -> bool:
    """``--debug`` given, or :data:`DEBUG_ENV` set to anything but empty / 0."""
    import os

    return bool(flag) or os.environ.get(DEBUG_ENV, "").strip() not in ("", "0")


def say_error(text: str, prog: str = "simvo") -> None:
    """Print one ``PROG: error:`` line on stderr: newlines folded, at most :data:`MAX_MESSAGE_CHARS`
    characters, a path that is not valid UTF-8 (surrogate escapes) shown escaped."""
    import sys

    line = " ".join(str(text).split("\n"))
    if len(line) > MAX_MESSAGE_CHARS:
        line = line[: MAX_MESSAGE_CHARS - 30] + f" ... ({len(line):,} characters cut)"
    print(f"{prog}: error: {line}".encode("utf-8", "backslashreplace").decode("utf-8"), file=sys.stderr)


def run_reporting(fn, *, debug: bool = False, prog: str = "simvo") -> int:
    """Run ``fn()`` (a command) and turn every error into one line and an exit code - never a traceback
    unless ``debug`` (:func:`debug_requested`):

    - :class:`SimvoError` (bad input, a failed external step): exit 2;
    - ``OSError`` (a path the user named: unreadable, a folder where a file belongs, a full disk): exit 2;
    - ``MemoryError``: exit 2, with a hint;
    - SIGTERM / SIGINT: the command is stopped like Ctrl-C (clean-up in ``finally`` blocks runs), exit
      128 + the signal's number;
    - anything else is a bug: one ``unexpected ...`` line, exit 1.
    """
    import signal
    import sys
    import traceback

    def _on_signal(signum, frame):
        raise Interrupted(signum)

    old = {}
    try:
        for sig in (signal.SIGTERM, signal.SIGINT):
            old[sig] = signal.signal(sig, _on_signal)
    except ValueError:  # not the main thread (an embedding program): its handlers stay
        old = {}
    try:
        return int(fn() or 0)
    except SimvoError as exc:
        if debug:
            traceback.print_exc()
        say_error(str(exc), prog)
        return 2
    except KeyboardInterrupt as exc:
        signum = int(getattr(exc, "signum", signal.SIGINT))
        print(f"{prog}: interrupted ({signal.Signals(signum).name}); temporary work removed", file=sys.stderr)
        return 128 + signum
    except OSError as exc:
        if debug:
            traceback.print_exc()
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        say_error(f"{exc.strerror or exc.__class__.__name__}{where}", prog)
        return 2
    except MemoryError:
        say_error("out of memory; use smaller sizes (resolution, batch, window) or a machine with more memory", prog)
        return 2
    except Exception as exc:  # a bug: one line, the traceback only on request
        if debug:
            traceback.print_exc()
        detail = " ".join(str(exc).split())[:300]
        say_error(f"unexpected {type(exc).__name__}: {detail} (a bug in simvo; rerun with --debug or {DEBUG_ENV}=1 "
                  "for the traceback)", prog)
        return 1
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
