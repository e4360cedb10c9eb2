"""Motion diagnostics: clip indices, true motions, the figures, the reference predictors, the driver."""

import math

import numpy as np
import pytest
import torch

from simvo import geometry as geo
from simvo.inference.diagnostics import ClipSource, DiagnosticsOptions, motion_diagnostics, plan_clips
from simvo.metrics import motion_diagnostics as md


def constant_twist_poses(n: int, yaw_per_frame_rad: float, forward_m: float) -> np.ndarray:
    """(n, 4, 4) KITTI-convention poses P_k = M^k, M = rotation about camera y by w and t = (0, 0, v)."""
    M = geo.pose6_yxz_to_se3([yaw_per_frame_rad, 0.0, 0.0, 0.0, 0.0, forward_m])
    return geo.compose_relative_motions(np.repeat(M[None], n - 1, axis=0))


def random_poses(rng, n: int) -> np.ndarray:
    """(n, 4, 4) poses of a wandering camera: random small rotations and mostly forward steps."""
    pose6 = np.column_stack([rng.normal(0, 0.03, (n - 1, 3)), rng.normal([0.02, -0.01, 0.12], 0.03, (n - 1, 3))])
    return geo.compose_relative_motions(geo.pose6_yxz_to_se3(pose6))


def test_clip_frame_indices():
    assert md.clip_frame_indices(10, 4, "moving").tolist() == [10, 11, 12, 13]
    assert md.clip_frame_indices(10, 4, "static").tolist() == [10, 10, 10, 10]
    assert md.clip_frame_indices(10, 4, "reversed").tolist() == [13, 12, 11, 10]
    assert md.clip_frame_indices(10, 4, "stride2").tolist() == [10, 12, 14, 16]
    assert md.clip_span_frames(4) == 7
    with pytest.raises(ValueError, match="unknown clip kind"):
        md.clip_frame_indices(0, 4, "sideways")
    with pytest.raises(ValueError, match="at least 2"):
        md.clip_frame_indices(0, 1, "moving")


def test_clip_starts():
    # 401 frames (a CI flight), 60-frame clips: starts spread over [25, 401 - 25 - 119] = [25, 257]
    assert md.clip_starts(401) == [25, 141, 257]
    assert md.clip_starts(401, clips_per_trajectory=1) == [141]
    assert md.clip_starts(401, clips_per_trajectory=2) == [25, 257]
    # short flight: the edges shrink to fit the 119-frame span; too short: none
    assert md.clip_starts(130) == [5, 6]
    assert md.clip_starts(119) == [0]
    assert md.clip_starts(118) == []
    for n in (119, 130, 200, 401):
        for s in md.clip_starts(n):
            assert 0 <= s and md.clip_frame_indices(s, 60, "stride2")[-1] <= n - 1


def test_true_motions_of_reordered_clips(rng):
    T = random_poses(rng, 40)
    moving = md.clip_true_pose6(T, md.clip_frame_indices(5, 8, "moving"))
    np.testing.assert_allclose(moving, geo.se3_to_pose6_yxz(geo.relative_motions(T[5:13])), atol=1e-12)
    # static: the identity (to the round-off of R^T R)
    np.testing.assert_allclose(md.clip_true_pose6(T, md.clip_frame_indices(5, 8, "static")), np.zeros((7, 6)),
                               atol=1e-15)
    # reversed: the inverses of the moving motions, in reverse order
    rev = md.clip_true_pose6(T, md.clip_frame_indices(5, 8, "reversed"))
    inv = geo.se3_to_pose6_yxz(geo.se3_inverse(geo.pose6_yxz_to_se3(moving))[::-1])
    np.testing.assert_allclose(rev, inv, atol=1e-12)
    # stride 2: each motion is the composition of two recorded ones
    s2 = md.clip_true_pose6(T, md.clip_frame_indices(5, 8, "stride2"))
    M = geo.relative_motions(T)
    np.testing.assert_allclose(s2, geo.se3_to_pose6_yxz(M[5:19:2] @ M[6:20:2]), atol=1e-12)


