"""Gymnasium environments (layer: above ``stream`` and ``nav``; below the jobs).

``import simvo`` (or any simvo module) registers them, so ``gymnasium.make("simvo/VONav-v0")``
works after it; Gymnasium 1.x reads no entry points, hence the registration at import.

Layer 3 of the package (README "Layout"): imports only its own layer and layers 0-2 (and stream);
`tests/test_layers.py` checks it.
"""

from __future__ import annotations

#: Steps of the default mission (ci_small_hop: 20 s at the default 25 Hz camera): the registered
#: ``max_episode_steps`` (a test checks it against the mission file).
DEFAULT_MAX_EPISODE_STEPS = 500


def register_envs() -> None:
    """Register simvo's envs with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if "simvo/VONav-v0" not in registry:
        register(id="simvo/VONav-v0", entry_point="simvo.envs.vonav_v0:VONavEnv",
                 max_episode_steps=DEFAULT_MAX_EPISODE_STEPS, disable_env_checker=False)


register_envs()
