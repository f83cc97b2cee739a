"""Gymnasium environments of mjmanip (installed as ``mjmanip.envs``), registered under the
``mjmanip/`` namespace when :mod:`mjmanip` is imported.

Gymnasium 1.x's convention for third-party environments::

    import gymnasium as gym
    import mjmanip

    gym.register_envs(mjmanip)  # a no-op that documents the import (and keeps linters quiet)
    env = gym.make("mjmanip/VisualServo-v0")

``gym.make("mjmanip:mjmanip/Reach-v0")`` imports the package itself. This module imports nothing
but Gymnasium: the environment classes load when an environment is made.

``gym.make_vec(env_id, num_envs)`` gives a :class:`mjmanip.envs.vector.ThreadedVectorEnv` (the
copies stepped on threads, equal to ``SyncVectorEnv``'s step for step; ``nthread=`` as a keyword);
``vectorization_mode="sync"`` gives Gymnasium's ``SyncVectorEnv`` (and takes ``wrappers=``).
"""
from __future__ import annotations

import gymnasium as gym

__all__ = ["register_envs", "ENV_IDS"]

ENV_IDS = {
    "mjmanip/Reach-v0": dict(entry_point="mjmanip.envs.reach:ReachEnv", max_episode_steps=300,
                             vector_entry_point="mjmanip.envs.vector:make_reach_vector_env"),
    # truncates itself after time_limit simulated seconds (default 30 s), whatever the control period
    "mjmanip/VisualServo-v0": dict(entry_point="mjmanip.envs.visual_servo:VisualServoEnv",
                                   vector_entry_point="mjmanip.envs.vector:make_visual_servo_vector_env"),
}


def register_envs() -> None:
    """Register every environment of :data:`ENV_IDS` (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, **kwargs)
