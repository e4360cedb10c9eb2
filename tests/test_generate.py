"""simvo generate end to end: analytic render goldens, ground truth that matches the pixels,
determinism, sensor agreement, resumability and clear failures."""

from __future__ import annotations

import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from simvo import geometry as geo
from simvo.errors import ConfigError, FormatError
from simvo.jobs.generate import Job, fly, generate, plan_jobs, run_job
from simvo.io import images, midair
from simvo.sensors import camera
from simvo.sim.render import OffscreenRenderer
from simvo.sim.scene import SCENES_DIR

SIZE = 64

SHORT_FLIGHT = textwrap.dedent("""
    name: test_short
    type: waypoints
    scene: ci_small
    yaw: {mode: velocity}
    max_accel_mps2: 4.0
    waypoints:
      - {position_m: [-14.0, -8.0, 2.0]}
      - {position_m: [-9.0, -9.0, 2.5], speed_mps: 4.0}
      - {position_m: [-5.0, -7.0, 3.0], speed_mps: 4.0}
""")

RANDOM_FLIGHT = textwrap.dedent("""
    name: test_random
    type: random
    scene: ci_small
    duration_s: 8.0
    climb_rate_mps: 4.0
    speed_mps: [3.0, 5.0]
    altitude_agl_m: [13.0, 16.0]
    turn_rate_deg_s: [-30.0, 30.0]
    maneuver_s: [1.0, 2.0]
    boundary_margin_m: 6.0
""")


@pytest.fixture(scope="module")
def flight_yaml(tmp_path_factory):
    d = tmp_path_factory.mktemp("flights")
    (d / "short.yaml").write_text(SHORT_FLIGHT)
    (d / "random.yaml").write_text(RANDOM_FLIGHT)
    return d


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, flight_yaml):
    out = tmp_path_factory.mktemp("data")
    jobs = plan_jobs(scene="ci_small", flights=[str(flight_yaml / "short.yaml")], climates=["sunny", "foggy"],
                     count=1, seed=3, resolution_px=SIZE, views="all", out_root=out)
    results = generate(jobs, show_progress=False)
    assert [r.status for r in results] == ["written", "written"], [r.message for r in results]
    return out


# ----------------------------------------------------------------------------- analytic goldens

GOLDEN_XML = """
<mujoco>
  <include file="{drone}"/>
  <visual><global offwidth="64" offheight="64"/><quality shadowsize="0" offsamples="0"/></visual>
  <worldbody>
    <light pos="0 0 50" dir="0 0 -1" directional="true"/>
    <geom name="wall" type="plane" pos="{wall_x} 0 0" zaxis="{zaxis}" size="200 200 0.1" rgba="0.5 0.5 0.5 1"/>
    <geom name="marker" type="sphere" pos="{mx} {my} {mz}" size="0.5" rgba="1 0 0 1" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
"""


def _golden_model(wall_x, marker, wall_normal=(-1.0, 0.0, 0.0)):
    xml = GOLDEN_XML.format(drone=SCENES_DIR / "drone" / "drone.xml", wall_x=wall_x, mx=marker[0], my=marker[1],
                            mz=marker[2], zaxis=" ".join(map(str, wall_normal)))
    return mujoco.MjModel.from_xml_string(xml)


def test_plane_at_known_distance_renders_that_depth():
    model = _golden_model(wall_x=12.0, marker=(50, 50, 50))
    data = mujoco.MjData(model)
    data.qpos[:3] = [2.0, 0.0, 1.0]  # 10 m in front of the wall, level, facing +x
    data.qpos[3:7] = [1, 0, 0, 0]
    mujoco.mj_forward(model, data)
    with OffscreenRenderer(model, SIZE, SIZE) as r:
        depth = r.render(data, "color_left", color=False, depth=True).depth_m
    # planar depth of a fronto-parallel plane is constant: 10 m everywhere
    np.testing.assert_allclose(depth, 10.0, rtol=1e-4)


