"""Baselines: zero motion, and the OpenCV classical VO on a ray-cast textured room."""

import cv2
import numpy as np
import pytest

from simvo import geometry as geo
from simvo.baselines import (
    ClassicalVOConfig,
    classical_vo_trajectory,
    run_classical_vo,
    scale_motions,
    zero_motion_trajectory,
)
from simvo.errors import ConfigError

# A closed box around the camera (KITTI camera axes: x right, y down, z forward): floor, ceiling,
# side walls and an end wall, each an (axis, coordinate in metres) plane.
ROOM_PLANES = [(1, 2.0), (1, -3.0), (0, -4.0), (0, 4.0), (2, 14.0)]
W_PX, H_PX = 256, 192
K = np.array([[128.0, 0.0, 128.0], [0.0, 128.0, 96.0], [0.0, 0.0, 1.0]])  # 90 deg horizontal FOV


def textures(rng, size=256):
    out = []
    for _ in ROOM_PLANES:
        t = cv2.GaussianBlur(rng.random((size, size)).astype(np.float32), (0, 0), 2.0)
        out.append(((t - t.min()) / (t.max() - t.min()) * 255).astype(np.float32))
    return out


def render_room(T_w_cam, tex, px_per_m=12.0):
    """Ray-cast the textured room from camera pose ``T_w_cam`` (4, 4): (H, W, 3) uint8 grey RGB."""
    u, v = np.meshgrid(np.arange(W_PX) + 0.5, np.arange(H_PX) + 0.5)
    rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = rays_cam @ T_w_cam[:3, :3].T
    c = T_w_cam[:3, 3]
    best = np.full((H_PX, W_PX), np.inf)
    img = np.zeros((H_PX, W_PX), np.float32)
    for (axis, value), t in zip(ROOM_PLANES, tex):
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (value - c[axis]) / d[..., axis]
        s = np.where(np.isfinite(s) & (s > 1e-6), s, np.inf)
        p = c + np.where(np.isfinite(s), s, 0.0)[..., None] * d
        a, b = [i for i in range(3) if i != axis]
        mx = np.mod(p[..., a] * px_per_m, t.shape[1] - 1).astype(np.float32)
        my = np.mod(p[..., b] * px_per_m, t.shape[0] - 1).astype(np.float32)
        val = cv2.remap(t, mx, my, cv2.INTER_LINEAR)
        nearer = s < best
        img = np.where(nearer, val, img)
        best = np.where(nearer, s, best)
    return np.repeat(np.clip(img, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


def flight(rel6, n):
    rel6 = np.tile(np.asarray(rel6, float), (n - 1, 1))
    return geo.compose_relative_motions(geo.pose6_yxz_to_se3(rel6)), rel6


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.mark.parametrize("rel6", [
    [0.02, 0.0, 0.0, 0.0, 0.0, 0.30],      # forward while turning right (+theta_y: yaw about camera y, down)
    [-0.02, 0.01, 0.0, 0.25, 0.0, 0.10],   # sideways right and a little forward, turning left, pitching
])
def test_classical_vo_recovers_rotation_and_translation_directions(rng, rel6):
    T_true, rel_true = flight(rel6, 10)
    tex = textures(rng)
    frames = [render_room(T, tex) for T in T_true]
    res = run_classical_vo(frames, K)
    assert res.T_rel_unit.shape == (9, 4, 4)
    assert res.status_counts()["essential"] == 9
    assert np.all(res.num_inliers > 100)
    # translation direction: unit vectors close to the truth
    t_est = res.T_rel_unit[:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(t_est, axis=1), 1.0, atol=1e-9)
    cos_t = np.sum(t_est * unit(rel_true[:, 3:]), axis=1)
    assert cos_t.min() > 0.9 and cos_t.mean() > 0.97
    # rotation: same axis and sense, angle within 0.01 rad of the truth
    rv_true = geo.so3_log(geo.euler_yxz_to_rotmat(rel_true[:, :3]))
    rv_est = geo.so3_log(res.T_rel_unit[:, :3, :3])
    assert np.sum(unit(rv_est.mean(0)) * unit(rv_true.mean(0))) > 0.95
    assert np.all(np.abs(np.linalg.norm(rv_est, axis=1) - np.linalg.norm(rv_true, axis=1)) < 0.01)
    assert np.all(np.sign(geo.se3_to_pose6_yxz(res.T_rel_unit)[:, 0]) == np.sign(rel6[0]))


def test_pure_rotation_takes_the_homography_path(rng):
    T_true, rel_true = flight([0.002, 0.0, 0.0, 0.0, 0.0, 0.0], 5)  # 0.1 deg/frame: ~0.26 px of flow
    tex = textures(rng)
    res = run_classical_vo([render_room(T, tex) for T in T_true], K)
    assert res.status == ["rotation_only"] * 4
    rv_est = geo.so3_log(res.T_rel_unit[:, :3, :3])
    np.testing.assert_allclose(rv_est[:, 1], 0.002, atol=1e-3)
    np.testing.assert_array_equal(res.T_rel_unit[:, :3, 3], 0.0)  # no direction known yet


def test_textureless_frames_fall_back_without_crashing(rng):
    tex = textures(rng)
    T_true, _ = flight([0.0, 0.0, 0.0, 0.0, 0.0, 0.3], 6)
    frames = [render_room(T, tex) for T in T_true[:3]] + [np.full((H_PX, W_PX, 3), 128, np.uint8)] * 3
    res = run_classical_vo(frames, K)
    assert res.status[:2] == ["essential", "essential"]
    assert res.status[2:] == ["kept_last"] * 3
    # the previous rotation again and the last direction (held in world axes): the previous motion
    np.testing.assert_array_equal(res.T_rel_unit[2, :3, :3], res.T_rel_unit[1, :3, :3])
    np.testing.assert_allclose(res.T_rel_unit[2], res.T_rel_unit[1], atol=1e-3)
    assert [s.status for s in res.steps[2:]] == ["lost"] * 3
    blank = run_classical_vo([np.zeros((64, 64, 3), np.uint8)] * 3, K)
    assert blank.status == ["zero", "zero"]
    np.testing.assert_array_equal(blank.T_rel_unit, np.broadcast_to(np.eye(4), (2, 4, 4)))


def test_large_images_are_downscaled_with_k(rng):
    T_true, rel_true = flight([0.01, 0.0, 0.0, 0.0, 0.0, 0.3], 4)
    tex = textures(rng)
    frames = [render_room(T, tex) for T in T_true]
    small = run_classical_vo(frames, K, ClassicalVOConfig(max_side_px=128))
    assert small.status_counts()["essential"] == 3
    cos_t = np.sum(small.T_rel_unit[:, :3, 3] * unit(rel_true[:, 3:]), axis=1)
    assert cos_t.min() > 0.9


def test_scale_policies(rng):
    T_gt, rel = flight([0.01, 0.0, 0.0, 0.1, 0.0, 1.0], 8)
    T_gt[:, :3, 3] *= np.linspace(1, 2, 8)[:, None]  # varying speed
    rel_gt = geo.relative_motions(T_gt)
    T_unit = rel_gt.copy()
    T_unit[:, :3, 3] = unit(rel_gt[:, :3, 3])
    oracle, s = scale_motions(T_unit, "oracle", T_gt=T_gt)
    assert s is None
    np.testing.assert_allclose(oracle, rel_gt, atol=1e-12)
    # a constant-speed estimate at 1/3 scale: sim3 finds the factor 3
    T_third = rel_gt.copy()
    T_third[:, :3, 3] /= 3.0
    T_gt_c = geo.compose_relative_motions(rel_gt)
    scaled, s = scale_motions(T_third, "sim3", T_gt=T_gt_c)
    assert s == pytest.approx(3.0, rel=1e-9)
    np.testing.assert_allclose(scaled, rel_gt, atol=1e-9)
    # degenerate (zero steps): unit steps kept, no scale
    zero = np.broadcast_to(np.eye(4), (7, 4, 4))
    out, s = scale_motions(zero, "sim3", T_gt=T_gt)
    assert s is None and np.array_equal(out, zero)
    with pytest.raises(ConfigError):
        scale_motions(T_unit, "magic", T_gt=T_gt)


def test_classical_vo_trajectory_with_oracle_scale_tracks_the_truth(rng):
    T_true, _ = flight([0.01, 0.0, 0.0, 0.05, 0.0, 0.3], 10)
    tex = textures(rng)
    traj, res, s = classical_vo_trajectory([render_room(T, tex) for T in T_true], K, T_true, np.arange(10) / 25.0)
    assert len(traj) == 10 and s is None
    # step lengths are the ground truth's; endpoint within 10 % of the path length
    np.testing.assert_allclose(np.diff(traj.path_lengths_m()), np.linalg.norm(geo.relative_motions(T_true)[:, :3, 3], axis=1))
    path = traj.path_lengths_m()[-1]
    assert np.linalg.norm(traj.positions_xyz[-1] - T_true[-1, :3, 3]) < 0.1 * path


def test_zero_motion():
    traj = zero_motion_trajectory(np.arange(5) / 25.0)
    assert len(traj) == 5
    np.testing.assert_array_equal(traj.as_matrices(), np.broadcast_to(np.eye(4), (5, 4, 4)))


def test_classical_vo_on_real_midair_frames(midair_fixture):
    """Frames 4-8 of the real Mid-Air trajectory (0.8 m and ~0.2 deg per frame, 1024x1024)."""
    from simvo.io import midair
    from simvo.io.images import read_color

    with midair.open_climate(midair_fixture) as climate:
        traj = climate.trajectory("trajectory_3000")
        paths = traj.image_paths()[4:9]
        rel = geo.relative_motions(traj.kitti_poses().as_matrices()[4:9])
    res = run_classical_vo([read_color(p) for p in paths], geo.intrinsics_from_fov(1024, 1024, 90.0))
    assert res.status == ["essential"] * 4
    rot_err_deg = np.degrees(geo.rotation_angle(np.swapaxes(rel[:, :3, :3], 1, 2) @ res.T_rel_unit[:, :3, :3]))
    assert rot_err_deg.max() < 0.1  # measured <= 0.03 deg; plain RANSAC gives 0.43
    cos_t = np.sum(unit(rel[:, :3, 3]) * res.T_rel_unit[:, :3, 3], axis=1)
    assert cos_t.min() > 0.995


# ----------------------------------------------------------------------------- the incremental front end


def angle_deg(a, b):
    a, b = unit(a), unit(b)
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b))))


