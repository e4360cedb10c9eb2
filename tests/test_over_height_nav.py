"""A VO of translation over height in the flight stack: the filter's extended Kalman update, the source's
measurements, the stack's fusion and the noise file's unit."""

from __future__ import annotations

import numpy as np
import pytest

from simvo import geometry as geo
from simvo.flight.filter import FilterNoise, InertialFilter
from test_flight import biased_takeoff

DT = 1.0 / 250.0


def test_the_over_height_update_is_linearised_right_gated_and_needs_a_height():
    """Its Jacobian is the finite difference of ``(p - c) / (c_z - ground)``; twice the true motion is
    rejected; a clone 10 cm above the ground fuses nothing and counts no rejection."""
    kf = InertialFilter()
    kf.reset(np.array([1.0, 2.0, 4.0]), velocity_xyz=[2.0, 0.5, 0.1])
    for _ in range(40):
        kf.predict(np.zeros(3), DT)
    x0, P0 = kf.x.copy(), kf.P.copy()

    def h(x):
        return (x[0:3] - x[9:12]) / (x[11] - 0.5)

    captured = {}
    real = kf._gated
    kf._gated = lambda H, y, R, kind: captured.update(H=H.copy(), y=y.copy()) or real(H, y, R, kind)
    kf.update_displacement_over_height(h(x0) + [0.01, 0.0, -0.02], np.eye(3), ground_z_m=0.5)
    np.testing.assert_allclose(captured["y"], [0.01, 0.0, -0.02], atol=1e-12)
    J = np.stack([(h(x0 + e * 1e-6) - h(x0 - e * 1e-6)) / 2e-6 for e in np.eye(len(x0))], axis=1)
    np.testing.assert_allclose(captured["H"], J, atol=1e-7)
    kf.x, kf.P, kf._gated = x0.copy(), P0.copy(), real
    tight = np.eye(3) * (0.01 * np.linalg.norm(h(x0))) ** 2
    assert not kf.update_displacement_over_height(2 * h(x0), tight, ground_z_m=0.5).accepted
    r = kf.update_displacement_over_height(h(x0) * 1.01, tight, ground_z_m=0.5)
    assert r.accepted and r.kind == "displacement-over-height"
    kf.reset(np.array([0.0, 0.0, 0.1]), velocity_xyz=[2.0, 0.0, 0.0])
    for _ in range(40):
        kf.predict(np.zeros(3), DT)
    r = kf.update_displacement_over_height(np.array([0.5, 0.0, 0.0]), np.eye(3) * 1e-4)
    assert not r.accepted and r.kind == "over-height-baseline" and kf.rejected_streak_s == 0.0


def fly_over_height(with_vo: bool, seed: int = 0, sigma: float = 0.004):
    """Take-off from a hover 3 m up, believed 3.3 m (the height is known only to its prior); 2.5 s at 1 m/s^2
    forward, then 5 s of cruise, with an accelerometer bias of 0.1 m/s^2 along the track; with ``with_vo``,
    every 25 Hz frame the motion over the frame's true height (``sigma`` heights of noise per axis, about
    1 cm), fused with a clone per frame. Returns (filter, true position, true velocity)."""
    rng = np.random.default_rng(seed)
    kf = InertialFilter(FilterNoise(initial_position_m=0.3))
    kf.reset(np.array([0.0, 0.0, 3.3]))
    clone = {"c": np.array([0.0, 0.0, 3.0])}

    def on_step(k, p_true):
        if with_vo and k % 10 == 0:
            u = (p_true - clone["c"]) / clone["c"][2] + rng.normal(0.0, sigma, 3)
            kf.update_displacement_over_height(u, np.eye(3) * sigma ** 2)
            kf.clone()
            clone["c"] = p_true.copy()

    p_true, v_true = biased_takeoff(kf, 7.5, on_step)
    return kf, p_true, v_true


