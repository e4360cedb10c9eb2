"""simvo/VONav-v0 in the Gymnasium manner: env checker, determinism, reward terms, ground-truth success."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from simvo import geometry as geo

import simvo.envs  # noqa: F401  (registers simvo/VONav-v0)
from simvo.errors import ConfigError
from simvo.jobs.fly import fly_mission, waypoint_policy

FAST = dict(resolution_px=32)


def make(**kw):
    return gym.make("simvo/VONav-v0", **{**FAST, **kw}).unwrapped


def test_check_env_passes():
    env = make(nav_source="noisy", observe_imu=True, start_jitter_m=0.3)
    check_env(env, skip_render_check=True)
    env.close()


def test_dt_and_spaces_follow_the_rates():
    env = make(nav_source="groundtruth", physics_rate_hz=500, control_rate_hz=250, camera_rate_hz=25)
    assert env.dt == pytest.approx(0.04) and env.frame_skip == 20
    assert set(env.observation_space.spaces) == {"position", "attitude", "velocity", "goal"}
    env.close()
    vo = make(nav_source="vo")  # the shipped CI checkpoint by default
    assert vo.checkpoint.endswith("selfattention_small.pt") and vo.metadata["render_fps"] == 25
    vo.close()
    assert make(nav_source="groundtruth", camera_rate_hz=50, physics_rate_hz=500, control_rate_hz=250).metadata["render_fps"] == 50
    with pytest.raises(ConfigError):
        make(nav_source="groundtruth", physics_rate_hz=500, control_rate_hz=300)


def _rollout(seed, steps=40):
    env = make(nav_source="noisy", start_jitter_m=0.5)
    obs, _ = env.reset(seed=seed)
    out = [np.concatenate([obs[k] for k in sorted(obs)])]
    rewards = []
    for _ in range(steps):
        a = waypoint_policy(obs, cruise_speed_mps=2.5, max_speed_mps=5, max_climb_mps=2, max_yaw_rate_rad_s=1)
        obs, r, term, trunc, info = env.step(a)
        out.append(np.concatenate([obs[k] for k in sorted(obs)]))
        rewards.append(r)
        # the reward is exactly the sum of the reported terms, in order
        total = 0.0
        for v in info["reward_terms"].values():
            total += v
        assert r == total
        if term or trunc:
            break
    env.close()
    return np.array(out), np.array(rewards)


@pytest.mark.slow
def test_same_seed_identical_rollouts_different_seed_differs():
    a_obs, a_r = _rollout(3)
    b_obs, b_r = _rollout(3)
    c_obs, _ = _rollout(4)
    np.testing.assert_array_equal(a_obs, b_obs)
    np.testing.assert_array_equal(a_r, b_r)
    assert not np.array_equal(a_obs[: len(c_obs)], c_obs[: len(a_obs)])


def test_ground_truth_navigation_reaches_the_goal(tmp_path):
    report = fly_mission("ci_small_hop", nav_source="groundtruth", resolution_px=32, record_dir=str(tmp_path))
    assert report.success and report.reason == "goal"
    assert report.final_true_error_m <= 1.5 and report.final_nav_error_m == 0.0
    # the flown episode became a Mid-Air trajectory through the same writer
    from simvo.io import midair

    t = midair.open_climate(tmp_path / "ci_small" / "sunny").trajectory(900)
    assert t.num_gt_rows == 4 * (t.num_frames - 1) + 1 and t.num_frames == report.steps + 1


def test_the_suite_has_low_and_high_missions_of_every_kind():
    from simvo.jobs.fly import suite_missions
    from simvo.sim.flight_spec import load_mission

    missions = [load_mission(n) for n in suite_missions()]
    assert len(missions) >= 6 and all(m.scene == "ci_small" for m in missions)
    low = [m for m in missions if np.all(np.vstack([m.start_xyz, m.waypoints_xyz])[:, 2] <= 6.0)]
    assert len(low) >= 6 and len(missions) - len(low) >= 1
    assert any(np.any(m.hold_s > 0) for m in missions)  # a hover at a waypoint
    assert len({round(np.degrees(m.start_yaw_rad)) for m in missions}) >= 3  # start headings
    climbs = [np.diff(np.vstack([m.start_xyz, m.waypoints_xyz])[:, 2]) for m in missions]
    assert any(np.all(c >= 0) and c.sum() >= 3 for c in climbs) and any(c.sum() <= -3 for c in climbs)


@pytest.mark.slow
def test_ground_truth_succeeds_on_every_suite_mission_from_jittered_starts():
    """"Always succeeds": every mission, from take-off points up to 0.5 m off per axis."""
    from simvo.jobs.fly import fly_suite

    rows, reports = fly_suite(seeds=(1, 2), start_jitter_m=0.5, nav_source="groundtruth", resolution_px=32)
    failed = [(r.mission, r.reason, round(r.final_true_error_m, 2)) for r in reports if not r.success]
    assert not failed
    assert all(r.final_true_error_m <= 1.5 for r in reports)


CRASH_MISSION = """
name: crash_test
type: mission
scene: ci_small
start: {position_m: [-14.0, -8.0, 1.5], yaw_deg: 45.0}
waypoints:
  - [-2.0, 4.0, 1.5]
