"""Motion augmentation: time reversal, frame skipping and static segments, frames and targets exactly right."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from simvo import geometry as geo
from simvo.data import FrameCache, Normalization, SegmentDataset, discover_sequences, segment_targets
from simvo.data.motion_augment import (SUGGESTED_MAX_STRIDE, SUGGESTED_REVERSE_PROBABILITY,
                                       SUGGESTED_STATIC_PROBABILITY, MotionAugmentConfig, draw_plan, plain_plan,
                                       plan_targets)
from simvo.data.synthetic import write_textured_plane_climate
from simvo.errors import ConfigError
from simvo.training.trainer import TrainConfig


def wandering_poses(rng, n: int) -> np.ndarray:
    """(n, 4, 4) KITTI-convention poses of a camera with random rotations and forward-biased steps."""
    pose6 = np.column_stack([rng.normal(0, 0.05, (n - 1, 3)), rng.normal([0.03, -0.02, 0.15], 0.05, (n - 1, 3))])
    return geo.compose_relative_motions(geo.pose6_yxz_to_se3(pose6))


@pytest.mark.parametrize("indices", [
    [3, 4, 5, 6, 7],            # as recorded
    [7, 6, 5, 4, 3],            # reversed
    [2, 4, 6, 8, 10, 12],       # stride 2
    [1, 4, 7, 10, 13],          # stride 3
    [13, 10, 7, 4, 1],          # stride 3, reversed
    [9, 9, 9, 9, 9, 9, 9],      # static
])
def test_targets_equal_those_of_the_reordered_ground_truth(rng, indices):
    """Composed / inverted motions equal the targets of the re-ordered frames' own poses."""
    T = wandering_poses(rng, 20)
    got = plan_targets(geo.relative_motions(T), indices)
    want = segment_targets(T[indices])
    np.testing.assert_allclose(got, want, atol=1e-12)
    if len(set(indices)) == 1:
        assert np.array_equal(got, np.zeros((len(indices) - 1, 6)))  # identity targets are exact zeros


def test_reversed_targets_are_the_inverted_motions_in_reverse_order(rng):
    T = wandering_poses(rng, 10)
    fwd = plan_targets(geo.relative_motions(T), [2, 3, 4, 5])
    rev = plan_targets(geo.relative_motions(T), [5, 4, 3, 2])
    inv = geo.se3_inverse(geo.pose6_yxz_to_se3(fwd))[::-1]
    np.testing.assert_allclose(geo.pose6_yxz_to_se3(rev), inv, atol=1e-12)
    # a forward flight played backwards flies backwards
    assert np.all(fwd[:, 5] > 0) and np.all(rev[:, 5] < 0)


def test_plans_follow_the_config():
    rng = np.random.default_rng(0)
    off = MotionAugmentConfig()
    assert not off.enabled
    plan = draw_plan(rng, off, 4, 6, 30)
    assert plan.is_plain and plan.frame_indices.tolist() == list(range(4, 10))
    assert plain_plan(4, 6).frame_indices.tolist() == plan.frame_indices.tolist()
    always_static = MotionAugmentConfig(static_probability=1.0, reverse_probability=1.0, max_stride=3)
    p = draw_plan(np.random.default_rng(1), always_static, 4, 6, 30)
    assert p.static and not p.reversed and len(set(p.frame_indices.tolist())) == 1 and 4 <= p.frame_indices[0] < 10
    always_rev = MotionAugmentConfig(reverse_probability=1.0)
    p = draw_plan(np.random.default_rng(2), always_rev, 4, 6, 30)
    assert p.reversed and p.frame_indices.tolist() == list(range(9, 3, -1))
    # the stride falls back to what fits: 5 frames from 20 of 25 fit stride 1 only
    strided = MotionAugmentConfig(max_stride=3)
    strides = {draw_plan(np.random.default_rng(s), strided, 20, 5, 25).stride for s in range(40)}
    assert strides == {1}
    strides = [draw_plan(np.random.default_rng(s), strided, 0, 5, 25).stride for s in range(300)]
    assert set(strides) == {1, 2, 3}
    # frequencies: 300 draws of P = 1/3 each: within 4 binomial sigma (~33)
    assert all(abs(strides.count(k) - 100) < 33 for k in (1, 2, 3))
    with pytest.raises(ValueError, match="does not fit"):
        draw_plan(rng, strided, 22, 5, 25)
    with pytest.raises(ValueError, match="probability"):
        MotionAugmentConfig(reverse_probability=1.5)
    with pytest.raises(ValueError, match="max_stride"):
        MotionAugmentConfig(max_stride=0)
    assert MotionAugmentConfig.suggested() == MotionAugmentConfig(
        SUGGESTED_REVERSE_PROBABILITY, SUGGESTED_STATIC_PROBABILITY, SUGGESTED_MAX_STRIDE)


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    root = tmp_path_factory.mktemp("motion_aug")
    write_textured_plane_climate(root / "Synth" / "sunny", num_trajectories=2, num_frames=40, size_px=32, seed=5)
    seqs = discover_sequences(root)
    cache = FrameCache(root / "cache", 32, 32, workers=1)
    for s in seqs:
        cache.ensure(s, progress=False)
    return seqs, cache


