"""Regenerate ``step_reference.npz`` for tests/test_step_reference.py — only for an intended
change of what the environments compute (say which in the commit):

    python tests/data/make_step_reference.py [PATH]

It records, with the installed mjmanip: the thesis policy driving VisualServo-v0 from test one
(multirate sampling; closed-form projection for 3000 steps, rendered cameras for 1000), every
10th step's joint angles, image coordinates and voltages; and Reach-v0 under seeded random
torques for 300 steps, its observations and rewards. The stored file was recorded before the
hot-path rewrite of the environment step, the loop's physics step, the thesis law and the ROI
renderer (commit 1d9be0e), so the test shows the rewrite changed nothing.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable

import gymnasium as gym
import numpy as np

import mjmanip  # noqa: F401
from mjmanip.envs.policies import ThesisServo, env_kwargs
from mjmanip.model import robots

#: (measurement, steps) of the thesis-policy runs
RUNS = (("closed-form", 3000), ("rendered", 1000))
REACH_STEPS = 300


def thesis_policy(measurement: str, steps: int, each: Callable | None = None):
    """(q, y, v) every 10th step; ``each(env)`` is called there too (the oracle's hook)."""
    env = gym.make("mjmanip/VisualServo-v0", measurement=measurement, **env_kwargs("multirate")).unwrapped
    policy = ThesisServo(robots.crs_a465(), env.dt, sampling="multirate")
    obs, _ = env.reset(seed=0, options={"preset": "test-one"})
    policy.reset(obs)
    q, y, v = [], [], []
    for k in range(steps):
        a = policy(obs)
        obs, *_ = env.step(a)
        if k % 10 == 0:
            q.append(env.data.qpos.copy())
            y.append(obs["image_coords"].copy())
            v.append(a)
            if each is not None:
                each(env)
    env.close()
    return np.array(q), np.array(y), np.array(v)


def reach(steps: int, each: Callable | None = None):
    """(observations, rewards) of Reach-v0 under seeded random torques; ``each(env)`` every step."""
    env = gym.make("mjmanip/Reach-v0")
    obs, _ = env.reset(seed=3)
    env.action_space.seed(3)
    out, rew = [obs], []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        out.append(obs)
        rew.append(r)
        if each is not None:
            each(env.unwrapped)
        if term or trunc:
            obs, _ = env.reset()
    env.close()
    return np.array(out), np.array(rew)


def main(argv: list[str]) -> None:
    path = Path(argv[0]) if argv else Path(__file__).with_name("step_reference.npz")
    data = {}
    for meas, steps in RUNS:
        q, y, v = thesis_policy(meas, steps)
        data.update({f"{meas}_q": q, f"{meas}_y": y, f"{meas}_v": v})
    data["reach_obs"], data["reach_reward"] = reach(REACH_STEPS)
    np.savez_compressed(path, **data)
    print(path)


if __name__ == "__main__":
    main(sys.argv[1:])