def projected(rng, R_cur_kf, t_cur_kf, n=300, noise_px=0.0):
    """Points 3-30 m in front of the keyframe camera, projected into it and into the current camera."""
    X = np.stack([rng.uniform(-8, 8, n), rng.uniform(-6, 6, n), rng.uniform(3, 30, n)], 1)
    Xc = X @ R_cur_kf.T + t_cur_kf
    keep = Xc[:, 2] > 0.5
    p0 = (X[keep] @ K.T)[:, :2] / X[keep, 2:3]
    p1 = (Xc[keep] @ K.T)[:, :2] / Xc[keep, 2:3]
    return p0 + rng.normal(0, noise_px, p0.shape), p1 + rng.normal(0, noise_px, p1.shape)


def test_two_view_fits_on_projected_points(rng):
    from simvo.baselines.classical_vo import _normalised, fit_rotation_only, refine_relative_pose

    Ki = np.linalg.inv(K)
    R = geo.so3_exp([0.01, -0.03, 0.005])
    # pure rotation: the rotation-only fit is exact and leaves only the noise
    p0, p1 = projected(rng, R, np.zeros(3), noise_px=0.05)
    Rf, res, inl, cov = fit_rotation_only(_normalised(Ki, p0), _normalised(Ki, p1), 128.0)
    assert np.degrees(geo.rotation_angle(Rf.T @ R)) < 0.01
    assert 0.03 < np.median(res) < 0.1 and inl.mean() > 0.95
    # rotation and a 0.1 m forward-right step: rotation-only leaves the translation's flow; the 5-parameter
    # refinement from a perturbed start recovers both
    c = unit([0.3, 0.0, 1.0]) * 0.1  # displacement kf -> cur in kf axes
    t = -R @ c
    p0, p1 = projected(rng, R, t, noise_px=0.05)
    x0, x1 = _normalised(Ki, p0), _normalised(Ki, p1)
    _, res_rot, _, _ = fit_rotation_only(x0, x1, 128.0)
    assert np.median(res_rot) > 0.2  # 3x the noise's median
    Rr, tr, r, cov_r, cov_d = refine_relative_pose(geo.so3_exp([0.002, 0.0, 0.0]) @ R, unit(t + [0.02, 0.01, 0.0]),
                                                   x0, x1, 128.0)
    assert np.degrees(geo.rotation_angle(Rr.T @ R)) < 0.01
    assert angle_deg(tr, t) < 1.0
    assert 0.0 < np.sqrt(np.trace(cov_d) / 2) < np.radians(1.0) and np.trace(cov_r) > 0


