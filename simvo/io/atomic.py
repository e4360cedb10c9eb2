"""Write-to-temporary-then-rename helpers, so a killed run never leaves a half-written output.

Every temporary simvo makes is recognised by a **marker**, never by its name alone: a temporary
folder holds :data:`TEMP_MARKER`, a JSON object ``{"format": "simvo-temp", "version": 1, "pid": ...,
"host": ..., "name": ...}`` naming the process that writes it; a temporary file is made inside such
a folder (``.NAME.tmp-<pid>-<random>/NAME``, renamed onto ``NAME`` when complete), or beside other
files inside a folder that is itself a marked temporary. :func:`remove_stale_temps` removes what a
killed run left (SIGKILL runs no clean-up): marked temporaries whose process is gone on this host.
A user's file or folder that only looks like a temporary (``.holiday.tmp-999999``) carries no
marker and is never touched.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import tempfile
from pathlib import Path
from typing import Iterator

TEMP_FORMAT = "simvo-temp"
TEMP_VERSION = 1
#: Marker file inside every temporary folder simvo makes.
TEMP_MARKER = ".simvo-temp.json"


def pid_alive(pid: int) -> bool:
    """True when a process with this id runs on this machine (or we may not signal it)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _host() -> str:
    return socket.gethostname()


def write_temp_marker(folder, name: str, *, pid: int | None = None) -> Path:
    """Mark ``folder`` as simvo's temporary for the output ``name`` written by process ``pid``
    (default: this one)."""
    path = Path(folder) / TEMP_MARKER
    doc = {"format": TEMP_FORMAT, "version": TEMP_VERSION, "pid": os.getpid() if pid is None else int(pid),
           "host": _host(), "name": str(name)}
    path.write_text(json.dumps(doc) + "\n", encoding="utf-8")
    return path


def read_temp_marker(folder) -> dict | None:
    """The marker of a simvo temporary folder, or None when ``folder`` is not one (no marker, a
    symlink, a marker that is not simvo's)."""
    folder = Path(folder)
    try:
        if folder.is_symlink() or not folder.is_dir():
            return None
        doc = json.loads((folder / TEMP_MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if (not isinstance(doc, dict) or doc.get("format") != TEMP_FORMAT or doc.get("version") != TEMP_VERSION
            or not isinstance(doc.get("pid"), int) or not isinstance(doc.get("name"), str)):
        return None
    return doc


def is_marked_temp(path) -> bool:
    """True when ``path`` is a temporary folder simvo made (it carries :data:`TEMP_MARKER`)."""
    return read_temp_marker(path) is not None


def make_temp_dir(parent, name: str) -> Path:
    """A fresh, marked temporary folder ``.NAME.tmp-<pid>-<random>`` in ``parent`` for the output ``name``.
    Call :func:`unmark_temp_dir` before renaming it into place (the marker is not part of the output)."""
    parent = Path(parent)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.tmp-{os.getpid()}-", dir=parent))
    try:
        write_temp_marker(tmp, name)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return tmp


def unmark_temp_dir(folder) -> None:
    """Remove the marker of a finished temporary folder just before it is renamed into place."""
    with contextlib.suppress(FileNotFoundError):
        (Path(folder) / TEMP_MARKER).unlink()


def remove_stale_temps(folder, name: str | None = None) -> list[Path]:
    """Remove the temporaries a killed writer left in ``folder``.

    Only folders carrying simvo's :data:`TEMP_MARKER` are touched, only when the process the marker
    names ran on this host and is no longer running, and with ``name`` only those of that output.
    A missing folder is fine. Returns what was removed.
    """
    folder = Path(folder)
    removed = []
    try:
        entries = list(folder.iterdir())
    except (FileNotFoundError, NotADirectoryError, PermissionError):
        return removed
    host = _host()
    for entry in entries:
        if not entry.name.startswith("."):
            continue
        doc = read_temp_marker(entry)
        if doc is None or (name is not None and doc["name"] != name):
            continue
        if doc.get("host", host) != host or pid_alive(doc["pid"]):
            continue
        shutil.rmtree(entry, ignore_errors=True)
        removed.append(entry)
    return removed


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """Yield a temporary path for ``path``; rename it onto ``path`` only if the block succeeds.

    The temporary is ``.NAME.tmp-<pid>-<random>/NAME`` (a marked temporary folder beside ``path``,
    so a killed run's leftover is recognised by :func:`remove_stale_temps`); inside a folder that is
    itself a marked temporary (an image folder being written) it is the plain ``.NAME.tmp-<pid>``
    beside ``path``, covered by that folder's marker. The temporary keeps ``path``'s name and suffix.
    (Stale temporaries are not looked for here - this runs once per image file; the commands call
    :func:`remove_stale_temps` for their outputs.)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if (path.parent / TEMP_MARKER).is_file():
        holder, tmp = None, path.with_name(f".{path.name}.tmp-{os.getpid()}")
    else:
        holder = make_temp_dir(path.parent, path.name)
        tmp = holder / path.name
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if holder is not None:
            shutil.rmtree(holder, ignore_errors=True)
        elif os.path.lexists(tmp):
            if tmp.is_dir() and not tmp.is_symlink():
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                tmp.unlink()


def marked_temp_file(path) -> Path:
    """A temporary file path for ``path`` inside a fresh marked temporary folder beside it (for writers
    that open the file themselves, e.g. HDF5); rename it onto ``path`` with ``os.replace`` and remove
    its folder with :func:`discard_temp_file`."""
    path = Path(path)
    return make_temp_dir(path.parent, path.name) / path.name


def discard_temp_file(tmp) -> None:
    """Remove a :func:`marked_temp_file` (if still there) and its marked folder."""
    holder = Path(tmp).parent
    if is_marked_temp(holder):
        shutil.rmtree(holder, ignore_errors=True)


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


@contextlib.contextmanager
def atomic_dir(path) -> Iterator[Path]:
    """Yield a fresh, marked temporary folder beside ``path`` and rename it onto ``path`` when the
    block succeeds (its marker removed first).

    An existing ``path`` is replaced only after the new folder is complete: it is moved into a marked
    temporary folder, the new one renamed into place, then the old one removed.
    """
    path = Path(os.path.abspath(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path.parent, path.name)
    tmp = make_temp_dir(path.parent, path.name)
    try:
        yield tmp
        unmark_temp_dir(tmp)
        if path.exists():
            old = make_temp_dir(path.parent, path.name)
            os.replace(path, old / path.name)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
