"""Training data: discovery (Mid-Air, KITTI), targets, segments, batching, cache, stats, augmentation."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from simvo import geometry as geo
from simvo.cli import main as cli_main
from simvo.data import (AugmentConfig, FrameCache, LengthGroupedBatchSampler, Normalization, SegmentDataset,
                        compute_stats, discover_sequences, draw_segments, load_stats, rebase, segment_targets,
                        split_validation)
from simvo.data.synthetic import write_textured_plane_climate
from simvo.errors import FormatError
from simvo.io.images import read_color, write_color_jpeg
from simvo.io.poses import write_kitti_poses


@pytest.fixture(scope="module")
def midair_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("midair")
    write_textured_plane_climate(root / "Kite_training" / "sunny", num_trajectories=2, num_frames=20, size_px=48, seed=1)
    write_textured_plane_climate(root / "Kite_training" / "foggy", num_trajectories=1, num_frames=16, size_px=48, seed=2,
                                 first_number=2000)
    return root


def _random_poses(rng, n):
    R = Rotation.random(n, random_state=int(rng.integers(1 << 31))).as_matrix()
    return geo.se3_from_rt(R, rng.normal(scale=5.0, size=(n, 3)))


def test_discover_midair(midair_root):
    seqs = discover_sequences(midair_root)
    assert [s.name for s in seqs] == ["Kite_training/foggy/trajectory_2000", "Kite_training/sunny/trajectory_0000",
                                      "Kite_training/sunny/trajectory_0001"]
    assert [s.num_frames for s in seqs] == [16, 20, 20]
    for s in seqs:
        np.testing.assert_allclose(s.T_w_cam[0], np.eye(4), atol=1e-12)
        assert s.rate_hz == 25.0 and all(p.is_file() for p in s.image_paths)


def test_discover_kitti(tmp_path, rng):
    seq = tmp_path / "sequences" / "05"
    (tmp_path / "poses").mkdir()
    T = _random_poses(rng, 8)
    T = geo.se3_inverse(T[0]) @ T
    (seq / "image_2").mkdir(parents=True)
    for i in range(8):
        cv2.imwrite(str(seq / "image_2" / f"{i:06d}.png"), rng.integers(0, 255, (40, 120, 3), dtype=np.uint8))
    write_kitti_poses(tmp_path / "poses" / "05.txt", T)
    (tmp_path / "sequences" / "11" / "image_2").mkdir(parents=True)  # a test sequence: no poses
    cv2.imwrite(str(tmp_path / "sequences" / "11" / "image_2" / "000000.png"), np.zeros((8, 8, 3), np.uint8))
    (seqs,) = [discover_sequences(tmp_path)]
    assert [s.name for s in seqs] == [f"{tmp_path.name}/sequences/05"] and seqs[0].rate_hz == 10.0
    assert [s.name for s in discover_sequences(seq)] == ["kitti/05"]
    np.testing.assert_allclose(seqs[0].T_w_cam, T, atol=1e-8)
    with pytest.raises(FormatError, match="no Mid-Air"):
        discover_sequences(tmp_path / "poses")


def test_targets_compose_back_to_ground_truth(rng):
    T = _random_poses(rng, 7)  # large, arbitrary rotations
    targets = segment_targets(T)
    assert targets.shape == (6, 6)
    composed = geo.compose_relative_motions(geo.pose6_yxz_to_se3(targets))
    np.testing.assert_allclose(composed, rebase(T), atol=1e-9, rtol=0)
    # angles are intrinsic y-x'-z'' (R = Ry Rx Rz), translation in the earlier camera frame
    rel = geo.se3_inverse(T[2]) @ T[3]
    np.testing.assert_allclose(Rotation.from_euler("YXZ", targets[2, :3]).as_matrix(), rel[:3, :3], atol=1e-12)
    np.testing.assert_allclose(targets[2, 3:], rel[:3, 3], atol=1e-12)


def test_dataset_targets_match_trajectory(midair_root):
    seqs = discover_sequences(midair_root)
    cache = FrameCache(midair_root.parent / "cache_targets", 64, 64)
    for s in seqs:
        cache.ensure(s)
    ds = SegmentDataset(seqs, cache, Normalization.identity(), seed=0)
    for i in range(len(ds)):
        seg = ds.segments[i]
        _, y = ds[i]
        poses = rebase(seqs[seg.sequence_index].T_w_cam[seg.start:seg.start + seg.length])
        composed = geo.compose_relative_motions(geo.pose6_yxz_to_se3(y.double().numpy()))
        np.testing.assert_allclose(composed, poses, atol=1e-5)  # float32 targets


def test_segments_cover_every_motion_once():
    segs = draw_segments([30, 12, 4], seed=3)
    assert all(5 <= s.length <= 7 for s in segs)
    assert draw_segments([30, 12, 4], seed=3) == segs and draw_segments([30, 12, 4], seed=4) != segs
    assert not [s for s in segs if s.sequence_index == 2]  # shorter than 5 frames
    for seq, n in ((0, 30), (1, 12)):
        mine = [s for s in segs if s.sequence_index == seq]
        assert mine[0].start == 0
        for a, b in zip(mine, mine[1:]):
            assert b.start == a.start + a.length - 1  # shares one frame: motions are disjoint
        assert mine[-1].start + mine[-1].length > n - 5  # only a tail shorter than 5 frames is left out
    # adding a sequence does not change the segments of the others
    assert draw_segments([30, 12], seed=3) == [s for s in segs if s.sequence_index < 2]


def test_batch_sampler_groups_lengths_and_depends_on_seed_and_epoch():
    lengths = [5, 6, 7, 5, 5, 6, 7, 7, 5, 6, 6, 5, 7, 5]
    s = LengthGroupedBatchSampler(lengths, batch_size=3, seed=9)
    s.set_epoch(0)
    e0 = list(s)
    assert sorted(i for b in e0 for i, _ in b) == list(range(len(lengths)))
    for b in e0:
        assert len({lengths[i] for i, _ in b}) == 1 and {e for _, e in b} == {0}
    assert list(s) == e0
    s.set_epoch(1)
    assert [[i for i, _ in b] for b in s] != [[i for i, _ in b] for b in e0]
    # two ranks: same number of steps, disjoint shares of the same global batches
    r0 = LengthGroupedBatchSampler(lengths, 3, seed=9, rank=0, world_size=2)
    r1 = LengthGroupedBatchSampler(lengths, 3, seed=9, rank=1, world_size=2)
    b0, b1 = list(r0), list(r1)
    assert len(b0) == len(b1) == len(r0)
    for x, y, g in zip(b0, b1, r0.global_batches()):
        assert sorted(i for i, _ in x + y) == sorted(g)
        assert len(g) >= 2


def test_cache_is_invalidated_by_size_and_source_change(tmp_path):
    root = tmp_path / "d"
    write_textured_plane_climate(root, num_trajectories=1, num_frames=6, size_px=48, seed=5)
    (seq,) = discover_sequences(root)
    cache = FrameCache(tmp_path / "cache", 32, 32)
    p1 = cache.ensure(seq)
    frames = np.array(cache.open(seq))
    assert frames.shape == (6, 32, 32, 3) and frames.dtype == np.uint8
    assert np.abs(frames[2].astype(int) - _area_resize(read_color(seq.image_paths[2]), 32)).max() == 0
    assert cache.ensure(seq) == p1  # up to date: not rebuilt
    assert FrameCache(tmp_path / "cache", 40, 32).path_for(seq) != p1
    # the source changes: a new file, the stale one removed
    write_color_jpeg(seq.image_paths[2], np.full((48, 48, 3), 200, np.uint8))
    st = os.stat(seq.image_paths[2])
    os.utime(seq.image_paths[2], ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    p2 = cache.ensure(seq)
    assert p2 != p1 and not p1.exists()
    assert np.array(cache.open(seq))[2].min() >= 195


def _area_resize(img, size):
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA).astype(int)


def test_stats_match_numpy_and_cli_stores_them(midair_root, capsys):
    seqs = discover_sequences(midair_root)
    paths = [p for s in seqs for p in s.image_paths]
    norm, frames, pixels = compute_stats(paths, workers=2)
    allpx = np.concatenate([read_color(p).reshape(-1, 3) for p in paths]).astype(np.float64) / 255.0
    np.testing.assert_allclose(norm.mean_rgb, allpx.mean(0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(norm.std_rgb, allpx.std(0), rtol=0, atol=1e-9)
    assert (frames, pixels) == (len(paths), allpx.shape[0])
    assert cli_main(["stats", "--data", str(midair_root)]) == 0
    doc = json.loads((midair_root / "simvo_stats.json").read_text())
    assert doc["format"] == "simvo-stats" and doc["num_frames"] == len(paths)
    loaded = load_stats(midair_root)
    np.testing.assert_allclose(loaded.mean_rgb, norm.mean_rgb, atol=1e-12)
    assert "mean RGB" in capsys.readouterr().out


def test_normalization_apply():
    norm = Normalization((0.2, 0.4, 0.6), (0.5, 0.25, 0.1))
    px = np.array([[[51, 102, 153]]], dtype=np.uint8)  # 0.2, 0.4, 0.6
    out = norm.apply_uint8(px)
    assert out.shape == (3, 1, 1)
    torch.testing.assert_close(out.flatten(), torch.zeros(3), atol=1e-6, rtol=0)


def test_augmentation_is_seeded_by_seed_epoch_index(midair_root):
    seqs = discover_sequences(midair_root)
    cache = FrameCache(midair_root.parent / "cache_aug", 48, 48)
    for s in seqs:
        cache.ensure(s)
    norm = Normalization((0.5, 0.5, 0.5), (0.25, 0.25, 0.25))
    aug = AugmentConfig(hole_probability=1.0)
    ds = SegmentDataset(seqs, cache, norm, seed=1, augment=aug)
    plain = SegmentDataset(seqs, cache, norm, seed=1, augment=None)
    a, ya = ds[(3, 0)]
    b, _ = ds[(3, 0)]
    c, _ = ds[(3, 1)]
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.equal(a, c)
    x, yx = plain[3]
    torch.testing.assert_close(ya, yx, rtol=0, atol=0)
    seg = plain.segments[3]
    raw = torch.from_numpy(np.array(cache.open(seqs[seg.sequence_index])[seg.start:seg.start + seg.length]))
    torch.testing.assert_close(x, norm.apply_uint8(raw), rtol=0, atol=0)
    assert (a == 0).flatten(1).any(1).all()  # every frame has a hole at the mean colour (0 after normalising)
    # a pickled copy (as DataLoader workers get) gives the same item
    import pickle

    torch.testing.assert_close(pickle.loads(pickle.dumps(ds))[(3, 0)][0], a, rtol=0, atol=0)


def test_dataloader_workers_give_the_same_batches(midair_root):
    seqs = discover_sequences(midair_root)
    cache = FrameCache(midair_root.parent / "cache_dl", 48, 48)
    for s in seqs:
        cache.ensure(s)
    ds = SegmentDataset(seqs, cache, Normalization.identity(), seed=2, augment=AugmentConfig())
    sampler = LengthGroupedBatchSampler(ds.lengths, batch_size=2, seed=2)
    sampler.set_epoch(4)

    def batches(workers):
        dl = torch.utils.data.DataLoader(ds, batch_sampler=sampler, num_workers=workers)
        return [x for x, _ in dl]

    for a, b in zip(batches(0), batches(2)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_split_validation_is_deterministic(midair_root):
    seqs = discover_sequences(midair_root)
    train, val, why = split_validation(seqs, 0.34)
    assert [s.name for s in val] == [seqs[2].name] and len(train) == 2 and "one in 3" in why
    train1, val1, why1 = split_validation(seqs[:1], 0.25)
    assert train1[0].num_frames + val1[0].num_frames == seqs[0].num_frames
    assert "last" in why1