goal_radius_m: 1.0
time_limit_s: 10.0
"""


def test_collision_terminates_with_crash_penalty(tmp_path):
    (tmp_path / "crash.yaml").write_text(CRASH_MISSION)
    env = make(nav_source="groundtruth", mission=str(tmp_path / "crash.yaml"))
    env.reset(seed=0)
    for _ in range(100):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0, 0.0, 0.0]))  # straight at box_a
        if term or trunc:
            break
    assert term and "box_a" in info["collision"] and info["reward_terms"]["crash"] == -env.weights["crash"]
    env.close()


def test_leaving_the_geofence_terminates_with_penalty():
    env = make(nav_source="groundtruth")
    env.reset(seed=0)
    for _ in range(450):
        _, r, term, trunc, info = env.step(np.array([0.0, 0.0, -1.0, 0.0]))  # dive below the 0.5 m floor
        if term or trunc:
            break
    assert term and info["collision"] is None and info["reward_terms"]["geofence"] == -env.weights["geofence"]
    env.close()


#: The GPS-free CI mission flown on VO with model/ci/selfattention_small.pt (seed 0, 128 px camera)
#: through the flight stack, measured on the 2-core AMD EPYC dev machine on 2026-12-23 with
#: `simvo fly ci_small_hop --nav vo --resolution 128`. The checkpoint of before (which replayed its
#: training prior) was caught after 2.0 s, 2.7 m flown, and held. The flow-pretrained one flies
#: towards the goal: after 3.96 s and 7.5 m the sequence test declares a nav fault (its innovations
#: over 1 s are inconsistent with the IMU) while the estimate is 0.56 m from the truth; the drone
#: holds 8.05 m from a goal that was 13.96 m away. Bounds: hovering at the start ends 13.96 m away;
#: a VO the velocity loop chased out of the scene (as before the gate) leaves by the geofence.
VO_START_GOAL_M = 13.96
VO_MAX_FINAL_ERROR_M = 10.0
VO_MAX_NAV_ERROR_M = 1.5


@pytest.mark.slow
def test_the_learned_vo_flies_towards_the_goal_and_the_stack_contains_it():
    """The shipped CI VO through the flight stack: it must make progress towards the goal (true final
    error well under the start-goal distance), its fused estimate must stay near the truth, and the
    flight must end neither at the geofence nor in a crash."""
    from simvo.jobs.regression import CHECKPOINTS

    report = fly_mission("ci_small_hop", nav_source="vo", checkpoint=str(CHECKPOINTS["SelfAttentionVO"]),
                         resolution_px=128, seed=0)
    np.testing.assert_allclose(report.est_xyz[0], report.true_xyz[0], atol=1e-9)  # known take-off pose
    assert report.reason not in ("geofence", "crash"), report.reason
    start_goal = float(np.linalg.norm(report.true_xyz[0] - report.waypoints_xyz[-1]))
    assert abs(start_goal - VO_START_GOAL_M) < 0.05
    assert report.final_true_error_m < VO_MAX_FINAL_ERROR_M < start_goal
    assert report.final_nav_error_m < VO_MAX_NAV_ERROR_M


#: low_start_west (goal radius 1.5 m, a turn to the north-west on the way) flown on the classical
#: visual-inertial source at 128 px from the suite's jittered start (seed 0, 0.5 m): measured on the
#: 2-core AMD EPYC on 2026-12-24 (`simvo fly low_start_west --nav vio --resolution 128 --jitter 0.5`),
#: on ci_small's multi-octave ground reaching 200 m: goal after 8.5 s, 0.48 m from it, the estimate
#: 0.28 m off after 17.2 m flown (with the IMU's scale alone, before the ground's height ratios:
#: 0.56 m and 0.74 m). The VIO completed it from every start in the suite runs (3/3); the whole
#: suite: 22/27 (issue notes).
@pytest.mark.slow
def test_the_visual_inertial_reference_reaches_a_low_missions_goal_on_vision_alone():
    """No ground truth in the stack: the classical front end's rotations and directions, the IMU's
    scale and the ground's. The flight must end at the goal (true error under the goal radius)."""
    report = fly_mission("low_start_west", nav_source="vio", resolution_px=128, seed=0, start_jitter_m=0.5)
    assert report.reason == "goal" and report.success
    assert report.final_true_error_m < 1.5
    assert 0.0 < report.final_nav_error_m < 0.5  # the stack's own estimate; 0.74 m without the ground's scale
    reference = fly_mission("low_start_west", nav_source="groundtruth", resolution_px=32, seed=0,
                            start_jitter_m=0.5)  # the same true start: the paths differ by the estimate alone
    n = min(len(report.true_xyz), len(reference.true_xyz))
    assert np.max(np.linalg.norm(report.true_xyz[:n] - reference.true_xyz[:n], axis=1)) > 0.05


