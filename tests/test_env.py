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


def test_vo_closes_the_loop_with_the_ci_checkpoint():
    """The engine's estimate is the navigation state: it differs from the truth and is reported.

    Measured on ci_small_hop with model/ci/selfattention_small.pt (seed 0): the drone does *not*
    reach the goal yet; VO drifts about 46% of the distance flown and the flight ends at the
    geofence after about 13 s (see model/ci/README.md). This test pins the plumbing, not success.
    """
    from simvo.regression import CHECKPOINTS

    env = make(nav_source="vo", checkpoint=str(CHECKPOINTS["SelfAttentionVO"]), resolution_px=128)
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(info["est_position"], info["true_position"], atol=1e-9)  # known take-off pose
    errors = []
    for _ in range(60):
        a = waypoint_policy(obs, cruise_speed_mps=2.5, max_speed_mps=5, max_climb_mps=2, max_yaw_rate_rad_s=1)
        obs, r, term, trunc, info = env.step(a)
        errors.append(info["vo_error_m"])
        if term or trunc:
            break
    env.close()
    assert np.all(np.isfinite(errors)) and max(errors) > 0.01  # the estimate is VO, not the truth
    np.testing.assert_allclose(obs["position"], info["est_position"])
