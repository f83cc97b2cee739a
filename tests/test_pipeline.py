"""Design-then-servo (mjmanip.pipeline): motor terms, gain transfer, cameras, the law for n ≥ 3
joints, the task and robot files, and a short end-to-end run."""
from __future__ import annotations

import json
import math
import time

import mujoco
import numpy as np
import pytest

from mjmanip import DHRobot, Link
from mjmanip.model import robots, tasks
from mjmanip.model import crs_a465 as crs
from mjmanip import pipeline as PL
from mjmanip import plant
from mjmanip.vision.cameras import CameraRig
from mjmanip.control import THESIS_GAINS
from mjmanip.servo.experiments import ServoConfig, run_servo
from mjmanip.design.task_file import load_task, task_from_mapping
from mjmanip.model.robot_file import RobotFileError, load_robot, robot_from_mapping, robot_to_toml
from mjmanip.kinematics.indices import HOMOGENIZED_INDICES, THESIS_INDICES
from mjmanip.plant.setup import prepare


# --------------------------------------------------------------------------------------------
# motors and gains
# --------------------------------------------------------------------------------------------
def test_scaled_motors_of_the_crs_itself_are_the_crs_motors():
    robot = crs.crs_a465("thesis")
    scaled, m = plant.scaled_crs_motors(robot, crs.Q_HOME)
    np.testing.assert_allclose(m.k, 1.0, rtol=1e-12)
    for a, b in zip(scaled.links, robot.links):
        assert a.gear == pytest.approx(b.gear) and a.armature == pytest.approx(b.armature)
        assert a.damping == pytest.approx(b.damping) and a.frictionloss == pytest.approx(b.frictionloss)
        assert a.ctrlrange == (-70.0, 70.0)


def test_motor_scaling_follows_the_gravity_load():
    """Twice the masses → twice the gravity moments → gear × 2, armature and damping × 4, friction × 2."""
    base = crs.crs_a465("thesis")
    heavy = base.replace(links=[l.with_(mass=2 * l.mass) for l in base.links])
    _, m1 = plant.scaled_crs_motors(base, crs.Q_HOME)
    _, m2 = plant.scaled_crs_motors(heavy, crs.Q_HOME)
    np.testing.assert_allclose(m2.k, 2 * m1.k, rtol=1e-9)
    np.testing.assert_allclose(m2.armature, 4 * m1.armature, rtol=1e-9)
    np.testing.assert_allclose(m2.damping, 4 * m1.damping, rtol=1e-9)
    np.testing.assert_allclose(m2.frictionloss, 2 * m1.frictionloss, rtol=1e-9)


def test_gravity_moment_of_the_crs_matches_its_printed_g():
    S = plant.gravity_moments(crs.crs_a465("thesis"), crs.Q_HOME)
    # at home the upper arm is vertical, the forearm horizontal: joint 3 carries p18 = 11 N·m
    assert S[2] == pytest.approx(crs.P[18], rel=1e-9)


def test_gain_transfer_is_the_identity_on_the_reference_loop():
    kappa = plant.loop_gain(crs.crs_a465("thesis"), crs.Q_HOME, CameraRig.thesis())
    gains, factor = plant.transfer_gains(kappa)
    assert factor == pytest.approx(1.0) and gains.k_p[0] == pytest.approx(THESIS_GAINS.k_p[0])
    # a loop twice as stiff per unit Kp gets half the Kp; every other gain is kept
    gains2, f2 = plant.transfer_gains(2 * kappa)
    assert f2 == pytest.approx(0.5) and gains2.lambda_y == THESIS_GAINS.lambda_y and gains2.k_d == THESIS_GAINS.k_d
    with pytest.raises(ValueError, match="loop gain must be positive"):
        plant.transfer_gains(0.0)