class _ExactEngine:
    """Camera-to-first-camera poses of a known camera path, as the streaming engine gives them."""

    def __init__(self, poses):
        self.poses, self.i = poses, 0

    def push(self, frame):
        self.i += 1
        return geo.se3_relative(self.poses[0], self.poses[self.i - 1])


def _stack_on_poses(poses_cam, noise, *, dt=0.04, imu=None):
    """A flight stack whose learned-VO source reads an exact engine along ``poses_cam`` while its IMU
    reads ``imu(k)`` (specific force, gyro) per 250 Hz step (default: at rest, level)."""
    from simvo.flight.sources import LearnedVOSource, SourceInputs
    from simvo.flight.stack import FlightStack
    from simvo.sim.drone import drone_from_model
    from simvo.sim.scene import build_scene

    drone = drone_from_model(build_scene("ci_small", render_size=(32, 32)).model)
    stack = FlightStack(drone, 250, LearnedVOSource(lambda: _ExactEngine(poses_cam), noise))
    stack.reset(np.zeros(3), 0.0, np.array([0, 0, 9.81]), SourceInputs(0.0, None), np.random.default_rng(0))
    for k in range(1, len(poses_cam)):
        for _ in range(int(round(dt * 250))):
            f, w = imu(k) if imu else (np.array([0, 0, 9.81]), np.zeros(3))
            stack.on_imu(f, w, 1 / 250)
        stack.on_frame(SourceInputs(k * dt, None))
    return stack


def test_the_learned_vo_source_reports_the_motion_between_frames_and_the_stack_holds_still_on_it():
    """An exact VO at rest: every motion is zero, accepted, and the estimate stays at take-off."""
    from simvo.flight.sources import MotionNoise

    poses = [np.eye(4)] * 51
    stack = _stack_on_poses(poses, MotionNoise((0.01, 0.01, 0.01), 0.001))
    assert stack.fault is None and stack.log.accepted["displacement"] == 50 and not stack.log.rejected
    assert np.linalg.norm(stack.estimate().position_xyz) < 0.01 and np.linalg.norm(stack.estimate().velocity_xyz) < 0.02


def test_a_vo_reporting_motion_the_imu_denies_is_a_fault_before_the_drone_follows():
    """The blind filter of before: a VO reporting 3.5 m/s at rest drove the velocity to 3.5 m/s (90 % in
    0.83 s) and the velocity loop flew the drone the other way. Now the stack declares a fault."""
    from simvo.flight.sources import R_FLU_CAM, MotionNoise

    # forward (camera z) at 3.5 m/s: 0.14 m per 25 Hz frame, with the CI VO's calibrated sigmas
    poses = [geo.se3_from_rt(np.eye(3), [0.0, 0.0, 0.14 * k]) for k in range(51)]
    stack = _stack_on_poses(poses, MotionNoise((0.0030, 0.0164, 0.0536), 0.0041))
    assert stack.fault is not None and "inconsistent with the IMU" in stack.fault
    assert np.linalg.norm(stack.estimate().velocity_xyz) < 1.0
    assert np.allclose(R_FLU_CAM @ [0, 0, 1.0], [1, 0, 0])  # camera forward is body forward


# --------------------------------------------------------------------------- the honest nav stack


def _dead_reckoning_flight(nav_source: str, seed: int = 0, **kw):
    """A blind policy on ci_small_hop: it ignores its observation and steers by integrating its
    own velocity commands from the nominal start. Returns (blind's own position, info)."""
    env = make(nav_source=nav_source, **kw)
    obs, info = env.reset(seed=seed)
    m = env.mission
    p_self, yaw_self = m.start_xyz.copy(), m.start_yaw_rad
    wp = 0
    for _ in range(env.max_steps):
        rel = m.waypoints_xyz[wp] - p_self
        if np.linalg.norm(rel) < 0.5:
            if wp == len(m.waypoints_xyz) - 1:
                break
            wp += 1
            rel = m.waypoints_xyz[wp] - p_self
        bearing = np.arctan2(rel[1], rel[0]) - yaw_self
        bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
        speed = min(2.0, np.linalg.norm(rel[:2]))
        a = np.array([speed * max(0.0, np.cos(bearing)) / env.limits[0], 0.0,
                      np.clip(rel[2], -1, 1) / env.limits[2], np.clip(2.0 * bearing, -1, 1)])
        obs, _, term, trunc, info = env.step(a)
        # integrate exactly what was commanded (the policy's own dead reckoning)
        yaw_rate = env.limits[3] * a[3]
        yaw_self += yaw_rate * env.dt
        from simvo import geometry as geo

        p_self = p_self + env.dt * (geo.rot_z(yaw_self) @ (env.limits[:3] * a[:3]))
        if term or trunc:
            break
    env.close()
    return p_self, info


