"""The thesis controller as a baseline policy over mjmanip/VisualServo-v0 (observations only)."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mjmanip  # noqa: F401  (registers the environments)
from mjmanip.model import robots
from mjmanip.envs.policies import ThesisServo, env_kwargs


@pytest.mark.parametrize("sampling", ["continuous", "multirate"])
def test_thesis_servo_reaches_the_test_one_goal(sampling):
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form", time_limit=10.0, **env_kwargs(sampling))
    base = env.unwrapped
    policy = ThesisServo(base.robot, base.dt, sampling=sampling)
    obs, info = env.reset(options={"preset": "test-one"})
    policy.reset(obs)
    assert info["pixel_error"] > 800
    peak = 0.0
    while True:
        action = policy(obs)
        peak = max(peak, float(np.abs(action).max()))
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    # the control issue measured 5 px within 6.9 s in both configurations, peak 4.3–4.5 V
    assert info["termination"] == "goal_reached" and info["pixel_error"] <= 5.0
    assert base.data.time < 8.0 and peak < 15.0


def test_rendered_multirate_servo_starts_converging():
    env = gym.make("mjmanip/VisualServo-v0", measurement="rendered", time_limit=2.0, **env_kwargs("multirate"))
    base = env.unwrapped
    policy = ThesisServo(base.robot, base.dt, sampling="multirate")
    obs, info = env.reset(options={"preset": "test-one"})
    policy.reset(obs)
    start = info["pixel_error"]
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    assert truncated and obs["visible"].all() and info["pixel_error"] < 0.6 * start


def test_bad_arguments():
    with pytest.raises(ValueError, match="needs a 3-joint robot"):
        ThesisServo(robots.puma560(), 0.001)
    with pytest.raises(ValueError, match="sampling must be 'continuous' or 'multirate'"):
        env_kwargs("thesis")