# --------------------------------------------------------------------------------------------
# cameras, scene, task placement
# --------------------------------------------------------------------------------------------
def test_fit_rig_keeps_the_placement_rule_and_every_waypoint_in_view():
    robot = robots.angular3()
    q0 = plant.ik_chain(robot, tasks.WELD_LINE, np.array([0.32, 1.29, -1.97]))[0][0]
    r = plant.marker_radius(robot)
    rig, info = plant.fit_rig(robot, q0, tasks.WELD_LINE, r)
    x0 = robot.fk(q0)[:3, 3]
    oc1, oc2 = rig[0].image_plane_point, rig[1].image_plane_point
    assert oc1[0] == pytest.approx(x0[0]) and oc1[2] == pytest.approx(x0[2]) and oc2[1] == 0.0  # [V §3.2]
    assert info["focal_length_mm"] < 12.0  # the thesis lens cannot see y = 1…3 m from o_c22 = 0
    for cam in rig:
        uv = cam.project(tasks.WELD_LINE)
        W, H = cam.resolution
        assert np.all((uv >= 0.05 * np.array([W, H])) & (uv <= 0.95 * np.array([W, H])))


def test_scene_drops_the_joint_geom_that_encloses_the_marker():
    robot = robots.scara()
    rig = CameraRig.thesis()
    xml = plant.scene_xml(robot, rig, plant.marker_radius(robot))
    model = mujoco.MjModel.from_xml_string(xml)
    body = model.body("link4").id
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
    assert [model.geom(g).name for g in geoms] == ["ee_marker"]


def test_crs_task_is_scaled_into_the_crs_workspace():
    W, note = plant.crs_task(tasks.WELD_LINE, robots.angular3())
    s = 0.711 / 6.0
    assert note["scale"] == pytest.approx(s, rel=1e-3)
    assert W[:, 2].mean() == pytest.approx(0.305)
    np.testing.assert_allclose(np.diff(W[:, :2], axis=0), s * np.diff(tasks.WELD_LINE[:, :2], axis=0))
    assert np.all(np.linalg.norm(W, axis=1) < 0.711)


# --------------------------------------------------------------------------------------------
# the law
# --------------------------------------------------------------------------------------------
def test_three_joint_law_reproduces_the_thesis_experiment():
    """n = 3: the pipeline's waypoint servo of the CRS A465 from home to test one's goal is the
    thesis experiment: the same plant (scene, law, sampling) through the same loop builder."""
    from mjmanip.servo.stability import goal_configuration

    cfg = ServoConfig(test="one", sampling="multirate", measurement="closed-form", seconds=8.0, log_every=10)
    robot, rig = crs.crs_a465("thesis"), CameraRig.thesis()
    q_f = goal_configuration(cfg)  # y(q_f) = y_f to 1e-9 px
    setup = plant.RobotSetup("crs_a465", "CRS A465", "reference", robot,
                             np.array([robot.fk(q)[:3, 3] for q in (crs.Q_HOME, q_f)]), {})
    setup.Q, setup.robot_m, setup.rig, setup.xml = np.array([crs.Q_HOME, q_f]), robot, rig, rig.to_mjcf(robot)
    setup.goals_px = np.array([plant.image_goals(rig, setup.waypoints[0])[0], cfg.y_goal])
    run = plant.servo_waypoints(setup, measurement="closed-form", sampling="multirate", time_limit_s=8.0, hold_s=8.0)
    ref = run_servo(cfg)
    w = run.goals[0]
    # the same operations in the same order: equal, not close
    np.testing.assert_array_equal(run.log["t"], ref.log["t"])
    np.testing.assert_array_equal(run.log["y"], ref.log["y"])
    np.testing.assert_array_equal(run.log["ctrl"], ref.log["v"])
    assert w.overshoot_px == ref.summary["overshoot_px"] and w.peak_control == ref.summary["peak_voltage_v"]


