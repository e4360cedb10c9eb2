"""Height above the ground from range depth (plane fits tied by the ground truth), and the translation-over-height
targets it gives the training segments."""

from __future__ import annotations

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.data import Normalization, SegmentDataset, discover_sequences, segment_targets
from simvo.data.ground_heights import GROUND_HEIGHT_UNIT_M, ground_heights_for, over_height_factors
from simvo.data.motion_augment import MotionAugmentConfig
from simvo.errors import ConfigError, FormatError
from simvo.io import midair
from simvo.io.images import write_color_jpeg, write_depth_png
from simvo.sensors.ground_plane import flight_ground_heights_m, ground_plane_in_camera
from simvo.sensors.optical_flow import pixel_rays
from simvo.training.trainer import TrainConfig
from test_motion_augment import synth  # noqa: F401  (the fixture: two textured-plane flights, cached)
from test_optical_flow import write_level_record

K64 = geo.intrinsics_from_fov(64, 64, 90.0)
SKY_M = 3000.0


def ground_range(K, size_px: int, height_m: float, R_world_cam: np.ndarray) -> np.ndarray:
    """(H, W) range of a level ground ``height_m`` below a camera of attitude ``R_world_cam`` (world z up;
    camera axes x right, y down, z forward): ``h / (ray . down)`` where the ray points down, sky elsewhere."""
    rays = pixel_rays(K, size_px, size_px)
    rays = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    down_cam = R_world_cam.T @ np.array([0.0, 0.0, -1.0])
    c = rays @ down_cam
    return np.where(c > 1e-3, height_m / np.maximum(c, 1e-3), SKY_M)


# camera axes in a z-up world for a level camera facing +x: x right = -y world, y down = -z, z forward = +x
R_LEVEL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@pytest.mark.parametrize("pitch_deg, roll_deg, size_px", [(0.0, 0.0, 64), (-12.0, 5.0, 64), (8.0, -10.0, 64),
                                                         (8.0, -10.0, 256)])  # 256 px: candidates scored on a sample
def test_plane_fit_gives_the_height_and_the_up_normal_of_a_tilted_camera(pitch_deg, roll_deg, size_px):
    R = R_LEVEL @ geo.rot_x(np.radians(pitch_deg)) @ geo.rot_z(np.radians(roll_deg))
    K = geo.intrinsics_from_fov(size_px, size_px, 90.0)
    d, n = ground_plane_in_camera(ground_range(K, size_px, 3.7, R), K)
    assert d == pytest.approx(3.7, abs=1e-6)
    np.testing.assert_allclose(n, R.T @ np.array([0.0, 0.0, 1.0]), atol=1e-6)  # up, in camera axes


def test_plane_fit_keeps_to_the_ground_beside_a_box():
    """A box face 1.5 m ahead covers a quarter of the lower image: the refits drop it."""
    rng = ground_range(K64, 64, 5.0, R_LEVEL)
    rng[40:, 40:] = 1.5
    d, _ = ground_plane_in_camera(rng, K64)
    assert d == pytest.approx(5.0, abs=0.01)


def test_plane_fit_of_sky_alone_is_none():
    assert ground_plane_in_camera(np.full((64, 64), SKY_M), K64) is None


def test_flight_heights_follow_the_ground_truth_through_frames_that_saw_a_wall():
    """A climb from 2 m by 0.1 m a frame with a yaw turn: frames 3 and 4 fitted a wall (wrong planes),
    frame 5 nothing; every height comes out exact."""
    n = 10
    T = np.stack([geo.se3_from_rt(geo.rot_z(0.05 * i) @ R_LEVEL, [0.3 * i, 0.0, 0.1 * i]) for i in range(n)])
    T = geo.se3_inverse(T[0]) @ T  # the world of camera 0 (KITTI's), as the dataset holds them
    true_h = 2.0 + 0.1 * np.arange(n)
    planes = {}
    for i in range(n):
        R_w_cam = geo.rot_z(0.05 * i) @ R_LEVEL
        planes[i] = ground_plane_in_camera(ground_range(K64, 64, true_h[i], R_w_cam), K64)
    planes[3] = (0.8, np.array([0.0, 0.0, -1.0]))
    planes[4] = (1.1, np.array([0.0, 0.0, -1.0]))
    planes[5] = None
    np.testing.assert_allclose(flight_ground_heights_m(planes, T), true_h, atol=1e-6)
    with pytest.raises(FormatError, match="sees the ground"):
        flight_ground_heights_m({0: None, 1: None}, T[:2])


