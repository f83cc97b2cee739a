"""The MJCF emitter: Menagerie-style checks on every emitted robot, structure, errors."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from mjmanip import DHRobot, Link
from mjmanip.model import robots
from mjmanip.util.compat import full_inertia, warning_counts
from mjmanip.model.mjcf import MARKER_RADIUS, MARKER_RGBA, save_mjcf, to_mjcf
from mjmanip.servo.open_loop import check_model
from mjmanip.benchmarks.oracles import random_robot

PREDEFINED = ["angular3", "scara", "angular6", "fanuc_arc_mate_100", "puma560", "crs_a465"]


def all_robots():
    out = [(name, robots.get(name)) for name in PREDEFINED]
    out.append(("crs_a465-physical", robots.crs_a465("physical")))
    out += [(f"random-{s}", random_robot(np.random.default_rng(100 + s))) for s in range(4)]
    return out


@pytest.mark.parametrize("name, robot", all_robots(), ids=[n for n, _ in all_robots()])
def test_menagerie_style_check(name, robot):
    """Compiles, 1 s of random controls, zero MuJoCo warnings, no NaN."""
    model = robot.to_model()
    report = check_model(model, seconds=1.0, torque_scale=2.0)
    assert report.ok, report
    assert report["steps"] == 1000


@pytest.mark.parametrize("name, robot", all_robots()[:7], ids=[n for n, _ in all_robots()[:7]])
def test_structure(name, robot):
    model = robot.to_model()
    data = mujoco.MjData(model)
    assert model.nq == model.nv == model.nu == robot.n
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    assert key >= 0
    np.testing.assert_allclose(model.key_qpos[key], robot.qhome, atol=1e-14)
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    T = robot.fk(robot.qhome)
    site = data.site("ee")
    np.testing.assert_allclose(site.xpos, T[:3, 3], atol=1e-12)
    np.testing.assert_allclose(site.xmat.reshape(3, 3), T[:3, :3], atol=1e-12)
    marker = data.geom("ee_marker")
    np.testing.assert_allclose(marker.xpos, T[:3, 3], atol=1e-12)
    gid = model.geom("ee_marker").id
    assert model.geom_contype[gid] == 0 and model.geom_conaffinity[gid] == 0
    assert model.mat_emission[model.geom_matid[gid]] == 1.0
    np.testing.assert_allclose(model.mat_rgba[model.geom_matid[gid]], MARKER_RGBA)
    # nothing collides (the theses have no contact); explicit inertials everywhere
    assert not np.any(model.geom_contype) and not np.any(model.geom_conaffinity)
    np.testing.assert_allclose(model.body_mass[2:], [L.mass for L in robot.links])
    # the marker colour is unique in the scene
    others = [i for i in range(model.nmat) if i != model.geom_matid[gid]]
    assert not any(np.allclose(model.mat_rgba[i][:3], MARKER_RGBA[:3], atol=0.2) for i in others)


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip((p - a) @ ab / max(ab @ ab, 1e-300), 0, 1)
    return np.linalg.norm(p - (a + t * ab))


@pytest.mark.parametrize("name", ["crs_a465", "angular3", "puma560"])
def test_link_geometry_stays_clear_of_the_marker(name):
    """A visual capsule reaching into the marker shifts its segmented centroid (docs/vision.md §4)."""
    robot = robots.get(name)
    model = robot.to_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    centre = data.geom("ee_marker").xpos
    body = model.geom("ee_marker").bodyid
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body or g == model.geom("ee_marker").id:
            continue
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            R = data.geom_xmat[g].reshape(3, 3)
            half = model.geom_size[g, 1] * R[:, 2]
            dist = _segment_distance(centre, data.geom_xpos[g] - half, data.geom_xpos[g] + half)
            assert dist >= model.geom_size[g, 0] + MARKER_RADIUS


def test_massless_link_is_refused_for_a_dynamic_model_but_fine_for_kinematics():
    r = DHRobot([Link(a=1.0, mass=1.0), Link(a=1.0)])
    assert r.fk([0.0, 0.0])[0, 3] == 2.0
    with pytest.raises(ValueError, match=r"link 2 \(joint2\) mass: 0 kg"):
        r.to_mjcf()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(timestep=0.0), "timestep must be a positive"),
        (dict(timestep=np.nan), "timestep must be a positive"),
        (dict(integrator="leapfrog"), "integrator must be"),
        (dict(marker_radius=-0.01), "marker_radius must be > 0"),
        (dict(offscreen=(0, 480)), "offscreen must be a positive"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        robots.angular3().to_mjcf(**kwargs)


def test_actuators_joints_and_limits_follow_the_links():
    robot = robots.crs_a465()
    model = robot.to_model()
    for i, L in enumerate(robot.links):
        assert model.actuator_gear[i, 0] == pytest.approx(L.gear)
        np.testing.assert_allclose(model.actuator_ctrlrange[i], L.ctrlrange)
        assert model.dof_damping[i] == pytest.approx(L.damping)
        assert model.dof_frictionloss[i] == pytest.approx(L.frictionloss)
        assert model.dof_armature[i] == pytest.approx(L.armature)
        assert model.jnt_limited[i] == (L.qlim is not None)
        if L.qlim is not None:
            np.testing.assert_allclose(model.jnt_range[i], L.qlim)


def test_flipped_joint_axis_and_prismatic_slide():
    model = robots.scara().to_model()
    assert model.jnt_type[3] == mujoco.mjtJoint.mjJNT_SLIDE
    np.testing.assert_array_equal(model.jnt_axis[2], [0, 0, -1])


def test_save_and_reload(tmp_path):
    robot = robots.angular6()
    path = save_mjcf(robot, tmp_path / "sub" / "angular6.xml")
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nq == 6
    assert path.read_text() == robot.to_mjcf()
    ET.fromstring(path.read_text())  # well-formed


def test_worldbody_extra_and_offscreen_size():
    cam = ET.Element("camera", name="front", pos="0 -2 0.5", xyaxes="1 0 0 0 0 1")
    model = robots.angular3().to_model(worldbody_extra=[cam], offscreen=(1224, 1026))
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "front") >= 0
    assert (model.vis.global_.offwidth, model.vis.global_.offheight) == (1224, 1026)


def test_full_inertia_helper_and_warning_counts():
    model = robots.puma560().to_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    M = full_inertia(model, data)
    assert M.shape == (6, 6)
    np.testing.assert_allclose(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    assert warning_counts(data) == {}


def test_emitted_text_has_no_roundoff_noise():
    text = to_mjcf(robots.crs_a465())
    assert "e-17" not in text and "e-18" not in text and "-0 " not in text