def test_more_than_three_joints_position_rows_and_null_space_hold():
    """A 6-joint arm on a position task: the image loop reaches the waypoint and the null-space PD
    keeps the arm at the IK reference; without it the null space drifts."""
    robot = robots.angular6()
    setup = plant.prepare("angular6", "angular6", "predefined", robot, tasks.WELD_LINE[:2], measurement="closed-form")
    assert setup.refused is None and setup.robot.n == 6
    run = plant.servo_waypoints(setup, measurement="closed-form", time_limit_s=8.0)
    assert run.summary["all_reached"] and run.summary["stop_reason"] is None
    q_end = run.log["q"][-1]
    held = float(np.linalg.norm(q_end - setup.Q[1]))
    loose = plant.RobotSetup(**{**setup.__dict__, "k_null": np.zeros(6), "d_null": np.zeros(6)})
    run2 = plant.servo_waypoints(loose, measurement="closed-form", time_limit_s=8.0)
    drift = float(np.linalg.norm(run2.log["q"][-1] - setup.Q[1]))
    assert held < 0.05 and drift > 5 * held


def test_fewer_than_three_joints_are_refused():
    planar = DHRobot([Link(a=0.5, mass=1.0), Link(a=0.4, mass=1.0)], name="planar2")
    s = plant.prepare("planar2", "planar", "predefined", planar, np.array([[0.5, 0.3, 0.0], [0.6, 0.2, 0.0]]), measurement="closed-form")
    assert "needs at least 3 joints" in s.refused
    with pytest.raises(ValueError, match="refused"):
        plant.servo_waypoints(s)


def test_pose_task_with_three_joints_is_servoed_on_positions_only():
    W, _ = plant.crs_task(tasks.TUBE_WELD, robots.fanuc_arc_mate_100())
    s = plant.prepare("crs_a465", "crs", "reference", crs.crs_a465(), W, measurement="closed-form", own_motors=True)
    assert s.refused is None and not s.orientation
    assert s.task_note["orientation"].startswith("not controlled")
    assert s.rows_label.startswith("position")


# --------------------------------------------------------------------------------------------
# robot and task files
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["crs_a465", "scara", "puma560"])
def test_robot_file_round_trip(tmp_path, name):
    robot = robots.get(name)
    path = tmp_path / f"{name}.toml"
    path.write_text(robot_to_toml(robot))
    assert load_robot(path).to_mjcf() == robot.to_mjcf()


@pytest.mark.parametrize("doc, field", [
    ({"link": []}, "link: needs at least one"),
    ({"link": [{"a": 1}]}, "link[1].type: missing"),
    ({"link": [{"type": "Q"}]}, "link[1].type: must be one of"),
    ({"link": [{"type": "R", "alpha": "ninety"}]}, "link[1].alpha: must be a number"),
    ({"link": [{"type": "R", "alfa": 1}]}, "link[1].alfa: unknown field"),
    ({"link": [{"type": "R", "qlim": [1, 0]}]}, "link[1].qlim: lower must be < upper"),
    ({"link": [{"type": "R", "mass": 1, "inertia": [1, 0.1, 0.1, 0, 0, 0]}]}, "link[1].inertia: breaks the triangle"),
    ({"link": [{"type": "R", "mass": -1}]}, "link[1].mass: must be >= 0"),
    ({"link": [{"type": "R"}], "base": [0, 0]}, "base: must be a list of 3"),
    ({"link": [{"type": "R"}], "angles": "grad"}, "angles: must be one of"),
    ({"link": [{"type": "R", "qlim": [-1, 1]}], "qhome": [3]}, "qhome[0]: must be within link[1].qlim"),
])
def test_robot_file_errors_name_the_field(doc, field):
    with pytest.raises(RobotFileError) as exc:
        robot_from_mapping(doc, source="arm.toml")
    assert str(exc.value).startswith("arm.toml: ") and field in str(exc.value)