@pytest.mark.slow
def test_blind_dead_reckoning_drifts_like_the_navigation_estimate():
    """Velocity commands are carried out on the *estimated* velocity and heading: a policy that
    ignores its observation ends as far from where it thinks it is as the nav estimate is from
    the truth (before the honest stack it ended 0.11 m off while the estimate was 19.7 m off)."""
    # a source whose velocity bias walks in time (0.2 m/s per sqrt(s)): the IMU alone cannot reject it
    p_blind, info = _dead_reckoning_flight("noisy", noisy_trans_frac=0.25, noisy_rot_rad=0.01, noisy_bias_walk_mps=0.2)
    blind_error = float(np.linalg.norm(p_blind - info["true_position"]))
    assert info["nav_error_m"] > 1.0  # the estimate drifted by metres
    assert blind_error > 0.5 * info["nav_error_m"]
    # and on ground truth, dead reckoning is as good as the controller's tracking of the shaped
    # reference: the commanded 2 m/s is reached at 1.5 m/s^2 (simvo.flight.reference), so the
    # integral of the commands runs ahead by v^2 / (2 a) = 1.33 m from rest, plus 0.5 m of tracking
    from simvo.flight.reference import ShaperLimits

    lag_m = 2.0 ** 2 / (2 * ShaperLimits().accel_max_mps2)
    p_blind, info = _dead_reckoning_flight("groundtruth")
    assert np.linalg.norm(p_blind - info["true_position"]) < lag_m + 0.5


def test_observation_depends_on_the_estimate_only():
    """Moving the true drone (same estimate) changes neither the observation nor the waypoint:
    switching follows the estimated distance, success the true one."""
    env = make(nav_source="noisy", start_jitter_m=0.5)
    obs, info = env.reset(seed=5)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.5, 0.0, 0.0, 0.0]))
    before = env._observation()
    # teleport the true drone onto the first waypoint; the estimator is not told
    import mujoco

    adr = env.sim.drone.qpos_adr
    env.sim.data.qpos[adr:adr + 3] = env.mission.waypoints_xyz[0]
    mujoco.mj_forward(env.sim.model, env.sim.data)
    after = env._observation()
    for k in before:
        np.testing.assert_array_equal(before[k], after[k])
    _, _, term, _, info = env.step(np.zeros(4))
    assert info["true_distance_to_waypoint_m"] < 0.5 and info["est_distance_to_waypoint_m"] > 3.0
    assert info["waypoint_index"] == 0 and not term  # the drone does not know it is there
    env.close()


def test_the_controller_closes_its_loops_on_the_estimate():
    env = make(nav_source="noisy", start_jitter_m=0.5)
    env.reset(seed=2)
    seen = []
    compute = env.stack.controller.compute

    def spy(state, setpoint):
        seen.append((state, env.stack.estimate(), env.sim.state))
        return compute(state, setpoint)

    env.stack.controller.compute = spy
    for _ in range(3):
        env.step(np.array([0.3, 0.0, 0.1, 0.1]))
    assert len(seen) == 3 * env.frame_skip // env.steps_per_control
    for state, est, true in seen:
        np.testing.assert_array_equal(state.position_xyz, est.position_xyz)
        np.testing.assert_array_equal(state.velocity_xyz, est.velocity_xyz)
        np.testing.assert_array_equal(state.quat_wxyz, est.quat_wxyz)
        np.testing.assert_array_equal(state.angular_velocity_body_xyz, est.angular_velocity_body_xyz)
        assert np.linalg.norm(state.position_xyz - true.position_xyz) > 0.05  # the unknown jitter
    assert not hasattr(env.sim, "controller")  # the simulator owns physics only
    env.close()


def test_the_estimate_starts_at_the_nominal_take_off_point():
    env = make(nav_source="noisy", start_jitter_m=0.5)
    obs, info = env.reset(seed=3)
    np.testing.assert_allclose(info["est_position"], env.mission.start_xyz, atol=1e-12)
    assert np.linalg.norm(info["true_position"] - env.mission.start_xyz) > 0.05
    env.close()


