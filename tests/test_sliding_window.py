"""Sliding-window inference: the window plan, the keep rule, and eq. 2 composition."""

import numpy as np
import pytest
import torch

from simvo import geometry as geo
from simvo.errors import ConfigError, TrajectoryError
from simvo.inference import (
    ImageFrames,
    TensorFrames,
    Window,
    compose_pose6,
    infer_trajectory,
    plan_windows,
    predict_pose6,
)
from simvo.trajectory import Trajectory


def covered_motions(plan):
    """Global motion indices contributed by each window, in order."""
    return [list(range(w.keep_from, w.stop - 1)) for w in plan]


@pytest.mark.parametrize("n", [2, 5, 29, 30, 31, 44, 45, 46, 100, 301])
@pytest.mark.parametrize("window,overlap", [(30, 15), (30, 1), (30, 29), (7, 3), (2, 1)])
def test_every_motion_comes_from_exactly_one_window(n, window, overlap):
    plan = plan_windows(n, window, overlap)
    flat = [m for ms in covered_motions(plan) for m in ms]
    assert flat == list(range(n - 1))
    stride = window - overlap
    for k, w in enumerate(plan):
        assert w.start == k * stride
        assert w.stop == min(w.start + window, n)
        assert w.num_frames >= 2
        assert w.start <= w.keep_from < w.stop - 1
    assert plan[-1].stop == n
    # only the last window may be shorter than the window length
    assert all(w.num_frames == window for w in plan[:-1])


def test_plan_small_cases():
    assert plan_windows(1) == []
    assert plan_windows(2) == [Window(0, 2, 0)]
    # shorter than one window: a single window of all frames
    assert plan_windows(10) == [Window(0, 10, 0)]
    # exactly one window
    assert plan_windows(30) == [Window(0, 30, 0)]
    # one frame more: a second, short window that adds only the last motion (29 -> 30)
    assert plan_windows(31) == [Window(0, 30, 0), Window(15, 31, 29)]
    assert plan_windows(31)[1].local_keep == slice(14, 15)
    # long: windows every 15 frames, each later one keeps its last 15 motions (local 14..28)
    plan = plan_windows(100)
    assert [w.start for w in plan] == [0, 15, 30, 45, 60, 75]
    assert [w.keep_from for w in plan] == [0, 29, 44, 59, 74, 89]
    assert [w.stop for w in plan] == [30, 45, 60, 75, 90, 100]
    assert all(w.local_keep == slice(14, 29) for w in plan[1:-1])
    assert plan[-1].local_keep == slice(14, 24)


@pytest.mark.parametrize("window,overlap", [(1, 0), (30, 0), (30, 30), (30, -1), (2.5, 1), (30, True)])
def test_bad_window_or_overlap_is_a_config_error(window, overlap):
    with pytest.raises(ConfigError):
        plan_windows(50, window, overlap)


def test_no_frames_is_an_error():
    with pytest.raises(TrajectoryError):
        plan_windows(0)


class IndexedTruthModel(torch.nn.Module):
    """Returns the true motion of each pair: frame i carries i in every pixel, and the model looks
    up ``truth[i]`` for the pair (i, i+1). Records the windows it was called on."""

    def __init__(self, truth_pose6):
        super().__init__()
        self.truth = torch.as_tensor(truth_pose6, dtype=torch.float64)
        self.calls = []

    def forward(self, frames):
        index = frames[:, :, 0, 0, 0].round().long()  # (B, n)
        self.calls.append(index.clone())
        assert torch.all(index[:, 1:] == index[:, :-1] + 1), "frames of a window must be consecutive"
        return self.truth[index[:, :-1]]


class WindowMarkerModel(torch.nn.Module):
    """Returns (window start frame, local motion index, 0, ...) so the test sees which window
    each contributed motion came from."""

    def forward(self, frames):
        b, n = frames.shape[:2]
        start = frames[:, 0, 0, 0, 0].double()
        out = torch.zeros(b, n - 1, 6, dtype=torch.float64)
        out[:, :, 0] = start[:, None]
        out[:, :, 1] = torch.arange(n - 1, dtype=torch.float64)[None]
        return out


def indexed_frames(n, hw=4):
    return TensorFrames(torch.arange(n, dtype=torch.float32)[:, None, None, None].expand(n, 3, hw, hw).clone())


def smooth_truth(rng, n):
    """A random smooth camera trajectory: (n, 4, 4) poses and its (n-1, 6) motions."""
    rel6 = np.concatenate([rng.normal(0, 0.02, (n - 1, 3)), rng.normal([0, 0, 1.0], 0.2, (n - 1, 3))], axis=1)
    T = geo.compose_relative_motions(geo.pose6_yxz_to_se3(rel6))
    return T, rel6


@pytest.mark.parametrize("n", [1, 2, 17, 30, 31, 95])
def test_fake_true_model_composes_to_the_true_trajectory(rng, n):
    T_true, rel6 = smooth_truth(rng, max(n, 2))
    T_true, rel6 = T_true[:n], rel6[: n - 1]
    model = IndexedTruthModel(rel6 if n > 1 else np.zeros((1, 6)))
    ts = np.arange(n) / 25.0
    traj = infer_trajectory(model, indexed_frames(n), ts, window=30, overlap=15)
    assert isinstance(traj, Trajectory) and len(traj) == n
    np.testing.assert_array_equal(traj.timestamps_s, ts)
    # eq. 2 on the true motions is the true trajectory (first pose = identity)
    np.testing.assert_allclose(traj.as_matrices(), T_true, atol=1e-9)
    direct = Trajectory.from_relative(geo.pose6_yxz_to_se3(rel6), ts) if n > 1 else None
    if direct is not None:
        np.testing.assert_allclose(traj.positions_xyz, direct.positions_xyz, atol=1e-12)


