"""Gymnasium environments. ``import simvo.envs`` registers them; Gymnasium also finds them
through the ``gymnasium.envs`` entry point, so ``gymnasium.make("simvo/VONav-v0")`` works as is."""

from __future__ import annotations


def register_envs() -> None:
    """Register simvo's envs with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if "simvo/VONav-v0" not in registry:
        register(id="simvo/VONav-v0", entry_point="simvo.envs.vonav_v0:VONavEnv", disable_env_checker=False)


register_envs()
