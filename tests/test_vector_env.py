"""The threaded vector environment (``mjmanip.envs.vector``): equal to Gymnasium's SyncVectorEnv of
the same copies step for step — observations, rewards, terminations, truncations, infos and
autoresets, bit for bit —, seeded per copy, registered for ``gym.make_vec``, bad input refused."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import mjmanip  # noqa: F401  (registers the environments)
from mjmanip.envs.vector import ThreadedVectorEnv, make_vector_env
from mjmanip.servo.loop import SimulationDiverged


def assert_same(a, b, where=""):
    """Exact equality of two step results (arrays, dicts of arrays, infos with object arrays)."""
    if isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{k}]")
    elif isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert b.dtype == object and a.shape == b.shape, where
        for k, (x, y) in enumerate(zip(a, b)):  # final_obs, final_info of SAME_STEP: None or a copy's own
            assert (x is None) == (y is None), f"{where}[{k}]: {x!r} != {y!r}"
            if x is not None:
                assert_same(x, y, f"{where}[{k}]")
    else:
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), f"{where}: {a} != {b}"


def lockstep(env_id, num_envs, steps, *, seed=7, autoreset_mode=AutoresetMode.NEXT_STEP, **kwargs):
    """Step the threaded vector env (2 threads) and SyncVectorEnv side by side on the same seeded
    random actions; every result must be equal. Returns (episode ends, autoresets seen)."""
    vec = make_vector_env(env_id, num_envs, nthread=2, autoreset_mode=autoreset_mode, **kwargs)
    ref = gym.make_vec(env_id, num_envs, vectorization_mode="sync", vector_kwargs={"autoreset_mode": autoreset_mode},
                       **kwargs)
    assert vec.nthread == 2
    assert_same(vec.reset(seed=seed), ref.reset(seed=seed), "reset")
    rng = np.random.default_rng(seed)
    low, high = vec.action_space.low, vec.action_space.high
    ends = resets = 0
    pending = np.zeros(num_envs, bool)
    for k in range(steps):
        a = rng.uniform(low, high).astype(np.float32)
        got, want = vec.step(a), ref.step(a)
        assert_same(got, want, f"step {k}")
        resets += int(pending.sum())
        pending = got[2] | got[3]
        ends += int(pending.sum())
    vec.close()
    ref.close()
    return ends, resets


def test_reach_equals_sync_vector_env_over_1000_steps():
    """Five copies (an odd number: the threads share them unevenly), 1000 steps: the time limit
    (300 steps) truncates each three times and a wide goal tolerance ends episodes at random steps,
    so the copies autoreset at different steps."""
    ends, resets = lockstep("mjmanip/Reach-v0", 5, 1000)
    assert resets >= 15
    ends, resets = lockstep("mjmanip/Reach-v0", 5, 1000, goal_tolerance=0.15)
    assert resets >= 15 and ends > 15  # terminations besides the truncations


def test_visual_servo_closed_form_equals_sync_vector_env_over_1000_steps():
    """Random volts lose the marker within a few steps: episodes end (marker_lost) and autoreset
    throughout, with the camera frames on their own clock inside each step."""
    ends, resets = lockstep("mjmanip/VisualServo-v0", 3, 1000, measurement="closed-form", time_limit=2.0)
    assert resets >= 30


@pytest.mark.parametrize("kwargs", [dict(action="position"), dict(action_mode="joint_velocity")],
                         ids=["position", "joint-velocity"])
def test_other_action_modes_equal_sync_vector_env(kwargs):
    lockstep("mjmanip/Reach-v0", 3, 150, **kwargs)


def test_same_step_autoreset_equals_sync_vector_env():
    ends, _ = lockstep("mjmanip/Reach-v0", 3, 400, autoreset_mode=AutoresetMode.SAME_STEP, goal_tolerance=0.15)
    assert ends > 0


def test_make_vec_gives_the_threaded_env_and_seeds_each_copy():
    envs = gym.make_vec("mjmanip/Reach-v0", num_envs=3, nthread=2)
    assert isinstance(envs, ThreadedVectorEnv) and isinstance(envs, gym.vector.VectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.single_observation_space == gym.make("mjmanip/Reach-v0").observation_space
    assert envs.action_space.shape == (3, 3) and envs.observation_space.shape[0] == 3
    obs, _ = envs.reset(seed=10)
    obs_list, _ = envs.reset(seed=[10, 11, 12])
    assert np.array_equal(obs, obs_list)
    for i in range(3):
        single = gym.make("mjmanip/Reach-v0")
        assert np.array_equal(single.reset(seed=10 + i)[0], obs[i])
        single.close()
    assert envs.get_attr("frame_skip") == (20, 20, 20)
    envs.close()


def test_a_diverging_copy_raises_in_the_caller():
    envs = make_vector_env("mjmanip/Reach-v0", 4, nthread=2)
    envs.reset(seed=0)
    envs.envs[2].unwrapped.data.qvel[0] = np.nan
    with pytest.raises(SimulationDiverged) as info:
        envs.step(np.zeros((4, 3), np.float32))
    assert "copy 2" in "".join(getattr(info.value, "__notes__", []))
    envs.close()


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="nthread"):
        make_vector_env("mjmanip/Reach-v0", 2, nthread=0)
    with pytest.raises(ValueError, match="num_envs"):
        make_vector_env("mjmanip/Reach-v0", 0)
    with pytest.raises(ValueError, match="nthread must be 1 for environments that render"):
        make_vector_env("mjmanip/VisualServo-v0", 2, nthread=2, measurement="rendered")
    envs = make_vector_env("mjmanip/Reach-v0", 2, nthread=2)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        envs.step(np.zeros((3, 3), np.float32))
    envs.close()


def test_rendering_copies_are_stepped_on_the_calling_thread():
    envs = gym.make_vec("mjmanip/VisualServo-v0", num_envs=2)  # measurement="rendered": its default
    assert envs.nthread == 1
    envs.reset(seed=0)
    envs.step(np.zeros((2, 3), np.float32))
    envs.close()


def test_threads_stop_when_the_env_is_closed_or_dropped():
    import gc
    import threading
    import weakref

    before = threading.active_count()
    envs = make_vector_env("mjmanip/Reach-v0", 3, nthread=2)
    envs.reset(seed=0)
    envs.step(np.zeros((3, 3), np.float32))
    assert threading.active_count() == before + 1
    ref = weakref.ref(envs)
    del envs
    gc.collect()
    assert ref() is None and threading.active_count() == before
    envs = make_vector_env("mjmanip/Reach-v0", 3, nthread=2)
    envs.close()
    envs.close()
    assert threading.active_count() == before
