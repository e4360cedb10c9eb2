"""generate --shard i/N on N "hosts" (processes, each its own --out) joined by simvo merge: the checks
that shards agree, the atomic and resumable merge, and equality with a single-host run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from simvo.cli import main
from simvo.io import midair
from simvo.io.midair import merge as merge_mod

ROOT = Path(__file__).resolve().parents[1]

FLIGHT = textwrap.dedent("""
    name: merge_short
    type: waypoints
    scene: ci_small
    yaw: {mode: velocity}
    max_accel_mps2: 4.0
    waypoints:
      - {position_m: [-14.0, -8.0, 2.0]}
      - {position_m: [-11.0, -8.5, 2.3], speed_mps: 4.0}
""")


def dataset_content(root: Path) -> dict:
    """Everything a dataset holds, as comparable values: every file's bytes except simvo's own
    bookkeeping (lock files, output marker, shard manifest), and every HDF5 dataset and attribute."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if not p.is_file() or p.name.endswith(".lock") or p.name in (".simvo-output.json", merge_mod.SHARD_MANIFEST):
            continue
        if p.name == midair.SENSOR_RECORDS:
            with h5py.File(p, "r") as f:
                out[rel + ":attrs"] = {k: str(v) for k, v in f.attrs.items()}

                def visit(name, obj, rel=rel):
                    out[f"{rel}:{name}:attrs"] = {k: str(v) for k, v in obj.attrs.items()}
                    if isinstance(obj, h5py.Dataset):
                        out[f"{rel}:{name}"] = obj[()].tobytes() if obj.dtype.kind != "O" else list(obj[()])
                f.visititems(visit)
        else:
            out[rel] = p.read_bytes()
    return out


def _generate(out: Path, flight: Path, shard: str | None = None) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "simvo", "generate", "--flight", str(flight), "--count", "2", "--climates",
           "sunny,foggy", "--resolution", "64", "--views", "color_left,depth", "--out", str(out), "--quiet"]
    if shard:
        cmd += ["--shard", shard]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.slow
def test_two_hosts_then_merge_equal_a_single_host_run(tmp_path):
    flight = tmp_path / "flight.yaml"
    flight.write_text(FLIGHT)
    procs = [_generate(tmp_path / f"host{i}", flight, f"{i}/2") for i in (1, 2)]  # two hosts at once
    procs.append(_generate(tmp_path / "single", flight))
    for p in procs:
        out, _ = p.communicate(timeout=600)
        assert p.returncode == 0, out
    manifests = [json.loads((tmp_path / f"host{i}" / merge_mod.SHARD_MANIFEST).read_text()) for i in (1, 2)]
    assert manifests[0]["plan_sha256"] == manifests[1]["plan_sha256"]
    assert manifests[0]["shard"] == [1, 2] and len(manifests[0]["trajectories"]) == 2
    merged = tmp_path / "merged"
    assert main(["merge", str(merged), str(tmp_path / "host1"), str(tmp_path / "host2")]) == 0
    a, b = dataset_content(merged), dataset_content(tmp_path / "single")
    assert sorted(a) == sorted(b) and len([k for k in a if k.endswith(".JPEG")]) > 4 * 10
    assert [k for k in a if a[k] != b[k]] == []
    for climate in ("ci_small/sunny", "ci_small/foggy"):
        assert midair.is_self_contained(merged / climate)
        assert not (merged / climate / midair.TRAJECTORY_STORE).exists()
    # the merge is an output of simvo: a second merge replaces it, a shard given twice is refused
    assert main(["merge", str(merged), str(tmp_path / "host1"), str(tmp_path / "host2")]) == 0
    assert main(["merge", str(tmp_path / "m2"), str(tmp_path / "host1"), str(tmp_path / "host1")]) == 2


# ----------------------------------------------------------------------------- fast: shards written directly


def _record(rng, name, frames=5):
    from tests.test_midair_writer import random_record

    return random_record(rng, frames=frames, name=name)


def _shard(root: Path, rng, trajectories: dict, *, i: int, n: int, plan: str = "p" * 64, views=("color_left",),
           resolution: int = 64) -> Path:
    """A shard root as generate --shard writes it: manifest, climate folders, image files."""
    listed = []
    for rel, names in trajectories.items():
        climate = root / rel
        settings = midair.settings_record(scene="ci_small", climate=rel.rsplit("/", 1)[-1], resolution_px=resolution,
                                          views=list(views), quality="full", fov_deg=90.0, camera_rate_hz=25.0,
                                          simvo_version="test")
        for name in names:
            rec = _record(rng, name)
            for view in views:
                d = climate / view / name
                d.mkdir(parents=True)
                for k in range(5):
                    (d / f"{k:06d}.{midair.VIEW_EXTENSIONS[view]}").write_bytes(rng.bytes(50 + k))
            files = midair.folder_files({v: climate / v / name for v in views})
            midair.write_trajectory(climate, name, rec, dataset_settings=settings,
                                    trajectory_settings={"seed": 1, midair.IMAGE_FILES_KEY: files})
            listed.append([rel, name])
    (root / merge_mod.SHARD_MANIFEST).write_text(json.dumps(
        {"format": "simvo-shard", "version": 1, "shard": [i, n], "plan_sha256": plan, "trajectories": listed}))
    return root


