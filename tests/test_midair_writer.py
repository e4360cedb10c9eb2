"""The Mid-Air writer: exact round trips, and the same layout as the real file."""

import h5py
import numpy as np
import pytest

from simvo.errors import FormatError
from simvo.io import midair


def random_record(rng, frames=9, name="trajectory_0000"):
    g = 4 * (frames - 1) + 1
    q = rng.normal(size=(g, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    n_gps = g // 100 + 1
    return midair.TrajectoryRecord(
        position=rng.normal(size=(g, 3)), velocity=rng.normal(size=(g, 3)), acceleration=rng.normal(size=(g, 3)),
        attitude_wxyz=q, angular_velocity_world=rng.normal(size=(g, 3)),
        imu=midair.ImuRecord(rng.normal(size=(g, 3)), rng.normal(size=(g, 3)), rng.normal(size=(1, 3)), rng.normal(size=(1, 3))),
        gps=midair.GpsRecord(rng.normal(size=(n_gps, 3)), rng.normal(size=(n_gps, 3)), *(rng.uniform(1, 3, (n_gps, 1)) for _ in range(4)),
                             rng.integers(4, 12, (n_gps, 1)).astype(np.int32)),
        camera_paths={v: [midair.image_relpath(v, name, i) for i in range(frames)] for v in midair.VIEW_EXTENSIONS},
        camera_local_positions={"color_right": np.array([0.0, 1.0, 0.0])},
    )


def assert_records_equal(a, b):
    for key in ("position", "velocity", "acceleration", "attitude_wxyz", "angular_velocity_world"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    for key in ("accelerometer", "gyroscope", "accelerometer_init_bias_est", "gyroscope_init_bias_est"):
        np.testing.assert_array_equal(getattr(a.imu, key), getattr(b.imu, key))
    for key in ("position", "velocity", "GDOP", "HDOP", "PDOP", "VDOP", "no_vis_sats"):
        np.testing.assert_array_equal(getattr(a.gps, key), getattr(b.gps, key))
    assert a.camera_paths == b.camera_paths


def test_write_read_roundtrip_is_exact(tmp_path, rng):
    recs = {f"trajectory_{i:04d}": random_record(rng, name=f"trajectory_{i:04d}") for i in (0, 1)}
    for name, rec in recs.items():
        midair.write_trajectory(tmp_path, name, rec)
    with midair.open_climate(tmp_path) as climate:
        assert climate.trajectory_names == sorted(recs)
        for name, rec in recs.items():
            back = climate.trajectory(name).read_record()
            assert_records_equal(rec, back)
            np.testing.assert_array_equal(back.camera_local_positions["color_right"], [0, 1, 0])
            np.testing.assert_array_equal(back.camera_local_positions["color_left"], [0, 0, 0])


def _layout(path):
    """name -> (dtype, rank, sorted attribute keys, attribute kinds) of every dataset of the first trajectory."""
    out = {}
    with h5py.File(path, "r") as f:
        g = f[sorted(f)[0]]

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                attrs = {k: (obj.attrs.get_id(k).get_type().get_class(), obj.attrs.get_id(k).shape) for k in obj.attrs}
                out[name] = (obj.dtype.str if obj.dtype.kind != "O" else str(h5py.check_string_dtype(obj.dtype)),
                             obj.ndim, sorted(obj.attrs), attrs)
        g.visititems(visit)
    return out


def test_written_layout_matches_real_file(tmp_path, midair_fixture):
    """Re-write the real trajectory with our writer: same datasets, dtypes, ranks, attributes, values."""
    with midair.open_climate(midair_fixture) as climate:
        real = climate.trajectory("trajectory_3000").read_record()
    midair.write_trajectory(tmp_path, "trajectory_3000", real)
    ours, theirs = _layout(tmp_path / midair.SENSOR_RECORDS), _layout(midair_fixture / midair.SENSOR_RECORDS)
    assert set(theirs) <= set(ours)
    for name, spec in theirs.items():
        assert ours[name] == spec, name
    with h5py.File(tmp_path / midair.SENSOR_RECORDS, "r") as a, h5py.File(midair_fixture / midair.SENSOR_RECORDS, "r") as b:
        for name in theirs:
            ka, kb = a["trajectory_3000"][name], b["trajectory_3000"][name]
            np.testing.assert_array_equal(ka[()], kb[()])
            for attr in kb.attrs:
                va, vb = ka.attrs[attr], kb.attrs[attr]
                assert type(va) is type(vb) and np.array_equal(va, vb), (name, attr)


def test_writer_rejects_bad_input(tmp_path, rng):
    rec = random_record(rng)
    rec.position = rec.position[:-1]
    with pytest.raises(FormatError, match="groundtruth/velocity|groundtruth/position|shape"):
        midair.write_trajectory(tmp_path, "trajectory_0000", rec)
    rec = random_record(rng)
    rec.attitude_wxyz[3, 0] = np.nan
    with pytest.raises(FormatError, match="NaN"):
        midair.write_trajectory(tmp_path, "trajectory_0000", rec)
    rec = random_record(rng)
    rec.camera_paths["color_left"][0] = "../outside.JPEG"
    with pytest.raises(FormatError, match="unsafe"):
        midair.write_trajectory(tmp_path, "trajectory_0000", rec)
    assert not (tmp_path / midair.SENSOR_RECORDS).exists()  # nothing half-written
    midair.write_trajectory(tmp_path, "trajectory_0000", random_record(rng))
    with pytest.raises(FormatError, match="exists already"):
        midair.write_trajectory(tmp_path, "trajectory_0000", random_record(rng))
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".sensor_records.hdf5.tmp")] == []


def test_trajectory_names_and_image_paths():
    assert midair.trajectory_name(3001) == "trajectory_3001"
    assert midair.image_relpath("depth", "trajectory_0002", 7) == "depth/trajectory_0002/000007.PNG"
    assert midair.image_relpath("color_left", "trajectory_0002", 7).endswith("000007.JPEG")
    with pytest.raises(FormatError):
        midair.trajectory_name(10000)


# --------------------------------------------------------------------------- storage: index + one file per trajectory


def _write_n(tmp_path, rng, n, frames=9):
    for i in range(n):
        name = midair.trajectory_name(i)
        midair.write_trajectory(tmp_path, name, random_record(rng, frames=frames, name=name))


def test_adding_a_trajectory_rewrites_no_other_trajectory(tmp_path, rng):
    """The index grows by a link; earlier trajectories' files are never rewritten (not O(N) I/O)."""
    _write_n(tmp_path, rng, 3, frames=200)
    store = midair.trajectory_store(tmp_path)
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes()) for p in store.glob("*.hdf5")}
    assert len(before) == 3
    midair.write_trajectory(tmp_path, "trajectory_0003", random_record(rng, frames=200, name="trajectory_0003"))
    after = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes()) for p in store.glob("*.hdf5")}
    assert {k: after[k] for k in before} == before and len(after) == 4
    index = tmp_path / midair.SENSOR_RECORDS
    assert index.stat().st_size < 32 * 1024 < (store / "trajectory_0003.hdf5").stat().st_size
    with h5py.File(index, "r") as f:  # a plain h5py client sees four ordinary trajectory groups
        assert sorted(f) == [midair.trajectory_name(i) for i in range(4)]
        assert f["trajectory_0002/groundtruth/position"].shape == (4 * 199 + 1, 3)
        assert isinstance(f.get("trajectory_0000", getlink=True), h5py.ExternalLink)


