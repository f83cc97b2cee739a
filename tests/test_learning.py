"""Issue #28, learning: the set-point action modes and their servo amplifier, the normalized
rewards and their bounds, Gymnasium's checker on every mode, the torch-free MLP policy and the
benchmark's ``learned:PATH`` controller."""
from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mjmanip  # noqa: F401  (registers the environments)
from mjmanip.envs.learned import FeatureObservation, HeldPolicy, MLPPolicy, save_policy

VS = "mjmanip/VisualServo-v0"
#: the inner loop's documented tolerance: a held set-point, settled, within this of q (rad)
HOLD_TOL = 1e-3


def _warnings_of_check(env) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    return sorted({str(w.message) for w in caught})


@pytest.mark.parametrize("kwargs", [
    dict(action_mode="joint_velocity"), dict(action_mode="delta_q"),
    dict(action_mode="joint_velocity", reward_mode="pixels"), dict(reward_mode="normalized", normalize_action=True),
    dict(action_mode="joint_velocity", reward_mode="precision")],
    ids=["jv", "dq", "jv-pixels", "voltage-normalized", "jv-precision"])
def test_check_env_is_silent_on_visual_servo(kwargs):
    env = gym.make(VS, measurement="closed-form", time_limit=2.0, **kwargs)
    assert _warnings_of_check(env.unwrapped) == []
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    env.close()


@pytest.mark.parametrize("action,reward_mode", [("joint_velocity", "distance"), ("delta_q", "distance"),
                                                ("joint_velocity", "precision")])
def test_check_env_is_silent_on_reach(action, reward_mode):
    env = gym.make("mjmanip/Reach-v0", action=action, reward_mode=reward_mode)
    assert _warnings_of_check(env.unwrapped) == []
    wrapped = _warnings_of_check(FeatureObservation(gym.make("mjmanip/Reach-v0", action_mode=action,
                                                             reward_mode=reward_mode).unwrapped))
    assert [m for m in wrapped if "has a wrapper applied" not in m] == []  # the features: bounded, float32
    env.close()


def test_the_voltage_mode_is_the_default_and_unchanged():
    """drop_prob=1: the issue's figure — the marker never seen, the episode ends at its 49th step
    with the pixel penalty for every step left (−2658.1 px × 552); and the explicit modes are the
    default's, bit for bit."""
    env = gym.make(VS, drop_prob=1.0)
    env.reset(seed=0)
    for k in range(1, 200):
        _, r, term, trunc, info = env.step(np.zeros(3, np.float32))
        if term:
            break
    assert (k, info["reward_kind"], int(r)) == (49, "marker_lost_terminal", -1467217)
    assert env.unwrapped.servo_amplifier is None
    env.close()
    runs = []
    for kw in (dict(), dict(action_mode="voltage", reward_mode="pixels")):
        env = gym.make(VS, measurement="closed-form", **kw)
        env.reset(seed=1)
        rng = np.random.default_rng(0)
        runs.append([(r, o["image_coords"].tolist()) for o, r, *_ in
                     (env.step(rng.uniform(-5, 5, 3).astype(np.float32)) for _ in range(20))])
        env.close()
    assert runs[0] == runs[1]


def _run(env, action, steps):
    for _ in range(steps):
        out = env.step(np.asarray(action, np.float32))
    return out


@pytest.mark.parametrize("mode", ["joint_velocity", "delta_q"])
def test_the_inner_loop_holds_a_set_point_against_the_scaled_gravity(mode):
    """The thesis plant (g = 1398 m/s²) away from home: zero volts let the arm fall; zero set-point
    motion holds it within HOLD_TOL; after a move the arm settles on the set-point within it."""
    q0 = [0.3, 1.1, -1.9]
    free = gym.make(VS, measurement="closed-form", normalize_action=True)
    free.reset(seed=0, options={"qpos": q0, "goal": (1226, 513, 513)})
    _run(free, [0.0, 0.5, 0.5], 10)  # normalized 0 ↔ 0 V: the motors let go
    assert np.abs(free.unwrapped.data.qpos - q0).max() > 0.05
    env = gym.make(VS, measurement="closed-form", action_mode=mode)
    env.reset(seed=0, options={"qpos": q0, "goal": (1226, 513, 513)})
    u = env.unwrapped
    _run(env, np.zeros(3), 20)
    assert np.abs(u.data.qpos - q0).max() < HOLD_TOL
    _run(env, [0.4, -0.3, 0.2], 5)
    _, _, _, _, info = _run(env, np.zeros(3), 20)  # 1 s to settle
    assert np.abs(u.data.qpos - u.servo_amplifier.q_ref).max() < HOLD_TOL
    assert np.abs(info["voltage"]).max() < 70.0  # inside the ctrlrange: holding, not saturated
    env.close()
    free.close()


