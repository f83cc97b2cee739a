"""Gymnasium environments of mjmanip (installed as ``mjmanip.envs``), registered under the
``mjmanip/`` namespace when :mod:`mjmanip` is imported.

Gymnasium 1.x's convention for third-party environments::

    import gymnasium as gym
    import mjmanip

    gym.register_envs(mjmanip)  # a no-op that documents the import (and keeps linters quiet)
    env = gym.make("mjmanip/VisualServo-v0")

``gym.make("mjmanip:mjmanip/Reach-v0")`` imports the package itself. This module imports nothing
but Gymnasium: the environment classes load when an environment is made.
"""
from __future__ import annotations

import gymnasium as gym

__all__ = ["register_envs", "ENV_IDS"]

ENV_IDS = {
    "mjmanip/Reach-v0": dict(entry_point="mjmanip.envs.reach:ReachEnv", max_episode_steps=300),
    # truncates itself after time_limit simulated seconds (default 30 s), whatever the control period
    "mjmanip/VisualServo-v0": dict(entry_point="mjmanip.envs.visual_servo:VisualServoEnv"),
}


def register_envs() -> None:
    """Register every environment of :data:`ENV_IDS` (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, **kwargs)