def test_a_write_killed_before_the_index_rename_leaves_the_old_file_readable(tmp_path, rng, monkeypatch):
    _write_n(tmp_path, rng, 2)
    index = tmp_path / midair.SENSOR_RECORDS
    old_bytes = index.read_bytes()
    import simvo.io.midair.writer as writer

    real_replace = writer.os.replace

    def die_on_index(src, dst):
        if str(dst) == str(index):
            raise KeyboardInterrupt("killed")  # as a kill between the data file and the index
        return real_replace(src, dst)

    monkeypatch.setattr(writer.os, "replace", die_on_index)
    new = random_record(rng, name="trajectory_0002")
    with pytest.raises(KeyboardInterrupt):
        midair.write_trajectory(tmp_path, "trajectory_0002", new)
    monkeypatch.setattr(writer.os, "replace", real_replace)
    assert index.read_bytes() == old_bytes
    assert [t.name for t in midair.open_climate(tmp_path).trajectories()] == ["trajectory_0000", "trajectory_0001"]
    assert not midair.has_trajectory(tmp_path, "trajectory_0002")
    midair.write_trajectory(tmp_path, "trajectory_0002", new)  # the rerun replaces the unlisted file
    with midair.open_climate(tmp_path) as c:
        assert_records_equal(c.trajectory(2).read_record(), new)


