"""mjmanip/VisualServo-v0: Gymnasium conformance, timing, presets, lifetime, vectorisation, video."""
from __future__ import annotations

import math
import resource

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mjmanip  # noqa: F401  (registers the environments)
from mjmanip.vision.cameras import CameraRig

pytestmark = pytest.mark.filterwarnings("ignore:.*(normalized space|render_fps).*")

NORMALISATION_ADVICE = "we recommend using a symmetric and normalized space"


def checker_warnings(env, **kwargs) -> list[str]:
    """Gymnasium's check_env, every warning it gives (as Stable-Baselines3's users would see them)."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, **kwargs)
    return sorted({str(w.message) for w in caught})


@pytest.mark.parametrize("kwargs", [dict(measurement="closed-form"), dict(),
                                    dict(obs_mode="both", measurement="closed-form"),
                                    dict(normalize_action=True, measurement="closed-form")],
                         ids=["closed-form", "rendered", "pixels", "normalized"])
def test_check_env(kwargs):
    """No warning but the advice to normalise the action space — and not that with normalize_action."""
    env = gym.make("mjmanip/VisualServo-v0", image_width=96, **kwargs)
    msgs = checker_warnings(env.unwrapped, skip_render_check=True)
    assert all(NORMALISATION_ADVICE in m for m in msgs), msgs
    assert bool(msgs) != bool(kwargs.get("normalize_action")), msgs
    assert env.action_space.dtype == np.float32
    env.close()


def test_pixel_observations_one_image_per_camera_named_after_it():
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form", obs_mode="pixels", image_width=96)
    obs, _ = env.reset(seed=0, options={"preset": "test-one"})
    h = round(96 * 1026 / 2452)
    for name in ("cam1", "cam2"):
        img = obs[f"pixels_{name}"]
        assert img.shape == (h, 96, 3) and img.dtype == np.uint8 and obs in env.observation_space
        assert env.observation_space[f"pixels_{name}"].shape == (h, 96, 3)
    assert "pixels" not in obs and not np.array_equal(obs["pixels_cam1"], obs["pixels_cam2"])
    env.close()


def test_calibration_from_the_environment_follows_the_rig():
    """env.unwrapped.calibration(): the rig as reset left it (test two rolls camera one), and it
    projects the marker where the environment's own closed-form projection does (− 0.5 px)."""
    import cv2

    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form").unwrapped
    for preset, roll in (("test-one", 0.0), ("test-two", math.radians(22.5))):
        obs, _ = env.reset(seed=0, options={"preset": preset})
        cal = env.calibration()
        assert list(cal) == ["cam1", "cam2"] and env.rig[0].roll == pytest.approx(roll)
        p = env.data.geom_xpos[env.model.geom("ee_marker").id]
        uv = env._marker_uv(env.data)
        for k, c in enumerate(cal.values()):
            got, _ = cv2.projectPoints(p[None], c.rvec, c.t, c.K, c.dist)
            np.testing.assert_allclose(got.reshape(2), uv[k] - 0.5, atol=1e-6)
        np.testing.assert_allclose(obs["image_coords"][:2], uv[0], atol=1e-9)  # camera one's (y1, y2)
    env.close()


def test_a_goal_outside_the_images_is_refused():
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form")
    with pytest.raises(ValueError, match=r"must lie inside the images: 0 <= y1 <= 2452"):
        env.reset(seed=0, options={"goal": (3000.0, 100.0, 200.0)})
    env.close()


@pytest.mark.skipif(__import__("importlib").util.find_spec("stable_baselines3") is None,
                    reason="stable-baselines3 is the optional 'rl' extra (pip install -e '.[rl]')")
@pytest.mark.parametrize("kwargs", [dict(normalize_action=True), dict(normalize_action=True, obs_mode="both")])
def test_stable_baselines3_check_env_is_silent(kwargs):
    import warnings

    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form", image_width=96, **kwargs).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    assert not caught, [str(w.message) for w in caught]
    env.close()


def test_check_env_with_rendering():
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form", render_mode="rgb_array")
    check_env(env.unwrapped)
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[1] > img.shape[0]
    env.close()


def _rollout(env, seed, steps=12):
    obs, info = env.reset(seed=seed)
    rows = [np.r_[obs["image_coords"], obs["goal"], obs["qpos"], obs["visible"], obs["frame_age"], info["pixel_error"]]]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        rows.append(np.r_[obs["image_coords"], obs["goal"], obs["qpos"], obs["visible"], obs["frame_age"], r,
                          info["pixel_error"], info["voltage"]])
    return np.concatenate(rows)


@pytest.mark.parametrize("measurement", ["closed-form", "rendered"])
def test_seeded_episodes_are_bit_identical(measurement):
    env = gym.make("mjmanip/VisualServo-v0", measurement=measurement)
    a, b = _rollout(env, 7), _rollout(env, 7)
    assert np.array_equal(a, b, equal_nan=True)
    assert not np.array_equal(a, _rollout(env, 8), equal_nan=True)  # goals differ
    env.close()


