"""Exact optical flow from depth and ground truth, and ``simvo stats --flow`` on Mid-Air-format data."""

from __future__ import annotations

import json

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.cli import main as cli_main
from simvo.data.flow_stats import dataset_flow_stats, format_flow_stats, pair_flow_figures
from simvo.io import midair
from simvo.io.images import write_color_jpeg, write_depth_png
from simvo.sensors.optical_flow import (SKY_DEPTH_M, flow_from_z_depth, pair_flow_summary, pixel_rays,
                                        range_to_z_depth, scale_flow_px, surface_mask)

K64 = geo.intrinsics_from_fov(64, 64, 90.0)


def plane_z_depth(K, T_w_cam, normal_w, offset_m, size_px):
    """Planar z-depth (H, W) of the plane n . X = offset (world frame) seen from camera pose T_w_cam."""
    rays_w = pixel_rays(K, size_px, size_px) @ T_w_cam[:3, :3].T
    s = (offset_m - T_w_cam[:3, 3] @ normal_w) / (rays_w @ normal_w)
    return s  # the camera rays have z = 1, so the ray parameter is the z-depth


def test_sideways_motion_over_a_fronto_parallel_plane_moves_every_pixel_by_f_b_over_z():
    z = np.full((64, 64), 4.0)
    T = geo.se3_from_rt(np.eye(3), [0.1, 0.0, 0.0])  # camera j 0.1 m to the right of camera i
    flow, rot, valid = flow_from_z_depth(z, K64, T)
    assert valid.all()
    np.testing.assert_allclose(flow[..., 0], -32 * 0.1 / 4.0, atol=1e-12)  # the scene moves left
    np.testing.assert_allclose(flow[..., 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(rot, 0.0, atol=1e-12)
    s = pair_flow_summary(flow, rot, valid)
    assert s["median_px"] == pytest.approx(0.8) and s["translation_median_px"] == pytest.approx(0.8)
    assert s["rotation_median_px"] == 0.0 and s["mask_fraction"] == 1.0
    assert scale_flow_px(0.8, 64, 128) == pytest.approx(1.6)


def test_general_motion_over_a_plane_matches_the_plane_homography(rng):
    """Flow of a tilted plane under a random rotation + translation equals the plane-induced homography
    u' ~ K (R - t n^T / d) K^-1 u (Hartley-Zisserman 13.1), computed independently; the rotational part is
    the infinite homography K R K^-1 whatever the depth."""
    T_w_i = np.eye(4)
    T_i_j = geo.pose6_yxz_to_se3(np.concatenate([rng.normal(0, 0.05, 3), rng.normal(0, 0.3, 3)]))
    n = np.array([0.1, -0.2, 1.0])
    n /= np.linalg.norm(n)
    offset = 6.0
    z = plane_z_depth(K64, T_w_i, n, offset, 64)
    flow, rot, valid = flow_from_z_depth(z, K64, T_i_j)
    T_j_i = geo.se3_inverse(T_i_j)
    R, t = T_j_i[:3, :3], T_j_i[:3, 3]
    H = K64 @ (R + np.outer(t, n) / offset) @ np.linalg.inv(K64)  # X_j = R X_i + t, n.X_i = d
    u, v = np.meshgrid(np.arange(64) + 0.5, np.arange(64) + 0.5)
    p = np.stack([u, v, np.ones_like(u)], -1) @ H.T
    want = p[..., :2] / p[..., 2:3] - np.stack([u, v], -1)
    assert valid.all()
    np.testing.assert_allclose(flow, want, atol=1e-9)
    H_inf = K64 @ R @ np.linalg.inv(K64)
    q = np.stack([u, v, np.ones_like(u)], -1) @ H_inf.T
    np.testing.assert_allclose(rot, q[..., :2] / q[..., 2:3] - np.stack([u, v], -1), atol=1e-9)


def test_sky_pixels_are_left_out_of_the_summary():
    """The upper half at the far plane (3 km: sky) has only rotational flow; the summary reads the wall below."""
    z = np.full((64, 64), 4.0)
    z[:32] = 3000.0
    T = geo.se3_from_rt(geo.rot_y(0.01), [0.1, 0.0, 0.0])
    flow, rot, valid = flow_from_z_depth(z, K64, T)
    assert valid.all()
    mask = surface_mask(z, valid)
    assert mask.sum() == 32 * 64 and not mask[:32].any() and SKY_DEPTH_M == 1000.0
    s = pair_flow_summary(flow, rot, mask)
    want = np.median(np.linalg.norm(flow[32:] - rot[32:], axis=-1))
    assert s["mask_fraction"] == 0.5 and s["translation_median_px"] == pytest.approx(want)
    assert s["translation_median_px"] == pytest.approx(0.8, rel=0.02)  # f b / Z, nearly: the rotation is small
    everything = pair_flow_summary(flow, rot, valid)
    assert everything["translation_median_px"] < s["translation_median_px"]


def test_points_behind_the_next_camera_and_bad_depth_are_invalid():
    z = np.full((8, 8), 2.0)
    z[0, 0], z[0, 1], z[0, 2] = np.nan, 0.0, np.inf
    T = geo.se3_from_rt(np.eye(3), [0.0, 0.0, 3.0])  # camera j 3 m ahead: the plane at 2 m is behind it
    flow, _, valid = flow_from_z_depth(z, geo.intrinsics_from_fov(8, 8, 90.0), T)
    assert not valid.any() and np.isnan(flow).all()
    assert pair_flow_summary(flow, flow, valid)["mask_fraction"] == 0.0
    T = geo.se3_from_rt(np.eye(3), [0.0, 0.0, 0.5])
    _, _, valid = flow_from_z_depth(z, geo.intrinsics_from_fov(8, 8, 90.0), T)
    assert valid.sum() == 61 and not valid[0, :3].any()


def test_range_to_z_depth():
    K = geo.intrinsics_from_fov(4, 4, 90.0)  # f = 2, c = 2: pixel (0.5, 0.5) is 1.5 px off in x and y
    z = range_to_z_depth(np.full((4, 4), 10.0), K)
    assert z[0, 0] == pytest.approx(10.0 / np.sqrt(1 + 2 * 0.75 ** 2))
    assert z[1, 1] == pytest.approx(10.0 / np.sqrt(1 + 2 * 0.25 ** 2))
    # round trip through a plane's range
    zz = plane_z_depth(K64, np.eye(4), np.array([0.0, 0.0, 1.0]), 3.0, 64)
    rng_m = zz * np.linalg.norm(pixel_rays(K64, 64, 64), axis=-1)
    np.testing.assert_allclose(range_to_z_depth(rng_m, K64), zz, atol=1e-12)


def test_pair_flow_figures_of_one_flight_from_an_array_a_list_or_a_stream():
    """One flight in memory: the camera steps right by 0.1 m, then 0.2 m, then 0.3 m per frame before a wall
    4 m ahead (0.8, 1.6, 2.4 px at 64 px); an array, a list and a one-pass stream of range frames give the
    same figures, in units of the native width; a stride skips pairs; bad input is one clear error each."""
    from simvo.errors import ConfigError, FormatError

    x_m = np.array([0.0, 0.1, 0.3, 0.6])
    T = np.stack([geo.se3_from_rt(np.eye(3), [x, 0.0, 0.0]) for x in x_m])
    range_m = np.stack([np.full((64, 64), 4.0) * np.linalg.norm(pixel_rays(K64, 64, 64), axis=-1)] * 4)
    figs = pair_flow_figures(range_m, T, K64)
    np.testing.assert_allclose(figs["median_px"] * 64, [0.8, 1.6, 2.4], rtol=1e-9)
    np.testing.assert_allclose(figs["translation_median_px"] * 64, [0.8, 1.6, 2.4], rtol=1e-9)
    np.testing.assert_allclose(figs["rotation_median_px"], 0.0, atol=1e-12)
    np.testing.assert_array_equal(figs["surface_fraction"], 1.0)
    for same in (list(range_m), (d for d in range_m)):
        got = pair_flow_figures(same, T, K64)
        for k, v in figs.items():
            np.testing.assert_array_equal(got[k], v)
    np.testing.assert_array_equal(pair_flow_figures(iter(range_m), T, K64, pair_stride=2)["median_px"],
                                  figs["median_px"][[0, 2]])
    assert pair_flow_figures(range_m[:1], T[:1], K64)["median_px"].shape == (0,)
    with pytest.raises(FormatError, match="3 depth frames for 4 camera poses"):
        pair_flow_figures(range_m[:3], T, K64)
    with pytest.raises(FormatError, match="3 depth frames for 4 camera poses"):
        pair_flow_figures(iter(range_m[:3]), T, K64)
    with pytest.raises(FormatError, match="one size"):
        pair_flow_figures([range_m[0], range_m[1][:32]] + list(range_m[2:]), T, K64)
    with pytest.raises(ConfigError, match="depth kind"):
        pair_flow_figures(range_m, T, K64, depth_kind="disparity")
    with pytest.raises(ConfigError, match="pair stride"):
        pair_flow_figures(range_m, T, K64, pair_stride=0)


def write_sideways_climate(climate_dir, number: int, num_frames: int, step_m: float, wall_m: float,
                           depth: bool, depth_value=None) -> None:
    """A Mid-Air trajectory flying right (NED +y = body right = camera +x) by ``step_m`` per frame,
    level and facing north, before a wall ``wall_m`` ahead: every pixel's z-depth is wall_m (written as
    range, Mid-Air's and simvo's depth definition)."""
    name = midair.trajectory_name(number)
    g = midair.GT_ROWS_PER_FRAME * (num_frames - 1) + 1
    pos = np.zeros((g, 3))
    pos[:, 1] = np.arange(g) * step_m / midair.GT_ROWS_PER_FRAME
    paths = {"color_left": [], **({"depth": []} if depth else {})}
    for j in range(num_frames):
        rel = midair.image_relpath("color_left", name, j)
        write_color_jpeg(climate_dir / rel, np.full((64, 64, 3), 100, np.uint8))
        paths["color_left"].append(rel)
        if depth:
            rel = midair.image_relpath("depth", name, j)
            z = np.full((64, 64), wall_m if depth_value is None else depth_value, np.float64)
            write_depth_png(climate_dir / rel, (z * np.linalg.norm(pixel_rays(K64, 64, 64), axis=-1)).astype(np.float32))
            paths["depth"].append(rel)
    write_level_record(climate_dir, name, pos, paths)


def write_level_record(climate_dir, name: str, pos, paths: dict) -> None:
    """The HDF5 group of a level, north-facing trajectory at ``pos`` ((G, 3) NED, ground-truth rate)
    whose images ``paths`` lists (zero IMU, a constant GPS fix)."""
    dt = 1.0 / midair.GT_RATE_HZ
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(pos), 1))
    vel = np.gradient(pos, dt, axis=0)
    rec = midair.TrajectoryRecord(
        position=pos, velocity=vel, acceleration=np.zeros_like(pos), attitude_wxyz=quat,
        angular_velocity_world=np.zeros_like(pos),
        imu=midair.ImuRecord(np.zeros_like(pos), np.zeros_like(pos), np.zeros((1, 3)), np.zeros((1, 3))),
        gps=midair.GpsRecord(pos[:1], vel[:1], *(np.ones((1, 1)) for _ in range(4)), np.full((1, 1), 10, np.int32)),
        camera_paths=paths)
    midair.write_trajectory(climate_dir, name, rec, overwrite=True)