def write_ground_flight(climate_dir, number: int, num_frames: int, h0_m: float, climb_m_per_frame: float,
                        depth: bool = True) -> None:
    """A level, north-facing Mid-Air trajectory climbing from ``h0_m`` over level ground (range depth of it)."""
    name = midair.trajectory_name(number)
    g = midair.GT_ROWS_PER_FRAME * (num_frames - 1) + 1
    pos = np.zeros((g, 3))
    pos[:, 2] = -climb_m_per_frame * np.arange(g) / midair.GT_ROWS_PER_FRAME  # NED: up is -z
    paths = {"color_left": [], **({"depth": []} if depth else {})}
    rng = np.random.default_rng(number)
    for j in range(num_frames):
        rel = midair.image_relpath("color_left", name, j)
        write_color_jpeg(climate_dir / rel, rng.integers(0, 255, (64, 64, 3), dtype=np.uint8))
        paths["color_left"].append(rel)
        if depth:
            rel = midair.image_relpath("depth", name, j)
            write_depth_png(climate_dir / rel, ground_range(K64, 64, h0_m + climb_m_per_frame * j, R_LEVEL)
                            .astype(np.float32))
            paths["depth"].append(rel)
    write_level_record(climate_dir, name, pos, paths)


def test_ground_heights_of_midair_flights_come_from_their_depth(tmp_path):
    climate = tmp_path / "Synth" / "sunny"
    write_ground_flight(climate, 0, 8, 2.5, 0.2)
    write_ground_flight(climate, 1, 6, 6.0, -0.1)
    seqs = discover_sequences(tmp_path)
    heights = ground_heights_for(seqs)
    # float16 depth: a few mm
    np.testing.assert_allclose(heights[0], 2.5 + 0.2 * np.arange(8), atol=5e-3)
    np.testing.assert_allclose(heights[1], 6.0 - 0.1 * np.arange(6), atol=5e-3)


def test_flights_without_depth_are_one_error_line(tmp_path):
    climate = tmp_path / "Synth" / "sunny"
    write_ground_flight(climate, 0, 6, 2.5, 0.0, depth=False)
    with pytest.raises(FormatError, match=r"no depth view.*simvo generate --views color_left,depth"):
        ground_heights_for(discover_sequences(tmp_path))


def test_over_height_targets_are_the_translation_over_the_height_of_the_frame_each_pair_is_in(synth):
    """Plain, reversed, strided and static segments: rotation as before, translation x unit / h(first frame of
    the pair in the segment), with heights that differ on every frame."""
    seqs, cache = synth
    norm = Normalization((0.5, 0.5, 0.5), (0.25, 0.25, 0.25))
    heights = [1.0 + 0.25 * np.arange(s.num_frames) + k for k, s in enumerate(seqs)]
    cfg = MotionAugmentConfig(reverse_probability=0.4, static_probability=0.2, max_stride=2)
    ds = SegmentDataset(seqs, cache, norm, seed=1, motion_augment=cfg, heights_m=heights)
    seen_reversed = False
    for epoch in range(3):
        for i, seg in enumerate(ds.segments):
            plan = ds.plan(i, epoch)
            _, targets = ds[(i, epoch)]
            want = segment_targets(seqs[seg.sequence_index].T_w_cam[plan.frame_indices])
            h = heights[seg.sequence_index][plan.frame_indices[:-1]]
            want[:, 3:6] *= (GROUND_HEIGHT_UNIT_M / h)[:, None]
            np.testing.assert_allclose(targets.numpy(), want, atol=2e-6)
            seen_reversed |= bool(plan.reversed)
    assert seen_reversed
    with pytest.raises(ValueError, match="one \\(F,\\) array per sequence"):
        SegmentDataset(seqs, cache, norm, heights_m=heights[:1])
    np.testing.assert_allclose(over_height_factors(np.array([0.1, 8.0]), [0, 1]), [GROUND_HEIGHT_UNIT_M / 0.3, 0.5])