def clips_of(T, starts, n):
    return md.MotionClips({k: [md.clip_true_pose6(T, md.clip_frame_indices(s, n, k)) for s in starts]
                           for k in md.CLIP_KINDS})


def test_figures_of_the_truth_and_of_the_reference_predictors_on_a_constant_twist():
    """Constant motion M (yaw w per frame about the camera's y, v forward): every figure in closed form."""
    w, v = 0.05, 0.12
    T = constant_twist_poses(120, w, v)
    truth = clips_of(T, [3, 40], 20)
    perfect = md.score_motion_clips(truth, truth)
    assert perfect["num_clips"] == 2 and perfect["num_pairs"] == 38
    assert perfect["static_fraction"] == 0.0
    assert perfect["moving_pred_trans_m"] == pytest.approx(v, abs=1e-12)
    assert perfect["reversed_corr_translation"] == pytest.approx(1.0, abs=1e-12)
    assert perfect["reversed_corr_rotation"] == pytest.approx(1.0, abs=1e-12)
    # reversed: t(inv M) = -R^T t = (v sin w, 0, -v cos w): backward at v cos w
    assert perfect["reversed_true_forward_m"] == pytest.approx(-v * math.cos(w), abs=1e-12)
    # M^2 moves R t + t: |.| = 2 v cos(w / 2)
    assert perfect["stride2_ratio"] == pytest.approx(2 * math.cos(w / 2), abs=1e-12)
    assert perfect["stride2_true_ratio"] == perfect["stride2_ratio"]
    assert md.targets_met(perfect) == {"static_fraction": True, "reversed_corr_translation": True,
                                       "stride2_ratio": True}

    refs = md.reference_predictions(truth)
    zero = md.score_motion_clips(refs[md.ZERO_NAME], truth)
    assert zero["static_fraction"] is None and zero["reversed_corr_translation"] is None
    assert zero["reversed_corr_rotation"] is None and zero["stride2_ratio"] == 0.0
    assert md.targets_met(zero) == {"static_fraction": False, "reversed_corr_translation": False,
                                    "stride2_ratio": False}
    mean = md.score_motion_clips(refs[md.MEAN_NAME], truth)
    assert mean["static_fraction"] == pytest.approx(1.0, abs=1e-12)
    # the mean motion is M itself: against inv(M), translation correlates -cos w, rotation -1
    assert mean["reversed_corr_translation"] == pytest.approx(-math.cos(w), abs=1e-12)
    assert mean["reversed_corr_rotation"] == pytest.approx(-1.0, abs=1e-12)
    assert mean["reversed_pred_forward_m"] == pytest.approx(v, abs=1e-12)
    assert mean["stride2_ratio"] == pytest.approx(1.0, abs=1e-12)
    assert not any(md.targets_met(mean).values())


def test_a_prior_of_any_scale_has_a_static_fraction_of_one(rng):
    T = random_poses(rng, 200)
    truth = clips_of(T, [10, 60], 30)
    prior = md.MotionClips({k: [np.tile([0.0, 0.0, 0.01, 0.0, 0.0, 0.021], (29, 1)) for _ in range(2)]
                            for k in md.CLIP_KINDS})
    fig = md.score_motion_clips(prior, truth)
    assert fig["static_fraction"] == pytest.approx(1.0, abs=1e-12)
    assert fig["reversed_corr_translation"] < -0.9
    assert fig["stride2_ratio"] == pytest.approx(0.021 / fig["moving_true_trans_m"], rel=1e-12)


def test_uncentred_correlation_and_bad_input():
    assert md.uncentred_correlation([[1.0, 2.0]], [[2.0, 4.0]]) == pytest.approx(1.0)
    assert md.uncentred_correlation([[1.0, 2.0]], [[-3.0, -6.0]]) == pytest.approx(-1.0)
    assert md.uncentred_correlation([[1.0, 0.0]], [[0.0, 5.0]]) == 0.0
    assert md.uncentred_correlation([[0.0, 0.0]], [[0.0, 5.0]]) is None
    with pytest.raises(ValueError, match="shapes differ"):
        md.uncentred_correlation([[1.0, 2.0]], [[1.0, 2.0, 3.0]])
    truth = clips_of(constant_twist_poses(50, 0.0, 0.1), [0], 10)
    short = md.MotionClips({k: [m[:-1] for m in truth.motions[k]] for k in md.CLIP_KINDS})
    with pytest.raises(ValueError, match="moving clips"):
        md.score_motion_clips(short, truth)