def test_joint_velocity_set_points_are_tracked_at_the_documented_speed():
    env = gym.make(VS, measurement="closed-form", action_mode="joint_velocity", max_joint_speed=0.8)
    env.reset(seed=0)
    u = env.unwrapped
    q0 = u.data.qpos.copy()
    _run(env, [0.5, -0.5, 0.25], 10)  # 0.5 s at (0.4, −0.4, 0.2) rad/s
    expected = np.array([0.4, -0.4, 0.2]) * 0.5
    assert np.allclose(u.servo_amplifier.q_ref - q0, expected, atol=1e-9)
    assert np.allclose(u.data.qpos - q0, expected, atol=0.02 * np.abs(expected).max())
    env.close()


def test_reach_set_points_hold_and_move():
    env = gym.make("mjmanip/Reach-v0", action_mode="delta_q", max_delta_q=0.02)
    env.reset(seed=0, options={"qpos": [0.5, 1.0, -1.0]})
    u = env.unwrapped
    _run(env, np.zeros(3), 20)
    assert np.abs(u.data.qpos - [0.5, 1.0, -1.0]).max() < HOLD_TOL
    _run(env, np.ones(3), 5)
    assert np.allclose(u.servo_amplifier.q_ref, [0.6, 1.1, -0.9], atol=1e-12)
    _run(env, np.zeros(3), 25)
    assert np.abs(u.data.qpos - [0.6, 1.1, -0.9]).max() < HOLD_TOL
    env.close()


def _turn_until_lost(**kwargs) -> tuple[list, bool]:
    """VisualServo-v0's base turned at full speed until the episode ends: the marker leaves camera
    one's view and is lost for 1 s. Returns the (reward, reward kind) of every step and whether the
    episode terminated."""
    lost = gym.make(VS, measurement="closed-form", action_mode="joint_velocity", time_limit=10.0, **kwargs)
    lost.reset(seed=0)
    rewards = []
    while True:
        _, r, term, trunc, info = lost.step(np.array([1.0, 0.0, 0.0], np.float32))
        rewards.append((r, info["reward_kind"]))
        if term or trunc:
            break
    lost.close()
    return rewards, term


def test_normalized_rewards_are_bounded_and_losing_the_marker_never_pays():
    env = gym.make(VS, measurement="closed-form", action_mode="joint_velocity", time_limit=3.0, success_bonus=2.0)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(60):
        _, r, term, trunc, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        assert -1.0 <= r <= 0.0 or (info["termination"] == "goal_reached" and r <= 2.0)
        if info["reward_kind"] == "pixel_error":
            assert r == pytest.approx(-info["pixel_error"] / math.sqrt(2452**2 + 1026**2 + 1026**2))
        if term or trunc:
            break
    env.close()
    # the base turned at full speed: the marker leaves camera one's view, lost for 1 s ends the episode
    rewards, term = _turn_until_lost()
    n_total = round(10.0 / 0.05)
    left = n_total - len(rewards)
    assert term and left > 0 and rewards[-1] == (-(1 + left), "marker_lost_terminal")
    assert all(r == -1.0 for r, kind in rewards if kind == "marker_lost_penalty")
    # continuing instead would have earned >= -1 a step for the `left` steps: -(1 + left) is the worst
    # such return, and the terminal reward is bounded by the episode length
    assert all(-1.0 <= r <= 0.0 for r, _ in rewards[:-1]) and rewards[-1][0] >= -(1 + n_total)