def test_direction_with_known_rotation_resolves_what_the_images_alone_confuse(rng):
    """With the rotation from another sensor held, the translation direction is a linear null vector: exact
    to the noise with the true rotation, pointing forward (cheirality), with an honest sigma; a rotation
    half a degree off shows why the images' own rotation is not enough at short baselines."""
    from simvo.baselines.classical_vo import _normalised, direction_with_known_rotation

    Ki = np.linalg.inv(K)
    R = geo.so3_exp([0.0, 0.02, 0.0])  # yawing right, 1.1 deg since the keyframe
    c = unit([0.2, 0.0, 1.0]) * 0.25  # 0.25 m forward-right (keyframe axes)
    t = -R @ c
    p0, p1 = projected(rng, R, t, noise_px=0.1)
    x0, x1 = _normalised(Ki, p0), _normalised(Ki, p1)
    t_est, sig = direction_with_known_rotation(R, x0, x1, 128.0)
    assert angle_deg(t_est, t) < 1.0  # the sign too: not the antipode
    err = np.radians(angle_deg(t_est, t))
    assert 0.0 < sig < np.radians(2.0) and err < 4.0 * sig
    off = direction_with_known_rotation(geo.so3_exp([0.0, np.radians(0.5), 0.0]) @ R, x0, x1, 128.0)[0]
    assert angle_deg(off, t) > 5.0
    assert direction_with_known_rotation(R, x0[:5], x1[:5], 128.0) is None  # too few points