def test_each_motion_comes_from_the_earliest_window_and_batches_group_equal_lengths():
    n = 76  # windows [0,30) [15,45) [30,60) [45,75) [60,76)
    pose6 = predict_pose6(WindowMarkerModel(), indexed_frames(n), window=30, overlap=15, batch_windows=3)
    expected = []
    for w in plan_windows(n, 30, 15):
        for m in range(w.keep_from, w.stop - 1):
            expected.append((w.start, m - w.start))
    np.testing.assert_array_equal(pose6[:, :2], np.array(expected, dtype=float))
    model = IndexedTruthModel(np.zeros((n, 6)))
    predict_pose6(model, indexed_frames(n), window=30, overlap=15, batch_windows=3)
    # batches: windows 0-2 (full), window 3 (full, batch limit), window 4 (short, its own batch)
    assert [tuple(c.shape) for c in model.calls] == [(3, 30), (1, 30), (1, 16)]
    assert [c[:, 0].tolist() for c in model.calls] == [[0, 15, 30], [45], [60]]


def test_batch_size_does_not_change_the_result(rng):
    n = 64
    _, rel6 = smooth_truth(rng, n)
    a = predict_pose6(IndexedTruthModel(rel6), indexed_frames(n), batch_windows=1)
    b = predict_pose6(IndexedTruthModel(rel6), indexed_frames(n), batch_windows=16)
    np.testing.assert_array_equal(a, b)


def test_model_is_put_in_eval_mode_and_wrong_shapes_fail():
    class Bad(torch.nn.Module):
        def forward(self, frames):
            return torch.zeros(frames.shape[0], frames.shape[1], 6)  # one motion too many

    m = Bad()
    m.train()
    with pytest.raises(ValueError, match="expected"):
        predict_pose6(m, indexed_frames(10))
    assert not m.training


def test_image_frames_decode_each_image_once_and_corrupt_by_index():
    reads = []

    def read(i):
        reads.append(i)
        return np.full((4, 4, 3), i, np.uint8)

    def corrupt(rgb, index):
        return rgb + 100 if index % 2 else rgb

    def preprocess(rgb):
        return torch.from_numpy(rgb.astype(np.float32)).permute(2, 0, 1)

    src = ImageFrames(list(range(40)), preprocess, corrupt=corrupt, read_image=read, threads=1)
    pose6 = predict_pose6(WindowMarkerModel(), src, window=10, overlap=4, batch_windows=2)
    assert pose6.shape == (39, 6)
    # overlapping frames of consecutive batches are reused, not decoded again
    assert sorted(reads) == list(range(40))
    block = src.load(3, 6)
    assert block[:, 0, 0, 0].tolist() == [103.0, 4.0, 105.0]


def test_compose_pose6_checks_lengths():
    with pytest.raises(TrajectoryError):
        compose_pose6(np.zeros((3, 6)), np.arange(3.0))
    traj = compose_pose6(np.zeros((0, 6)), [0.0])
    assert len(traj) == 1


# ----------------------------------------------------------------------------- corrupted inputs


def test_corruption_specs():
    from simvo.data.augment import AugmentConfig
    from simvo.inference.corruption import parse_corruption

    train = parse_corruption("train")
    cfg = AugmentConfig()
    assert train.spec == "brightness=0.2,contrast=0.3,saturation=0.3,holes=0.3"
    assert train.augment_config() == cfg
    c = parse_corruption(" holes=0.5 , brightness ")
    assert (c.spec, c.brightness_delta, c.contrast, c.hole_probability) == ("brightness=0.2,holes=0.5", 0.2, 0.0, 0.5)
    for bad in ("fog=1", "holes=2", "brightness=x", "holes=0", ""):
        with pytest.raises(ConfigError):
            parse_corruption(bad)


def test_corruptor_is_deterministic_per_trajectory_and_frame(rng):
    from simvo.inference.corruption import make_corruptor, parse_corruption

    img = rng.integers(0, 256, (40, 48, 3), dtype=np.uint8)
    photo = make_corruptor(parse_corruption("brightness=0.3,contrast=0.3,saturation=0.3"), "Env/sunny/trajectory_0001")
    a = photo(img, 0)
    assert a.dtype == np.uint8 and a.shape == img.shape and np.abs(a.astype(int) - img).mean() > 1
    # photometric draws are per trajectory: every frame index gets the same change; a new run too
    np.testing.assert_array_equal(photo(img, 7), a)
    again = make_corruptor(parse_corruption("brightness=0.3,contrast=0.3,saturation=0.3"), "Env/sunny/trajectory_0001")
    np.testing.assert_array_equal(again(img, 3), a)
    other = make_corruptor(parse_corruption("brightness=0.3,contrast=0.3,saturation=0.3"), "Env/sunny/trajectory_0002")
    assert not np.array_equal(other(img, 0), a)
    # holes are per frame, filled with the given colour, and leave the rest untouched
    holes = make_corruptor(parse_corruption("holes=1"), "t", fill_rgb=(1.0, 0.0, 1.0))
    outs = [holes(img, i) for i in range(4)]
    changed = [np.any(o != img, axis=2) for o in outs]
    assert all(c.any() for c in changed) and not np.array_equal(changed[0], changed[1])
    np.testing.assert_array_equal(outs[2][changed[2]], np.broadcast_to([255, 0, 255], (changed[2].sum(), 3)))
    np.testing.assert_array_equal(holes(img, 2), outs[2])