def test_motions_over_height_hold_the_speed_the_accelerometer_bias_would_take():
    """Without the VO the bias takes the speed 0.75 m/s off in 7.5 s; with its motions over height (scaled by
    the filter's own, wrong, height) the bias is learned and the speed and the track stay right, and the height
    comes within 0.2 m of the truth: the acceleration shows the IMU's metres beside the images' heights (in
    cruise speed and height together are a scale the motions cannot see)."""
    blind, _, v_true = fly_over_height(False)
    assert blind.velocity_xyz[0] - v_true[0] > 0.7
    for seed in range(3):
        kf, p_true, v_true = fly_over_height(True, seed)
        assert kf.velocity_xyz[0] == pytest.approx(v_true[0], abs=0.3)
        assert kf.accel_bias_xyz[0] == pytest.approx(0.1, abs=0.05)
        assert abs(kf.position_xyz[2] - p_true[2]) < 0.2  # believed 0.3 m off
        assert np.linalg.norm(kf.position_xyz[:2] - p_true[:2]) < 1.0  # of 15.6 m flown; blind: 2.8 m


class _ScaledExactEngine:
    """A perfect ground-height VO along ``poses`` at ``height_m`` over the ground: its translations are
    ``t * unit / h`` (what ``--translation-target ground-height`` trains a network to give)."""

    def __init__(self, poses, height_m: float, unit_m: float):
        self.poses, self.i, self.scale = poses, 0, unit_m / height_m

    def push(self, frame):
        self.i += 1
        T = geo.se3_relative(self.poses[0], self.poses[self.i - 1])
        T[:3, 3] *= self.scale
        return T


def _stack(poses, noise, *, ground_z_m, height_m=3.0, unit_m=4.0, dt=0.04):
    from simvo.flight.sources import LearnedVOSource, SourceInputs
    from simvo.flight.stack import FlightStack, StackSettings
    from simvo.sim.drone import drone_from_model
    from simvo.sim.scene import build_scene

    drone = drone_from_model(build_scene("ci_small", render_size=(32, 32)).model)
    src = LearnedVOSource(lambda: _ScaledExactEngine(poses, height_m, unit_m), noise, over_height_unit_m=unit_m)
    stack = FlightStack(drone, 250, src, settings=StackSettings(ground_z_m=ground_z_m))
    stack.reset(np.array([0.0, 0.0, height_m]), 0.0, np.array([0, 0, 9.81]), SourceInputs(0.0, None),
                np.random.default_rng(0))
    for k in range(1, len(poses)):
        for _ in range(int(round(dt * 250))):
            stack.on_imu(np.array([0, 0, 9.81]), np.zeros(3), 1 / 250)
        stack.on_frame(SourceInputs(k * dt, None))
    return stack


def test_the_stack_fuses_motions_over_height_over_a_level_map_and_skips_them_without_one():
    from simvo.flight.sources import MotionNoise

    noise = MotionNoise((0.003, 0.003, 0.003), 0.001, "height")
    poses = [np.eye(4)] * 51
    stack = _stack(poses, noise, ground_z_m=0.0)
    assert stack.fault is None and stack.log.accepted["displacement-over-height"] == 50 and not stack.log.rejected
    assert np.linalg.norm(stack.estimate().position_xyz - [0, 0, 3.0]) < 0.01
    # a VO reporting 3.5 m/s forward at rest is denied by the IMU within 1 s, as a metric one is
    fast = _stack([geo.se3_from_rt(np.eye(3), [0.0, 0.0, 0.14 * k]) for k in range(51)], noise, ground_z_m=0.0)
    assert "rejected for 1.0 s" in fast.fault and np.linalg.norm(fast.estimate().velocity_xyz) < 0.01
    # at 1 m/s its first motions pass the gate and pull the height down with the speed up, until the height is
    # too uncertain to scale by (5 of its sigmas): the stack then falls silent into a fault (2 s after the last
    # accepted motion), with 0.44 m/s of false speed in its estimate
    slow = _stack([geo.se3_from_rt(np.eye(3), [0.0, 0.0, 0.04 * k]) for k in range(76)], noise, ground_z_m=0.0)
    assert "no navigation measurement accepted" in slow.fault and slow.log.rejected["over-height-baseline"] > 40
    assert np.linalg.norm(slow.estimate().velocity_xyz) < 0.5
    # no map of a level ground: nothing to scale by, nothing fused; the stack falls silent into a fault
    blind = _stack([np.eye(4)] * 76, noise, ground_z_m=None)
    assert "displacement-over-height" not in blind.log.accepted and blind.log.skipped == 50  # then the fault
    assert blind.fault is not None and "no navigation measurement accepted" in blind.fault