def test_huber_gauss_newton_reaches_scipys_minimum(rng):
    """The hand-written robust solver (why: speed, its docstring) lands where scipy's least_squares with
    the same Huber loss does, outliers and all, and reports the same modified Jacobian's covariance."""
    from scipy.optimize import least_squares

    from simvo.baselines.classical_vo import _covariance, _normalised, huber_gauss_newton, refine_relative_pose

    Ki = np.linalg.inv(K)
    R = geo.so3_exp([0.004, -0.02, 0.003])
    c = unit([0.2, -0.1, 1.0]) * 0.2
    p0, p1 = projected(rng, R, -R @ c, noise_px=0.1)
    p1[:15] += rng.normal(0.0, 3.0, (15, 2))  # 15 gross outliers
    x0, x1 = _normalised(Ki, p0), _normalised(Ki, p1)

    def res(w):
        y = x0 @ (geo.so3_exp(w) @ R).T
        return (128.0 * (y[:, :2] / y[:, 2:3] - x1[:, :2] / x1[:, 2:3])).ravel()

    ours, J_ours = huber_gauss_newton(res, 3, 0.5)
    ref = least_squares(res, np.zeros(3), loss="huber", f_scale=0.5, x_scale=1.0 / 128.0)
    assert np.degrees(np.linalg.norm(ours - ref.x)) < 1e-4
    cov_ours, cov_ref = _covariance(J_ours, res(ours), 3), _covariance(ref.jac, res(ref.x), 3)
    np.testing.assert_allclose(np.sqrt(np.diag(cov_ours)), np.sqrt(np.diag(cov_ref)), rtol=0.05)
    # the 5-parameter Sampson refinement through it: recovers the direction from a perturbed start
    _, t_est, _, _, cov_d = refine_relative_pose(geo.so3_exp([0.001, 0.0, 0.0]) @ R, unit(-R @ c + [0.05, 0.0, 0.0]),
                                                 x0[15:], x1[15:], 128.0)
    assert angle_deg(t_est, -R @ c) < 1.0 and np.all(np.isfinite(cov_d))


def test_the_front_end_reads_k_with_pixel_corners_at_integers(monkeypatch):
    """MuJoCo renders the optical axis through the image centre, W/2 with pixel corners at integers
    (simvo's K), (W - 1)/2 in OpenCV's pixel-centre coordinates that tracks have. Straight forward
    steps rendered at 256 px in ci_small: with K converted the directions err by under 0.2 deg; with
    K used as given the focus of expansion is half a pixel off (0.2-0.3 deg)."""
    import mujoco

    import simvo.baselines.classical_vo as cv
    from simvo.envs.vonav_v0 import VONavEnv

    env = VONavEnv(nav_source="groundtruth", mission="low_straight", resolution_px=256)
    env.reset(seed=0)
    d, m = env.sim.data, env.bundle.model
    start, quat = d.qpos[0:3].copy(), d.qpos[3:7].copy()
    forward = geo.quat_to_rotmat(quat)[:, 0]

    def render(offset_m):
        d.qpos[0:3], d.qpos[3:7] = start + offset_m * forward, quat
        mujoco.mj_forward(m, d)
        return env._ensure_renderer().render(d, "color_left", color=True, depth=False).color_rgb

    frames = [render(s) for s in (0.0, 0.05, 0.1, 0.2)]
    env.close()
    K256 = geo.intrinsics_from_fov(256, 256, 90.0)

    def errors_deg():
        out = []
        for f in frames[1:]:
            fe = cv.ClassicalFrontEnd(K256, ClassicalVOConfig(keyframe_parallax_mrad=0.0))
            fe.reset(frames[0])
            step = fe.push(f, R_prev_cur_prior=np.eye(3), prior_sigma_rad=1e-6)
            out.append(angle_deg(step.t_dir_kf, [0.0, 0.0, 1.0]))
        return np.array(out)

    converted = errors_deg()
    monkeypatch.setattr(cv.geo, "intrinsics_to_pixel_centres", lambda K: np.array(K, float))
    as_given = errors_deg()
    # measured: 0.12 / 0.07 / 0.03 deg converted, 0.21 / 0.27 / 0.30 deg as given
    assert np.all(converted < 0.2) and np.median(converted) < 0.5 * np.median(as_given), (converted, as_given)