def test_missing_trajectory_file_is_one_clear_error_and_consolidate_makes_one_file(tmp_path, rng):
    _write_n(tmp_path, rng, 2)
    single = midair.consolidate(tmp_path, tmp_path / "single" / midair.SENSOR_RECORDS)
    with h5py.File(single, "r") as f:
        assert sorted(f) == ["trajectory_0000", "trajectory_0001"]
        assert not isinstance(f.get("trajectory_0000", getlink=True), h5py.ExternalLink)
    with midair.open_climate(tmp_path) as a, midair.open_climate(single.parent) as b:
        for t in ("trajectory_0000", "trajectory_0001"):
            assert_records_equal(a.trajectory(t).read_record(), b.trajectory(t).read_record())
    (midair.trajectory_store(tmp_path) / "trajectory_0001.hdf5").unlink()
    with midair.open_climate(tmp_path) as c:
        with pytest.raises(FormatError, match="data file .*trajectory_0001.hdf5 is missing"):
            c.trajectory(1).read_record()


def test_a_missing_store_file_is_never_read_from_another_folder(tmp_path, rng, monkeypatch):
    """HDF5 resolves a relative external link from HDF5_EXT_PREFIX or the current folder too: simvo
    resolves its links itself, inside the climate folder only (another folder's trajectory of the same
    name must not be read in its place)."""
    a, b = tmp_path / "a", tmp_path / "b"
    ra, rb = random_record(rng), random_record(rng)
    midair.write_trajectory(a, "trajectory_0000", ra)
    midair.write_trajectory(b, "trajectory_0000", rb)
    monkeypatch.setenv("HDF5_EXT_PREFIX", str(b))
    with midair.open_climate(a) as c:  # a's own file wins over the prefix
        assert_records_equal(c.trajectory(0).read_record(), ra)
    (midair.trajectory_store(a) / "trajectory_0000.hdf5").unlink()
    monkeypatch.chdir(b)
    with midair.open_climate(a) as c:
        with pytest.raises(FormatError, match="is missing"):
            c.trajectory(0).read_record()
    with pytest.raises(FormatError, match="is missing"):
        midair.read_settings(a)
    # a link that points outside the store is refused
    with h5py.File(b / midair.SENSOR_RECORDS, "a") as f:
        del f["trajectory_0000"]
        f["trajectory_0000"] = h5py.ExternalLink("../a/x.hdf5", "/trajectory_0000")
    with midair.open_climate(b) as c:
        with pytest.raises(FormatError, match="links to"):
            c.trajectory(0).read_record()


# --------------------------------------------------------------------------- a file every client can walk


def _walk(path):
    names = []
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: names.append(n))
    return names


def test_a_finished_climate_is_one_self_contained_file_every_walker_sees(tmp_path, rng):
    import shutil

    climate = tmp_path / "climate"
    recs = {midair.trajectory_name(i): random_record(rng, name=midair.trajectory_name(i)) for i in range(2)}
    for name, rec in recs.items():
        midair.write_trajectory(climate, name, rec)
    index = climate / midair.SENSOR_RECORDS
    # while appending: links, which walkers do not follow (what public scripts tripped over)
    assert "trajectory_0000/groundtruth/position" not in _walk(index) and not midair.is_self_contained(climate)
    assert midair.finish_climate(climate) is True
    assert midair.is_self_contained(climate) and not midair.trajectory_store(climate).exists()
    assert {"trajectory_0000/groundtruth/position", "trajectory_0001/groundtruth/position"} <= set(_walk(index))
    # f.copy of the root, and the file copied alone, are whole datasets
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copyfile(index, alone / midair.SENSOR_RECORDS)
    with h5py.File(index, "r") as f, h5py.File(tmp_path / "rootcopy.hdf5", "w") as g:
        f.copy("/", g, name="root")
    with h5py.File(tmp_path / "rootcopy.hdf5", "r") as g:
        np.testing.assert_array_equal(g["root/trajectory_0001/groundtruth/position"][()], recs["trajectory_0001"].position)
    with midair.open_climate(alone) as c:
        for name, rec in recs.items():
            assert_records_equal(c.trajectory(name).read_record(), rec)
    assert midair.finish_climate(climate) is False  # self-contained already: left as it is