def test_the_source_reports_heights_and_checks_its_noise_unit(tmp_path):
    from simvo.flight.calibration import load_motion_noise, write_motion_noise
    from simvo.flight.sources import LearnedVOSource, MotionNoise, SourceInputs

    poses = [geo.se3_from_rt(np.eye(3), [0.01 * k, 0.0, 0.1 * k]) for k in range(3)]
    noise = MotionNoise((0.002, 0.003, 0.004), 0.001, "height")
    src = LearnedVOSource(lambda: _ScaledExactEngine(poses, 2.0, 4.0), noise, over_height_unit_m=4.0)
    src.reset(SourceInputs(0.0, None), None)
    (m,) = src.update(SourceInputs(0.04, None))
    assert m.kind == "motion_over_height"
    np.testing.assert_allclose(m.translation_ref, [0.005, 0.0, 0.05], atol=1e-12)  # metres over the 2 m height
    np.testing.assert_allclose(np.sqrt(np.diag(m.translation_cov)), [0.002, 0.003, 0.004])
    with pytest.raises(ValueError, match="noise is in 'm'"):
        LearnedVOSource(lambda: None, MotionNoise((0.01,) * 3, 0.001), over_height_unit_m=4.0)
    with pytest.raises(ValueError, match="noise is in 'height'"):
        LearnedVOSource(lambda: None, noise)
    ck = tmp_path / "gh.pt"
    path = write_motion_noise(ck, noise, measured_on="val", pairs=10)
    assert "translation_sigma_over_height" in path.read_text()
    assert load_motion_noise(ck) == noise
    write_motion_noise(ck, MotionNoise((0.01, 0.02, 0.03), 0.002), measured_on="val", pairs=10)
    assert load_motion_noise(ck).translation_unit == "m"


def test_the_env_flies_a_ground_height_checkpoint_only_over_level_ground_with_noise_in_heights(tmp_path):
    """The env's source for a ground-height checkpoint reports motions over height; over a scene without level
    ground, or with a noise file measured in metres, it refuses in one line."""
    from simvo.envs.vonav_v0 import VONavEnv
    from simvo.errors import ConfigError
    from simvo.flight.calibration import write_motion_noise
    from simvo.flight.sources import MotionNoise
    from simvo.models import build_model
    from simvo.models.presets import ModelPreset
    from simvo.data.normalization import Normalization
    from simvo.training.checkpoints import save_checkpoint

    tiny = ModelPreset(name="tiny", image_width_px=64, image_height_px=64, channel_multiplier=0.0625,
                       rnn_hidden_size=8, rnn_num_layers=1, attention_layers=1, attention_heads=2, head_hidden_size=8)
    ck = save_checkpoint(tmp_path / "gh.pt", {
        "model_kind": "selfattention", "preset": tiny.to_dict(), "model_state": build_model("selfattention", tiny).state_dict(),
        "normalization": Normalization((0.4, 0.5, 0.6), (0.2, 0.25, 0.3)).to_dict(), "epoch": 1,
        "train_config": {"translation_target": "ground-height"}})
    write_motion_noise(ck, MotionNoise((0.003, 0.003, 0.005), 0.002, "height"), measured_on="test", pairs=2)
    env = VONavEnv(mission="ci_small_hop", nav_source="vo", checkpoint=str(ck), resolution_px=32)
    try:
        src = env._make_source()
        assert src.over_height_unit_m == 4.0 and src.noise.translation_unit == "height"
        env._level_ground_z_m = None  # as over outdoor's terrain
        with pytest.raises(ConfigError, match="has no level ground"):
            env._make_source()
        env._level_ground_z_m = 0.0
        write_motion_noise(ck, MotionNoise((0.01, 0.01, 0.02), 0.002), measured_on="test", pairs=2)
        with pytest.raises(ConfigError, match="measured for another translation unit"):
            env._make_source()
    finally:
        env.close()