def test_depth_files_hold_range_on_a_plane_at_an_angle(tmp_path):
    """A plane at an angle: the renderer's z and the written range match the ray-plane intersection
    at every pixel, and range / z reaches sqrt(3) at the corners of the 90 degree image."""
    normal = np.array([-1.0, -0.4, 0.25])  # faces the camera, turned about z and tilted
    model = _golden_model(wall_x=12.0, marker=(50, 50, 50), wall_normal=normal)
    data = mujoco.MjData(model)
    cam_zup = np.array([2.0, 0.0, 1.0])
    data.qpos[:3] = cam_zup  # level, facing +x (camera z = world +x, x = world -y, y = world -z)
    data.qpos[3:7] = [1, 0, 0, 0]
    mujoco.mj_forward(model, data)
    with OffscreenRenderer(model, SIZE, SIZE) as r:
        z_rendered = r.render(data, "color_left", color=False, depth=True).depth_m
    K = geo.intrinsics_from_fov(SIZE, SIZE, 90.0)
    u, v = np.meshgrid(np.arange(SIZE) + 0.5, np.arange(SIZE) + 0.5)
    ray_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)  # z = 1
    ray_world = np.stack([ray_cam[..., 2], -ray_cam[..., 0], -ray_cam[..., 1]], -1)
    n = normal / np.linalg.norm(normal)
    t = (n @ (np.array([12.0, 0.0, 0.0]) - cam_zup)) / (ray_world @ n)  # ray parameter = z-depth
    z_true, range_true = t, t * np.linalg.norm(ray_cam, axis=-1)
    np.testing.assert_allclose(z_rendered, z_true, rtol=2e-4)
    range_m = camera.range_from_zdepth(z_rendered, K)
    images.write_depth_png(tmp_path / "d.PNG", range_m)
    back = images.read_depth(tmp_path / "d.PNG")
    np.testing.assert_allclose(back, range_true, rtol=1e-3)  # float16 keeps 11 bits
    corners = (slice(None, None, SIZE - 1),) * 2
    ratio = back[corners] / z_rendered[corners]
    # pixel-centre corners of a 64 px image: sqrt(1 + 2 (31.5/32)^2) = 1.7141 (sqrt(3) at the image corners)
    np.testing.assert_allclose(ratio, np.sqrt(1 + 2 * (31.5 / 32) ** 2), rtol=1e-3)
    np.testing.assert_allclose(camera.zdepth_from_range(back, K), z_rendered, rtol=1e-3)
    print("max range/z ratio", float((back / z_rendered).max()), "max |range err| rel",
          float(np.abs(back / range_true - 1).max()), "max |z err| rel", float(np.abs(z_rendered / z_true - 1).max()))


def test_marker_appears_where_K_and_the_ground_truth_pose_predict(rng):
    marker_zup = np.array([8.0, -1.5, 2.5])
    model = _golden_model(wall_x=30.0, marker=marker_zup)
    data = mujoco.MjData(model)
    K = geo.intrinsics_from_fov(SIZE, SIZE, 90.0)
    with OffscreenRenderer(model, SIZE, SIZE) as r:
        for _ in range(5):
            p = np.array([0.0, 0.0, 2.0]) + rng.normal(0, 0.5, 3)
            R = geo.rot_z(rng.uniform(-0.3, 0.3)) @ geo.rot_y(rng.uniform(-0.2, 0.2)) @ geo.rot_x(rng.uniform(-0.3, 0.3))
            data.qpos[:3] = p
            data.qpos[3:7] = geo.rotmat_to_quat(R)
            mujoco.mj_forward(model, data)
            rgb = r.render(data, "color_left").color_rgb.astype(float)
            red = (rgb[..., 0] > rgb[..., 1] + 50) & (rgb[..., 0] > rgb[..., 2] + 50)
            assert red.sum() >= 5
            vs, us = np.nonzero(red)
            observed = np.array([us.mean() + 0.5, vs.mean() + 0.5])
            # prediction through the Mid-Air frames: z-up/FLU -> NED/FRD -> body->camera -> K
            R_ned, p_ned = geo.zup_flu_to_ned_frd(R, p)
            T_w_cam = geo.body_to_camera_poses(geo.se3_from_rt(R_ned, p_ned))
            uv, z = geo.project_points(K, geo.se3_inverse(T_w_cam), (geo.R_NED_ZUP @ marker_zup)[None])
            assert z[0] > 0
            np.testing.assert_allclose(observed, uv[0], atol=0.75)


