"""``simvo bench env``: closed-loop env steps per second and real-time factor on this machine.

One episode of ``simvo/VONav-v0`` on the ``ci_small_hop`` mission with the built-in waypoint
policy, per navigation source: ground truth (physics + rendering only: the privileged path),
noisy (physics + rendering + the onboard stack: IMU, Mahony attitude, Kalman filter at the
control rate), VIO (the stack and the classical front end: KLT tracks, a rotation-only fit each
frame, directions solved with the gyro's rotation held, no essential matrix) and VO (the stack plus the streaming engine with the
committed CI checkpoint, preset small_64px: the 128 px camera frames are resized to 64 px for the
model), at 128 px. Real-time factor = simulated
seconds / wall seconds; one env step is one 25 Hz camera frame.
"""

from __future__ import annotations

import time

from simvo.resources import data_dir

CI_CHECKPOINT = data_dir("model") / "ci" / "selfattention_small.pt"


def bench_env(quick: bool = False, resolution_px: int = 128, checkpoint: str | None = None) -> list[dict]:
    from simvo.envs.vonav_v0 import VONavEnv
    from simvo.jobs.fly import waypoint_policy

    ckpt = checkpoint or (str(CI_CHECKPOINT) if CI_CHECKPOINT.is_file() else None)
    rows = []
    for nav in ("groundtruth", "noisy", "vio", "vo"):
        if nav == "vo" and ckpt is None:
            rows.append({"nav_source": nav, "note": "no checkpoint (model/ci/selfattention_small.pt missing)"})
            continue
        env = VONavEnv(nav_source=nav, checkpoint=ckpt, resolution_px=resolution_px)
        obs, _ = env.reset(seed=0)
        steps, t0 = 0, time.perf_counter()
        limit = 40 if quick else 10_000
        while steps < limit:
            a = waypoint_policy(obs, cruise_speed_mps=env.mission.cruise_speed_mps, max_speed_mps=env.limits[0],
                                max_climb_mps=env.limits[2], max_yaw_rate_rad_s=env.limits[3])
            obs, _, term, trunc, info = env.step(a)
            steps += 1
            if term or trunc:
                break
        wall = time.perf_counter() - t0
        env.close()
        rows.append({"nav_source": nav, "resolution_px": resolution_px, "steps": steps,
                     "steps_per_s": steps / wall, "real_time_factor": steps * env.dt / wall,
                     "success": bool(info["is_success"]), "final_nav_error_m": info["nav_error_m"],
                     "outcome": info["outcome"]})
    return rows
