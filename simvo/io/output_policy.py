"""The one output policy of every command: what simvo may write, and what it may replace
(and its counterpart for inputs: :func:`require_inside`, every file a dataset names is read from
inside the dataset).

Rules (the same for ``evaluate``, ``view``, ``stream`` and ``generate``):

1. An output is never an input, never inside an input and never a folder that holds an input
   (replacing it would delete what the run reads). ``--overwrite`` does not change this.
2. An existing file or folder is replaced only when simvo wrote it: it carries simvo's marker
   (format :data:`MARKER_FORMAT`, version :data:`MARKER_VERSION`, the kind of output) and nothing
   was added or changed since (a folder's marker lists every file it holds; a file's marker holds
   its size and SHA-256). The command says that it replaces an earlier output. An empty folder
   may always be used. Anything else is refused with one line, unless the user passes
   ``--overwrite``.
3. An output folder is never the working folder or one above it, nor ``/``.

Markers: a folder output holds :data:`FOLDER_MARKER`; a file output ``NAME`` has the hidden
sidecar ``.NAME.simvo-output.json`` beside it (:func:`file_marker_path`). Both are JSON objects
``{"format": "simvo-output", "version": 1, "kind": ..., "simvo_version": ..., ...}``.

:func:`os_errors` turns an ``OSError`` of writing an output (read-only or full disk, ``/proc``,
a file where a folder is needed) into one :class:`~simvo.errors.ConfigError` line naming it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

from simvo.errors import ConfigError

MARKER_FORMAT = "simvo-output"
MARKER_VERSION = 1
#: Marker file inside a folder output.
FOLDER_MARKER = ".simvo-output.json"


def resolved(path) -> Path:
    """Absolute path with symlinks resolved (also for paths that do not exist yet).

    Raises:
        ConfigError: the path is empty, holds a NUL byte or cannot be encoded for the file system.
    """
    text = os.fspath(path)
    if not str(text).strip():
        raise ConfigError("empty path")
    if "\0" in str(text):
        raise ConfigError(f"path {text!r} holds a NUL byte")
    try:
        os.fsencode(text)
    except UnicodeError:
        raise ConfigError(f"path {text!r} cannot be encoded for this file system") from None
    return Path(os.path.realpath(os.path.abspath(os.path.expanduser(text))))


def is_within(path: Path, folder: Path) -> bool:
    """True when resolved ``path`` is ``folder`` or inside it."""
    return path == folder or folder in path.parents


def require_inside(path, root, where: str) -> Path:
    """``path`` (unchanged) when its real location, symlinks followed, is inside ``root``'s: every
    file a dataset names is read only from inside the dataset.

    Raises:
        FormatError: it leads outside (a symlink to a file elsewhere, a linked folder).
    """
    from simvo.errors import FormatError

    real_root, real = Path(os.path.realpath(root)), Path(os.path.realpath(path))
    if not is_within(real, real_root):
        raise FormatError(f"{where}: {path} leads outside the dataset folder {root} (to {real}); refusing to read it")
    return Path(path)


def file_marker_path(path) -> Path:
    """The hidden sidecar marker of a file output: ``.NAME.simvo-output.json`` beside it."""
    path = Path(path)
    return path.with_name(f".{path.name}.simvo-output.json")


def _marker(kind: str, **extra) -> str:
    from simvo import __version__

    doc = {"format": MARKER_FORMAT, "version": MARKER_VERSION, "kind": kind, "simvo_version": __version__, **extra}
    return json.dumps(doc, indent=1) + "\n"


def _read_marker(path: Path, kind: str) -> dict | None:
    """The marker at ``path`` when it is simvo's, of ``kind`` and a version we know; else None."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if (not isinstance(doc, dict) or doc.get("format") != MARKER_FORMAT or doc.get("version") != MARKER_VERSION
            or doc.get("kind") != kind):
        return None
    return doc


def _files_under(folder: Path) -> set[str]:
    """Every file under ``folder`` (relative, POSIX), without simvo's marked temporaries (a running or
    killed writer's, :mod:`simvo.io.atomic`): those are simvo's own and removed by the next run."""
    from simvo.io.atomic import TEMP_MARKER, is_marked_temp

    out = set()
    for dirpath, dirnames, filenames in os.walk(folder):
        rel = Path(dirpath).relative_to(folder)
        for name in filenames:
            if name != TEMP_MARKER:
                out.add((rel / name).as_posix())
        for name in list(dirnames):  # symlinked folders are not walked: list them as entries
            if (Path(dirpath) / name).is_symlink():
                out.add((rel / name).as_posix())
            elif is_marked_temp(Path(dirpath) / name):
                dirnames.remove(name)
    return out


def _owned(rel: str, files: set[str], trees: Iterable[str]) -> bool:
    """``rel`` is a listed file or lies under one of the marker's owned sub-folders."""
    return rel in files or any(t in (".", "") or rel == t or rel.startswith(t.rstrip("/") + "/") for t in trees)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_folder_marker(folder, kind: str) -> Path:
    """Write the marker of a finished folder output (call on the temporary folder before the rename):
    it lists every file the folder holds, so later additions are noticed."""
    folder = Path(folder)
    files = sorted(_files_under(folder) - {FOLDER_MARKER})
    path = folder / FOLDER_MARKER
    path.write_text(_marker(kind, files=files), encoding="utf-8")
    return path