def test_precision_rewards_are_the_log_distance_bounded_and_losing_the_marker_never_pays():
    """reward_mode="precision": −ln(1 + e/σ)/ln(1 + D/σ) ∈ [−1, 0]; the lost-marker rule as normalized."""
    D = math.sqrt(2452**2 + 1026**2 + 1026**2)
    env = gym.make(VS, measurement="closed-form", action_mode="joint_velocity", time_limit=3.0,
                   reward_mode="precision", precision_px=8.0)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(60):
        _, r, term, trunc, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        assert -1.0 <= r <= 0.0 or info["termination"] == "goal_reached"
        if info["reward_kind"] == "pixel_error":
            assert r == pytest.approx(-math.log1p(info["pixel_error"] / 8.0) / math.log1p(D / 8.0), rel=1e-12)
        if term or trunc:
            break
    env.close()
    # halving the error pays alike at every scale (the normalized reward pays 0.0018 from 10 to 5 px)
    u = gym.make(VS, measurement="closed-form", action_mode="joint_velocity", reward_mode="precision").unwrapped
    gain = [math.log1p(e / 5.0) - math.log1p(e / 10.0) for e in (10.0, 1000.0)]
    assert u.precision_px == 5.0 and gain[0] / u._log_diag > 0.05 and gain[1] / gain[0] == pytest.approx(1.6, abs=0.1)
    u.close()
    rewards, term = _turn_until_lost(reward_mode="precision")
    left = round(10.0 / 0.05) - len(rewards)
    assert term and left > 0 and rewards[-1] == (-(1 + left), "marker_lost_terminal")
    assert all(r == -1.0 for r, kind in rewards if kind == "marker_lost_penalty")
    assert all(-1.0 <= r <= 0.0 for r, _ in rewards[:-1])
    for bad, match in ((dict(reward_mode="log"), "reward_mode"), (dict(precision_px=0.0), "precision_px")):
        with pytest.raises(ValueError, match=match):
            gym.make(VS, measurement="closed-form", action_mode="joint_velocity", **bad)


def test_reach_precision_reward_is_the_bounded_log_distance():
    env = gym.make("mjmanip/Reach-v0", action="joint_velocity", reward_mode="precision")
    u = env.unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(30):
        _, r, term, trunc, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        assert -1.0 <= r <= 0.0
        assert r == pytest.approx(-math.log1p(info["distance"] / 0.01) / u._log_reach, rel=1e-12)
    assert u.precision_m == 0.01 and env.unwrapped.reward_mode == "precision"
    env.close()
    default = gym.make("mjmanip/Reach-v0", action="joint_velocity")
    default.reset(seed=0)
    _, r, _, _, info = default.step(np.zeros(3, np.float32))
    assert r == -info["distance"]
    for bad, match in ((dict(reward_mode="log"), "reward_mode"), (dict(precision_m=-1.0), "precision_m")):
        with pytest.raises(ValueError, match=match):
            gym.make("mjmanip/Reach-v0", **bad)


def test_precision_features_add_the_symlog_error_in_tolerances():
    """feature_spec's precision features: sign(e)·ln(1 + |e|/tol) of the image error (VisualServo-v0)
    and of goal − tool (Reach-v0), after the scaled ones; a policy file carries the mask."""
    from mjmanip.envs.learned import feature_spec, symlog

    vs = FeatureObservation(gym.make(VS, measurement="closed-form", action_mode="joint_velocity"))
    obs, _ = vs.unwrapped.reset(seed=2)
    x = vs.observation(obs)
    e = obs["image_coords"][:3] - obs["goal"]
    np.testing.assert_allclose(x[-3:], np.sign(e) * np.log1p(np.abs(e) / 5.0), rtol=1e-6)
    np.testing.assert_allclose(x[:3], e / 250.0, rtol=1e-6)
    assert vs.observation_space.shape == (18,) and vs.observation_space.contains(x)
    plain = feature_spec(vs.env, precision=False)
    assert "obs_symlog" not in plain and len(plain["obs_offset"]) == 15
    vs.close()
    reach = FeatureObservation(gym.make("mjmanip/Reach-v0", action="joint_velocity"))
    o, _ = reach.env.reset(seed=0)
    x = reach.observation(o)
    np.testing.assert_allclose(x[-3:], symlog(o[-3:] / 0.01), rtol=1e-6)
    assert reach.preprocessing["obs_keys"] == ["obs", "obs[-3:]"] and reach.observation_space.contains(x)
    reach.close()
    with pytest.raises(ValueError, match="obs\\[i:j\\]"):
        from mjmanip.envs.learned import features
        features(np.zeros(3), ["obs[a:]"], 0.0, 1.0)


