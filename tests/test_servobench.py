"""The eye-to-hand servo benchmark: scenarios, the image channel, the controllers, the runner
(serial = dask LocalCluster), the command."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import mjmanip  # noqa: F401
from mjmanip.model import robots
from mjmanip.servobench import (CONTROLLERS, Episode, episodes_for, from_callable, register, results_markdown,
                                run_episode, run_suite, scenario, summarize)
from mjmanip.servobench.runner import NOT_APPLICABLE
from mjmanip.servobench.scenarios import FAMILIES, LEVELS, perturbed_kinematics, perturbed_rig
from mjmanip.vision.cameras import CameraRig

ROOT = Path(__file__).resolve().parents[1]


def test_every_family_has_four_levels_and_none_is_nominal():
    for f in FAMILIES:
        sc = [scenario(f, lev, 3) for lev in LEVELS]
        assert [s.level for s in sc] == list(LEVELS)
        none = sc[0]
        assert not none.env_kwargs.get("pixel_noise_px") and not none.focal_error and not none.kinematic_error
    assert scenario("theta1", "moderate", 0).reset_options == {"theta1": pytest.approx(math.radians(22.5))}
    assert scenario("frame_rate", "severe", 0).env_kwargs == {"camera_fps": 5.0}
    with pytest.raises(ValueError, match="family must be one of"):
        scenario("wind", "mild", 0)
    with pytest.raises(ValueError, match="level must be one of none, mild, moderate, severe"):
        scenario("theta1", "extreme", 0)


def test_perturbed_rig_and_kinematics():
    rig = CameraRig.thesis()
    assert perturbed_rig(rig, 0.0, 0.0, 0.0, np.random.default_rng(0)) is rig
    p = perturbed_rig(rig, 0.03, 3.0, 0.05, np.random.default_rng(1))
    for a, b in zip(rig, p):
        assert np.linalg.norm(np.asarray(b.position) - a.position) == pytest.approx(0.03)
        angle = math.degrees(math.acos(np.clip(np.dot(a.direction, b.direction), -1, 1)))
        assert angle <= 3.0 + 1e-9 and b.focal_length == pytest.approx(1.05 * a.focal_length)
    r = robots.crs_a465()
    k = perturbed_kinematics(r, 0.1)
    assert [l.a for l in k.links] == pytest.approx([1.1 * l.a for l in r.links])
    assert perturbed_kinematics(r, 0.0) is r


def test_image_channel_noise_drops_latency_are_seeded():
    from mjmanip.vision.channel import FrameChannel

    uv, seen = np.array([[100.0, 200.0], [300.0, 400.0]]), np.array([True, True])
    off = FrameChannel()
    np.testing.assert_array_equal(off(uv, seen)[0], uv)
    ch = FrameChannel(pixel_noise_px=2.0, drop_prob=0.3, latency_frames=2)
    ch.reset(np.random.default_rng(5))
    a = [ch(uv + k, seen) for k in range(40)]
    ch.reset(np.random.default_rng(5))
    b = [ch(uv + k, seen) for k in range(40)]
    assert all(np.array_equal(x[0], y[0], equal_nan=True) for x, y in zip(a, b))
    # the first frame is never dropped, and before it the arm was at rest: three deliveries of it
    assert all(x[1].all() for x in a[:3]) and np.array_equal(a[0][0], a[2][0])
    assert np.abs(a[0][0] - uv).max() < 10  # frame 0, noisy
    delivered = [(k - 2, x) for k, x in enumerate(a) if k >= 3 and x[1].all()]  # frame k − 2 arrives at call k
    assert 0.5 < len(delivered) / 37 < 0.9 and ch.dropped > 0
    assert all(not x[1].any() and np.isnan(x[0]).all() for k, x in enumerate(a) if k >= 3 and not x[1].all())
    noise = np.concatenate([x[0] - (uv + j) for j, x in delivered])
    assert abs(np.mean(noise)) < 1.0 and 1.5 < np.std(noise) < 2.5  # σ = 2 px, centred on the delayed frame
    with pytest.raises(ValueError, match="drop_prob"):
        FrameChannel(drop_prob=1.5)


def test_environment_exposes_the_truth_the_benchmark_judges_by():
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form", control_period=0.001,
                   pixel_noise_px=3.0, terminate_on_goal=False).unwrapped
    obs, _ = env.reset(seed=2, options={"theta1": math.radians(10)})
    assert env.rig[0].roll == pytest.approx(math.radians(10)) and env.goal_point is not None
    np.testing.assert_allclose(env.rig.project(env.goal_point)[0], env.goal[:2], atol=1e-9)
    y_true = env.true_image_point()
    assert np.linalg.norm(obs["image_coords"][:3] - y_true) > 0.1  # the observation is noisy, the truth is not
    env.close()


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_every_built_in_controller_reaches_a_nominal_goal(controller):
    r = run_episode(Episode(controller, "none", "none", 1))
    assert r["success"], r
    assert r["final_px"] <= 5.0 and r["peak_v"] <= 70.0 and r["stop"] is None and r["final_mm"] < 10.0


def test_a_user_policy_plugs_in_and_a_failure_is_a_safe_stop_not_a_crash():
    register("zero-volts", _zero_volts)
    try:
        r = run_episode(Episode("zero-volts", "none", "none", 0, time_limit_s=5.0))
    finally:
        CONTROLLERS.pop("zero-volts")
    assert not r["success"] and r["stop"] == "marker_lost" and r["peak_v"] == 0.0


def _zero_volts(ctx):
    return from_callable(lambda obs: np.zeros(3), name="zero-volts")


def _nan_volts(ctx):
    return from_callable(lambda obs: np.full(3, np.nan), name="nan-volts")


def _raises(ctx):
    def fail(obs):
        raise RuntimeError("my controller is broken")
    return from_callable(fail, name="raises")


def test_a_broken_controller_is_a_safe_stop_with_its_reason():
    register("nan-volts", _nan_volts)
    register("raises", _raises)
    try:
        bad = run_episode(Episode("nan-volts", "none", "none", 0))
        broken = run_episode(Episode("raises", "none", "none", 0))
    finally:
        CONTROLLERS.pop("nan-volts")
        CONTROLLERS.pop("raises")
    assert not bad["success"] and bad["stop"] == "invalid_action" and "expected 3 finite volts" in bad["error"]
    assert broken["stop"] == "controller_error" and broken["error"] == "RuntimeError: my controller is broken"
    rows = summarize([bad, broken], ["pixel_noise"])
    assert rows[0]["safe_stops"] == {"invalid_action": 1} and rows[1]["safe_stops"] == {"controller_error": 1}


def test_suite_rows_and_not_applicable_families():
    eps = episodes_for(["thesis-continuous", "calibrated-oracle"], ["latency", "pixel_noise"], 2)
    assert not [e for e in eps if (e.controller, e.family) in NOT_APPLICABLE]
    assert len(eps) == 2 * (2 + 2 * 3 * 2) - 3 * 2  # 2 goals: none + 2 families × 3 levels; continuous: no latency
    assert {e.measurement for e in eps} == {"closed-form"}
    assert {e.measurement for e in episodes_for(["calibrated-oracle"], ["latency"], 1, measurement="rendered")} == \
        {"rendered"}
    with pytest.raises(ValueError, match="measurement must be one of 'rendered', 'closed-form', got 'fast'"):
        episodes_for(["calibrated-oracle"], ["latency"], 1, measurement="fast")
    fake = [{"controller": e.controller, "family": e.family, "level": e.level, "seed": e.seed, "success": True,
             "time_s": 2.0, "final_px": 1.0, "final_mm": 0.5, "overshoot_px": 0.0, "peak_v": 1.0, "stop": None}
            for e in eps]
    rows = summarize(fake, ["latency", "pixel_noise"])
    assert {(r["controller"], r["family"]) for r in rows} == {("thesis-continuous", "pixel_noise"),
                                                             ("calibrated-oracle", "latency"),
                                                             ("calibrated-oracle", "pixel_noise")}
    assert all(r["episodes"] == 2 and r["success_rate"] == 1.0 for r in rows)
    assert "| calibrated-oracle | latency | severe | 2 | 100 % |" in results_markdown(rows, {"title": "t",
                                                                                             "description": ""})


def test_suite_on_a_dask_local_cluster_equals_serial():
    distributed = pytest.importorskip("distributed")
    eps = [Episode("calibrated-oracle", "pixel_noise", "severe", 0, time_limit_s=4.0),
           Episode("ibvs-broyden", "dropped_frames", "moderate", 1, time_limit_s=4.0)]
    serial = run_suite(eps)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = run_suite(eps, client.get_executor())
    strip = lambda rs: [{k: v for k, v in r.items() if k != "wall_s"} for r in rs]  # noqa: E731
    assert strip(serial) == strip(remote)


def test_the_command_writes_the_table(tmp_path):
    out = tmp_path / "suite"
    r = subprocess.run([sys.executable, "-c", "from mjmanip.cli import main; raise SystemExit(main())", "bench",
                        "servo-suite", "--quick", "--controllers",
                        "calibrated-oracle", "--families", "pixel_noise", "--goals", "1", "--workers", "1",
                        "--no-throughput", "--no-progress", "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "results.json").read_text())
    assert {"controller", "family", "level", "episodes", "success_rate", "median_time_s",
            "median_final_px"} <= set(doc["rows"][0])
    assert len(doc["rows"]) == 4 and (out / "results.md").is_file() and (out / "success.png").is_file()


def test_another_robot_gets_scaled_motors_placement_cameras_and_transferred_gains(tmp_path):
    from mjmanip.servobench.plant import plant

    crs = plant("crs_a465")
    assert crs.gains is None and np.all(crs.motor_scale == 1.0)
    p = plant("angular3")
    from mjmanip.plant.setup import loop_gain, transfer_gains

    expected, factor = transfer_gains(loop_gain(p.robot, p.robot.qhome, p.rig))
    assert p.gains == expected and factor != pytest.approx(1.0)  # Kp transferred to this loop
    assert all(l.ctrlrange == (-70.0, 70.0) for l in p.robot.links) and np.all(p.motor_scale > 0)
    r = run_episode(Episode("calibrated-oracle", "none", "none", 0, robot="angular3"))
    assert r["success"] and r["robot"] == "angular3" and r["final_mm"] < 10.0
    with pytest.raises(ValueError, match="'thesis-multirate' needs a 3-joint robot.*puma560.*6 joints"):
        episodes_for(["thesis-multirate"], ["pixel_noise"], 1, robot="puma560")
    with pytest.raises(ValueError, match="2 joints"):
        plant(_two_joint_file(tmp_path))


def _two_joint_file(folder: Path) -> str:
    path = folder / "two.toml"
    path.write_text('name = "two"\n' + "".join(
        '[[link]]\ntype = "R"\nd = 0.0\na = 0.5\nalpha = 0.0\nmass = 1.0\ncom = [-0.25, 0.0, 0.0]\n' for _ in range(2)))
    return str(path)


def test_ibvs_rejects_bad_inner_loop_gains():
    from mjmanip.envs.ibvs import BroydenIBVS

    r = robots.crs_a465()
    with pytest.raises(ValueError, match="kv must be a positive finite number or 3 of them"):
        BroydenIBVS(r, 1e-3, kv=[1.0, 2.0])
    with pytest.raises(ValueError, match="ki must be a non-negative"):
        BroydenIBVS(r, 1e-3, ki=-1.0)
    assert BroydenIBVS(r, 1e-3, kv=[1.0, 2.0, 3.0]).kv.tolist() == [1.0, 2.0, 3.0]


@pytest.mark.parametrize("path", ["env", "loop"])
def test_throughput_reports_the_run_and_its_floors(path):
    from mjmanip.benchmarks.servo_suite import throughput

    r = throughput(0.1, path)  # the figures are the benchmark's; asserted here is how they relate
    assert r["simulated_s"] == 0.1 and math.isfinite(r["wall_s"])
    assert r["realtime_factor"] == pytest.approx(r["simulated_s"] / r["wall_s"], rel=1e-12)
    assert all(math.isfinite(r[k]) for k in ("render_floor_factor", "physics_factor"))
    assert r["of_floor"] == pytest.approx(r["realtime_factor"] / r["render_floor_factor"], rel=1e-12)


def test_throughput_names_its_paths():
    from mjmanip.benchmarks.servo_suite import throughput

    with pytest.raises(ValueError, match="path must be 'env' or 'loop', got 'gym'"):
        throughput(0.1, "gym")


def test_a_channel_does_not_change_the_seeded_goal():
    plain = gym.make("mjmanip/VisualServo-v0", measurement="closed-form").unwrapped
    noisy = gym.make("mjmanip/VisualServo-v0", measurement="closed-form", pixel_noise_px=2.0, drop_prob=0.3,
                     latency_frames=1).unwrapped
    for seed in range(3):
        g_plain, g_noisy = plain.reset(seed=seed)[0]["goal"], noisy.reset(seed=seed)[0]["goal"]
        np.testing.assert_array_equal(g_plain, g_noisy)
    plain.close()
    noisy.close()


def test_rendered_suites_leave_out_the_millisecond_camera_unless_asked():
    from mjmanip.benchmarks.servo_suite import default_controllers

    assert default_controllers() == default_controllers("closed-form") == list(CONTROLLERS)
    rendered = default_controllers("rendered")
    assert "thesis-continuous" not in rendered and len(rendered) == len(CONTROLLERS) - 1


def test_a_moved_camera_that_cannot_see_the_start_is_drawn_again():
    # seed 13's first 10 cm / 10° draw leaves the marker at home out of a camera's view: no visual
    # controller could begin, so the rig is drawn again (the same draws for every controller)
    r = run_episode(Episode("calibrated-oracle", "camera_pose", "severe", 13))
    assert r["rig_draws"] == 2 and r["success"] and r["stop"] is None
    assert run_episode(Episode("calibrated-oracle", "none", "none", 13, time_limit_s=1.0))["rig_draws"] == 1


def test_one_frame_channel_for_the_loop_the_env_and_the_benchmark():
    """FrameChannel's blackout and first-frame rule, and the loop's ChannelSensor forming the
    features from what the channel passes."""
    import mujoco

    from mjmanip.servo.experiments import ServoConfig, thesis_plant
    from mjmanip.vision.channel import FrameChannel
    from mjmanip.vision.sensors import ChannelSensor, ClosedFormSensor

    uv, seen = np.array([[10.0, 20.0], [30.0, 40.0]]), np.array([True, True])
    ch = FrameChannel(blackout=(1, 0.5, 1.0))
    assert ch.active
    out, vis = ch(uv, seen, 0.2)
    assert vis.tolist() == [True, True] and out.tolist() == uv.tolist()
    out, vis = ch(uv, seen, 0.5)  # camera two blacked out in [0.5, 1.0)
    assert vis.tolist() == [True, False] and np.isnan(out[1]).all() and out[0].tolist() == [10.0, 20.0]
    assert ch(uv, seen, 1.0)[1].tolist() == [True, True]
    with pytest.raises(ValueError, match="needs the frame's time"):
        ch(uv, seen)
    with pytest.raises(ValueError, match="blackout camera 2 does not exist \\(the frames have 2 cameras"):
        FrameChannel(blackout=(2, 0.0, 1.0))(uv, seen, 0.5)
    always = FrameChannel(drop_prob=1.0)
    assert always(uv, seen)[1].all() and not always(uv, seen)[1].any()  # the first frame is never dropped
    assert always.dropped == 1
    for bad in ((2, 1.0, 0.5), (-1, 0.0, 1.0), (0, 0.0)):
        with pytest.raises(ValueError, match="blackout must be"):
            FrameChannel(blackout=bad)
    # the loop's sensor through the channel: camera two's coordinate y3 is NaN in the blackout
    p = thesis_plant(ServoConfig(test="one"))
    model, data = p.scene()
    inner = ClosedFormSensor(model, p.rig)
    sensor = ChannelSensor(inner, FrameChannel(blackout=(1, 0.0, 1.0)))
    y, vis = sensor.measure(data)
    y_inner, _ = inner.measure(data)
    assert vis.tolist() == [True, True, False] and np.isnan(y[2]) and y[:2].tolist() == y_inner[:2].tolist()
    data.time = 1.0
    mujoco.mj_forward(model, data)
    y, vis = sensor.measure(data)
    assert vis.all() and y.tolist() == inner.measure(data)[0].tolist()
    assert sensor.features is inner.features and sensor.measurement == "closed-form"