def test_diagnostics_table():
    fig = {"moving_pred_trans_m": 0.146, "moving_true_trans_m": 0.12, "static_fraction": None,
           "reversed_corr_translation": -0.95, "reversed_corr_rotation": 0.5, "reversed_pred_forward_m": 0.137,
           "stride2_ratio": 1.2}
    table = md.diagnostics_table({"X": fig})
    assert table.splitlines()[2] == "| X | 0.1460 | 0.1200 | - | -0.950 | 0.500 | +0.1370 | 1.200 |"


class BrightnessFlow(torch.nn.Module):
    """A network that reads motion from its input: forward translation = the rise in mean intensity between
    the two frames of each pair (images whose grey level is proportional to the frame index then 'move' by
    that amount). No parameters are learnt; it checks which frames the driver feeds, in which order."""

    def forward(self, frames):  # (B, n, 3, H, W) -> (B, n-1, 6)
        level = frames.mean(dim=(2, 3, 4))
        out = torch.zeros(frames.shape[0], frames.shape[1] - 1, 6, dtype=frames.dtype)
        out[..., 5] = level[:, 1:] - level[:, :-1]
        return out


def test_driver_feeds_the_reordered_frames_and_scores_the_references():
    """Frame k of each flight has grey level k/255 and the camera moves 0.1 m forward per frame; the
    brightness network then predicts exactly the true forward steps (in units of 1/255), so its figures are
    the truth's: static 0, reversed +1, stride 2 twice the moving clips'."""
    from simvo.training.checkpoints import LoadedModel

    n = 140
    T = constant_twist_poses(n, 0.0, 0.1)
    sources = [ClipSource("a", [f"a/{k}" for k in range(n)], T), ClipSource("b", [f"b/{k}" for k in range(n)], T)]

    def read_image(path):
        return np.full((8, 8, 3), int(path.split("/")[1]), np.uint8)

    def preprocess(rgb):
        return torch.from_numpy(rgb).permute(2, 0, 1).to(torch.float32)

    opts = DiagnosticsOptions(clip_frames=40, clips_per_trajectory=2, window_frames=10, overlap_frames=4)
    assert plan_clips(sources, opts) == [(0, 25), (0, 36), (1, 25), (1, 36)]
    lm = LoadedModel("Brightness", BrightnessFlow(), None, preprocess, {})
    doc = motion_diagnostics([lm], sources, opts, read_image=read_image)
    assert doc["clips"][1] == {"trajectory": "a", "start_frame": 36}
    assert list(doc["estimators"]) == ["Brightness", md.ZERO_NAME, md.MEAN_NAME]
    b = doc["estimators"]["Brightness"]
    assert b["moving_pred_trans_m"] == pytest.approx(1.0) and b["moving_true_trans_m"] == pytest.approx(0.1)
    assert b["static_fraction"] == 0.0
    assert b["reversed_corr_translation"] == pytest.approx(1.0)
    assert b["reversed_pred_forward_m"] == pytest.approx(-1.0)
    assert b["stride2_pred_trans_m"] == pytest.approx(2.0)
    assert doc["estimators"][md.MEAN_NAME]["static_fraction"] == pytest.approx(1.0)
    assert doc["estimators"][md.MEAN_NAME]["reversed_corr_translation"] == pytest.approx(-1.0)
    assert doc["estimators"][md.ZERO_NAME]["stride2_ratio"] == 0.0
    short = motion_diagnostics([lm], [ClipSource("c", ["c/0"] * 50, T[:50])], opts, read_image=read_image)
    assert short["estimators"] == {} and "79 frames" in short["note"]