def test_appending_to_a_finished_file_moves_no_data_and_a_killed_append_keeps_it(tmp_path, rng, monkeypatch):
    import simvo.io.midair.writer as writer

    recs = {midair.trajectory_name(i): random_record(rng, frames=200, name=midair.trajectory_name(i)) for i in range(3)}
    for name in ("trajectory_0000", "trajectory_0001"):
        midair.write_trajectory(tmp_path, name, recs[name])
    midair.finish_climate(tmp_path)
    index = tmp_path / midair.SENSOR_RECORDS
    ino, old_bytes = index.stat().st_ino, index.read_bytes()
    real_replace = writer.os.replace

    def die_on_index(src, dst):
        if str(dst) == str(index):
            raise KeyboardInterrupt("killed")
        return real_replace(src, dst)

    monkeypatch.setattr(writer.os, "replace", die_on_index)
    with pytest.raises(KeyboardInterrupt):
        midair.write_trajectory(tmp_path, "trajectory_0002", recs["trajectory_0002"])
    monkeypatch.setattr(writer.os, "replace", real_replace)
    assert index.read_bytes() == old_bytes and midair.is_self_contained(tmp_path)
    midair.write_trajectory(tmp_path, "trajectory_0002", recs["trajectory_0002"])
    bases = list(midair.trajectory_store(tmp_path).glob("base-*.hdf5"))
    assert any(b.stat().st_ino == ino for b in bases)  # the finished file's data stays put (hard link)
    assert index.stat().st_size < 32 * 1024
    with midair.open_climate(tmp_path) as c:
        assert c.trajectory_names == sorted(recs)
        for name, rec in recs.items():
            assert_records_equal(c.trajectory(name).read_record(), rec)
    midair.finish_climate(tmp_path)
    assert midair.is_self_contained(tmp_path) and not midair.trajectory_store(tmp_path).exists()
    assert "trajectory_0002/imu/gyroscope" in _walk(index)


def test_consolidate_command_on_folders_written_before(tmp_path, rng, capsys):
    from simvo.cli import main

    root = tmp_path / "data"
    for sub in ("Synth/sunny", "Synth/foggy"):
        midair.write_trajectory(root / sub, "trajectory_0000", random_record(rng))
    assert main(["consolidate", str(root)]) == 0
    out = capsys.readouterr().out
    assert out.count("consolidated") == 2 and "1 trajectories inline" in out
    assert all(midair.is_self_contained(root / sub) for sub in ("Synth/sunny", "Synth/foggy"))
    assert main(["consolidate", str(root / "Synth/sunny")]) == 0
    assert "self-contained already" in capsys.readouterr().out


def test_consolidate_leaves_the_real_file_untouched(capsys, midair_fixture):
    """The real file is self-contained: nothing is written into its folder (not even a lock file);
    it lists all 8 views, and `views` finds the one whose images are there."""
    from simvo.cli import main

    before = sorted(p.name for p in midair_fixture.iterdir())
    assert main(["consolidate", str(midair_fixture)]) == 0 and "self-contained already" in capsys.readouterr().out
    assert sorted(p.name for p in midair_fixture.iterdir()) == before
    with midair.open_climate(midair_fixture) as c:
        t = c.trajectory("trajectory_3000")
        assert t.listed_views == sorted(midair.VIEW_EXTENSIONS) and t.views == ["color_left"]


def test_consolidate_never_replaces_a_file_simvo_did_not_write(tmp_path, rng, capsys):
    from simvo.cli import main

    theirs = tmp_path / "theirs"
    theirs.mkdir()
    with h5py.File(theirs / midair.SENSOR_RECORDS, "w") as f:
        f["results"] = np.arange(3)
        f["trajectory_0000"] = h5py.ExternalLink("elsewhere.hdf5", "/x")
    before = (theirs / midair.SENSOR_RECORDS).read_bytes()
    assert main(["consolidate", str(theirs)]) == 2
    assert "not a Mid-Air sensor_records file" in capsys.readouterr().err
    assert (theirs / midair.SENSOR_RECORDS).read_bytes() == before
    # a simvo index whose store file is gone: one line, nothing replaced
    ours = tmp_path / "ours"
    midair.write_trajectory(ours, "trajectory_0000", random_record(rng))
    (midair.trajectory_store(ours) / "trajectory_0000.hdf5").unlink()
    before = (ours / midair.SENSOR_RECORDS).read_bytes()
    assert main(["consolidate", str(ours)]) == 2 and "is missing" in capsys.readouterr().err
    assert (ours / midair.SENSOR_RECORDS).read_bytes() == before