def test_dataset_flow_stats_measure_each_flight_once_at_every_input_size(tmp_path):
    """Two flights with depth (0.1 and 0.2 m right per frame before a wall 4 m ahead: 0.8 and 1.6 px at 64 px),
    the same flights rendered again as another climate (not counted twice), and one flight without depth."""
    root = tmp_path / "data"
    sunny, cloudy = root / "Synth" / "sunny", root / "Synth" / "cloudy"
    write_sideways_climate(sunny, 0, 5, 0.1, 4.0, depth=True)
    write_sideways_climate(sunny, 1, 5, 0.2, 4.0, depth=True)
    write_sideways_climate(sunny, 2, 5, 0.2, 4.0, depth=False)
    write_sideways_climate(cloudy, 3000, 5, 0.1, 4.0, depth=True)
    doc = dataset_flow_stats(root, input_widths_px=(32, 128))
    assert doc["trajectories"] == ["Synth/cloudy/trajectory_3000", "Synth/sunny/trajectory_0001"]
    assert doc["no_depth"] == ["Synth/sunny/trajectory_0002"] and doc["num_pairs"] == 8
    assert doc["native_width_px"] == [64] and doc["depth_kind"] == "range"
    # 4 pairs at 0.8 px and 4 at 1.6 px (64 px): percentiles by linear interpolation over the 8 values
    at128 = doc["per_input_width"]["128"]["median_px"]
    assert at128["p50"] == pytest.approx(2.4, rel=1e-3) and at128["mean"] == pytest.approx(2.4, rel=1e-3)
    assert at128["p10"] == pytest.approx(1.6, rel=1e-3) and at128["p90"] == pytest.approx(3.2, rel=1e-3)
    at32 = doc["per_input_width"]["32"]
    assert at32["translation_median_px"]["p10"] == pytest.approx(0.4, rel=1e-3)
    assert at32["rotation_median_px"]["p90"] == pytest.approx(0.0, abs=1e-9)
    text = format_flow_stats(doc)
    assert "| 128 | 1.600 | 2.400 | 3.200 | 1.600 | 2.400 | 3.200 | 0.000 |" in text
    assert "1 trajectories have no depth view" in text and "surface (not sky) per pair: median 100%" in text
    # each flight's own figures: 0.8 px per pair (x2 at 128 px) for the cloudy copy of flight 0, 1.6 for flight 1
    own = dataset_flow_stats(root, input_widths_px=(128,), per_trajectory=True)["per_trajectory"]
    assert sorted(own) == doc["trajectories"]
    assert own["Synth/cloudy/trajectory_3000"]["per_input_width"]["128"]["median_px"]["p50"] == pytest.approx(1.6, rel=1e-3)
    assert own["Synth/sunny/trajectory_0001"]["per_input_width"]["128"]["median_px"]["p90"] == pytest.approx(3.2, rel=1e-3)
    assert own["Synth/sunny/trajectory_0001"]["num_pairs"] == 4
    # range files misread as z: depth too large towards the edges, so the flow shrinks there
    as_z = dataset_flow_stats(root, input_widths_px=(128,), depth_kind="z")
    assert as_z["per_input_width"]["128"]["median_px"]["p50"] < 2.4 / 1.05


def test_stats_cli_flow_only_and_no_depth(tmp_path, capsys):
    root = tmp_path / "data"
    write_sideways_climate(root / "Synth" / "sunny", 0, 4, 0.1, 4.0, depth=True)
    out = tmp_path / "flow.json"
    assert cli_main(["stats", "--data", str(root), "--flow-only", "--input-size", "64", "--json", str(out)]) == 0
    assert "| 64 | 0.800 | 0.800 | 0.800 |" in capsys.readouterr().out
    assert json.loads(out.read_text())["per_input_width"]["64"]["median_px"]["p50"] == pytest.approx(0.8, rel=1e-3)
    assert not (root / "simvo_stats.json").exists()
    bare = tmp_path / "bare"
    write_sideways_climate(bare / "Synth" / "sunny", 0, 4, 0.1, 4.0, depth=False)
    assert cli_main(["stats", "--data", str(bare), "--flow"]) == 0
    printed = capsys.readouterr().out
    assert "optical flow: no depth in this dataset" in printed and (bare / "simvo_stats.json").is_file()
    with pytest.raises(SystemExit):
        cli_main(["stats", "--data", str(bare), "--flow", "--input-size", "0"])
    assert "expected comma-separated widths" in capsys.readouterr().err
