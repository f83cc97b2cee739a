"""mjmanip/Reach-v0: Gymnasium conformance, reproducibility, bad input."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mjmanip  # noqa: F401  (registers the environments)
from mjmanip.model import robots

CASES = [dict(), dict(action="position"), dict(robot="scara"), dict(robot=robots.angular3(), action="position")]


@pytest.mark.parametrize("normalize", [False, True], ids=["ranges", "normalized"])
@pytest.mark.parametrize("kwargs", CASES, ids=["crs-torque", "crs-position", "scara", "angular3-object"])
def test_check_env(kwargs, normalize):
    """Only the normalisation advice, and not even that with normalize_action=True: every Box is
    bounded (unlimited hinges are observed wrapped, speeds clipped), actions are float32."""
    import warnings

    env = gym.make("mjmanip/Reach-v0", normalize_action=normalize, **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    msgs = {str(w.message) for w in caught}
    assert all("we recommend using a symmetric and normalized space" in m for m in msgs), msgs
    assert bool(msgs) != normalize, msgs
    assert env.action_space.dtype == np.float32 and env.observation_space.dtype == np.float64
    env.close()


def test_unlimited_hinges_are_observed_wrapped_and_normalized_actions_span_the_range():
    env = gym.make("mjmanip/Reach-v0", robot="angular3", normalize_action=True).unwrapped
    env.reset(seed=0, options={"qpos": [7.0, -4.0, 0.5]})
    obs = env._observe()
    np.testing.assert_allclose(obs[:3], [7.0 - 2 * np.pi, -4.0 + 2 * np.pi, 0.5])
    assert obs in env.observation_space
    env.step(np.array([1.0, -1.0, 0.0], np.float32))
    np.testing.assert_allclose(env.data.ctrl, [env._act_hi[0], env._act_lo[1], 0.5 * (env._act_lo[2] + env._act_hi[2])])
    env.close()


def rollout(seed, steps=50):
    env = gym.make("mjmanip/Reach-v0")
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        out.append(np.r_[obs, reward, info["distance"]])
    env.close()
    return np.concatenate(out)


def test_seeded_episodes_are_bit_identical():
    assert np.array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3), rollout(4))


def test_goal_is_reachable_and_position_servo_reaches_it():
    env = gym.make("mjmanip/Reach-v0", action="position", robot="angular3", frame_skip=20)
    env.reset(seed=0)
    base = env.unwrapped
    q_goal = np.array([0.4, -0.6, 0.9])
    obs, info = env.reset(seed=1, options={"goal": base.robot.fk(q_goal)[:3, 3]})
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(q_goal)
        if terminated:
            break
    assert terminated and info["is_success"] and info["distance"] < base.goal_tolerance


def test_time_limit_truncates():
    env = gym.make("mjmanip/Reach-v0", max_episode_steps=5, terminate_on_success=False)
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(action="velocity"), "action must be 'torque' or 'position'"),
        (dict(goal_tolerance=0.0), "goal_tolerance must be a positive"),
        (dict(torque_limit=-1.0), "torque_limit must be positive"),
        (dict(frame_skip=0), "frame_skip must be a positive integer"),
        (dict(robot="ur5"), "unknown robot 'ur5'"),
    ],
)
def test_bad_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("mjmanip/Reach-v0", **kwargs)


def test_bad_reset_options_and_actions():
    env = gym.make("mjmanip/Reach-v0").unwrapped
    with pytest.raises(ValueError, match=r"options\['goal'\] must be a finite 3-vector"):
        env.reset(options={"goal": [0.1, np.nan, 0.2]})
    with pytest.raises(ValueError, match=r"options\['qpos'\] must be 3 finite joint positions"):
        env.reset(options={"qpos": [0.0, 1.0]})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be 3 finite values"):
        env.step(np.array([0.0, np.inf, 0.0]))