def claim_folder(folder, kind: str, *, files: Iterable[str] = (), trees: Iterable[str] = ()) -> Path:
    """Mark a folder output that a command fills over time (a training run, a fly report, a DAgger run)
    *before* writing into it: the marker lists the files it will write (``files``, relative) and the
    sub-folders that are wholly its own (``trees``: checkpoints of rounds, a frame cache), merged with
    what an earlier marker of the same kind listed. Call it after :func:`check_output` allowed the
    folder. Returns the marker's path."""
    from simvo.io.atomic import atomic_write_text

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    old = _read_marker(folder / FOLDER_MARKER, kind) or {}
    listed = set(map(str, old.get("files") or ())) | {str(f) for f in files}
    owned = set(map(str, old.get("trees") or ())) | {str(t) for t in trees}
    return atomic_write_text(folder / FOLDER_MARKER, _marker(kind, files=sorted(listed), trees=sorted(owned)))


def write_file_marker(path, kind: str, *, complete: bool = True) -> Path:
    """Write the sidecar marker of a file output. ``complete=False`` marks a file being written
    line by line (a killed writer leaves it so; it still counts as simvo's)."""
    from simvo.io.atomic import atomic_write_text

    path = Path(path)
    extra = {"complete": False} if not complete else {
        "complete": True, "size_bytes": path.stat().st_size, "sha256": _sha256(path)}
    return atomic_write_text(file_marker_path(path), _marker(kind, **extra))


def _simvo_wrote_folder(folder: Path, kind: str) -> tuple[bool, str]:
    doc = _read_marker(folder / FOLDER_MARKER, kind)
    if doc is None:
        return False, f"it does not carry simvo's {kind} marker ({FOLDER_MARKER})"
    listed = doc.get("files")
    if not isinstance(listed, list):
        return False, f"its marker {FOLDER_MARKER} is damaged"
    trees = doc.get("trees") or []
    if not isinstance(trees, list):
        return False, f"its marker {FOLDER_MARKER} is damaged"
    listed_set = set(map(str, listed))
    extra = sorted(f for f in _files_under(folder) - {FOLDER_MARKER} if not _owned(f, listed_set, map(str, trees)))
    if extra:
        more = f" and {len(extra) - 1} more" if len(extra) > 1 else ""
        return False, f"it holds {extra[0]!r}{more}, which simvo did not write"
    return True, ""


def _simvo_wrote_file(path: Path, kind: str) -> tuple[bool, str]:
    doc = _read_marker(file_marker_path(path), kind)
    if doc is None:
        return False, f"simvo did not write it (no {kind} marker {file_marker_path(path).name} beside it)"
    if doc.get("complete") is False:
        return True, ""
    try:
        same = doc.get("size_bytes") == path.stat().st_size and doc.get("sha256") == _sha256(path)
    except OSError:
        same = False
    if not same:
        return False, "it changed since simvo wrote it"
    return True, ""


@dataclass(frozen=True)
class OutputCheck:
    """Result of :func:`check_output`.

    Attributes:
        path: the output, resolved.
        replaces: an existing output will be replaced.
        note: what the command should tell the user (replacing an earlier output), or None.
    """

    path: Path
    replaces: bool
    note: str | None


def check_output(path, *, kind: str, folder: bool, inputs: Iterable = (), overwrite: bool = False,
                 what: str = "--out") -> OutputCheck:
    """Apply the module's rules to one output before anything is written.

    Args:
        path: the output path as given.
        kind: what simvo writes there (``evaluation``, ``view-recording``, ``stream-poses``, ...);
            only an earlier output of the same kind is replaced without ``overwrite``.
        folder: the output is a folder (else a file).
        inputs: every file or folder the command reads (datasets, checkpoints, sources).
        overwrite: replace an existing file or folder simvo did not write (never an input).
        what: the option's name, for messages.

    Returns:
        An :class:`OutputCheck`.

    Raises:
        ConfigError: one of the rules forbids writing there (the message names the path and why).
    """
    given = os.fspath(path)
    out = resolved(path)
    label = f"{what} {given}"
    if out == Path(out.anchor):
        raise ConfigError(f"{label}: refusing to write to the file-system root")
    _check_inputs(out, label, inputs)
    cwd = resolved(os.getcwd())
    if folder and is_within(cwd, out) and out.exists():
        raise ConfigError(f"{label} is the working folder or above it; choose a new folder for the output")
    _check_parent(out, label)
    if not os.path.lexists(out):
        return OutputCheck(out, False, None)
    if folder and not out.is_dir():
        raise ConfigError(f"{label} exists and is not a folder")
    if not folder and out.is_dir():
        raise ConfigError(f"{label} is a folder; give a file name")
    if folder and not any(out.iterdir()):
        return OutputCheck(out, False, None)
    ok, why = (_simvo_wrote_folder if folder else _simvo_wrote_file)(out, kind)
    if ok:
        return OutputCheck(out, True, f"replacing the earlier simvo {kind} at {given}")
    if overwrite:
        return OutputCheck(out, True, f"replacing {given} (--overwrite; {why})")
    raise ConfigError(f"{label} exists and {why}; refusing to replace it - choose a new {what} or pass --overwrite")


