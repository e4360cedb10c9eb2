"""simvo/VONav-v0 in the Gymnasium manner: env checker, determinism, reward terms, ground-truth success."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import simvo.envs  # noqa: F401  (registers simvo/VONav-v0)
from simvo.errors import ConfigError
from simvo.fly import fly_mission, waypoint_policy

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
    with pytest.raises(ConfigError, match="needs a checkpoint"):
        make(nav_source="vo")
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


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_ground_truth_mission_succeeds_from_jittered_starts(seed):
    """"Always succeeds": from take-off points up to 0.5 m off per axis (drawn from the seed)."""
    report = fly_mission("ci_small_hop", nav_source="groundtruth", resolution_px=32, seed=seed, start_jitter_m=0.5)
    assert report.success and report.reason == "goal" and report.final_true_error_m <= 1.5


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


#: The GPS-free CI mission flown on VO with model/ci/selfattention_small.pt (seed 0, 128 px camera),
#: measured on the 2-core AMD EPYC dev machine on 2026-12-12 with `simvo fly --checkpoint
#: model/ci/selfattention_small.pt` (1 and 2 torch threads): the flight ends at the geofence floor
#: after 12.9 s, 15.23-15.24 m from the goal, the VO position 19.0 m off after 31.2 m flown (61% of
#: the distance): the estimate climbs steadily while the drone holds height and then sinks, so the
#: altitude hold flies it down (model/ci/README.md). The same flight on model/ci/deepvo_small.pt
#: ends 18.6 m from the goal with 177% drift, so these bounds fail for a VO as poor as that.
#: Bounds: the measured figures + ~15%; tighten them when a better checkpoint lands.
VO_MISSION_FINAL_ERROR_BOUND_M = 17.5
VO_MISSION_DRIFT_BOUND = 0.70


def test_gps_free_mission_on_vo_ends_within_the_measured_radius():
    """The CI mission on the small CI checkpoint ends within the radius measured for it (above).

    The checkpoint is a regression reference, not usable odometry (model/ci/README.md): it does not
    reach the goal. This test fails when a change to the renderer, scene, engine or checkpoint makes
    closed-loop VO navigation worse than measured; tighten the bounds when a better checkpoint lands.
    """
    from simvo.regression import CHECKPOINTS

    report = fly_mission("ci_small_hop", nav_source="vo", checkpoint=str(CHECKPOINTS["SelfAttentionVO"]),
                         resolution_px=128, seed=0)
    assert report.reason in {"goal", "geofence", "time limit"}  # not a crash
    assert np.all(np.isfinite(report.est_xyz)) and report.final_nav_error_m > 0.01  # the estimate is VO
    np.testing.assert_allclose(report.est_xyz[0], report.true_xyz[0], atol=1e-9)  # known take-off pose
    assert report.final_true_error_m <= VO_MISSION_FINAL_ERROR_BOUND_M
    assert report.nav_error_per_distance <= VO_MISSION_DRIFT_BOUND


def test_tilt_aided_vo_takes_roll_and_pitch_from_the_attitude_estimate():
    """With exact VO motions the tilt-aided source is the truth, but for the modelled AHRS tilt error."""
    from simvo import geometry as geo
    from simvo.envs.navigation import VOTiltAidedSource

    rng = np.random.default_rng(0)
    poses = [geo.se3_from_rt(geo.so3_exp(rng.normal(0, 0.2, 3)), rng.normal(0, 5, 3)) for _ in range(6)]

    class ExactEngine:  # camera-to-first-camera poses, as the streaming engine gives
        def __init__(self):
            self.i = 0

        def push(self, frame):
            self.i += 1
            return geo.se3_relative(poses[0], poses[self.i - 1])

    exact = VOTiltAidedSource(ExactEngine, tilt_bias_rad=0.0, tilt_noise_rad=0.0)
    exact.reset(poses[0], None, np.random.default_rng(1))
    for T in poses[1:]:
        np.testing.assert_allclose(exact.update(None, T), T, atol=1e-9)
    noisy = VOTiltAidedSource(ExactEngine, tilt_bias_rad=0.01, tilt_noise_rad=0.0)
    noisy.reset(poses[0], None, np.random.default_rng(1))
    T = noisy.update(None, poses[1])
    np.testing.assert_allclose(T[:3, 3], poses[1][:3, 3], atol=1e-9)  # the first step's translation is VO's
    angle = np.linalg.norm(geo.so3_log(T[:3, :3].T @ poses[1][:3, :3]))
    assert 0.001 < angle < 0.05  # only the tilt bias