def test_camera_data_lists_all_eight_views_and_views_says_which_have_images(tmp_path, rng):
    """As on the real file: every view listed (a class-based loader indexes camera_data/color_right),
    with Mid-Air's paths and local_position; `views` says which were written."""
    from simvo.sensors.records import build_trajectory_record, sensors_for_flight

    t = np.arange(0, 1.0 + 1e-9, 0.01)
    pos = np.column_stack([t, 0 * t, 2 + 0 * t])
    quats = np.tile([1.0, 0, 0, 0], (len(t), 1))
    gt, imu_r, gps_r = sensors_for_flight(pos, quats, seed=1)
    rec = build_trajectory_record(gt, imu_r, gps_r, name="trajectory_0000", views=("color_left",), n_frames=26,
                                  local_positions={"color_right": np.array([0.0, 1.0, 0.0])})
    settings = midair.settings_record(scene="s", climate="sunny", resolution_px=64, views=["color_left"],
                                      quality="full", fov_deg=90.0, camera_rate_hz=25.0, simvo_version="x")
    midair.write_trajectory(tmp_path, "trajectory_0000", rec, dataset_settings=settings)
    midair.finish_climate(tmp_path)
    with h5py.File(tmp_path / midair.SENSOR_RECORDS, "r") as f:
        cams = f["trajectory_0000/camera_data"]
        assert sorted(cams) == sorted(midair.VIEW_EXTENSIONS)
        assert cams["color_right"][3] == b"color_right/trajectory_0000/000003.JPEG"
        assert cams["stereo_disparity"][0] == b"stereo_disparity/trajectory_0000/000000.PNG"
        np.testing.assert_array_equal(cams["color_right"].attrs["local_position"], [0, 1, 0])
        assert all(cams[v].shape == (26,) for v in cams)
    with midair.open_climate(tmp_path) as c:
        assert c.trajectory(0).views == ["color_left"] and len(c.trajectory(0).listed_views) == 8
        with pytest.raises(FormatError, match="'color_right' \\(listed, as Mid-Air lists every view, but its images"):
            c.trajectory(0).image_paths("color_right")
    assert settings["depth"] == midair.DEPTH_DEFINITION


def test_image_files_problem_names_missing_empty_and_changed_files(tmp_path, rng):
    """What a resume checks before it skips a listed trajectory: every listed file, none empty, and the
    count and bytes the commit recorded."""
    from simvo.io.staging import ImageFolders

    rec = random_record(rng, frames=4)
    settings = midair.settings_record(scene="s", climate="sunny", resolution_px=8, views=["color_left", "depth"],
                                      quality="full", fov_deg=90.0, camera_rate_hz=25.0, simvo_version="x")
    with midair.climate_lock(tmp_path):
        folders = ImageFolders(tmp_path, "trajectory_0000", ("color_left", "depth"))
        with folders as tmp:
            for k in range(4):
                (tmp["color_left"] / f"{k:06d}.JPEG").write_bytes(b"j" * (10 + k))
                (tmp["depth"] / f"{k:06d}.PNG").write_bytes(b"p" * 20)
            midair.commit_trajectory(tmp_path, "trajectory_0000", rec, folders, dataset_settings=settings,
                                     trajectory_settings={"seed": 0})
    _, flights = midair.read_settings(tmp_path)
    assert flights["trajectory_0000"][midair.IMAGE_FILES_KEY] == {"color_left": [4, 46], "depth": [4, 80]}

    def problem():
        _, fl = midair.read_settings(tmp_path)
        return midair.image_files_problem(tmp_path, "trajectory_0000", ["color_left", "depth"], fl["trajectory_0000"])

    assert problem() is None
    d = tmp_path / "depth" / "trajectory_0000"
    (d / "000001.PNG").write_bytes(b"p" * 19)
    assert problem() == "depth/trajectory_0000 holds 4 files of 79 bytes, 4 of 80 were written"
    (d / "000001.PNG").write_bytes(b"")
    assert problem() == "depth/trajectory_0000/000001.PNG is empty"
    (tmp_path / "color_left" / "trajectory_0000" / "000003.JPEG").unlink()
    assert problem() == "color_left/trajectory_0000 misses 1 of 4 images (first 000003.JPEG)"
    # a re-render replaces the folders the group lists (they are simvo's), and the group
    with midair.climate_lock(tmp_path):
        folders = ImageFolders(tmp_path, "trajectory_0000", ("color_left", "depth"), replace_listed=True)
        with folders as tmp:
            for k in range(4):
                (tmp["color_left"] / f"{k:06d}.JPEG").write_bytes(b"j" * (10 + k))
                (tmp["depth"] / f"{k:06d}.PNG").write_bytes(b"p" * 20)
            midair.commit_trajectory(tmp_path, "trajectory_0000", rec, folders, dataset_settings=settings,
                                     trajectory_settings={"seed": 0}, overwrite=True)
    assert problem() is None
