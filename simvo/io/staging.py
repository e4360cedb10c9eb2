"""Staging of image folders: written hidden, renamed into place under the climate lock with a journal.

Used by every writer of Mid-Air image folders (``simvo generate``, the env's closed-loop recordings).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Callable, Sequence


class ImageFolders:
    """Hidden temporary image folders of one trajectory, renamed into place by :meth:`commit`.

    The temporary folders are ``<view>/.trajectory_XXXX.tmp-<pid>``, each marked as simvo's
    (:data:`simvo.io.atomic.TEMP_MARKER`); entering removes the marked ones that a killed run (a
    process no longer running) left - a user's folder of a similar name carries no marker and stays. :meth:`commit` runs under the climate's
    HDF5 lock (:func:`simvo.io.midair.climate_lock`), so two runs into one folder never mix: it
    writes a journal (``.simvo-commit-trajectory_XXXX.json``) naming the folders it is about to
    rename, and :meth:`done` removes it once the HDF5 group is written. A final folder that
    exists is replaced only when it is empty or a journal shows a killed commit left it;
    any other folder there was not written by simvo and is never touched. ``replace_listed``:
    the trajectory's HDF5 group lists the final folders already (a re-render of a trajectory whose
    images are incomplete, ``simvo generate`` on resume), so they are simvo's and are replaced.
    """

    def __init__(self, climate_dir: Path, traj_name: str, views: Sequence[str], *, replace_listed: bool = False):
        self.replace_listed = replace_listed
        self.climate_dir = Path(climate_dir)
        self.traj_name = traj_name
        self.final = {v: Path(climate_dir) / v / traj_name for v in views}
        self.tmp = {v: d.with_name(f".{d.name}.tmp-{os.getpid()}") for v, d in self.final.items()}
        self.journal = Path(climate_dir) / f".simvo-commit-{traj_name}.json"

    def __enter__(self) -> dict[str, Path]:
        from simvo.errors import FormatError
        from simvo.io.atomic import is_marked_temp, remove_stale_temps, write_temp_marker

        try:
            for d in self.tmp.values():
                d.parent.mkdir(parents=True, exist_ok=True)
                remove_stale_temps(d.parent)  # what killed runs (processes no longer running) left
                if os.path.lexists(d):
                    if not is_marked_temp(d):
                        raise FormatError(f"{d} exists and simvo did not make it; refusing to replace it - "
                                          "move it away")
                    shutil.rmtree(d)
                d.mkdir(parents=True)
                write_temp_marker(d, d.name)
        except BaseException:
            self.__exit__()
            raise
        return self.tmp

    def _journal_folders(self) -> set[Path]:
        """The final folders a killed commit named, as paths under this climate folder (the journal
        stores them relative to it, so a rerun that spells ``--out`` differently still finds them)."""
        import json

        try:
            rels = json.loads(self.journal.read_text(encoding="utf-8"))["folders"]
            return {self.climate_dir / Path(p) for p in rels if not Path(p).is_absolute() and ".." not in Path(p).parts}
        except (OSError, ValueError, KeyError, TypeError):
            return set()

    def commit(self) -> None:
        """Rename the temporary folders into place (the caller holds the climate lock).

        Raises:
            FormatError: a final folder exists that simvo did not write (nothing is changed).
        """
        import json

        from simvo.errors import FormatError
        from simvo.io.atomic import atomic_write_text

        left = self._journal_folders() | (set(self.final.values()) if self.replace_listed else set())
        for d in self.final.values():
            if d.exists() and not (d in left or (d.is_dir() and not any(d.iterdir()))):
                raise FormatError(f"{d} exists but no HDF5 group lists it and simvo did not leave it; refusing to "
                                  "replace it - move it away or choose another --out")
        rel = [d.relative_to(self.climate_dir).as_posix() for d in self.final.values()]
        atomic_write_text(self.journal, json.dumps({"folders": rel}) + "\n")
        from simvo.io.atomic import unmark_temp_dir

        for v, d in self.final.items():
            if d.exists():
                shutil.rmtree(d)  # empty, or left by a commit killed before its HDF5 group was written
            unmark_temp_dir(self.tmp[v])
            os.replace(self.tmp[v], d)

    def commit_and_write(self, write: Callable[[], object]) -> None:
        """The whole commit, under the climate lock the caller holds: rename the folders into place,
        ``write()`` the HDF5 group that lists them, then drop the journal. When ``write`` fails the
        folders are removed again, unless the index lists the trajectory already (a failure after
        its rename, e.g. an interrupt): then they are the trajectory's."""
        from simvo.io.midair import has_trajectory

        self.commit()
        try:
            write()
        except BaseException:
            if not has_trajectory(self.climate_dir, self.traj_name):
                self.roll_back()
            raise
        self.done()

    def roll_back(self) -> None:
        """Remove the folders :meth:`commit` renamed into place (the HDF5 group could not be written)."""
        for d in self.final.values():
            shutil.rmtree(d, ignore_errors=True)
        self.done()

    def done(self) -> None:
        """The HDF5 group lists the folders now: the journal is no longer needed."""
        try:
            self.journal.unlink()
        except FileNotFoundError:
            pass

    def __exit__(self, *exc) -> None:
        from simvo.io.atomic import is_marked_temp

        for d in self.tmp.values():
            if is_marked_temp(d):  # still ours (a committed one was renamed away)
                shutil.rmtree(d, ignore_errors=True)