def test_the_keyframe_baseline_is_an_angle_the_same_at_every_resolution(rng):
    """The same slow forward flight read at 256 px and downscaled to 128 px: the keyframe spans (the
    baseline a direction is measured over) agree within 1.5x; a threshold in pixels gave the 256 px
    images half the baseline (7 frames against 11 here), and those directions failed the filter's
    consistency test in closed loop."""
    T, _ = flight([0.0, 0.0, 0.0, 0.0, 0.0, 0.01], 45)
    tex = textures(rng)
    frames = [render_room(t, tex) for t in T]
    spans = {side: np.mean(run_classical_vo(frames, K, ClassicalVOConfig(max_side_px=side)).keyframe_spans())
             for side in (128, 1024)}
    assert 1 / 1.5 < spans[1024] / spans[128] < 1.5, spans
    # in pixels (half the angle at twice the focal length) the span halves
    px = ClassicalVOConfig(max_side_px=1024, keyframe_parallax_mrad=ClassicalVOConfig().keyframe_parallax_mrad / 2)
    assert np.mean(run_classical_vo(frames, K, px).keyframe_spans()) < spans[128] / 1.4


def test_the_horizon_band_keeps_new_corners_off_the_horizon(rng):
    """Given gravity's direction in the camera (the VIO's attitude estimate), no corner is detected on a
    ray within ``horizon_band_deg`` of the horizon, at reset or on re-detection; the band follows the
    camera's pitch; without a direction (the offline baseline) corners are detected there as before."""
    from simvo.baselines import ClassicalFrontEnd
    from simvo.errors import TrajectoryError

    T, _ = flight([0.0, 0.0, 0.0, 0.0, 0.0, 0.02], 6)
    tex = textures(rng)
    frames = [render_room(t, tex) for t in T]
    band = ClassicalVOConfig().horizon_band_deg
    assert band > 0
    for pitch_deg in (0.0, 10.0):  # camera level, then pitched 10 deg nose-down
        R_world_cam = geo.so3_exp([-np.radians(pitch_deg), 0.0, 0.0])  # about x (right): forward tips down
        down_cam = R_world_cam.T @ np.array([0.0, 1.0, 0.0])  # world "down" is the level camera's +y
        assert down_cam[2] > 0 or pitch_deg == 0.0  # nose-down: gravity has a forward part
        # the horizon's image row at the centre column: the ray (0, y, 1) perpendicular to down
        row_horizon = K[1, 2] - 0.5 - K[1, 1] * down_cam[2] / down_cam[1]
        for down in (down_cam, None):
            fe = ClassicalFrontEnd(K, ClassicalVOConfig(min_tracks=10_000))  # re-detect every frame
            fe.reset(frames[0], down_cam=down)
            seen = [fe.pts.copy()]
            for f in frames[1:]:
                fe.push(f, down_cam=down)
                seen.append(fe.pts.copy())
            centre = [p[np.abs(p[:, 0] - (K[0, 2] - 0.5)) < 8] for p in seen]
            near = [np.abs(p[:, 1] - row_horizon) for p in centre]
            half_px = K[1, 1] * np.tan(np.radians(band))  # the band's half-height at the centre column
            if down is None:
                assert any((d < 0.8 * half_px).sum() >= 3 for d in near)
            else:
                assert all(len(d) > 0 and d.min() > 0.9 * half_px for d in near)
                assert len(seen[0]) > 100
    fe = ClassicalFrontEnd(K)
    with pytest.raises(TrajectoryError, match="down_cam"):
        fe.reset(frames[0], down_cam=[0.0, np.nan, 0.0])


def test_the_ground_homography_reads_the_distance_over_the_height(rng):
    """Forward and a little sideways through the room, 2 m above its floor, with the gyroscope's rotation
    held and gravity's direction given: each direction comes with ``|c| / h`` (distance since the
    keyframe over the keyframe's height above the floor) within 5 % of the truth and a sigma that
    covers it, although the side walls and the end wall are in view (points off the plane); without
    gravity's direction there is no ratio."""
    from simvo.baselines import ClassicalFrontEnd
    from simvo.baselines.classical_vo import ground_displacement_over_height

    T, _ = flight([0.002, 0.0, 0.0, 0.0, 0.004, 0.03], 16)  # pitch a little, sideways 4 mm, forward 3 cm
    tex = textures(rng)
    frames = [render_room(t, tex) for t in T]
    R_rel = geo.relative_motions(T)[:, :3, :3]
    h_floor = ROOM_PLANES[0][1]  # the floor, y = +2 m (y down)
    for down in ([0.0, 1.0, 0.0], None):
        fe = ClassicalFrontEnd(K)
        fe.reset(frames[0], down_cam=None if down is None else T[0][:3, :3].T @ down)
        steps = [fe.push(f, R_prev_cur_prior=R, down_cam=None if down is None else Tk[:3, :3].T @ down)
                 for f, R, Tk in zip(frames[1:], R_rel, T[1:])]
        directions = [s for s in steps if s.status == "direction"]
        assert len(directions) >= 2
        if down is None:
            assert all(s.ground_ratio is None for s in directions)
            continue
        for s in directions:
            T_kf = T[s.keyframe_index]
            true = np.linalg.norm(T[s.frame_index][:3, 3] - T_kf[:3, 3]) / (h_floor - T_kf[1, 3])
            assert s.ground_ratio == pytest.approx(true, rel=0.05)
            assert abs(s.ground_ratio - true) < 3 * s.ground_ratio_sigma < 0.2 * true
    # the homography alone: exact rays of floor points and of wall points (off the plane: not inliers)
    pts = np.c_[rng.uniform(-3, 3, 200), np.full(200, 2.0), rng.uniform(2, 12, 200)]
    pts[:50, 0], pts[:50, 1] = 4.0, rng.uniform(-2, 2, 50)  # the right wall
    c = np.array([0.03, -0.01, 0.2])
    R_kf_cur = geo.so3_exp([0.01, -0.02, 0.005])
    x_kf, X_cur = pts / pts[:, 2:3], (pts - c) @ R_kf_cur
    x_cur = X_cur / X_cur[:, 2:3]
    x_cur[:, :2] += rng.normal(0.0, 0.05 / 128.0, (200, 2))  # 0.05 px of tracking noise
    c_over_h, cov, inl = ground_displacement_over_height(R_kf_cur.T, [0.0, 1.0, 0.0], x_kf, x_cur, 128.0)
    assert np.linalg.norm(c_over_h - c / 2.0) < 3 * np.sqrt(np.trace(cov)) < 0.01 * np.linalg.norm(c / 2.0)
    assert inl[50:].mean() > 0.95 and inl[:50].sum() < 10