def test_robot_file_units(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text('name = "arm"\nangles = "deg"\nlengths = "mm"\n[[link]]\ntype = "R"\nalpha = 90\nmass = 1\n'
                    '[[link]]\ntype = "R"\na = 400\nmass = 1\ncom = [-200, 0, 0]\n[[link]]\ntype = "P"\nqlim = [0, 300]\nmass = 0.5\n')
    r = load_robot(path)
    assert r.kinds == "RRP" and r.links[0].alpha == pytest.approx(math.pi / 2)
    assert r.links[1].a == pytest.approx(0.4) and r.links[2].qlim == pytest.approx((0.0, 0.3))


def test_task_files(tmp_path):
    t = task_from_mapping({"lengths": "mm", "angles": "deg",
                           "waypoints": [[600, 0, 300, 0, 45, 0], [600, 0, 310, 0, 0, 0]]}, source="tube.toml")
    assert t.kind == "pose" and t.waypoints[0, 0] == pytest.approx(0.6) and t.waypoints[0, 4] == pytest.approx(math.pi / 4)
    assert load_task("weld-line").waypoints.shape == (5, 3)
    spec = task_from_mapping({"waypoints": [[1, 0, 0.5], [1, 0.2, 0.5]],
                              "design": {"joints": "RRP", "bounds": {"a?": [0.1, 1.0], "m?": [0.5, 2.0]}}}).design
    assert spec.template.kinds == "RRP" and spec.fitness == "weighted"
    for doc, field in [
        ({"waypoints": [[1, 0, 0]]}, "waypoints: needs a list of at least 2"),
        ({"waypoints": [[1, 0, 0], [1, 0]]}, "waypoints[1]: must be a list of 3"),
        ({"waypoints": [[1, 0, 0], [1, 0, "x"]]}, "waypoints[1][2]: must be a number"),
        ({"waypoints": [[1, 0, 0], [1, 1, 0]], "design": {"seed": "ur5"}}, "design.seed: must be one of"),
        ({"waypoints": [[1, 0, 0], [1, 1, 0]], "design": {"joints": "RRX", "bounds": {}}}, "design.joints"),
        ({"waypoints": [[1, 0, 0], [1, 1, 0]], "design": {"joints": "RR"}}, "design.bounds: required"),
        ({"waypoints": [[1, 0, 0], [1, 1, 0]], "design": {"seed": "angular3", "bounds": {"zz?": [0, 1]}}},
         "design.bounds:"),
        ({"waypoints": [[1, 0, 0], [1, 1, 0]], "design": {"seed": "angular3", "bounds": {"a?": [1, 0]}}},
         "design.bounds.a?: lower must be < upper"),
        ({"waypoints": [[1, 0, 0], [1, 1, 0]], "speed": 1}, "speed: unknown field"),
    ]:
        with pytest.raises(RobotFileError) as exc:
            task_from_mapping(doc, source="t.toml")
        assert field in str(exc.value), (field, str(exc.value))
    with pytest.raises(RobotFileError, match="not a task name"):
        load_task(tmp_path / "missing.toml")


def test_yaml_task_file(tmp_path):
    pytest.importorskip("yaml")
    p = tmp_path / "t.yaml"
    p.write_text("name: line\nwaypoints:\n  - [1.0, 0.0, 0.5]\n  - [1.0, 0.2, 0.5]\n")
    assert load_task(p).waypoints.shape == (2, 3)


# --------------------------------------------------------------------------------------------
# a short pipeline run, rendered, with its outputs
# --------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_short_pipeline_run_writes_the_report(tmp_path):
    task = tmp_path / "line.toml"
    task.write_text("name = 'three_points'\nwaypoints = [[3.0, 1.0, 2.0], [2.5, 1.5, 2.0], [2.0, 2.0, 2.0]]\n")
    cfg = PL.PipelineConfig(task=str(task), quick=True, population=16, generations=4,
                            robots=("designed", "crs_a465"), time_limit_s=10.0, video_fps=2.0, progress=False)
    t0 = time.perf_counter()
    report = PL.run_pipeline(cfg, tmp_path / "out", say=lambda s: None)
    elapsed = time.perf_counter() - t0
    out = tmp_path / "out"
    doc = json.loads((out / "report.json").read_text())
    # the reported wall time is this run's (how long it takes is the benchmarks' business)
    assert 0 < report["wall_time_s"] <= elapsed and doc["wall_time_s"] == report["wall_time_s"]
    assert doc["task"]["name"] == "three_points" and [r["name"] for r in doc["robots"]][-1] == "crs_a465"
    # two RRR arms on a position task: no robot mixes units, the comparison is on the raw indices
    assert doc["indices"] == list(THESIS_INDICES)
    for r in doc["robots"]:
        assert r["refused"] is None and r["reached"] is True and max(r["miss_m"]) < 1e-6
        assert r["control"] == "visual servoing"
        assert set(r["indices"]["per_pose"]) == set(THESIS_INDICES + HOMOGENIZED_INDICES)
        assert len(r["indices"]["per_pose"]["km"]) == 3
        ws = r["servo"]["waypoints"]
        assert [w["index"] for w in ws] == [2, 3] and all(isinstance(w["reached"], bool) for w in ws)
        assert r["servo"]["summary"]["measurement"] == "rendered" and r["servo"]["summary"]["renders"] > 0
        # the headline, from the logged trajectory: a waypoint the report calls reached was held within
        # the tolerance (true image point; the rule judges the latest 45 ms frame) for the hold time
        log = np.load(out / doc["logs"][r["name"]])
        goals = np.array(r["goals_px"])
        t_start = 0.0
        for w in ws:
            t_end = t_start + w["time_s"]
            if w["reached"]:
                seg = (log["t"] >= t_end - cfg.hold_s + 0.045) & (log["t"] <= t_end) & (log["wp"] == w["index"] - 1)
                err = np.linalg.norm(log["y"][seg] - goals[w["index"] - 1], axis=1)
                assert seg.sum() >= 10 and err.max() <= cfg.tolerance_px + 0.5, (r["name"], w["index"], err.max())
            t_start = t_end
    crs_row = doc["robots"][-1]
    assert crs_row["task"]["scale"] < 1 and crs_row["servo"]["summary"]["stop_reason"] is None
    assert max(w["final_error_px"] for w in crs_row["servo"]["waypoints"]) < 10.0
    assert mujoco.MjModel.from_xml_path(str(out / "designed_robot.xml")).nv == 3
    assert mujoco.MjModel.from_xml_path(str(out / "designed_scene.xml")).ncam == 2
    assert load_robot(out / "designed_robot.toml").n == 3
    pin = pytest.importorskip("pinocchio")
    assert pin.buildModelFromUrdf(str(out / "designed_robot.urdf")).nv == 3 and doc["mjcf"]["urdf"] == "designed_robot.urdf"
    assert (out / "designed_cameras.mp4").stat().st_size > 0 and (out / "servo_errors.png").is_file()
    md = (out / "report.md").read_text()
    assert "| robot | joints | task | control |" in md and "CRS A465 (thesis plant)" in md
    assert "Task: as given." in md and "Task: none" not in md  # the designed robot's task, unscaled


def test_a_robot_that_cannot_reach_the_task_is_refused_with_its_miss(capsys):
    far = np.array([[100.0, 100.0, 100.0], [101.0, 100.0, 100.0]])
    s = prepare("angular3", "3-DOF", "predefined", robots.angular3(), far, measurement="closed-form", n_starts=4)
    assert s.reached is False and not s.reached_per_pose.any() and s.Q is None
    assert np.all(s.miss_m > 160.0)  # ~ 173 m to the waypoints less the arm's reach
    assert s.refused.startswith("out of reach (tolerance 0.0001 m, 0.001 rad): the IK misses waypoint 1 by 1")
    assert "waypoint 2 by" in s.refused