def test_a_policy_file_keeps_its_symlog_features(tmp_path):
    rng = np.random.default_rng(4)
    W, b = _random_mlp(rng, [4, 6, 2], "relu", "tanh")
    mask = np.array([False, True, False, True])
    path = save_policy(tmp_path / "s.npz", W, b, activation="relu", output="tanh", obs_keys=["obs"],
                       obs_offset=np.zeros(4), obs_scale=np.full(4, 0.5), obs_symlog=mask)
    pol = MLPPolicy.load(path)
    obs = np.array([0.3, -40.0, 2.0, 7.0])
    x = obs / 0.5
    x[mask] = np.sign(x[mask]) * np.log1p(np.abs(x[mask]))
    np.testing.assert_allclose(pol(obs), np.tanh(np.maximum(x @ W[0] + b[0], 0) @ W[1] + b[1]), atol=1e-12)
    assert np.array_equal(MLPPolicy.load(pol.save(tmp_path / "t.npz")).obs_symlog, mask)
    old = MLPPolicy.load(save_policy(tmp_path / "o.npz", W, b, activation="relu", output="tanh", obs_keys=["obs"],
                                     obs_offset=np.zeros(4), obs_scale=np.ones(4)))
    assert old.obs_symlog is None  # a file written before the mask: no transform
    with pytest.raises(ValueError, match="obs_symlog"):
        MLPPolicy(W, b, obs_symlog=[True])


def _random_mlp(rng, sizes, activation, output):
    W = [rng.normal(size=(a, b)) / math.sqrt(a) for a, b in zip(sizes[:-1], sizes[1:])]
    b = [rng.normal(size=s) * 0.1 for s in sizes[1:]]
    return W, b


@pytest.mark.parametrize("activation,output", [("relu", "tanh"), ("tanh", "clip")])
def test_the_npz_mlp_equals_a_reference_forward_pass(tmp_path, activation, output):
    rng = np.random.default_rng(1)
    sizes = [5, 16, 8, 3]
    W, b = _random_mlp(rng, sizes, activation, output)
    off, scale = rng.normal(size=5), rng.uniform(0.5, 2, 5)
    lo, hi = np.array([-2.0, -1.0, 0.0]), np.array([2.0, 3.0, 1.0])
    path = save_policy(tmp_path / "p.npz", W, b, activation=activation, output=output, obs_keys=["obs"],
                       obs_offset=off, obs_scale=scale, action_low=lo, action_high=hi,
                       meta={"env_kwargs": {"action_mode": "delta_q", "time_limit": 5.0}, "control_period": 0.05})
    pol = MLPPolicy.load(path)
    act = {"relu": lambda x: np.maximum(x, 0), "tanh": np.tanh}[activation]
    for _ in range(5):
        obs = rng.normal(size=5)
        h = (obs - off) / scale
        for k in range(3):
            h = h @ W[k] + b[k]
            if k < 2:
                h = act(h)
        a = np.tanh(h) if output == "tanh" else np.clip(h, -1, 1)
        np.testing.assert_allclose(pol(obs), lo + (a + 1) / 2 * (hi - lo), rtol=0, atol=1e-12)
    assert pol.env_kwargs == {"action_mode": "delta_q"}  # the action keywords only


def test_held_policy_decides_at_its_training_period():
    W, b = [np.eye(2)], [np.zeros(2)]
    calls = []

    class Counting(MLPPolicy):
        def __call__(self, obs):
            calls.append(obs)
            return np.array([0.5, -0.5])

    for mode, between in (("joint_velocity", [0.5, -0.5]), ("delta_q", [0.0, 0.0])):
        calls.clear()
        pol = Counting(W, b, meta={"env_kwargs": {"action_mode": mode}, "control_period": 0.05})
        held = HeldPolicy(pol, 1e-3)
        held.reset(None)
        outs = [held(k) for k in range(120)]
        assert calls == [0, 50, 100]
        assert np.array_equal(outs[0], [0.5, -0.5]) and np.array_equal(outs[1], between)


def test_learned_spec_runs_in_the_benchmark_with_its_action_mode(tmp_path):
    from mjmanip.servobench.controllers import ControllerSpecError, resolve_controller
    from mjmanip.servobench.runner import Episode, run_episode

    env = FeatureObservation(gym.make(VS, measurement="closed-form", action_mode="joint_velocity"))
    p = env.preprocessing
    n_in = env.observation_space.shape[0]
    env.close()
    rng = np.random.default_rng(0)
    W, b = _random_mlp(rng, [n_in, 8, 3], "relu", "tanh")
    W[-1] *= 0.0  # a still policy: zero velocity, so the arm holds at home
    path = save_policy(tmp_path / "still.npz", W, b, activation="relu", output="tanh", obs_keys=p["obs_keys"],
                       obs_offset=p["obs_offset"], obs_scale=p["obs_scale"], obs_symlog=p["obs_symlog"],
                       meta={"env_kwargs": {"action_mode": "joint_velocity"}, "control_period": 0.05})
    factory = resolve_controller(f"learned:{path}")
    assert factory.env_kwargs == {"action_mode": "joint_velocity"}
    r = run_episode(Episode(f"learned:{path}", "none", "none", 0, time_limit_s=0.3))
    assert r["error"] is None and r["stop"] is None and not r["success"]
    assert 0.0 < r["peak_v"] < 70.0  # the inner loop's volts (holding against gravity), not the action
    with pytest.raises(ControllerSpecError, match="no such policy file"):
        resolve_controller(f"learned:{tmp_path / 'missing.npz'}")


