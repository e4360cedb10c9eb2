"""Gymnasium environments (layer: above ``stream`` and ``flight``; below the jobs).

``import simvo`` (or any simvo module) registers them, so ``gymnasium.make("simvo/VONav-v0")``
works after it; Gymnasium 1.x reads no entry points, hence the registration at import.

Layer 3 of the package (README "Layout"): imports only its own layer and layers 0-2 (and stream);
`tests/test_layers.py` checks it.
"""

from __future__ import annotations

#: The registered ``max_episode_steps``: none. Each mission has its own time limit, and the env
#: truncates at it (``env.max_steps`` = time limit x camera rate: 500 steps for ci_small_hop, 875 for
#: high_survey at 25 Hz), so a fixed TimeLimit would cut the longer missions (it cut high_survey at 500).
DEFAULT_MAX_EPISODE_STEPS = None


def register_envs() -> None:
    """Register simvo's envs with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if "simvo/VONav-v0" not in registry:
        register(id="simvo/VONav-v0", entry_point="simvo.envs.vonav_v0:VONavEnv",
                 max_episode_steps=DEFAULT_MAX_EPISODE_STEPS, disable_env_checker=False)


register_envs()