# ----------------------------------------------------------------------------- the dataset


@pytest.mark.slow
def test_dataset_reads_back_with_every_view(dataset):
    for climate in ("sunny", "foggy"):
        with midair.open_climate(dataset / "ci_small" / climate) as c:
            name = f"trajectory_{midair.trajectory_name(0 if climate == 'sunny' else 2000)[-4:]}"
            t = c.trajectory(name)
            f, g = t.num_frames, t.num_gt_rows
            assert g == 4 * (f - 1) + 1 and f > 30
            assert set(t.views) == set(midair.VIEW_EXTENSIONS)
            np.testing.assert_array_equal(t.camera_local_position("color_right"), [0, 1, 0])
            img = images.read_color(t.image_paths("color_left")[0])
            assert img.shape == (SIZE, SIZE, 3)
            seg = images.read_label_png(t.image_paths("segmentation")[0])
            assert len(np.unique(seg)) >= 2
    # the same flight under both climates, different pixels
    a = midair.open_climate(dataset / "ci_small" / "sunny").trajectory(0)
    b = midair.open_climate(dataset / "ci_small" / "foggy").trajectory(2000)
    np.testing.assert_array_equal(a.read_record().position, b.read_record().position)
    assert a.image_paths()[5].read_bytes() != b.image_paths()[5].read_bytes()


