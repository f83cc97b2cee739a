"""Pose servoing from the images: the tool's markers (model, MJCF, kinematics), their stacked image
features (rendered against closed form), the law on them with lost markers left out, the
predictor's row-wise Broyden update, and a six-joint robot servoed to a pose goal from the
rendered images alone."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mjmanip.control.gains import THESIS_GAINS
from mjmanip.control.laws import marker_law
from mjmanip.control.observer_pid import ObserverPID, rotation_assumed
from mjmanip.control.predictor import FramePredictor
from mjmanip.control.sampled import SampledServo
from mjmanip.design.task_file import load_task
from mjmanip.kinematics.markers import MarkerKinematics
from mjmanip.kinematics.site import SiteKinematics
from mjmanip.model import robots
from mjmanip.model.markers import MARKER_COLOURS, TRIAD_SPREAD, ToolMarkers
from mjmanip.model.transforms import rpy_to_matrix
from mjmanip.plant import pose as P
from mjmanip.plant import servo as PS
from mjmanip.plant.setup import prepare
from mjmanip.servo.goals import GoalSchedule
from mjmanip.servo.plant import build_loop
from mjmanip.vision.cameras import CameraRig
from mjmanip.vision.features import ImageFeatures
from mjmanip.vision.sensors import ClosedFormSensor, RenderedSensor


# --------------------------------------------------------------------------------------------
# the markers
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    (dict(offsets=np.zeros((0, 3)), radius=0.01, colours=()), "1 <= k <= 4"),
    (dict(offsets=np.zeros((5, 3)), radius=0.01, colours=MARKER_COLOURS + MARKER_COLOURS[:1]), "1 <= k <= 4"),
    (dict(offsets=[[0, 0, 0], [np.nan, 0, 0]], radius=0.01, colours=MARKER_COLOURS[:2]), "must be finite"),
    (dict(offsets=[[0, 0, 0]], radius=-1.0, colours=MARKER_COLOURS[:1]), "radius must be a positive"),
    (dict(offsets=[[0, 0, 0], [0.1, 0, 0]], radius=0.01, colours=MARKER_COLOURS[:1]), "one RGBA per marker"),
    (dict(offsets=[[0, 0, 0], [0.1, 0, 0]], radius=0.01, colours=(MARKER_COLOURS[0],) * 2), "distinct colours"),
    (dict(offsets=[[0, 0, 0], [0.1, 0, 0]], radius=0.01, colours=((0, 1, 1, 1), MARKER_COLOURS[0])),
     "distinct colours among magenta, yellow, green, red"),
    (dict(offsets=[[0, 0, 0], [0.015, 0, 0]], radius=0.01, colours=MARKER_COLOURS[:2]), "at least two radii"),
])
def test_tool_markers_refuse_bad_layouts_and_say_why(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ToolMarkers(**kwargs)


def test_triad_mounting_and_pose_determination():
    m = ToolMarkers.triad(0.01)
    assert m.k == 3 and m.determines_pose and m.spread == pytest.approx(TRIAD_SPREAD * 0.01)
    assert m.names == ("ee_marker", "ee_marker_1", "ee_marker_2") and m.colour_names == ("magenta", "yellow", "green")
    assert not ToolMarkers.single().determines_pose
    R = rpy_to_matrix([0.3, -0.2, 1.1])
    t = ToolMarkers.triad(0.01, spread=0.06, rotation=R, offset=[0.01, 0.02, -0.03])
    assert np.allclose(t.offsets, [0.01, 0.02, -0.03] + np.array([[0, 0, 0], [0.06, 0, 0], [0, 0.06, 0]]) @ R.T)
    with pytest.raises(ValueError, match="proper 3 × 3 rotation"):
        ToolMarkers.triad(0.01, rotation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="offset must be 3 finite"):
        ToolMarkers.triad(0.01, offset=[0, 0])


def test_mjcf_places_every_marker_at_its_offset_in_its_colour():
    robot = robots.get("fanuc_arc_mate_100")
    m = ToolMarkers.triad(0.02, spread=0.12, rotation=rpy_to_matrix([0.4, 0.1, -0.7]), offset=[0.03, -0.02, -0.01])
    model = robot.to_model(markers=m)
    data = mujoco.MjData(model)
    data.qpos[:] = [0.2, -0.4, 0.3, 0.5, -0.6, 0.7]
    mujoco.mj_forward(model, data)
    site = model.site("ee").id
    expect = m.world_points(data.site_xpos[site], data.site_xmat[site].reshape(3, 3))
    for j, name in enumerate(m.names):
        g = model.geom(name)
        assert np.allclose(data.geom_xpos[g.id], expect[j], atol=1e-12)
        assert tuple(model.mat_rgba[g.matid[0]]) == pytest.approx(m.colours[j])
        assert g.size[0] == pytest.approx(0.02) and model.body_mass[g.bodyid[0]] > 0 and g.contype[0] == 0
    kin = MarkerKinematics(robot, m)
    assert np.allclose(kin.points(data.qpos), expect.ravel(), atol=1e-12)


def test_marker_jacobian_matches_finite_differences():
    robot = robots.get("fanuc_arc_mate_100")
    kin = MarkerKinematics(robot, ToolMarkers.triad(0.02, rotation=rpy_to_matrix([0.2, 0.3, 0.4]), offset=[0.05, 0, 0]))
    q = np.array([0.3, -0.5, 0.4, 0.2, -0.7, 0.9])
    J = kin.jacobian(q)
    h = 1e-6
    num = np.stack([(kin.points(q + h * e) - kin.points(q - h * e)) / (2 * h) for e in np.eye(6)], axis=1)
    assert J.shape == (9, 6) and np.allclose(J, num, atol=1e-7)


# --------------------------------------------------------------------------------------------
# features and the image map
# --------------------------------------------------------------------------------------------
def test_image_features_layout_and_the_thesis_map():
    f = ImageFeatures(3)
    assert f.m == 12 and f.style == "stacked" and [list(g) for g in f.groups[:2]] == [[0, 1], [2, 3]]
    uv = np.arange(12.0).reshape(2, 3, 2)  # (cameras, markers, (u, v))
    y = f.from_uv(uv)
    assert y[4 * 1 + 2 * 1] == uv[1, 1, 0] and y[4 * 2 + 1] == uv[0, 2, 1]
    vis = np.ones((2, 3), bool)
    vis[1, 2] = False
    assert np.flatnonzero(~f.visibility(vis)).tolist() == [10, 11]
    assert f.describe([10, 11], ["m", "y", "g"]) == "g in camera two"
    for th in (0.0, math.radians(22.5)):  # one marker: the thesis' y and R_θ' from the cameras' orientations
        rig = CameraRig.thesis(th)
        assert np.allclose(ImageFeatures().image_map([c.rotation for c in rig]), rotation_assumed(th), atol=1e-15)
    with pytest.raises(ValueError, match="use style='stacked'"):
        ImageFeatures(3, style="thesis")
    T = f.relative_weighting(10.0)
    assert np.allclose(T, T.T) and np.linalg.eigvalsh(T).min() > 0.99
    common = np.tile([1.0, 2.0, 3.0, 4.0], 3)  # every marker moving alike: kept as is
    assert np.allclose(T @ common, common)
    keep = np.ones(12, bool)
    keep[[4, 5]] = False
    Tk = f.relative_weighting(10.0, keep)
    assert np.all(Tk[[4, 5]] == 0) and np.all(Tk[:, [4, 5]] == 0) and np.allclose(Tk @ (common * keep), common * keep)


def test_goal_schedule_bounds_every_feature_and_skips_hidden_ones():
    g = GoalSchedule([np.zeros(4)], groups=[np.array([0, 1]), np.array([2, 3])], tolerance_px=5.0)
    assert g.error(np.array([3.0, 4.0, 0.0, 1.0]), np.zeros(4)) == pytest.approx(5.0)
    assert g.error(np.array([3.0, 4.0, np.nan, np.nan]), np.zeros(4)) == pytest.approx(5.0)
    assert g.error(np.full(4, np.nan), np.zeros(4)) == math.inf
    assert GoalSchedule([np.zeros(4)]).error(np.array([3.0, 4.0, 0.0, 1.0]), np.zeros(4)) == pytest.approx(math.sqrt(26))


# --------------------------------------------------------------------------------------------
# the law with lost markers, and the predictor on partial frames
# --------------------------------------------------------------------------------------------
def _toy_law(m=4, n=2):
    J = np.array([[1.0, 0.2], [0.1, 1.0]])
    G = np.vstack([np.eye(2)] * (m // 2))
    return ObserverPID(lambda q: J, THESIS_GAINS.scaled(k_p=1.0), image_map=G, point=lambda q: np.asarray(q, float))


def test_masked_coordinates_leave_the_output_and_come_back_without_a_kick():
    law = _toy_law()
    servo = SampledServo(law, "continuous", 1e-3, mask_lost_after=0.0)
    q = np.zeros(2)
    y0, goal = np.array([10.0, 20.0, 10.0, 20.0]), np.array([12.0, 18.0, 12.0, 18.0])
    servo.reset(y0, goal, q)
    for k in range(1, 50):
        servo.step(k * 1e-3, q, (y0, np.ones(4, bool)))
    ints = law.integral_states([2, 3]).copy()
    hidden = np.array([True, True, False, False])
    servo.step(0.05, q, (np.array([10.0, 20.0, np.nan, np.nan]), hidden))
    assert servo.events[-1][1] == [2, 3] and servo.events[-1][2] is True and servo.determined
    assert law.visible.tolist() == hidden.tolist() and np.allclose(law.map_for(hidden)[2:], 0)
    for k in range(51, 300):  # the hidden pair's held input runs its integrators meanwhile
        servo.step(k * 1e-3, q, (np.array([10.0, 20.0, np.nan, np.nan]), hidden))
    wound = law.integral_states([2, 3])  # what integrating the held input made of them
    y_back = np.array([10.0, 20.0, 30.0, 40.0])  # seen again far from where it was held
    servo.step(0.3, q, (y_back, np.ones(4, bool)))
    assert law.visible is None and servo.events[-1][1] == []
    # the observer restarted at the new point (one 1 ms update since): z ≈ 0, not the 20 px jump
    assert np.abs(law.z[2:]).max() < 0.05 and np.abs(law.y_d[2:] - y_back[2:]).max() < 0.05
    # ∫z and σ as they were at the loss (plus that one update), not wound up by the held input
    after = law.integral_states([2, 3])
    assert np.abs(after - ints).max() < 0.2 * np.abs(wound - ints).max()


def test_a_lost_pair_that_leaves_too_few_coordinates_counts_as_lost():
    law = _toy_law(m=2)
    servo = SampledServo(law, "continuous", 1e-3, mask_lost_after=0.0)
    servo.reset(np.array([1.0, 2.0]), np.array([2.0, 3.0]), np.zeros(2))
    servo.step(0.001, np.zeros(2), (np.array([1.0, np.nan]), np.array([True, False])))
    assert not servo.determined and servo.events[-1][2] is False
    servo.step(0.2, np.zeros(2), None)
    assert servo.lost_time == pytest.approx(0.2)
    with pytest.raises(ValueError, match="mask_lost_after needs a law"):
        SampledServo(object.__new__(type("L", (), {"__call__": lambda s: 0, "reset": 0, "get_state": 0})),
                     "continuous", 1e-3, mask_lost_after=0.0)


def test_predictor_learns_the_visible_rows_while_others_are_hidden():
    M_true = np.array([[3.0, -1.0], [0.5, 2.0], [-2.0, 1.0]])
    pred = FramePredictor(lambda q: np.asarray(q, float), min_step=1e-6)
    q = np.zeros(2)
    pred.reset(q, M_true @ q)
    vis = np.array([True, True, False])
    for step in ([1.0, 0.0], [0.0, 1.0], [0.5, -0.3]):  # row 3 hidden throughout
        q = q + step
        pred.propagate(q)
        pred.correct(np.where(vis, M_true @ q, np.nan), vis)
    assert np.allclose(pred.M[:2], M_true[:2], atol=1e-12) and np.all(pred.M[2] == 0)
    q2 = q + [0.2, 0.1]
    pred.propagate(q2)
    pred.correct(M_true @ q2, np.ones(3, bool))  # the row seen again learns over its own displacement
    dp = q2  # since its last sighting, at the start
    assert pred.M[2] @ dp == pytest.approx(M_true[2] @ dp)


# --------------------------------------------------------------------------------------------
# a six-joint robot servoed to a pose from the rendered images
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fanuc_pose():
    task = load_task("tube-weld")
    return prepare("fanuc_arc_mate_100", "FANUC", "predefined", robots.get("fanuc_arc_mate_100"), task.waypoints[:3],
                   measurement="rendered")


def test_three_marker_rendered_features_match_the_closed_form(fanuc_pose):
    s = fanuc_pose
    assert s.refused is None and s.markers.k == 3 and not s.hidden
    model = mujoco.MjModel.from_xml_string(s.xml)
    data = mujoco.MjData(model)
    names = list(s.markers.names)
    truth = ClosedFormSensor(model, s.rig, names)
    rendered = RenderedSensor(model, s.rig, marker_geom=names, predict="projection")
    try:
        for q in s.Q:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            y, vis = rendered.measure(data)
            assert vis.all()
            assert np.abs(y - truth.true_y(data)[0]).max() < 0.1
            assert rendered.marker_uv.shape == (2, 3, 2) and len(rendered.last_markers[1]) == 3
    finally:
        rendered.close()


def test_six_joints_reach_a_pose_from_the_images_alone(fanuc_pose, monkeypatch):
    s = fanuc_pose

    def no_mass_matrix(self, q):
        raise AssertionError("the pose law must not use M(q)")

    monkeypatch.setattr(SiteKinematics, "mass_matrix", no_mass_matrix)
    servo = build_loop(PS.servo_plant(s, measurement="closed-form", sampling="multirate"), None).servo
    assert isinstance(servo.law, ObserverPID) and servo.law.image_map.shape == (12, 9)
    run = PS.servo_waypoints(s, measurement="rendered", time_limit_s=8.0)
    assert run.summary["stop_reason"] is None and run.summary["all_reached"], run.summary
    for w in run.goals:
        assert w.feature_error_px < 5.0 and math.degrees(w.orientation_error_rad) < 2.0
    assert run.summary["renders"] > 0 and run.summary["features"]["m"] == 12


def test_pose_markers_are_mounted_so_none_hides_another(fanuc_pose):
    s = fanuc_pose
    sep = P._separation(s.rig, s.markers, P._task_poses(s.waypoints))
    assert sep > 1.0 and s.camera["marker_mounting"]["separation"] == pytest.approx(sep)
    untilted = ToolMarkers.triad(s.markers.radius, spread=s.markers.spread)
    assert P._separation(s.rig, untilted, P._task_poses(s.waypoints)) < sep


@pytest.mark.slow
def test_tube_weld_through_the_pipeline(tmp_path):
    from mjmanip.pipeline import PipelineConfig, run_pipeline

    cfg = PipelineConfig(task="tube-weld", quick=True, seed=1, robots=("designed",), video=False, progress=False)
    report = run_pipeline(cfg, tmp_path, say=lambda s: None)
    (r,) = report["robots"]
    assert r["control"] == "visual servoing (pose)" and r["markers"]["k"] == 3 and r["refused"] is None
    assert r["task"].get("cameras") is None or "closed-form" not in r["task"]["cameras"]
    sm = r["servo"]["summary"]
    assert sm["measurement"] == "rendered" and sm["all_reached"] and sm["stop_reason"] is None
    assert sm["features"]["m"] == 12 and r["gains"]["k_null"] == [0.0] * 6  # no joint-space term
    for w in r["servo"]["waypoints"]:
        assert w["reached"] and w["feature_error_px"] < 5.0 and math.degrees(w["orientation_error_rad"]) < 2.0
    md = (tmp_path / "report.md").read_text()
    assert "worst marker error (px)" in md and "Markers: 3 (magenta, yellow, green)" in md


def test_a_marker_the_robot_hides_is_reported_per_waypoint_and_the_cameras_stay_rendered(monkeypatch):
    real = P.marker_visibility

    def green_hidden_at_waypoint_2(model, rig, markers, Q):
        vis = real(model, rig, markers, Q)
        vis[1, 1, 2] = False  # waypoint 2: camera two loses the green marker, on every branch and mounting
        return vis

    monkeypatch.setattr(P, "marker_visibility", green_hidden_at_waypoint_2)
    task = load_task("tube-weld")
    s = prepare("fanuc_arc_mate_100", "FANUC", "predefined", robots.get("fanuc_arc_mate_100"), task.waypoints[:3],
                measurement="rendered")
    assert s.refused is None and not s.occluded and s.measurement == "rendered"
    assert s.hidden == [{"waypoint": 2, "hidden": ["marker 3 (green) from camera two"], "pose_determined": True}]
    assert "at waypoint 2 the robot hides marker 3 (green) from camera two (the law runs on the other features)" \
        in s.task_note["cameras"]
    assert len(s.visibility) == 24  # every confirmed (mounting, branch) pair was rendered: none was all-visible


def test_marker_law_refuses_what_it_cannot_servo():
    rig = CameraRig.thesis()
    robot = robots.get("fanuc_arc_mate_100")
    rots = [c.rotation for c in rig]
    with pytest.raises(ValueError, match="3 image coordinates cannot servo 6 joints"):
        marker_law(MarkerKinematics(robot, ToolMarkers.single()), rots)
    with pytest.raises(ValueError, match="must be a MarkerKinematics"):
        marker_law(SiteKinematics(robot), rots)
    with pytest.raises(ValueError, match="one finite 3 × 3 rotation"):
        marker_law(MarkerKinematics(robot, ToolMarkers.triad(0.02)), [np.eye(2)])
    with pytest.raises(ValueError, match="relative_weight"):
        marker_law(MarkerKinematics(robot, ToolMarkers.triad(0.02)), rots, relative_weight=0.0)
    law = marker_law(MarkerKinematics(robot, ToolMarkers.triad(0.02)), rots, relative_weight=10.0)
    keep = np.ones(12, bool)
    keep[[2, 3]] = False
    assert np.all(law.map_for(keep)[[2, 3]] == 0) and law.image_map.shape == (12, 9)
