"""Joining datasets that ``simvo generate --shard i/N`` wrote on N hosts into one (``simvo merge``).

Each shard is a dataset root (its own ``--out``) holding ``simvo_shard.json`` (the shard ``[i, N]``,
the SHA-256 of the whole plan and the shard's trajectories: :func:`simvo.jobs.generate.write_shard_manifest`)
and Mid-Air climate folders (``<Scene>/<climate>/``, under ``<split>/`` for recipes).

Checks, all before anything is written: the shards are of one plan (same digest and N, each index
once, none missing; roots without a manifest may only be merged with each other), every shard holds
the trajectories its manifest lists with all their image files (:func:`~simvo.io.midair.writer.image_files_problem`),
a climate folder found in several shards has the same settings record in each (scene, resolution,
views, quality, simvo version, ...), and no trajectory is in two shards.

Writing: the merge is built in ``.<OUT>.merging/`` beside ``OUT`` through the one commit path
(:func:`~simvo.io.midair.writer.commit_trajectory`: image folders staged then renamed, the HDF5 group
copied as it is), one trajectory at a time, so a killed merge is resumed by running it again with the
same shards (its journal ``.simvo-merge.json`` names them; other shards are refused). When every
trajectory is in, each ``sensor_records.hdf5`` is made self-contained, the folder gets simvo's output
marker and is renamed to ``OUT``: ``OUT`` appears complete or not at all. Image files are copied
(``link=True``: hard-linked, no extra space, where the file system allows).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Callable, Sequence

from simvo.errors import ConfigError, FormatError

SHARD_MANIFEST = "simvo_shard.json"
MERGE_JOURNAL = ".simvo-merge.json"
OUTPUT_KIND = "merged-dataset"


def _read_manifest(root: Path) -> dict | None:
    path = root / SHARD_MANIFEST
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise FormatError(f"{path}: not a simvo shard manifest (not JSON)") from None
    ok = (isinstance(doc, dict) and doc.get("format") == "simvo-shard" and isinstance(doc.get("shard"), list)
          and len(doc["shard"]) == 2 and all(isinstance(x, int) for x in doc["shard"])
          and isinstance(doc.get("plan_sha256"), str) and isinstance(doc.get("trajectories"), list))
    if not ok:
        raise FormatError(f"{path}: not a simvo shard manifest")
    return doc


def _check_plan(roots: Sequence[Path], manifests: list[dict | None]) -> None:
    have = [m is not None for m in manifests]
    if any(have) and not all(have):
        raise ConfigError(f"{roots[have.index(False)]} has no {SHARD_MANIFEST} but "
                          f"{roots[have.index(True)]} does: merge the shards of one 'generate --shard' job only")
    if not any(have):
        return
    plans = {m["plan_sha256"] for m in manifests}
    sizes = {m["shard"][1] for m in manifests}
    if len(plans) > 1 or len(sizes) > 1:
        raise ConfigError("the shards are of different generate jobs (their plans or shard counts differ): "
                          + ", ".join(f"{r} = shard {m['shard'][0]}/{m['shard'][1]}" for r, m in zip(roots, manifests)))
    n = sizes.pop()
    seen: dict[int, Path] = {}
    for r, m in zip(roots, manifests):
        i = m["shard"][0]
        if i in seen:
            raise ConfigError(f"shard {i}/{n} is given twice: {seen[i]} and {r}")
        seen[i] = r
    missing = sorted(set(range(1, n + 1)) - set(seen))
    if missing:
        raise ConfigError(f"shard(s) {', '.join(f'{i}/{n}' for i in missing)} missing: give all {n} shards "
                          "(run 'generate --shard i/N' for the missing ones)")


def plan_merge(shards: Sequence) -> list[tuple[Path, str, str, dict]]:
    """Check the shards (module docstring) and return what to merge: (shard root, climate folder relative
    to it, trajectory name, the climate's settings record), sorted by climate and name.

    Raises:
        ConfigError / FormatError: the first disagreement found, naming the shards.
    """
    from simvo.io.midair.reader import find_climates, read_settings
    from simvo.io.midair.format import settings_differences
    from simvo.io.midair.writer import image_files_problem

    roots = [Path(s) for s in shards]
    if not roots:
        raise ConfigError("give at least one shard folder")
    for r in roots:
        if not r.is_dir():
            raise ConfigError(f"shard {r}: no such folder")
    real = [os.path.realpath(r) for r in roots]
    for k, r in enumerate(real):
        if real.index(r) != k:
            raise ConfigError(f"shard {roots[k]} is given twice")
    manifests = [_read_manifest(r) for r in roots]
    _check_plan(roots, manifests)
    settings: dict[str, tuple[Path, dict]] = {}
    owner: dict[tuple[str, str], Path] = {}
    items = []
    for root, manifest in zip(roots, manifests):
        climates = find_climates(root)
        if not climates and manifest is None:
            raise ConfigError(f"shard {root}: no Mid-Air climate folder (sensor_records.hdf5) in it")
        found = set()
        for climate in climates:
            rel = climate.relative_to(root).as_posix()
            if rel == ".":
                raise ConfigError(f"shard {root} is a climate folder; give the dataset root (generate's --out)")
            record, flights = read_settings(climate)
            if record is None:
                raise FormatError(f"{climate}: no simvo settings record (not written by simvo generate); "
                                  "refusing to merge it")
            if rel in settings:
                first, want = settings[rel]
                diff = settings_differences(want, record)
                if diff:
                    raise ConfigError(f"{rel}: the shards {first} and {root} were written with other settings "
                                      f"({'; '.join(diff)}); they are not shards of one job")
            else:
                settings[rel] = (root, record)
            for name in sorted(flights):
                if (rel, name) in owner:
                    raise ConfigError(f"{rel}/{name} is in two shards, {owner[rel, name]} and {root}: "
                                      "each trajectory must come from one shard")
                owner[rel, name] = root
                problem = image_files_problem(climate, name, record.get("views", []), flights[name])
                if problem:
                    raise FormatError(f"shard {root}: {rel}: {problem}; rerun generate for this shard first")
                items.append((root, rel, name, record))
                found.add((rel, name))
        if manifest is not None:
            lack = [f"{rel}/{name}" for rel, name in manifest["trajectories"] if (rel, name) not in found]
            if lack:
                i, n = manifest["shard"]
                raise ConfigError(f"shard {i}/{n} ({root}) lacks {lack[0]}" + (f" and {len(lack) - 1} more" if len(lack) > 1 else "")
                                  + f": it is not complete - rerun 'generate --shard {i}/{n}' into it")
    if not items:
        raise ConfigError("the shards hold no trajectories")
    return sorted(items, key=lambda t: (t[1], t[2]))


def merge(out, shards: Sequence, *, link: bool = False, overwrite: bool = False,
          log: Callable[[str], None] = print) -> Path:
    """Merge the shard datasets into one self-contained dataset at ``out`` (module docstring).

    ``overwrite``: replace an existing ``out`` that simvo did not write (never a shard). Returns ``out``.

    Raises:
        ConfigError / FormatError: disagreeing or incomplete shards, an ``out`` the output policy
            refuses, or an interrupted merge of other shards in the staging folder.
    """
    from simvo.io.atomic import remove_stale_temps
    from simvo.io.midair.format import SENSOR_RECORDS, TRAJECTORY_SETTINGS_ATTR, _settings_of
    from simvo.io.midair.reader import has_trajectory, linked_group
    from simvo.io.midair.writer import (IMAGE_FILES_KEY, SCENE_SIDECAR, climate_lock, commit_trajectory,
                                        finish_climate)
    from simvo.io.output_policy import check_output, resolved, write_folder_marker
    from simvo.io.staging import ImageFolders

    import h5py

    check = check_output(out, kind=OUTPUT_KIND, folder=True, inputs=list(shards), overwrite=overwrite)
    items = plan_merge(shards)
    out = check.path
    stage = out.with_name(f".{out.name}.merging")
    journal = {"format": "simvo-merge", "version": 1, "shards": [str(resolved(s)) for s in shards]}
    if stage.exists():
        try:
            old = json.loads((stage / MERGE_JOURNAL).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise ConfigError(f"{stage} exists and is not an interrupted simvo merge; move it away") from None
        if old != journal:
            raise ConfigError(f"{stage} holds an interrupted merge of other shards ({', '.join(old.get('shards', []))}); "
                              "rerun that merge, or remove the folder")
        log(f"resuming the merge in {stage}")
    else:
        stage.mkdir(parents=True)
        (stage / MERGE_JOURNAL).write_text(json.dumps(journal) + "\n", encoding="utf-8")
    copied = 0
    for root, rel, name, record in items:
        src_climate, dst_climate = root / rel, stage / rel
        if has_trajectory(dst_climate, name):
            continue  # merged before the interruption
        views = list(record.get("views", []))
        sidecar_path = src_climate / SCENE_SIDECAR
        sidecar = json.loads(sidecar_path.read_text(encoding="utf-8")) if sidecar_path.is_file() else None
        dst_climate.mkdir(parents=True, exist_ok=True)
        with climate_lock(dst_climate), h5py.File(src_climate / SENSOR_RECORDS, "r") as f:
            files: dict = {}
            try:
                group = linked_group(f, src_climate, name, files)
                flight = _settings_of(group.attrs, f"{src_climate}:{name}", TRAJECTORY_SETTINGS_ATTR) or {}
                flight.pop(IMAGE_FILES_KEY, None)  # recounted from the copies
                folders = ImageFolders(dst_climate, name, views)
                with folders as tmp:
                    for view in views:
                        for p in sorted((src_climate / view / name).iterdir()):
                            if link:
                                try:
                                    os.link(p, tmp[view] / p.name)
                                    continue
                                except OSError:
                                    pass
                            shutil.copyfile(p, tmp[view] / p.name)
                    commit_trajectory(dst_climate, name, group, folders, dataset_settings=record,
                                      trajectory_settings=flight, sidecar=sidecar)
            finally:
                for h in files.values():
                    h.close()
        copied += 1
    for climate in sorted({stage / rel for _, rel, _, _ in items}):
        finish_climate(climate)
        remove_stale_temps(climate)
    (stage / MERGE_JOURNAL).unlink()
    write_folder_marker(stage, OUTPUT_KIND)
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        os.replace(out, old)
        os.replace(stage, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(stage, out)
    log(f"merged {len(items)} trajectories ({copied} copied now) from {len(shards)} shard(s) into {out}"
        + (f" ({check.note})" if check.note else ""))
    return out