def test_the_sampson_refinements_analytic_jacobian_is_its_finite_difference(rng, monkeypatch):
    """The 5-parameter refinement's analytic Jacobian (why: speed) equals central differences of its
    residuals, and the refinement lands where the forward-difference solver does."""
    from simvo.baselines import classical_vo as cv

    Ki = np.linalg.inv(K)
    R = geo.so3_exp([0.004, -0.02, 0.003])
    c = unit([0.2, -0.1, 1.0]) * 0.2
    p0, p1 = projected(rng, R, -R @ c, noise_px=0.1)
    x0, x1 = cv._normalised(Ki, p0), cv._normalised(Ki, p1)
    R0, t0 = geo.so3_exp([0.001, 0.0, 0.0]) @ R, unit(-R @ c + [0.05, 0.0, 0.0])
    seen = {}

    def spy(res, n_params, f_scale, **kw):
        seen["res"], seen["jac"] = res, kw["jac"]
        return real(res, n_params, f_scale, **kw)

    real = cv.huber_gauss_newton
    monkeypatch.setattr(cv, "huber_gauss_newton", spy)
    R_a, t_a, _, cov_r_a, cov_d_a = cv.refine_relative_pose(R0, t0, x0, x1, 128.0)
    for p in (np.zeros(5), np.array([0.003, -0.001, 0.002, 0.02, -0.01])):
        r = seen["res"](p)
        J_fd = np.stack([(seen["res"](p + h) - seen["res"](p - h)) / 2e-7 for h in 1e-7 * np.eye(5)], axis=1)
        np.testing.assert_allclose(seen["jac"](p, r), J_fd, atol=1e-5 * np.abs(J_fd).max())

    def forward_differences(res, n_params, f_scale, **kw):
        return real(res, n_params, f_scale)

    monkeypatch.setattr(cv, "huber_gauss_newton", forward_differences)
    R_f, t_f, _, cov_r_f, cov_d_f = cv.refine_relative_pose(R0, t0, x0, x1, 128.0)
    assert np.degrees(geo.rotation_angle(R_a.T @ R_f)) < 1e-4 and angle_deg(t_a, t_f) < 1e-4
    np.testing.assert_allclose(np.diag(cov_d_a), np.diag(cov_d_f), rtol=1e-4)


def test_front_end_with_a_held_rotation_needs_no_essential_matrix(rng, monkeypatch):
    """Given the gyroscope's rotation every frame, the direction is solved with it held on every track (no
    LMedS essential matrix: it took 24 ms of a 40 ms closed-loop frame) and reads the sub-pixel forward
    motion as well as the essential-matrix path does."""
    from simvo.baselines import ClassicalFrontEnd

    T_true, _ = flight([0.001, 0.0, 0.0, 0.0, 0.0, 0.02], 16)
    tex = textures(rng)
    frames = [render_room(T, tex) for T in T_true]
    R_rel = geo.relative_motions(T_true)[:, :3, :3]

    def run(config):
        fe = ClassicalFrontEnd(K, config)
        fe.reset(frames[0])
        return [fe.push(f, R_prev_cur_prior=R) for f, R in zip(frames[1:], R_rel)]

    errors = {}
    for with_e in (False, True):
        calls = []
        real = cv2.findEssentialMat
        monkeypatch.setattr(cv2, "findEssentialMat", lambda *a, **k: calls.append(1) or real(*a, **k))
        steps = run(ClassicalVOConfig(essential_with_prior=with_e))
        monkeypatch.setattr(cv2, "findEssentialMat", real)
        assert bool(calls) == with_e
        directions = [s for s in steps if s.status == "direction"]
        assert len(directions) >= 2
        errors[with_e] = [angle_deg(s.t_dir_kf, geo.se3_relative(T_true[s.keyframe_index], T_true[s.frame_index])[:3, 3])
                          for s in directions]
        assert all(0 < s.dir_sigma_rad < np.radians(10) for s in directions)
    assert max(errors[False]) < 3.0 and max(errors[True]) < 3.0
    # a held rotation the images disagree with (0.3 deg/frame of yaw the camera did not make, a gyroscope
    # gone wrong): its spans give no direction, and the front end counts them
    fe = ClassicalFrontEnd(K, ClassicalVOConfig())
    fe.reset(frames[0])
    wrong = [fe.push(f, R_prev_cur_prior=R @ geo.so3_exp([0.0, np.radians(0.3), 0.0])) for f, R in zip(frames[1:], R_rel)]
    assert not any(s.status == "direction" for s in wrong) and fe.rejected_spans >= 2