def test_dataset_serves_the_planned_frames_and_their_ground_truth_targets(synth):
    """Every segment, several epochs: the frames are the cache's frames at the plan's indices (bit-exact,
    photometric augmentation off) and the targets those of the re-ordered ground-truth poses."""
    seqs, cache = synth
    norm = Normalization((0.5, 0.5, 0.5), (0.25, 0.25, 0.25))
    cfg = MotionAugmentConfig(reverse_probability=0.4, static_probability=0.2, max_stride=3)
    ds = SegmentDataset(seqs, cache, norm, seed=3, motion_augment=cfg)
    plain = SegmentDataset(seqs, cache, norm, seed=3)
    kinds = {"plain": 0, "reversed": 0, "static": 0, "strided": 0}
    for epoch in range(4):
        for i, seg in enumerate(ds.segments):
            plan = ds.plan(i, epoch)
            assert plan.frame_indices.shape == (seg.length,)
            frames, targets = ds[(i, epoch)]
            u8 = np.array(cache.open(seqs[seg.sequence_index]))[plan.frame_indices]
            want_frames = norm.apply(torch.from_numpy(u8).permute(0, 3, 1, 2).to(torch.float32) / 255.0)
            assert torch.equal(frames, want_frames)
            want = segment_targets(seqs[seg.sequence_index].T_w_cam[plan.frame_indices])
            np.testing.assert_allclose(targets.numpy(), want, atol=2e-6)  # float32 targets
            if plan.static:
                assert torch.equal(targets, torch.zeros(seg.length - 1, 6))
                kinds["static"] += 1
            elif plan.reversed:
                kinds["reversed"] += 1
            if plan.stride > 1:
                kinds["strided"] += 1
            if plan.is_plain:
                kinds["plain"] += 1
                f0, t0 = plain[(i, epoch)]
                assert torch.equal(f0, frames) and torch.equal(t0, targets)
    assert all(v > 0 for v in kinds.values()), kinds
    # the plan depends on (seed, epoch, index) only
    assert ds.plan(3, 2).frame_indices.tolist() == SegmentDataset(seqs, cache, norm, seed=3,
                                                                  motion_augment=cfg).plan(3, 2).frame_indices.tolist()


def test_train_config_and_cli_carry_the_motion_augmentation(tmp_path):
    from simvo.cli import build_parser
    from simvo.commands.train import _motion_options

    cfg = TrainConfig(data=tmp_path, reverse_probability=0.25, static_probability=0.1, max_stride=3)
    assert cfg.motion_augment() == MotionAugmentConfig.suggested()
    with pytest.raises(ConfigError, match="motion augmentation: reverse_probability"):
        TrainConfig(data=tmp_path, reverse_probability=-0.1)
    parser = build_parser()
    args = parser.parse_args(["train", "--motion-augment", "--static-prob", "0.3"])
    assert _motion_options(args) == {"reverse_probability": SUGGESTED_REVERSE_PROBABILITY,
                                     "static_probability": 0.3, "max_stride": SUGGESTED_MAX_STRIDE}
    assert _motion_options(parser.parse_args(["train"])) == {"reverse_probability": 0.0, "static_probability": 0.0,
                                                             "max_stride": 1}
    # the help states the suggested values (written out there, since the command module must not import torch)
    help_text = " ".join(parser._subparsers._group_actions[0].choices["train"].format_help().split())
    assert (f"time reversal {SUGGESTED_REVERSE_PROBABILITY:g}, static segments {SUGGESTED_STATIC_PROBABILITY:g}, "
            f"frame skipping with strides 1-{SUGGESTED_MAX_STRIDE}") in help_text