def test_frames_arrive_at_the_camera_rate_and_coordinates_only_change_then():
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form", control_period=0.01).unwrapped
    env.reset(seed=0)
    last, changes, ages = env._observe()["image_coords"], 0, []
    for _ in range(50):  # 0.5 s of the zero-voltage droop: the marker moves, and stays in view
        obs, *_ = env.step(np.zeros(3))
        assert obs["visible"].all()
        ages.append(float(obs["frame_age"][0]))
        if not np.array_equal(obs["image_coords"], last):
            changes += 1
            last = obs["image_coords"]
    assert changes == 11  # 22 frames/s (frames at k/22 s, k = 1..11); the one at t = 0 was the reset's
    assert max(ages) <= 1 / 22 + 1e-9 and min(ages) >= 0.0


def test_goals_are_visible_in_both_cameras():
    env = gym.make("mjmanip/VisualServo-v0").unwrapped
    W, H = env.rig[0].resolution
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        y1, y2, y3 = obs["goal"]
        assert 0 < y1 < W and 0 < y2 < H and 0 < y3 < H
    env.close()


def test_presets_set_start_goal_and_camera_roll():
    env = gym.make("mjmanip/VisualServo-v0", measurement="rendered").unwrapped
    obs, _ = env.reset(options={"preset": "test-one"})
    np.testing.assert_allclose(obs["goal"], [1850, 100, 200])
    np.testing.assert_allclose(obs["image_coords"][:3], [1226, 513, 513], atol=0.05)  # the thesis' y_i
    obs, _ = env.reset(options={"preset": "test-two"})
    assert math.isclose(env.rig[0].roll, math.radians(22.5))
    np.testing.assert_allclose(obs["image_coords"][:3], [1226, 513, 513], atol=0.05)  # rolled about the centre
    # a small motion shows the roll: camera one's image axes are rotated by 22.5°
    q = env.robot.qhome + np.array([0.0, 0.05, 0.0])
    obs, _ = env.reset(options={"preset": "test-two", "qpos": q})
    d = obs["image_coords"][:2] - np.array([1226.0, 513.0])
    obs0, _ = env.reset(options={"preset": "test-one", "qpos": q})
    d0 = obs0["image_coords"][:2] - np.array([1226.0, 513.0])
    angle = math.degrees(math.atan2(d[1], d[0]) - math.atan2(d0[1], d0[0]))
    assert abs(abs(angle) - 22.5) < 0.1
    env.close()


def test_marker_lost_terminates_and_says_why():
    env = gym.make("mjmanip/VisualServo-v0", measurement="rendered")
    env.reset(options={"preset": "test-one"})
    for _ in range(200):  # zero volts: the arm droops out of camera one's view
        obs, r, terminated, truncated, info = env.step(np.zeros(3))
        if terminated:
            break
    assert terminated and info["termination"] == "marker_lost" and not info["is_success"]
    assert not obs["visible"].all()
    # a lost marker is a fixed, documented penalty (the image diagonal), not an error of held
    # coordinates; the terminating step pays it for every step left, so ending early never pays
    left = round((env.unwrapped.time_limit - env.unwrapped.data.time) / env.unwrapped.dt)
    assert left > 0 and info["reward_kind"] == "marker_lost_terminal"
    assert r == pytest.approx(-np.hypot(2452, 1026) * (1 + left))
    env.close()


def test_frames_without_the_marker_pay_the_fixed_penalty():
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form")
    env.reset(options={"preset": "test-one"})
    kinds = set()
    for _ in range(200):
        obs, r, terminated, truncated, info = env.step(np.zeros(3))
        if not obs["visible"].all() and not terminated:
            kinds.add(info["reward_kind"])
            assert r == -np.hypot(2452, 1026)
        if terminated:
            break
    assert kinds == {"marker_lost_penalty"}
    env.close()


def test_reward_is_the_pixel_error_while_both_cameras_see_the_marker():
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form", lost_penalty_px=1e4)
    obs, info = env.reset(options={"preset": "test-one"})
    obs, r, *_, info = env.step(np.zeros(3))
    assert obs["visible"].all() and info["reward_kind"] == "pixel_error" and r == -info["pixel_error"]
    with pytest.raises(ValueError, match="lost_penalty_px"):
        gym.make("mjmanip/VisualServo-v0", lost_penalty_px=-1.0)
    env.close()


def test_time_limit_is_in_simulated_seconds():
    for period in (0.05, 0.01):
        env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form", control_period=period, time_limit=0.2)
        env.reset(options={"preset": "test-one"})
        flags = [env.step(np.full(3, 2.0))[3] for _ in range(int(round(0.2 / period)))]
        assert flags[-1] and not any(flags[:-1])
        env.close()