def _check_inputs(out: Path, label: str, inputs: Iterable) -> None:
    """Rule 1: the output is no input, not inside one and does not hold one."""
    for item in inputs:
        if item is None:
            continue
        src = resolved(item)
        if is_within(out, src):
            raise ConfigError(f"{label} is {'the input' if out == src else 'inside the input'} {item}; "
                              "choose an output outside what simvo reads")
        if is_within(src, out):
            raise ConfigError(f"{label} holds the input {item}; writing it would replace what simvo reads - "
                              "choose another output")


def _check_parent(out: Path, label: str) -> None:
    """The nearest existing ancestor of ``out`` must be a folder."""
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(f"{label}: {parent} is a file, not a folder")
            return


@contextlib.contextmanager
def os_errors(label: str) -> Iterator[None]:
    """Turn an ``OSError`` while writing an output into one :class:`ConfigError` line naming ``label``
    (a read-only or full disk, ``/proc``, a file where a folder belongs)."""
    try:
        yield
    except OSError as exc:
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        raise ConfigError(f"cannot write {label}: {exc.strerror or exc.__class__.__name__}{where}") from None


def remove_file_marker(path) -> None:
    """Remove a file output's sidecar marker, if any (the file is replaced by one simvo does not mark)."""
    with contextlib.suppress(FileNotFoundError):
        file_marker_path(path).unlink()


_SAFE_NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-")


def safe_name(text, what: str) -> str:
    """Check a name that becomes one path component (a recipe split, a scene): letters, digits,
    ``. _ -``, 1-100 characters, not starting with ``.`` or ``-``; returns it as a string.

    Raises:
        ConfigError: anything else (``../x``, ``a/b``, an empty or hidden name, a number that is not text).
    """
    if not isinstance(text, str):
        raise ConfigError(f"{what} must be a name (text), got {text!r}")
    if not (1 <= len(text) <= 100) or not set(text) <= _SAFE_NAME_CHARS or text[0] in ".-":
        raise ConfigError(f"{what} {text!r} is not a safe folder name: use 1-100 letters, digits, '.', '_' or '-', "
                          "not starting with '.' or '-'")
    return text


def probe_writable(folder, label: str) -> None:
    """Create ``folder`` (and its parents) and a throw-away file in it, so an output that cannot be
    written (``/proc``, a read-only disk, a file on the way) fails before the work, in one line."""
    import tempfile

    folder = Path(folder)
    _check_parent(folder / "x", label)
    with os_errors(label):
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder, prefix=".simvo-probe-"):
            pass


def check_dataset_root(path, what: str = "--out", inputs: Iterable = ()) -> Path:
    """A dataset root that ``simvo generate`` (or ``fly --record``) adds to: never an input, inside one or
    holding one (a flight spec, a checkpoint), never ``/`` or the working folder's ancestors; create it and
    make sure files can be written in it (a file there, ``/proc``, a read-only disk fail here, in one line).
    Returns it resolved. (Adding to a dataset replaces nothing: the Mid-Air writer refuses a trajectory,
    folder or index that is there already and that simvo did not write.)"""
    import tempfile

    root = resolved(path)
    label = f"{what} {os.fspath(path)}"
    if root == Path(root.anchor):
        raise ConfigError(f"{label}: refusing to write to the file-system root")
    if is_within(resolved(os.getcwd()), root) and root != resolved(os.getcwd()):
        raise ConfigError(f"{label} is above the working folder; choose a folder for the dataset")
    _check_inputs(root, label, inputs)
    if root.exists() and not root.is_dir():
        raise ConfigError(f"{label} exists and is not a folder")
    _check_parent(root, label)
    with os_errors(label):
        root.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=root, prefix=".simvo-probe-"):
            pass
    return root


#: Attribute set on every argparse action that names something a command writes (see :func:`output_option`).
OUTPUT_ATTR = "simvo_output"


def output_option(parser, *flags, kind: str, folder: bool, policy: str = "marker", **kwargs):
    """Add an option that names an output, tagged for this policy: the command checks it with
    :func:`check_output` (or the ``policy`` named) before any work starts. ``kind`` is the kind of output
    simvo writes there; ``folder`` whether it is a folder; ``policy``: ``marker`` (replaced only when
    simvo's marker says it wrote it, else ``--overwrite``), ``dataset`` (a dataset root added to, by
    :func:`check_dataset_root`: never an input; the Mid-Air writer replaces nothing), ``sections`` (a
    Markdown file whose sections simvo updates: only a file simvo began). ``tests/test_reliability.py``
    enumerates every parser, fails for an output option that is not tagged, and tries each tagged one on
    a user's file. Returns the argparse action."""
    action = parser.add_argument(*flags, **kwargs)
    setattr(action, OUTPUT_ATTR, {"kind": kind, "folder": folder, "policy": policy})
    return action