def test_a_poor_gyroscope_gives_way_to_the_images_rotation(rng):
    """Forward through the room with the held rotation 0.15 deg off per frame at random, as declared (a
    poor gyroscope: its error bends every direction by ``f sigma / parallax``): weighed against the
    images' own rotation the directions are read within a few degrees; held as it is, they are many
    times worse. With an exact, confident gyroscope the weighing changes nothing."""
    from simvo.baselines import ClassicalFrontEnd

    T, _ = flight([0.001, 0.0, 0.0, 0.0, 0.0, 0.02], 31)
    tex = textures(rng)
    frames = [render_room(t, tex) for t in T]
    R_rel = geo.relative_motions(T)[:, :3, :3]
    sigma = np.radians(0.15)
    noisy = [R @ geo.so3_exp(rng.normal(0.0, sigma, 3)) for R in R_rel]

    def errors(priors, prior_sigma, fuse):
        fe = ClassicalFrontEnd(K, ClassicalVOConfig(fuse_image_rotation=fuse))
        fe.reset(frames[0])
        steps = [fe.push(f, R_prev_cur_prior=R, prior_sigma_rad=prior_sigma) for f, R in zip(frames[1:], priors)]
        d = [s for s in steps if s.status == "direction"]
        assert len(d) >= 3
        return np.array([angle_deg(s.t_dir_kf, geo.se3_relative(T[s.keyframe_index], T[s.frame_index])[:3, 3])
                         for s in d])

    exact = errors(R_rel, 1e-6, True)
    np.testing.assert_allclose(exact, errors(R_rel, 1e-6, False), atol=1e-3)
    fused, held = errors(noisy, sigma, True), errors(noisy, sigma, False)
    # measured: medians 0.26 deg (exact gyroscope), 1.3 deg weighed, 22 deg held
    assert np.median(fused) < 3.0
    assert np.median(held) > 5.0 * np.median(fused)


def test_front_end_keyframes_read_sub_pixel_forward_motion(rng):
    """0.02 m forward per frame in the room (0.1-0.6 px of flow per frame): no pair alone has the parallax,
    so the front end keeps the keyframe and measures the direction over several frames."""
    from simvo.baselines import ClassicalFrontEnd

    T_true, rel = flight([0.001, 0.0, 0.0, 0.0, 0.0, 0.02], 16)  # and a slow right turn, 0.057 deg/frame
    tex = textures(rng)
    frames = [render_room(T, tex) for T in T_true]
    fe = ClassicalFrontEnd(K, ClassicalVOConfig())
    fe.reset(frames[0])
    steps = [fe.push(f) for f in frames[1:]]
    directions = [s for s in steps if s.status == "direction"]
    assert len(directions) >= 2
    assert all(s.frame_index - s.keyframe_index >= 2 for s in directions)  # spans several frames
    # chained: each direction refers to the frame of the previous one
    assert [s.keyframe_index for s in directions[1:]] == [s.frame_index for s in directions[:-1]]
    for s in directions:
        T_kc = geo.se3_relative(T_true[s.keyframe_index], T_true[s.frame_index])
        assert angle_deg(s.t_dir_kf, T_kc[:3, 3]) < 3.0
        assert np.degrees(geo.rotation_angle(T_kc[:3, :3].T @ s.R_kf_cur)) < 0.05
        assert s.new_keyframe and 0 < s.dir_sigma_rad < np.radians(10) and s.parallax_px >= 0.75
    for s in steps:
        true_R = geo.relative_motions(T_true)[s.frame_index - 1, :3, :3]
        err_deg = np.degrees(geo.rotation_angle(true_R.T @ s.R_prev_cur))
        # before the first direction the rotation-only fit absorbs a little of the forward motion; the first
        # direction's frame carries that correction (measured 0.04-0.10 deg), every other frame reads < 0.05
        assert err_deg < (0.15 if s is directions[0] else 0.05)
        assert 0 < s.rot_sigma_rad < np.radians(1.0)
        if s.status == "rotation":
            assert s.t_dir_kf is None and s.R_kf_cur is None and s.keyframe_index is None and s.dir_sigma_rad is None