def test_translation_target_is_checked_and_fixed_on_resume():
    with pytest.raises(ConfigError, match="--translation-target must be one of metric, ground-height"):
        TrainConfig(translation_target="feet")
    from simvo.training.trainer import _RESUME_FIXED

    assert "translation_target" in _RESUME_FIXED


# ---- a ground-height checkpoint in evaluate and stream -----------------------------------------------------

@pytest.fixture(scope="module")
def ground_height_checkpoints(tmp_path_factory):
    """Two level flights with depth (2.5 m climbing 0.1 m a frame; 6 m) and one tiny SelfAttentionVO saved twice:
    as a metric checkpoint and as a ground-height one (the same weights)."""
    import torch

    from simvo.models import build_model
    from simvo.models.presets import ModelPreset
    from simvo.training.checkpoints import save_checkpoint

    root = tmp_path_factory.mktemp("gh_eval")
    climate = root / "data" / "Synth" / "sunny"
    write_ground_flight(climate, 0, 16, 2.5, 0.1)
    write_ground_flight(climate, 1, 12, 6.0, 0.0)
    tiny = ModelPreset(name="tiny", image_width_px=64, image_height_px=64, channel_multiplier=0.0625,
                       rnn_hidden_size=8, rnn_num_layers=1, attention_layers=1, attention_heads=2, head_hidden_size=8)
    torch.manual_seed(0)
    model = build_model("selfattention", tiny)
    payload = {"model_kind": "selfattention", "preset": tiny.to_dict(), "model_state": model.state_dict(),
               "normalization": Normalization((0.4, 0.5, 0.6), (0.2, 0.25, 0.3)).to_dict(), "epoch": 1}
    metric = save_checkpoint(root / "metric.pt", {**payload, "train_config": {"translation_target": "metric"}})
    gh = save_checkpoint(root / "gh.pt", {**payload, "train_config": {"translation_target": "ground-height"}})
    return root / "data", metric, gh


def _estimated_motions(out, estimator: str, trajectory: str) -> np.ndarray:
    import json

    from simvo.io.poses import read_kitti_poses

    doc = json.loads((out / "metrics.json").read_text())
    path = out / doc["estimators"][estimator]["trajectories"][trajectory]["pose_files"]["kitti"]
    return geo.relative_motions(read_kitti_poses(path).as_matrices())