def test_custom_rig_and_robot():
    from mjmanip.model import robots
    from mjmanip.vision.thesis_model import thesis_placement

    robot = robots.angular3()
    robot = robot.replace(links=[l.with_(ctrlrange=(-500.0, 500.0)) for l in robot.links])
    rig = thesis_placement(robot, [0.3, -0.6, 1.2])
    env = gym.make("mjmanip/VisualServo-v0", robot=robot, rig=rig, measurement="closed-form")
    obs, _ = env.reset(seed=0, options={"qpos": [0.3, -0.6, 1.2]})
    np.testing.assert_allclose(obs["image_coords"][:2], [1226, 513], atol=1e-6)  # camera one centred on the start
    env.close()


def test_close_frees_renderers_and_200_cycles_do_not_leak():
    env = gym.make("mjmanip/VisualServo-v0", measurement="rendered").unwrapped
    env.reset(seed=0)
    sensor = env._sensor
    env.close()
    assert sensor.closed
    env.close()  # idempotent
    rss = []
    for i in range(200):
        e = gym.make("mjmanip/VisualServo-v0", measurement="rendered", control_period=0.01)
        e.reset(seed=i, options={"preset": "test-one"})
        e.step(np.zeros(3))
        e.close()
        if i in (60, 199):
            rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    # peak RSS, KiB: measured +19.6 MB over cycles 20–60 (allocator warm-up), then +0 KiB from 60 to 199;
    # an environment left alive (e.g. by a reference cycle) costs ~3.8 MB a cycle, 500 MB here
    assert rss[1] - rss[0] < 16_000


def _make_rendered():
    return gym.make("mjmanip/VisualServo-v0", measurement="rendered", render_mode="rgb_array")


def test_sync_and_async_vector_envs_with_rendering():
    """Async workers are spawned, each with its own EGL context: a forked child inherits the
    parent's live GL driver threads and can deadlock in Mesa (seen here with ``fork``)."""
    for make in (lambda fns: gym.vector.SyncVectorEnv(fns),
                 lambda fns: gym.vector.AsyncVectorEnv(fns, context="spawn")):
        envs = make([_make_rendered for _ in range(2)])
        obs, _ = envs.reset(seed=[1, 2])
        assert obs["image_coords"].shape == (2, 4) and obs["visible"].all()
        obs, r, term, trunc, info = envs.step(np.zeros((2, 3)))
        assert r.shape == (2,)
        frames = envs.render()
        assert len(frames) == 2 and frames[0].ndim == 3
        envs.close()


def test_make_vec():
    envs = gym.make_vec("mjmanip/VisualServo-v0", num_envs=2, vectorization_mode="sync", measurement="closed-form")
    obs, _ = envs.reset(seed=0)
    assert obs["qpos"].shape == (2, 3)
    envs.close()


def test_record_video(tmp_path):
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form", render_mode="rgb_array", time_limit=0.5)
    env = gym.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda k: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        done = term or trunc
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(measurement="stereo"), "measurement must be one of 'rendered', 'closed-form', got 'stereo'"),
        (dict(obs_mode="rgb"), "obs_mode must be one of"),
        (dict(control_period=0.0015), "control_period must be a multiple of the physics timestep"),
        (dict(camera_fps=0), "camera_fps must be a positive"),
        (dict(render_mode="ascii"), "render_mode must be None or one of"),
        (dict(image_width=4), "image_width must be an integer >= 8"),
        (dict(rig=CameraRig([CameraRig.thesis()[0]])), "rig must have 2 cameras"),
    ],
)
def test_bad_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("mjmanip/VisualServo-v0", **kwargs)


def test_bad_reset_options_and_actions():
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form").unwrapped
    with pytest.raises(ValueError, match=r"options\['preset'\] must be one of"):
        env.reset(options={"preset": "test-three"})
    with pytest.raises(ValueError, match=r"options\['goal'\] must be \(y1, y2, y3\)"):
        env.reset(options={"goal": [1.0, 2.0]})
    with pytest.raises(ValueError, match="outside the joint limits"):
        env.reset(options={"qpos": [0.0, -1.0, 0.0]})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"start": [0, 0, 0]})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be 3 finite values"):
        env.step(np.array([np.nan, 0.0, 0.0]))
    env.close()


def test_human_rendering_without_a_display_is_a_clear_error(monkeypatch):
    import mjmanip.envs.visual_servo as vs

    monkeypatch.setattr(vs, "_HAS_DISPLAY", False)
    with pytest.raises(ValueError, match="render_mode='human' needs a display"):
        vs.VisualServoEnv(render_mode="human", measurement="closed-form")


def test_every_attribute_the_docs_name_exists():
    """docs/gymnasium.md names attributes as ``env.unwrapped.NAME``: each is one the environment has."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "gymnasium.md").read_text(encoding="utf-8")
    names = sorted(set(re.findall(r"env\.unwrapped\.(\w+)", text)))
    assert "dt" in names and "frame_period" in names
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form")
    try:
        missing = [n for n in names if not hasattr(env.unwrapped, n)]
    finally:
        env.close()
    assert not missing, f"docs/gymnasium.md names env.unwrapped.{missing}, which the environment does not have"
