"""``simvo bench env``: closed-loop env steps per second and real-time factor on this machine.

One episode of ``simvo/VONav-v0`` on the ``ci_small_hop`` mission with the built-in waypoint
policy, per navigation source: ground truth (physics + rendering only: the privileged path),
noisy (physics + rendering + the onboard stack: IMU, Mahony attitude, Kalman filter at the
control rate), VIO (the stack and the classical front end: KLT tracks, a rotation-only fit each
frame, directions solved with the gyro's rotation held, no essential matrix, the ground's
homography per direction) and VO (the stack plus the streaming engine with the committed CI
checkpoint, preset small_64px: the 128 px camera frames are resized to 64 px for the model), at
128 px. Real-time factor = simulated seconds / wall seconds; one env step is one 25 Hz camera frame.

Each source's episode (the same one: seed 0) is timed ``repeats`` times, the sources interleaved
(ground truth, noisy, VIO, VO, then again), and the median is reported with the range: the 2-core
VM's speed drifts by up to 1.5x within minutes (identical VIO episodes ran at 35-46 steps/s), and
interleaving lets that drift reach every source alike.
"""

from __future__ import annotations

import time

from simvo.resources import data_dir

CI_CHECKPOINT = data_dir("model") / "ci" / "selfattention_small.pt"


def bench_env(quick: bool = False, resolution_px: int = 128, checkpoint: str | None = None,
              repeats: int | None = None) -> list[dict]:
    """One row per navigation source: median steps/s over ``repeats`` interleaved runs of its
    episode (default 3; 1 with ``quick``, which also stops each episode after 40 steps)."""
    from statistics import median

    ckpt = checkpoint or (str(CI_CHECKPOINT) if CI_CHECKPOINT.is_file() else None)
    repeats = (1 if quick else 3) if repeats is None else int(repeats)
    navs = ("groundtruth", "noisy", "vio", "vo")
    runs: dict[str, list[dict]] = {nav: [] for nav in navs}
    for _ in range(repeats):
        for nav in navs:
            if nav == "vo" and ckpt is None:
                continue
            runs[nav].append(_episode(nav, ckpt, resolution_px, 40 if quick else 10_000))
    rows = []
    for nav in navs:
        if not runs[nav]:
            rows.append({"nav_source": nav, "note": "no checkpoint (model/ci/selfattention_small.pt missing)"})
            continue
        rates = [r["steps_per_s"] for r in runs[nav]]
        last = runs[nav][-1]
        mid = median(rates)
        rows.append({"nav_source": nav, "resolution_px": resolution_px, "steps": last["steps"],
                     "steps_per_s": mid, "steps_per_s_range": f"{min(rates):.3g}-{max(rates):.3g}",
                     "real_time_factor": mid * last["dt"], "success": last["success"],
                     "final_nav_error_m": last["final_nav_error_m"], "outcome": last["outcome"]})
    return rows


def _episode(nav: str, checkpoint: str | None, resolution_px: int, limit: int) -> dict:
    """One timed episode of ``nav`` on ci_small_hop from seed 0 (env construction not timed)."""
    from simvo.envs.vonav_v0 import VONavEnv
    from simvo.jobs.fly import waypoint_policy

    env = VONavEnv(nav_source=nav, checkpoint=checkpoint, resolution_px=resolution_px)
    obs, _ = env.reset(seed=0)
    steps, t0 = 0, time.perf_counter()
    while steps < limit:
        a = waypoint_policy(obs, cruise_speed_mps=env.mission.cruise_speed_mps, max_speed_mps=env.limits[0],
                            max_climb_mps=env.limits[2], max_yaw_rate_rad_s=env.limits[3])
        obs, _, term, trunc, info = env.step(a)
        steps += 1
        if term or trunc:
            break
    wall = time.perf_counter() - t0
    env.close()
    return {"steps": steps, "steps_per_s": steps / wall, "dt": env.dt, "success": bool(info["is_success"]),
            "final_nav_error_m": info["nav_error_m"], "outcome": info["outcome"]}