def test_disparity_times_z_is_512_px_m_at_any_resolution(dataset):
    """Disparity files are at Mid-Air's 1024 px scale (f = 512 px, B = 1 m) at 64 px too:
    disparity x z = f B at every pixel, z from the depth file's range."""
    t = midair.open_climate(dataset / "ci_small" / "sunny").trajectory(0)
    K = geo.intrinsics_from_fov(SIZE, SIZE, 90.0)
    residuals = []
    for i in (0, t.num_frames // 2, t.num_frames - 1):
        z = camera.zdepth_from_range(images.read_depth(t.image_paths("depth")[i]), K)
        disp = images.read_disparity(t.image_paths("stereo_disparity")[i])
        residuals.append(np.abs(disp * z / (midair.DISPARITY_FOCAL_PX * 1.0) - 1.0).max())
        # the native-resolution disparity that matches left to right pixels is W / 1024 of it
        np.testing.assert_allclose(disp * SIZE / 1024 * z, K[0, 0] * 1.0, rtol=2e-3)
    print("max |disparity z / 512 - 1|", max(residuals))
    assert max(residuals) < 2e-3  # two float16 roundings (4.9e-4 each) and the conversion


def _client_read(climate_dir, traj):
    """Read one trajectory as a public Mid-Air client would, from the formats alone (h5py, OpenCV,
    numpy; nothing of simvo): path strings from camera_data, PNG bits viewed as float16, the FAQ's
    range -> z conversion with f = W/2 and the centre at W/2 (pixel centres at +0.5), and
    M4Depth's disparity -> depth, z = 512 / disparity."""
    import cv2
    import h5py

    with h5py.File(climate_dir / "sensor_records.hdf5", "r") as f:
        names = list(f.keys())
        cams = f[traj]["camera_data"]
        paths = {view: [p.decode("utf-8") if isinstance(p, bytes) else p for p in cams[view][()]] for view in cams}
        pos = f[traj]["groundtruth"]["position"][()]
    frames = []
    for rel_depth, rel_disp in list(zip(paths["depth"], paths["stereo_disparity"]))[::40]:
        d = cv2.imread(str(climate_dir / rel_depth), cv2.IMREAD_UNCHANGED).view(np.float16).astype(np.float64)
        disp = cv2.imread(str(climate_dir / rel_disp), cv2.IMREAD_UNCHANGED).view(np.float16).astype(np.float64)
        h, w = d.shape
        f_px, cx, cy = w / 2.0, w / 2.0, h / 2.0
        uu, vv = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        z_from_depth = d * f_px / np.sqrt((uu - cx) ** 2 + (vv - cy) ** 2 + f_px ** 2)
        frames.append((z_from_depth, 512.0 / disp))
    return names, paths, pos, frames


def test_a_public_client_reads_our_depth_and_disparity_right(dataset):
    climate = dataset / "ci_small" / "sunny"
    names, paths, pos, frames = _client_read(climate, "trajectory_0000")
    assert names == ["trajectory_0000"]
    assert paths["depth"][3] == "depth/trajectory_0000/000003.PNG"
    assert paths["color_left"][3] == "color_left/trajectory_0000/000003.JPEG"
    assert all((climate / p).is_file() for view in paths for p in paths[view])
    assert len(pos) == 4 * (len(paths["color_left"]) - 1) + 1
    worst = 0.0
    for z_depth, z_disp in frames:
        rel = np.abs(z_depth / z_disp - 1.0)
        worst = max(worst, float(rel.max()))
    print("client: max |z(depth) / z(disparity) - 1|", worst)
    # z-depth written as range would disagree by up to 1.7x at the corners; disparity at the
    # native 64 px scale would read 16x too far
    assert worst < 2e-3


def test_ground_truth_matches_pixels(tmp_path, flight_yaml):
    """Warping frame i into i+1 with depth and the recorded pose beats no warp by a wide margin."""
    size = 128
    jobs = plan_jobs(scene="ci_small", flights=[str(flight_yaml / "short.yaml")], climates=["sunny"], count=1,
                     seed=0, resolution_px=size, views="color_left,depth", out_root=tmp_path)
    assert generate(jobs, show_progress=False)[0].status == "written"
    t = midair.open_climate(tmp_path / "ci_small" / "sunny").trajectory(0)
    P = t.kitti_poses().as_matrices()
    K = geo.intrinsics_from_fov(size, size, 90.0)
    color, depth = t.image_paths("color_left"), t.image_paths("depth")
    ratios, shifted = [], []
    for i in range(10, t.num_frames - 2, 6):
        src = images.read_color(color[i]).astype(np.float32)
        tgt = images.read_color(color[i + 1]).astype(np.float32)
        depth_tgt = camera.zdepth_from_range(images.read_depth(depth[i + 1]), K)  # files hold range
        errors = {}
        for name, T_src_tgt in (("true", geo.se3_inverse(P[i]) @ P[i + 1]),
                                ("late", geo.se3_inverse(P[i + 1]) @ P[i + 2])):
            warped, valid = camera.warp_to_target(src, depth_tgt, K, T_src_tgt)
            valid &= depth_tgt < 200.0  # surfaces only: the sky matches either way and dilutes both errors
            errors[name] = np.abs(warped - tgt)[valid].mean()
        ratios.append(np.abs(src - tgt)[valid].mean() / errors["true"])
        shifted.append(errors["late"] / errors["true"])
    print("no-warp / warp error ratios", np.round(ratios, 2), "median", np.median(ratios))
    # measured at 128 px on ci_small: median ratio about 3.5 (JPEG and bilinear resampling bound it)
    assert np.median(ratios) > 2.5, ratios
    # the recorded pose of this frame pair explains the pixels better than the next pair's pose
    assert np.median(shifted) > 1.0, shifted


def test_velocities_and_imu_agree_with_physics(dataset, flight_yaml):
    t = midair.open_climate(dataset / "ci_small" / "sunny").trajectory(0)
    rec = t.read_record()
    job = Job("ci_small", str(flight_yaml / "short.yaml"), 0, "sunny", 3, SIZE, ("color_left",), str(dataset))
    _, flight = fly(job)
    g = rec.position.shape[0]
    # finite-difference velocity vs the simulator's own velocity, rotated into the Mid-Air world
    R_W_zup = flight.gt.T_start_zup[:3, :3].T
    v_true = flight.record.velocity_xyz[:g] @ R_W_zup.T
    assert np.abs(rec.velocity[1:-1] - v_true[1:-1]).max() < 0.02
    # accelerometer minus the noise-free specific force is the bias plus white noise
    R = midair.open_climate(dataset / "ci_small" / "sunny").trajectory(0).groundtruth("imu").trajectory.rotmats
    f_body = np.einsum("nji,nj->ni", R, rec.acceleration - [0, 0, 9.81])
    resid = rec.imu.accelerometer - f_body - flight.imu.acc_bias[:g]
    assert resid.std() < 3 * 0.2  # the largest noise std the Mid-Air model draws is 0.2 m/s^2
    np.testing.assert_allclose(resid.std(), np.std(flight.imu.accelerometer[:g] - f_body - flight.imu.acc_bias[:g]))


@pytest.mark.slow
def test_same_seed_same_files_different_seed_different_flight(tmp_path, flight_yaml):
    spec = str(flight_yaml / "random.yaml")
    outs = []
    for name, seed in (("a", 11), ("b", 11), ("c", 12)):
        jobs = plan_jobs(scene="ci_small", flights=[spec], climates=["sunny"], count=1, seed=seed,
                         resolution_px=16, views="color_left", out_root=tmp_path / name)
        assert generate(jobs, show_progress=False)[0].status == "written"
        outs.append(midair.open_climate(tmp_path / name / "ci_small" / "sunny").trajectory(0))
    a, b, c = outs
    ra, rb, rc = a.read_record(), b.read_record(), c.read_record()
    for key in ("position", "attitude_wxyz", "angular_velocity_world"):
        np.testing.assert_array_equal(getattr(ra, key), getattr(rb, key))
    np.testing.assert_array_equal(ra.imu.accelerometer, rb.imu.accelerometer)
    assert [p.read_bytes() for p in a.image_paths()] == [p.read_bytes() for p in b.image_paths()]
    n = min(len(ra.position), len(rc.position))
    assert np.abs(ra.position[:n] - rc.position[:n]).max() > 0.5


def test_rerun_skips_complete_and_cleans_leftovers(tmp_path, flight_yaml):
    jobs = plan_jobs(scene="ci_small", flights=[str(flight_yaml / "short.yaml")], climates=["sunny"], count=1, seed=0,
                     resolution_px=32, views="color_left,depth", out_root=tmp_path)
    climate = tmp_path / "ci_small" / "sunny"
    # what a killed run leaves: a half-written hidden image folder and no HDF5 group
    stale = climate / "color_left" / ".trajectory_0000.tmp-999"
    stale.mkdir(parents=True)
    (stale / "000000.JPEG").write_bytes(b"partial")
    (climate / "color_left" / "trajectory_0000").mkdir()
    assert generate(jobs, show_progress=False)[0].status == "written"
    assert generate(jobs, show_progress=False)[0].status == "skipped"
    t = midair.open_climate(climate).trajectory(0)
    assert all(p.is_file() for p in t.image_paths("depth"))
    assert len(list((climate / "color_left" / "trajectory_0000").iterdir())) == t.num_frames


@pytest.mark.slow
def test_rerun_re_renders_trajectories_whose_images_are_incomplete(tmp_path, flight_yaml, capsys):
    """Integrity on resume: a listed trajectory is skipped only with every image file there (count,
    size); else it is re-rendered, saying why, to the same bytes. The finished file is self-contained."""
    import h5py

    jobs = plan_jobs(scene="ci_small", flights=[str(flight_yaml / "short.yaml")], climates=["sunny"], count=2, seed=0,
                     resolution_px=32, views="color_left,depth", out_root=tmp_path)
    generate(jobs, show_progress=False)
    climate = tmp_path / "ci_small" / "sunny"
    with h5py.File(climate / midair.SENSOR_RECORDS, "r") as f:
        names = []
        f.visititems(lambda n, o: names.append(n))
    assert {"trajectory_0000/groundtruth/position", "trajectory_0001/groundtruth/position"} <= set(names)
    good = {p: p.read_bytes() for p in sorted(climate.rglob("*.*G"))}
    (climate / "color_left" / "trajectory_0000" / "000004.JPEG").unlink()
    depth = climate / "depth" / "trajectory_0001" / "000002.PNG"
    depth.write_bytes(depth.read_bytes()[:-10])  # truncated: same count, fewer bytes
    from simvo.cli import main

    assert main(["generate", "--flight", str(flight_yaml / "short.yaml"), "--count", "2", "--climates", "sunny",
                 "--resolution", "32", "--views", "color_left,depth", "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("re-rendering") and "color_left/trajectory_0000 misses 1 of" in out[0]
    assert "depth/trajectory_0001 holds" in out[1] and "bytes" in out[1]
    assert sum(line.startswith("wrote") and "re-rendered" in line for line in out) == 2
    assert {p: p.read_bytes() for p in sorted(climate.rglob("*.*G"))} == good
    assert [r.status for r in generate(jobs, show_progress=False)] == ["skipped", "skipped"]
    assert midair.is_self_contained(climate)


def test_collision_is_reported_and_nothing_written(tmp_path):
    spec = tmp_path / "crash.yaml"
    spec.write_text(SHORT_FLIGHT.replace("[-5.0, -7.0, 3.0]", "[-5.0, -7.0, -2.0]").replace("test_short", "crash"))
    jobs = plan_jobs(scene="ci_small", flights=[str(spec)], climates=["sunny"], count=1, seed=0,
                     resolution_px=32, views="color_left", out_root=tmp_path / "out")
    res = generate(jobs, show_progress=False)[0]
    assert res.status == "failed" and ("touched" in res.message or "collision" in res.message.lower()
                                       or "ground" in res.message), res.message
    assert not (tmp_path / "out" / "ci_small" / "sunny" / midair.SENSOR_RECORDS).exists()
    assert not list((tmp_path / "out").rglob("*.JPEG"))


def test_job_planning_and_bad_options():
    two = ["ci_small_short", "ci_explore"]
    jobs = plan_jobs(scene="ci_small", flights=two, climates=["sunny", "cloudy", "winter"], count=2, seed=5,
                     resolution_px=64, views="color_left", out_root="/x")
    assert len(jobs) == 12
    assert sorted({j.number for j in jobs}) == [0, 1, 2, 3, 3000, 3001, 3002, 3003, 6000, 6001, 6002, 6003]
    shard = plan_jobs(scene="ci_small", flights=two, climates=["sunny"], count=2, seed=5, resolution_px=64,
                      views="color_left", out_root="/x", shard=(1, 2))
    assert [j.flight_index for j in shard] == [1, 3]
    with pytest.raises(ConfigError, match="unknown climate"):
        plan_jobs(scene="ci_small", flights=["ci_small_short"], climates=["rainy"], count=1, seed=0, resolution_px=64,
                  views="color_left", out_root="/x")
    with pytest.raises(ConfigError, match="unknown view"):
        plan_jobs(scene="ci_small", flights=["ci_small_short"], climates=["sunny"], count=1, seed=0, resolution_px=64,
                  views="color_left,thermal", out_root="/x")


def test_cli_default_error_is_one_line(tmp_path, capsys):
    from simvo.cli import main

    code = main(["generate", "--out", str(tmp_path), "--flight", "no_such_flight", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("simvo: error:") and "not found" in err[0]


def test_rendering_works_without_mujoco_gl_set():
    """The README's command runs with no MUJOCO_GL in the environment: importing simvo picks EGL."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    code = ("import simvo.jobs.generate, mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); "
            "r = mujoco.Renderer(m, 8, 8); r.render(); print('ok')")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-500:]


# ----------------------------------------------------------------------------- a dataset that is what was asked


def test_spec_scene_must_be_the_scene_flown(tmp_path):
    plan = dict(climates=["sunny"], count=1, seed=0, resolution_px=16, views="color_left", out_root="/x")
    with pytest.raises(ConfigError, match="written for scene 'urban', not 'ci_small'"):
        plan_jobs(scene="ci_small", flights=["urban_canyon"], **plan)
    assert {j.scene for j in plan_jobs(scene=None, flights=["urban_canyon"], **plan)} == {"urban"}
    with pytest.raises(ConfigError, match="different scenes"):
        plan_jobs(scene=None, flights=["urban_canyon", "ci_explore"], **plan)
    bad = tmp_path / "bad.yaml"
    bad.write_text(SHORT_FLIGHT.replace("scene: ci_small", "scene: nosuchscene"))
    with pytest.raises(ConfigError, match="unknown scene 'nosuchscene'"):
        plan_jobs(scene=None, flights=[str(bad)], **plan)
    # no --flight: the scene's own flight; no --scene either: ci_small
    assert [j.flight for j in plan_jobs(scene="outdoor", flights=None, **plan)] == ["outdoor_survey"]
    assert [(j.scene, j.flight) for j in plan_jobs(scene=None, flights=None, **plan)] == [("ci_small", "ci_small_short")]


def test_flight_leaving_the_flyable_box_fails_before_rendering(tmp_path):
    spec = tmp_path / "far.yaml"  # no scene: key, so it may fly in ci_small, but 30 m out of its 21 m box
    spec.write_text(SHORT_FLIGHT.replace("scene: ci_small\n", "").replace("[-5.0, -7.0, 3.0]", "[30.0, -7.0, 3.0]"))
    job = Job("ci_small", str(spec), 0, "sunny", 0, 16, ("color_left",), str(tmp_path / "out"))
    with pytest.raises(ConfigError, match=r"planned path leaves the scene's flyable box at t = [0-9.]+ s, position \(21\.[0-2]"):  # first sample past x = 21 m
        fly(job)
    res = generate([job], show_progress=False)[0]
    assert res.status == "failed" and "flyable box" in res.message
    assert not (tmp_path / "out").exists()


def _snapshot(climate):
    return {p.relative_to(climate): p.read_bytes() for p in sorted(climate.rglob("*")) if p.is_file()}


def test_adding_other_settings_to_a_dataset_is_refused(tmp_path, flight_yaml):
    short, other = str(flight_yaml / "short.yaml"), str(flight_yaml / "random.yaml")
    base = dict(scene="ci_small", flights=[short], climates=["sunny"], count=1, seed=0, resolution_px=16,
                views="color_left", out_root=tmp_path)
    assert generate(plan_jobs(**base), show_progress=False)[0].status == "written"
    climate = tmp_path / "ci_small" / "sunny"
    recorded, flights = midair.read_settings(climate)
    assert recorded["resolution_px"] == 16 and recorded["views"] == ["color_left"] and recorded["quality"] == "full"
    assert recorded["scene"] == "ci_small" and recorded["simvo_version"] and "range" in recorded["depth"]
    assert flights["trajectory_0000"]["flight"] == "test_short" and flights["trajectory_0000"]["seed"] == 0
    before = _snapshot(climate)
    for change, message in ((dict(resolution_px=32), "resolution_px 16 -> 32"),
                            (dict(views="color_left,depth"), "views"),
                            (dict(quality="fast"), "quality 'full' -> 'fast'"),
                            (dict(flights=[other]), "trajectory_0000 holds another flight"),
                            (dict(seed=1), "seed 0 -> 1")):
        with pytest.raises(FormatError, match=message):
            generate(plan_jobs(**{**base, **change}), show_progress=False)
    assert _snapshot(climate) == before  # nothing rewritten, the sidecar included
    assert generate(plan_jobs(**base), show_progress=False)[0].status == "skipped"
    # another flight number with the same settings joins the folder
    assert generate(plan_jobs(**{**base, "count": 2}), show_progress=False)[1].status == "written"
    # a folder written without the record (an older simvo) takes nothing
    import h5py

    with h5py.File(climate / midair.SENSOR_RECORDS, "a") as f:
        del f.attrs[midair.DATASET_SETTINGS_ATTR]
    with pytest.raises(FormatError, match="without simvo's settings record"):
        generate(plan_jobs(**{**base, "count": 3}), show_progress=False)


def test_evaluate_and_view_refuse_absurd_ground_truth(tmp_path, dataset):
    import shutil

    import h5py

    from simvo.jobs.evaluate import EvaluateOptions, evaluate
    from simvo.jobs.view import record_dataset

    climate = tmp_path / "ci_small" / "sunny"
    shutil.copytree(dataset / "ci_small" / "sunny", climate)
    with h5py.File(climate / midair.SENSOR_RECORDS, "a") as f:
        f["trajectory_0000/groundtruth/position"][41, 1] = 1e300
    with pytest.raises(FormatError, match=r"'groundtruth/position' row 41 is absurd"):
        evaluate([], tmp_path, tmp_path / "eval", EvaluateOptions(baselines=("zero",), plots=False, lengths_m=(5.0,)),
                 log=lambda s: None)
    with pytest.raises(FormatError, match="row 41 is absurd"):
        record_dataset(tmp_path, tmp_path / "v.rrd", show_progress=False)
    with h5py.File(climate / midair.SENSOR_RECORDS, "a") as f:
        f["trajectory_0000/groundtruth/position"][41, 1] = np.inf
    with pytest.raises(FormatError, match="row 41 is NaN or infinite"):
        midair.open_climate(climate).trajectory(0).read_record()
    assert not (tmp_path / "eval").exists() and not (tmp_path / "v.rrd").exists()


def test_evaluation_ground_truth_check_names_the_frame():
    from simvo.errors import TrajectoryError
    from simvo.jobs.evaluate import check_groundtruth_positions

    pos = np.zeros((20, 3))
    check_groundtruth_positions("kitti/07", pos)
    pos[12, 0] = 2e6
    with pytest.raises(TrajectoryError, match="kitti/07: ground truth of frame 12"):
        check_groundtruth_positions("kitti/07", pos)


def test_a_killed_commit_is_finished_by_a_rerun_spelling_the_folder_otherwise(tmp_path, monkeypatch):
    """The commit journal names its folders relative to the climate folder: a run killed between renaming
    the image folders and writing the HDF5 group is taken over by a rerun given ``--out`` as another
    spelling of the same folder (absolute, or with ``./``)."""
    from simvo.io.staging import ImageFolders

    climate = tmp_path / "out" / "Synth" / "sunny"
    first = ImageFolders(climate, "trajectory_0000", ("color_left",))
    with first as tmp:
        (tmp["color_left"] / "000000.JPEG").write_bytes(b"x")
        first.commit()  # ... and killed here: no done(), no HDF5 group
    monkeypatch.chdir(tmp_path)
    again = ImageFolders(Path("./out/Synth/sunny"), "trajectory_0000", ("color_left",))
    with again as tmp:
        (tmp["color_left"] / "000000.JPEG").write_bytes(b"y")
        again.commit()
        again.done()
    assert (climate / "color_left" / "trajectory_0000" / "000000.JPEG").read_bytes() == b"y"
