"""Reference trajectories for tests/test_step_reference.py, recorded before the hot-path rewrite of
the environment step, the servo loop's physics step, the thesis law and the ROI renderer (commit
1d9be0e): run it with that commit's package to regenerate ``step_reference.npz``.

    python tests/data/make_step_reference.py tests/data/step_reference.npz
"""
import sys

import gymnasium as gym
import numpy as np

import mjmanip  # noqa: F401
from mjmanip.envs.policies import ThesisServo, env_kwargs
from mjmanip.model import robots


def thesis_policy(measurement: str, steps: int):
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
    env.close()
    return np.array(q), np.array(y), np.array(v)


def reach(steps: int):
    env = gym.make("mjmanip/Reach-v0")
    obs, _ = env.reset(seed=3)
    env.action_space.seed(3)
    out, rew = [obs], []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        out.append(obs)
        rew.append(r)
        if term or trunc:
            obs, _ = env.reset()
    env.close()
    return np.array(out), np.array(rew)


def main(path: str) -> None:
    data = {}
    for meas, steps in (("projection", 3000), ("rendered", 1000)):
        q, y, v = thesis_policy(meas, steps)
        data.update({f"{meas}_q": q, f"{meas}_y": y, f"{meas}_v": v})
    data["reach_obs"], data["reach_reward"] = reach(300)
    np.savez_compressed(path, **data)


if __name__ == "__main__":
    main(sys.argv[1])