def test_step_after_the_end_raises_and_the_mission_limits_the_episode():
    env = make(nav_source="groundtruth", mission="ci_small_hop")
    assert env.max_steps == 500
    from simvo.envs import DEFAULT_MAX_EPISODE_STEPS

    # no TimeLimit of the registry: each mission's own limit (high_survey's 875 steps were cut at 500)
    assert gym.spec("simvo/VONav-v0").max_episode_steps is DEFAULT_MAX_EPISODE_STEPS is None
    long = gym.make("simvo/VONav-v0", mission="high_survey", nav_source="groundtruth", **FAST)
    assert long.unwrapped.max_steps == 875 and long.spec.max_episode_steps is None
    long.close()
    env.reset(seed=0)
    for _ in range(450):
        *_, term, trunc, info = env.step(np.array([0.0, 0.0, -1.0, 0.0]))
        if term or trunc:
            break
    assert term and info["outcome"] == "geofence"
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(4))
    env.reset(seed=0)
    env.step(np.zeros(4))  # fine again after reset
    env.close()


@pytest.mark.slow
def test_time_limit_truncates_at_the_missions_own_limit():
    env = make(nav_source="groundtruth", mission="low_hover")
    env.reset(seed=0)
    steps = 0
    while True:
        *_, term, trunc, info = env.step(np.zeros(4))  # hover at the start: never arrives
        steps += 1
        if term or trunc:
            break
    assert trunc and not term and info["outcome"] == "time limit" and steps == env.max_steps
    assert env.max_steps == round(env.mission.time_limit_s * env.camera_rate_hz)
    env.close()


@pytest.mark.slow
def test_async_vector_env_with_the_default_fork_start_method():
    """AsyncVectorEnv forks after building a throwaway env in the parent; the GL context is made on
    first use in each worker, so the workers no longer block in Mesa (they hung forever before).
    Run in a fresh interpreter: this test process has drawn with GL already (other tests), and a
    fork of it cannot make a context (the next test)."""
    import os
    import subprocess
    import sys

    script = (
        "import gymnasium as gym, numpy as np, simvo.envs\n"
        "envs = gym.vector.AsyncVectorEnv([lambda: gym.make('simvo/VONav-v0', nav_source='groundtruth', "
        "resolution_px=32)] * 2)\n"
        "try:\n"
        "    obs, info = envs.reset(seed=[0, 1])\n"
        "    obs, r, term, trunc, info = envs.step(np.zeros((2, 4), dtype=np.float32))\n"
        "    assert obs['position'].shape == (2, 3) and np.all(np.isfinite(r))\n"
        "    print('stepped', flush=True)\n"
        "finally:\n"
        "    envs.close(terminate=True)\n")
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    assert res.returncode == 0 and "stepped" in res.stdout, res.stderr[-2000:]


def _error_in_a_fork(work) -> str:
    """Run ``work()`` in a forked child; returns the ConfigError message it raised ("no error" if none).
    A child that hangs (Mesa) is killed and fails the test."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    q = ctx.Queue()

    def child():
        try:
            work()
            q.put("no error")
        except ConfigError as exc:
            q.put(str(exc))

    p = ctx.Process(target=child)
    p.start()
    p.join(60)
    if p.is_alive():
        p.kill()
    assert p.exitcode == 0
    return q.get(timeout=5)


def test_a_renderer_in_a_fork_of_a_process_that_drew_is_refused_not_hung():
    env = make(nav_source="groundtruth")
    env.reset(seed=0)  # this process has drawn with GL
    # a fresh env's first reset would block forever in Mesa
    msg = _error_in_a_fork(lambda: make(nav_source="groundtruth").reset(seed=1))
    assert "forked from one that had drawn with OpenGL" in msg and "'spawn'" in msg
    env.close()


def test_an_env_used_before_a_fork_says_so_in_the_child():
    env = make(nav_source="groundtruth")
    env.reset(seed=0)  # the GL context now exists in this process
    assert "made in another process" in _error_in_a_fork(lambda: env.reset(seed=1))
    env.close()


@pytest.mark.parametrize("camera_rate_hz, control_rate_hz", [(20, 500), (50, 250)])
def test_recordings_at_other_camera_rates_map_each_frame_to_its_own_row(tmp_path, camera_rate_hz, control_rate_hz):
    """Frame j of a recording is the ground-truth row of the instant it was rendered."""
    from simvo import geometry as geo
    from simvo.flight.sources import camera_pose_from_body
    from simvo.io import midair

    env = make(nav_source="groundtruth", camera_rate_hz=camera_rate_hz, control_rate_hz=control_rate_hz,
               physics_rate_hz=500, record_dir=str(tmp_path))
    env.reset(seed=0)
    true_cam = [camera_pose_from_body(geo.se3_from_quat_pos(env.sim.state.quat_wxyz, env.sim.state.position_xyz))]
    for _ in range(12):
        env.step(np.array([0.6, 0.2, 0.3, 0.5]))
        s = env.sim.state
        true_cam.append(camera_pose_from_body(geo.se3_from_quat_pos(s.quat_wxyz, s.position_xyz)))
    path = env.write_recording(tmp_path)
    env.close()
    traj = midair.open_climate(path.parent).trajectory(path.name)
    assert traj.camera_rate_hz == camera_rate_hz and traj.num_frames == 13
    assert traj.num_gt_rows == (100 // camera_rate_hz) * 12 + 1
    poses = traj.kitti_poses()  # camera-to-first-camera, at the frame instants
    np.testing.assert_allclose(np.diff(poses.timestamps_s), 1.0 / camera_rate_hz)
    expected = [geo.se3_relative(true_cam[0], T) for T in true_cam]
    np.testing.assert_allclose(poses.as_matrices(), np.array(expected), atol=1e-6)


def _readme_gym_block() -> str:
    """The ```python block of README.md right after "The closed-loop env is a Gymnasium env"."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    start = text.index("```python\n", text.index("The closed-loop env is a Gymnasium env")) + len("```python\n")
    return text[start:text.index("```", start)]