def test_pure_rotation_test_rejects_rotation_and_keeps_small_translation(rng):
    from simvo.baselines import ClassicalFrontEnd

    tex = textures(rng)
    T_rot, _ = flight([0.005, -0.002, 0.001, 0.0, 0.0, 0.0], 12)  # 0.3 deg/frame, 0.7 px of flow per frame
    fe = ClassicalFrontEnd(K)
    fe.reset(render_room(T_rot[0], tex))
    steps = [fe.push(render_room(T, tex)) for T in T_rot[1:]]
    assert [s.status for s in steps] == ["rotation"] * 11  # no direction out of pure rotation
    R_acc = np.eye(3)
    for s in steps:
        R_acc = R_acc @ s.R_prev_cur
    assert np.degrees(geo.rotation_angle(T_rot[-1, :3, :3].T @ R_acc)) < 0.05
    # the same rotation with a small sideways step (0.01 m/frame): a direction comes out, to the right
    T_mix, _ = flight([0.005, -0.002, 0.001, 0.01, 0.0, 0.0], 12)
    fe.reset(render_room(T_mix[0], tex))
    steps = [fe.push(render_room(T, tex)) for T in T_mix[1:]]
    directions = [s for s in steps if s.status == "direction"]
    assert directions
    for s in directions:
        T_kc = geo.se3_relative(T_mix[s.keyframe_index], T_mix[s.frame_index])
        assert angle_deg(s.t_dir_kf, T_kc[:3, 3]) < 5.0


def test_front_end_api_errors_and_one_implementation(rng):
    from simvo.baselines import ClassicalFrontEnd
    from simvo.errors import TrajectoryError

    with pytest.raises(ConfigError):
        ClassicalFrontEnd(np.eye(2))
    fe = ClassicalFrontEnd(K)
    with pytest.raises(TrajectoryError):
        fe.push(np.zeros((H_PX, W_PX, 3), np.uint8))
    T_true, _ = flight([0.0, 0.0, 0.0, 0.0, 0.0, 0.05], 6)
    tex = textures(rng)
    frames = [render_room(T, tex) for T in T_true]
    fe.reset(frames[0])
    steps = [fe.push(f) for f in frames[1:]]
    with pytest.raises(TrajectoryError):
        fe.push(np.zeros((10, 10, 3), np.uint8))
    res = run_classical_vo(frames, K)  # the offline baseline is the same front end
    assert [s.status for s in res.steps] == [s.status for s in steps]
    np.testing.assert_allclose(np.stack([s.R_prev_cur for s in res.steps]), np.stack([s.R_prev_cur for s in steps]))


#: The issue's targets for the classical front end at 128 px on the low missions (median per-pair
#: translation-direction and rotation errors, t_rel over 10 m with oracle scale); low_straight
#: measured 3.41 deg, 0.070 deg, 2.27 % (module docstring of simvo/baselines/classical_vo.py).
DIR_MEDIAN_BOUND = 4.0
ROT_MEDIAN_BOUND = 0.1
T_REL_BOUND = 5.0


@pytest.mark.slow
def test_classical_front_end_on_a_recorded_low_flight(tmp_path):
    """low_straight flown on ground truth at 128 px and recorded (0.3-0.8 px of translational flow per pair),
    then `simvo evaluate --baselines classical`: the per-pair errors and drift the module docstring reports
    for this flight must meet the issue's targets."""
    import json

    from simvo.cli import main

    rec, out = tmp_path / "rec", tmp_path / "eval"
    assert main(["fly", "low_straight", "--nav", "groundtruth", "--resolution", "128", "--seed", "0",
                 "--record", str(rec), "--out", str(tmp_path / "fly"), "--quiet"]) == 0
    assert main(["evaluate", "--data", str(rec), "--out", str(out), "--baselines", "classical", "--lengths", "10",
                 "--no-plots", "--motion-clips", "0"]) == 0
    est = json.loads((out / "metrics.json").read_text())["estimators"]["classical VO (oracle scale)"]
    pairs, traj = est["pairs"], next(iter(est["trajectories"].values()))
    assert pairs["num_direction_pairs"] > 180 and pairs["num_pairs_without_direction"] == 0
    assert pairs["dir_err_median_deg"] < DIR_MEDIAN_BOUND
    assert pairs["rot_err_median_deg"] < ROT_MEDIAN_BOUND
    assert est["mean"]["t_rel_percent"] < T_REL_BOUND
    assert traj["extra"]["steps"]["essential"] > 180  # the old rotation-only test kept 36 of 206