@pytest.fixture
def two_shards(tmp_path, rng):
    a = _shard(tmp_path / "a", rng, {"ci_small/sunny": ["trajectory_0000"], "ci_small/foggy": ["trajectory_2000"]},
               i=1, n=2)
    b = _shard(tmp_path / "b", rng, {"ci_small/sunny": ["trajectory_0001"], "ci_small/foggy": ["trajectory_2001"]},
               i=2, n=2)
    return a, b


def test_merge_joins_shards_into_one_self_contained_dataset(tmp_path, two_shards, capsys):
    a, b = two_shards
    out = tmp_path / "out"
    assert main(["merge", str(out), str(a), str(b)]) == 0
    assert "merged 4 trajectories" in capsys.readouterr().out
    with midair.open_climate(out / "ci_small" / "sunny") as c:
        assert c.trajectory_names == ["trajectory_0000", "trajectory_0001"]
        with midair.open_climate(b / "ci_small" / "sunny") as src:
            np.testing.assert_array_equal(c.trajectory(1).read_record().position, src.trajectory(1).read_record().position)
        assert [p.read_bytes() for p in c.trajectory(1).image_paths()] == \
            [(b / "ci_small/sunny/color_left/trajectory_0001" / f"{k:06d}.JPEG").read_bytes() for k in range(5)]
    assert midair.is_self_contained(out / "ci_small" / "foggy")
    assert not (tmp_path / ".out.merging").exists()


@pytest.mark.parametrize("case, message", [
    ("duplicate", "is in two shards"),
    ("settings", "were written with other settings"),
    ("missing", "shard(s) 3/3 missing"),
    ("plan", "different generate jobs"),
    ("incomplete", "misses 1 of 5 images"),
    ("unlisted", "lacks ci_small/sunny/trajectory_0009"),
])
def test_merge_refuses_shards_that_disagree(tmp_path, rng, capsys, case, message):
    a = _shard(tmp_path / "a", rng, {"ci_small/sunny": ["trajectory_0000"]}, i=1, n=2 if case != "missing" else 3)
    kw = {"i": 2, "n": 2 if case != "missing" else 3, "plan": "q" * 64 if case == "plan" else "p" * 64,
          "resolution": 32 if case == "settings" else 64}
    b = _shard(tmp_path / "b", rng, {"ci_small/sunny": ["trajectory_0000" if case == "duplicate" else "trajectory_0001"]},
               **kw)
    if case == "incomplete":
        (b / "ci_small/sunny/color_left/trajectory_0001/000003.JPEG").unlink()
    if case == "unlisted":
        doc = json.loads((b / merge_mod.SHARD_MANIFEST).read_text())
        doc["trajectories"].append(["ci_small/sunny", "trajectory_0009"])
        (b / merge_mod.SHARD_MANIFEST).write_text(json.dumps(doc))
    assert main(["merge", str(tmp_path / "out"), str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists() and not (tmp_path / ".out.merging").exists()


def test_a_killed_merge_resumes_and_out_appears_only_when_complete(tmp_path, two_shards, monkeypatch, capsys):
    import simvo.io.midair.writer as writer

    a, b = two_shards
    out = tmp_path / "out"
    real = writer.write_trajectory
    calls = []

    def die_on_third(*args, **kw):
        calls.append(args[1])
        if len(calls) == 3:
            raise KeyboardInterrupt("killed")
        return real(*args, **kw)

    monkeypatch.setattr(writer, "write_trajectory", die_on_third)
    with pytest.raises(KeyboardInterrupt):
        merge_mod.merge(out, [a, b], log=lambda m: None)
    assert not out.exists() and (tmp_path / ".out.merging").is_dir()
    monkeypatch.setattr(writer, "write_trajectory", real)
    # other shards than the interrupted merge's are refused; the same ones resume
    c = _shard(tmp_path / "c", np.random.default_rng(9), {"ci_small/sunny": ["trajectory_0005"]}, i=1, n=1, plan="r" * 64)
    assert main(["merge", str(out), str(c)]) == 2 and "interrupted merge of other shards" in capsys.readouterr().err
    assert main(["merge", str(out), str(a), str(b)]) == 0
    assert "resuming" in capsys.readouterr().out
    with midair.open_climate(out / "ci_small" / "sunny") as s, midair.open_climate(out / "ci_small" / "foggy") as f:
        assert s.trajectory_names + f.trajectory_names == ["trajectory_0000", "trajectory_0001",
                                                           "trajectory_2000", "trajectory_2001"]


def test_merge_never_replaces_what_simvo_did_not_write(tmp_path, two_shards, capsys):
    a, b = two_shards
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("precious")
    assert main(["merge", str(out), str(a), str(b)]) == 2
    assert "refusing to replace it" in capsys.readouterr().err and (out / "mine.txt").read_text() == "precious"
    assert main(["merge", str(a / "inside"), str(a), str(b)]) == 2  # never into a shard


def test_merge_link_hard_links_the_images(tmp_path, two_shards):
    a, b = two_shards
    out = tmp_path / "out"
    assert main(["merge", "--link", str(out), str(a), str(b)]) == 0
    src = a / "ci_small/sunny/color_left/trajectory_0000/000002.JPEG"
    dst = out / "ci_small/sunny/color_left/trajectory_0000/000002.JPEG"
    assert dst.read_bytes() == src.read_bytes() and dst.stat().st_ino == src.stat().st_ino