def test_evaluate_makes_a_ground_height_models_translations_metric_with_the_flights_heights(
        tmp_path, ground_height_checkpoints, one_torch_thread):
    """The same network as a ground-height checkpoint: every pair's rotation as the metric one's, its
    translation times h / 4 m of the pair's first frame; the report says how it was scaled."""
    import json

    from simvo.cli import main

    data, metric, gh = ground_height_checkpoints
    out = tmp_path / "out"
    assert main(["evaluate", "--checkpoint", str(metric), "--checkpoint", str(gh), "--data", str(data), "--out",
                 str(out), "--window", "6", "--overlap", "2", "--lengths", "0.5", "--baselines", "none", "--no-plots",
                 "--motion-clips", "5", "--motion-clips-per-trajectory", "1"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    names = list(doc["estimators"])
    assert any("translation over the height above the ground" in n for n in doc["notes"])
    for traj, h in (("Synth/sunny/trajectory_0000", 2.5 + 0.1 * np.arange(15)),
                    ("Synth/sunny/trajectory_0001", np.full(11, 6.0))):
        m, g = _estimated_motions(out, names[0], traj), _estimated_motions(out, names[1], traj)
        np.testing.assert_allclose(g[:, :3, :3], m[:, :3, :3], atol=1e-6)
        np.testing.assert_allclose(g[:, :3, 3], m[:, :3, 3] * (h / GROUND_HEIGHT_UNIT_M)[:, None], rtol=2e-3,
                                   atol=1e-7)
    diag = doc["motion_diagnostics"]["estimators"]
    assert diag[names[0]]["static_fraction"] == pytest.approx(diag[names[1]]["static_fraction"], rel=0.05)


def test_a_ground_height_model_without_depth_or_height_is_one_error_line(tmp_path, ground_height_checkpoints,
                                                                         capsys):
    from simvo.cli import main

    _, _, gh = ground_height_checkpoints
    plain = tmp_path / "plain"
    write_ground_flight(plain / "Synth" / "sunny", 0, 8, 2.5, 0.0, depth=False)
    assert main(["evaluate", "--checkpoint", str(gh), "--data", str(plain), "--out", str(tmp_path / "o"),
                 "--baselines", "none", "--no-plots", "--lengths", "0.5", "--motion-clips", "none"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no depth view" in err[0]
    traj = plain / "Synth" / "sunny" / "trajectory_0000"
    assert main(["stream", str(traj), "--checkpoint", str(gh), "--out", str(tmp_path / "p.jsonl")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "a video stream carries no height" in err[-1]


def test_train_on_translation_over_height_records_it_refuses_a_resume_to_metric_and_needs_depth(
        tmp_path, tiny_preset, one_torch_thread, capsys):
    """`simvo train --translation-target ground-height` on flights with depth (one epoch, tiny model): the
    checkpoint says so (what evaluate, fly and calibrate_nav read), a resume as metric is refused, and flights
    without depth are one error line."""
    from simvo.cli import main
    from simvo.training import read_checkpoint
    from simvo.training.checkpoints import checkpoint_translation_target

    data = tmp_path / "data"
    for k, (h0, climb) in enumerate([(2.5, 0.1), (4.0, -0.05), (3.0, 0.0)]):
        write_ground_flight(data / "Synth" / "sunny", k, 14, h0, climb)
    args = ["train", "--data", str(data), "--preset", str(tiny_preset), "--loader-workers", "0", "--batch-size", "2",
            "--quiet", "--seed", "1", "--out", str(tmp_path / "run")]
    assert main([*args, "--epochs", "1", "--translation-target", "ground-height"]) == 0
    ck = tmp_path / "run" / "last.pt"
    assert read_checkpoint(ck)["data"]["translation_target"] == "ground-height"
    assert checkpoint_translation_target(ck) == "ground-height"
    capsys.readouterr()
    assert main([*args, "--epochs", "2", "--resume"]) == 2  # metric now: refused
    assert "translation_target: 'ground-height' -> 'metric'" in capsys.readouterr().err
    plain = tmp_path / "plain"
    write_ground_flight(plain / "Synth" / "sunny", 0, 14, 2.5, 0.0, depth=False)
    write_ground_flight(plain / "Synth" / "sunny", 1, 14, 2.5, 0.0, depth=False)
    assert main(["train", "--data", str(plain), "--preset", str(tiny_preset), "--loader-workers", "0", "--quiet",
                 "--epochs", "1", "--out", str(tmp_path / "run2"), "--translation-target", "ground-height"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no depth view" in err[0]


def test_calibrate_nav_measures_a_ground_height_vo_in_heights(ground_height_checkpoints, tmp_path):
    """Its noise file holds sigmas in heights (what the flight stack's source checks); the metric checkpoint's
    stays in metres; flights without depth cannot calibrate a ground-height VO."""
    import shutil

    from simvo.flight.calibration import load_motion_noise, write_motion_noise
    from simvo.jobs.calibrate_nav import calibrate_nav

    data, metric, gh = ground_height_checkpoints
    ck = shutil.copy(gh, tmp_path / "gh.pt")
    noise, pairs = calibrate_nav(ck, data, show_progress=False)
    assert noise.translation_unit == "height" and pairs == 15 + 11
    write_motion_noise(ck, noise, measured_on=str(data), pairs=pairs)
    assert load_motion_noise(ck) == noise
    assert calibrate_nav(metric, data, show_progress=False)[0].translation_unit == "m"
    plain = tmp_path / "plain"
    write_ground_flight(plain / "Synth" / "sunny", 0, 6, 2.5, 0.0, depth=False)
    with pytest.raises(FormatError, match="no depth view"):
        calibrate_nav(ck, plain, show_progress=False)