@pytest.mark.slow
def test_readme_gym_lines_work_in_a_fresh_process():
    """The README's lines exactly, in a fresh interpreter: ``import simvo`` registers the env and no
    arguments fly VO on the shipped checkpoint; then the spec and the step's results are checked."""
    import subprocess
    import sys

    check = ("\nassert env.spec.max_episode_steps is None and env.metadata['render_fps'] == 25\n"
             "print('ok', sorted(obs), info['est_position'].shape, info['outcome'])\nenv.close()\n")
    out = subprocess.run([sys.executable, "-c", _readme_gym_block() + check], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "ok ['attitude', 'goal', 'position', 'velocity'] (3,) None" in out.stdout


@pytest.mark.slow
def test_onboard_estimate_tracks_the_truth_through_a_hover_mission():
    """The attitude and velocity the loops close on stay close to the truth while the drone
    accelerates, hovers and goes on (low_hover on noisy nav): a tilt estimate that trusted the
    accelerometer as gravity (Mahony k_p = 1/s) was 5-7 deg off on average and never arrived."""
    env = make(mission="low_hover", nav_source="noisy", start_jitter_m=0.5)
    obs, info = env.reset(seed=0)
    tilt_deg, vel_err = [], []
    while True:
        a = waypoint_policy(obs, cruise_speed_mps=2.5, max_speed_mps=5, max_climb_mps=2, max_yaw_rate_rad_s=1)
        obs, _, term, trunc, info = env.step(a)
        up_est = env.stack.ahrs.R_world_body.T @ np.array([0, 0, 1.0])
        up_true = env.sim.state.rotation.T @ np.array([0, 0, 1.0])
        tilt_deg.append(np.degrees(np.arccos(np.clip(up_est @ up_true, -1, 1))))
        vel_err.append(np.linalg.norm(env.stack.filter.velocity_xyz - env.sim.state.velocity_xyz))
        if term or trunc:
            break
    env.close()
    assert info["outcome"] == "goal"
    assert np.mean(tilt_deg) < 2.0 and np.max(tilt_deg) < 5.0
    assert np.mean(vel_err) < 0.2 and np.max(vel_err) < 0.5


@pytest.mark.slow
def test_recorded_depth_gives_the_flow_a_mission_flies_in(tmp_path):
    """`record_depth`: each recorded frame has its range depth (Mid-Air's definition: the range along the
    pixel ray, so >= the planar z-depth and equal on the optical axis), and the suite's flow figure puts
    the low mission's translational flow above the high one's (the same 2.5 m/s from 3 m vs 15 m up)."""
    from simvo import geometry as geo
    from simvo.io import midair
    from simvo.io.images import read_depth
    from simvo.jobs.fly import mission_flow

    report = fly_mission("low_straight", nav_source="groundtruth", resolution_px=32, seed=0,
                         record_dir=str(tmp_path), record_depth=True)
    with midair.open_climate(tmp_path / "ci_small" / "sunny") as climate:
        traj = climate.trajectory(report.recorded.rsplit("/", 1)[-1])
        assert traj.views == ["color_left", "depth"]
        paths = traj.image_paths("depth")
        assert len(paths) == traj.num_frames == report.steps + 1
        range_m = read_depth(paths[len(paths) // 2])
    from simvo.sensors.optical_flow import range_to_z_depth

    K = geo.intrinsics_from_fov(32, 32, 90.0)
    z = range_to_z_depth(range_m, K)
    assert np.all(range_m >= z - 1e-3) and np.all(np.isfinite(range_m))
    assert range_m[0, 0] / z[0, 0] == pytest.approx(np.sqrt(1 + ((0.5 - 16) / 16) ** 2 + ((0.5 - 16) / 16) ** 2), rel=1e-2)
    with pytest.raises(ConfigError, match="record_dir"):
        gym.make("simvo/VONav-v0", nav_source="groundtruth", record_depth=True)
    low = mission_flow("low_straight", resolution_px=32, input_width_px=128)
    high = mission_flow("high_survey", resolution_px=32, input_width_px=128)
    assert low["num_pairs"] > 100 and high["num_pairs"] > 100
    assert low["translation_median_px"] > 2.0 * high["translation_median_px"] > 0.0


@pytest.mark.slow
def test_mission_flow_in_memory_equals_the_recorded_flights_flow_and_writes_nothing(tmp_path, monkeypatch):
    """`fly --flow` measures the flight in memory: the env's kept depth and poses are the recording's
    (depth at its float16 storage, KITTI poses as the reader gives them), and mission_flow's figures
    equal `stats --flow` on the flight recorded with depth, while nothing is written anywhere."""
    import os
    import tempfile

    from simvo.data.flow_stats import FIGURES, dataset_flow_stats
    from simvo.envs.vonav_v0 import VONavEnv
    from simvo.io import images, midair
    from simvo.jobs.fly import mission_flow

    # the old path: the flight recorded with its depth, read back by the dataset reader
    rec_dir = tmp_path / "recorded"
    report = fly_mission("ci_small_hop", nav_source="groundtruth", seed=0, resolution_px=32,
                         record_dir=str(rec_dir), record_depth=True, collect_depth=True)
    kept = report.depth_flight
    with midair.open_climate(rec_dir / "ci_small" / "sunny") as climate:
        traj = climate.trajectory(report.recorded.rsplit("/", 1)[-1])
        paths = traj.image_paths("depth")
        assert len(kept.range_m) == len(paths) == traj.num_frames
        for i in (0, len(paths) // 2, len(paths) - 1):
            np.testing.assert_array_equal(images.depth_as_stored(kept.range_m[i]), images.read_depth(paths[i]))
        np.testing.assert_array_equal(kept.T_cam0_cam, traj.kitti_poses("color_left").as_matrices())
    recorded = dataset_flow_stats(rec_dir, input_widths_px=(64,))

    # the new path writes nothing: no temporary folder, no recording, no image, and the cwd stays empty
    def refuse(*a, **k):
        raise AssertionError("mission_flow wrote to disk")

    for owner, name in ((tempfile, "TemporaryDirectory"), (tempfile, "mkdtemp"), (tempfile, "mkstemp"),
                        (VONavEnv, "write_recording"), (midair, "commit_trajectory"), (images, "write_depth_png"),
                        (images, "write_color_jpeg")):
        monkeypatch.setattr(owner, name, refuse)
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    flow = mission_flow("ci_small_hop", resolution_px=32, input_width_px=64)
    assert os.listdir(work) == []
    assert flow["num_pairs"] == recorded["num_pairs"] == len(paths) - 1 and flow["input_width_px"] == 64
    for k in FIGURES:
        assert flow[k] == pytest.approx(recorded["per_input_width"]["64"][k]["p50"], rel=1e-12, abs=1e-15)
    assert flow["median_px"] > 0
    with pytest.raises(ConfigError, match="collect_depth"):
        make(nav_source="groundtruth").depth_flight()


@pytest.mark.slow
def test_fly_suite_cli_writes_the_table_with_each_missions_flow(tmp_path, capsys):
    """`simvo fly --suite --flow`: suite.json and suite.md with the mission's flow figures (from its ground-truth
    flight with depth); --flow without --suite and --record-depth without --record are one clear error each."""
    import json

    from simvo.cli import main as cli_main

    out = tmp_path / "suite"
    assert cli_main(["fly", "--suite", "--missions", "low_straight", "--seeds", "0", "--nav", "groundtruth",
                     "--resolution", "32", "--flow", "--quiet", "--out", str(out)]) == 0
    doc = json.loads((out / "suite.json").read_text())
    row = doc["missions"][0]
    assert row["mission"] == "low_straight" and row["successes"] == 1 and doc["seeds"] == [0]
    from simvo.jobs.fly import mission_flow

    flow = mission_flow("low_straight", resolution_px=32)  # the same deterministic ground-truth flight
    assert row["flow_median_px"] == pytest.approx(flow["median_px"], rel=1e-9) and flow["median_px"] > 0
    assert row["flow_translation_median_px"] == pytest.approx(flow["translation_median_px"], rel=1e-9)
    md = (out / "suite.md").read_text()
    assert "| flow (px) | translation flow (px) |" in md
    assert f"| {row['flow_median_px']:.2f} | {row['flow_translation_median_px']:.2f} |" in md
    assert md in capsys.readouterr().out
    assert cli_main(["fly", "--flow"]) == 2 and "--flow is a --suite option" in capsys.readouterr().err
    assert cli_main(["fly", "--record-depth"]) == 2 and "--record-depth needs --record" in capsys.readouterr().err


def test_a_recording_holds_the_imu_readings_the_drone_flew_on(tmp_path):
    """The IMU rows of a recording are the readings the flight stack read (logged at the control rate,
    the latest at or before each 100 Hz row, in Mid-Air's axes), not a fresh IMU from the truth; the
    settings record is generate's (with the depth definition) and the file is self-contained."""
    import h5py

    from simvo.io import midair

    env = make(nav_source="noisy", control_rate_hz=250, physics_rate_hz=500, record_dir=str(tmp_path))
    env.reset(seed=3)
    flown = []
    for _ in range(10):
        env.step(np.array([0.5, 0.1, 0.3, 0.2]))
        flown.append(env._imu_reading)
    log = list(env.imu.log)
    path = env.write_recording(tmp_path)
    env.close()
    with midair.open_climate(path.parent) as c:
        traj = c.trajectory(path.name)
        rec = traj.read_record()
        settings = c.settings
    t = np.array([r[0] for r in log])
    f_flu = np.array([r[1] for r in log])
    w_flu = np.array([r[2] for r in log])
    assert any(np.array_equal(flown[-1][0], f) for f in f_flu)  # the log holds what the stack read
    R = traj.groundtruth("imu").trajectory.rotmats
    flip = np.diag([1.0, -1.0, -1.0])
    for r in (0, 1, 7, len(rec.position) - 1):
        k = np.searchsorted(t, r / 100 + 1e-9, side="right") - 1
        np.testing.assert_array_equal(rec.imu.accelerometer[r], f_flu[k] @ flip)
        np.testing.assert_allclose(rec.imu.gyroscope[r], R[r] @ (flip @ w_flu[k]), atol=1e-12)
    assert settings["depth"] == midair.DEPTH_DEFINITION and settings["source"].startswith("simvo/VONav-v0")
    assert midair.is_self_contained(path.parent)
    with h5py.File(path.parent / midair.SENSOR_RECORDS, "r") as f:
        names = []
        f.visititems(lambda n, o: names.append(n))
        assert f"{path.name}/groundtruth/position" in names
        assert sorted(f[path.name]["camera_data"]) == sorted(midair.VIEW_EXTENSIONS)


def test_the_gyroscope_reads_each_control_periods_rotation_not_a_point_sample():
    """A noiseless IMU's rates, integrated over a camera frame as the attitude estimator does, give the
    true rotation of the frame in a fast manoeuvre (the mean rate per period, as a delta-angle IMU outputs
    it); a point sample of the rate at each period's start, integrated forward, does not."""
    from simvo.sensors.imu import ImuNoiseModel, OnboardImu

    env = make(nav_source="noisy", control_rate_hz=250, physics_rate_hz=500, action_mode="thrust_rates")
    env.reset(seed=0)
    env.imu = OnboardImu(env.control_rate_hz, np.random.default_rng(0), ImuNoiseModel(0.0, 0.0, 0.0, 0.0))
    errors_deg, point_errors_deg = [], []
    for k in range(12):
        R0 = env.sim.state.rotation.copy()
        start = len(env.imu.log)
        rates = []  # the body rate before every physics step
        orig = env.sim.step_physics

        def stepped():
            rates.append(env.sim.state.angular_velocity_body_xyz.copy())
            orig()

        env.sim.step_physics = stepped
        env.step(np.array([0.0, 0.8, -0.6, 0.7]) * (1 if k % 4 < 2 else -1))  # rolling, pitching, yawing hard
        env.sim.step_physics = orig
        R1 = env.sim.state.rotation
        R_imu = np.eye(3)
        for _, _, w in env.imu.log[start:]:
            R_imu = R_imu @ geo.so3_exp(w / env.control_rate_hz)
        R_point = np.eye(3)
        for w in rates[::env.steps_per_control]:  # the rate at each control period's start
            R_point = R_point @ geo.so3_exp(w / env.control_rate_hz)
        R_true = R0.T @ R1
        errors_deg.append(np.degrees(geo.rotation_angle(R_true.T @ R_imu)))
        point_errors_deg.append(np.degrees(geo.rotation_angle(R_true.T @ R_point)))
        assert np.degrees(geo.rotation_angle(R_true)) > 0.5  # a fast manoeuvre
    env.close()
    assert max(errors_deg) < 1e-4  # float round-off of composing the periods
    assert max(point_errors_deg) > 100 * max(max(errors_deg), 1e-4)