def test_the_package_never_imports_torch():
    code = ("import sys, mjmanip, mjmanip.envs.learned, mjmanip.servobench.controllers, mjmanip.servobench.runner\n"
            "import gymnasium as gym\n"
            "gym.make('mjmanip/VisualServo-v0', measurement='closed-form', action_mode='delta_q').reset(seed=0)\n"
            "assert 'torch' not in sys.modules, 'torch imported'\n")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_goal_curriculum_draws_goals_nearer_home():
    env = gym.make(VS, measurement="closed-form", action_mode="delta_q")
    home = env.reset(seed=0)[1]["pixel_error"]
    dist = {}
    for spread in (1.0, 0.25):
        env.unwrapped.set_goal_spread(spread)
        dist[spread] = np.mean([env.reset(seed=k)[1]["pixel_error"] for k in range(20)])
    assert dist[0.25] < 0.5 * dist[1.0] and home > 0
    with pytest.raises(ValueError, match="goal_spread"):
        env.unwrapped.set_goal_spread(1.5)
    env.close()


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_the_exported_actor_acts_as_stable_baselines3_predicts(tmp_path, algo):
    """scripts/train_sb3.py's export (the optional ``rl`` extra): the ``.npz`` policy's action is
    the agent's deterministic one (float32 round-off) on the features it was built on."""
    pytest.importorskip("stable_baselines3")
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("train_sb3", Path(__file__).parents[1] / "scripts" / "train_sb3.py")
    T = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(T)
    from stable_baselines3 import PPO, SAC

    env = T.make_env("visual-servo-jv", env_kwargs={"time_limit": 1.0})
    model = {"sac": SAC, "ppo": PPO}[algo]("MlpPolicy", env, seed=0, device="cpu",
                                           policy_kwargs={"net_arch": [16, 16]})
    path = T.export_policy(model, tmp_path / "p.npz", env_name="visual-servo-jv", env_kwargs={"time_limit": 1.0},
                           spec=env.preprocessing)
    pol = MLPPolicy.load(path)
    assert pol.env_kwargs == {"action_mode": "joint_velocity"} and pol.meta["control_period"] == 0.05
    o, _ = env.reset(seed=0)
    for _ in range(5):
        a, _ = model.predict(o, deterministic=True)
        np.testing.assert_allclose(pol.act(o.astype(float)), a, atol=1e-5)
        o, *_ = env.step(a)
    env.close()


def test_eval_learned_runs_a_reach_policy_on_reach_itself(tmp_path):
    """scripts/eval_learned.py's Reach-v0 path: the environment built with the policy's recorded
    keywords, the episodes the same as a loop written out here (NumPy only)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("eval_learned", Path(__file__).parents[1] / "scripts" / "eval_learned.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    kw = {"action": "joint_velocity", "reward_mode": "precision"}
    env = FeatureObservation(gym.make("mjmanip/Reach-v0", **kw))
    p = env.preprocessing
    rng = np.random.default_rng(5)
    W, b = _random_mlp(rng, [env.observation_space.shape[0], 8, 3], "relu", "tanh")
    path = save_policy(tmp_path / "r.npz", W, b, activation="relu", output="tanh", obs_keys=p["obs_keys"],
                       obs_offset=p["obs_offset"], obs_scale=p["obs_scale"], obs_symlog=p["obs_symlog"],
                       meta={"env_id": "mjmanip/Reach-v0", "env_kwargs": kw})
    out = mod.eval_reach(path, 2, 300)
    pol = MLPPolicy.load(path)
    raw = env.env  # the policy computes its own features from the raw observation
    for ep in out["episodes"]:
        o, _ = raw.reset(seed=ep["seed"])
        done, steps = False, 0
        while not done:
            x, _, term, trunc, info = raw.step(pol(o).astype(np.float32))
            o, done, steps = x, term or trunc, steps + 1
        assert (ep["final_m"], ep["steps"], ep["success"]) == (info["distance"], steps, info["is_success"])
    assert [e["seed"] for e in out["episodes"]] == [300, 301]
    assert out["summary"]["success_rate"] == np.mean([e["success"] for e in out["episodes"]])
    env.close()
