"""Camera geometry, the thesis' projection model [V 2.39–2.73] and the MuJoCo camera mapping
(no rendering here; rendered agreement is in test_vision.py)."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import cv2
import mujoco
import numpy as np
import pytest

from mjmanip.vision.cameras import THESIS_OC1, THESIS_OC2, Camera, CameraRig, window_intrinsics
from mjmanip.vision.thesis_model import (ThesisCameraParams, thesis_A, thesis_B, thesis_image_coords,
                                        thesis_image_jacobian, thesis_placement, thesis_R, thesis_y1_prime)
from mjmanip.model.robots import crs_a465

RNG = np.random.default_rng(2452)
THETAS = (0.0, math.radians(22.5))
F = 289855.0 * 0.012


@pytest.fixture(scope="module")
def robot():
    return crs_a465()


def workspace_points(n: int) -> np.ndarray:
    return RNG.uniform([0.1, -0.3, 0.0], [0.7, 0.3, 0.6], (n, 3))


def num_jac(f, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = [(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(len(x))]
    return np.stack(cols, axis=-1)


# --------------------------------------------------------------------------------------------
# the thesis rig
# --------------------------------------------------------------------------------------------
def test_thesis_rig_is_spec_section_6():
    rig = CameraRig.thesis()
    c1, c2 = rig
    assert rig.names == ("cam1", "cam2")
    np.testing.assert_allclose(c1.position, [0.406, 1.8 - 0.012, 0.305], atol=1e-15)
    np.testing.assert_allclose(c2.position, [0.5, 0.0, 1.8 - 0.012], atol=1e-15)
    np.testing.assert_allclose(c1.image_plane_point, THESIS_OC1, atol=1e-15)
    np.testing.assert_allclose(c2.image_plane_point, THESIS_OC2, atol=1e-15)
    el1, el2 = c1.mjcf_element(), c2.mjcf_element()
    assert el1.get("xyaxes") == "-1 0 0 0 0 1" and el2.get("xyaxes") == "1 0 0 0 1 0"
    assert el1.get("focalpixel") == "3478.26 3478.26" and el1.get("resolution") == "2452 1026"
    assert "fovy" not in el1.attrib
    assert c1.focal_pixels == pytest.approx(3478.26)
    np.testing.assert_allclose(c1.principal_point, [1226, 513])
    # the thesis' initial image point [1226, 513, 513] is the image centre at home (0.406, 0, 0.305)
    np.testing.assert_allclose(thesis_image_coords([0.406, 0, 0.305], rig), [1226, 513, 513], atol=1e-12)


@pytest.mark.parametrize("theta1", THETAS, ids=["theta1=0", "theta1=22.5deg"])
def test_thesis_model_equals_closed_form_projection(theta1):
    rig = CameraRig.thesis(theta1)
    X = workspace_points(200)
    y = thesis_image_coords(X, rig)
    uv1, uv2 = rig[0].project(X), rig[1].project(X)
    err = np.abs(y - np.column_stack([uv1[:, 0], uv1[:, 1], uv2[:, 1]]))
    assert err.max() < 1e-9  # the same model: (2.43) is the pinhole with the mapping of docs/vision.md §1
    np.testing.assert_allclose(thesis_y1_prime(X, rig), uv2[:, 0], atol=1e-9)
    # compact form (2.51) through R_θ and A
    p = ThesisCameraParams.from_rig(rig)
    y51 = np.einsum("ij,njk,nk->ni", thesis_R(theta1), thesis_A(X, p), X - p.oc) + p.u0
    np.testing.assert_allclose(y51, y, atol=1e-9)


def test_scalar_2_40_as_printed_is_the_inconsistent_one():
    rig = CameraRig.thesis(math.radians(22.5))
    p = ThesisCameraParams.from_rig(rig)
    X = workspace_points(20)
    al1 = p.alpha1 * p.lambda1 / (p.oc1[1] - X[:, 1] - p.lambda1)
    c, s = math.cos(p.theta1), math.sin(p.theta1)
    printed = -al1 * s * (X[:, 0] - p.oc1[0]) + al1 * c * (X[:, 2] - p.oc1[2]) + p.u0[1]  # (2.40) as printed
    matrix = -al1 * s * (X[:, 0] - p.oc1[0]) - al1 * c * (X[:, 2] - p.oc1[2]) + p.u0[1]  # (2.43)
    np.testing.assert_allclose(thesis_image_coords(X, rig)[:, 1], matrix, atol=1e-9)
    assert np.abs(printed - rig[0].project(X)[:, 1]).max() > 50


def test_y1_prime_printed_sign_is_a_mirror():
    rig = CameraRig.thesis()
    X = workspace_points(10)
    col = rig[1].project(X)[:, 0]
    np.testing.assert_allclose(thesis_y1_prime(X, rig), col, atol=1e-9)
    printed = thesis_y1_prime(X, rig, printed=True)
    np.testing.assert_allclose(printed - 1226.0, -(col - 1226.0), atol=1e-9)


def test_physical_theta2_roll_mixes_x_into_y3():
    """Table 4.3's θ2 = 75°: (2.41) keeps y3 independent of x; a real roll does not (docs/vision.md §4)."""
    rig = CameraRig.thesis(theta2=math.radians(75.0))
    x = np.array([0.406, 0.0, 0.305])
    J = rig[1].image_jacobian(x)
    al2 = F / (1.8 - 0.305 - 0.012)
    assert J[1, 0] == pytest.approx(al2 * math.sin(math.radians(75.0)), rel=1e-9)  # ∂v/∂x
    dy3_dx = num_jac(lambda p: thesis_image_coords(p, ThesisCameraParams.from_rig(rig)), x)[2, 0]
    assert dy3_dx == pytest.approx(0.0, abs=1e-6)


# --------------------------------------------------------------------------------------------
# derivatives: image Jacobian, B of (2.64), R_θ B J(q) of (2.67)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("roll", [0.0, 0.7])
def test_image_jacobian_matches_finite_differences(roll):
    cam = Camera("c", (0.3, 1.5, 0.4), (-0.2, -1.0, 0.1), roll=roll, resolution=(800, 600),
                 principal_point=(410.5, 290.25))
    for x in workspace_points(5):
        np.testing.assert_allclose(cam.image_jacobian(x), num_jac(cam.project, x), rtol=1e-6, atol=1e-4)
    batch = workspace_points(4)
    np.testing.assert_allclose(cam.image_jacobian(batch), np.stack([cam.image_jacobian(x) for x in batch]))


@pytest.mark.parametrize("theta1", THETAS, ids=["theta1=0", "theta1=22.5deg"])
def test_B_is_the_derivative_of_the_model(theta1):
    rig = CameraRig.thesis(theta1)
    R = thesis_R(theta1)
    for x in workspace_points(6):
        dydx = num_jac(lambda p: thesis_image_coords(p, rig), x)
        np.testing.assert_allclose(R @ thesis_B(x, rig), dydx, rtol=1e-6, atol=1e-3)
        # (2.69): det B
        p = ThesisCameraParams.from_rig(rig)
        al1 = F / (p.oc1[1] - x[1] - p.lambda1)
        al2 = F / (p.oc2[2] - x[2] - p.lambda2)
        det = al1**2 * al2 * (1 - (x[2] - p.oc[2]) * (x[1] - p.oc[1])
                              / ((p.oc1[1] - x[1] - p.lambda1) * (p.oc2[2] - x[2] - p.lambda2)))
        assert np.linalg.det(thesis_B(x, rig)) == pytest.approx(det, rel=1e-9)
    np.testing.assert_allclose(np.linalg.inv(R), R.T, atol=1e-15)  # (2.71)


def test_image_jacobian_in_joint_space(robot):
    rig = CameraRig.thesis(math.radians(22.5))
    for _ in range(4):
        q = robot.qhome + RNG.uniform(-0.4, 0.4, 3)
        num = num_jac(lambda qq: thesis_image_coords(robot.fk(qq)[:3, 3], rig), q)
        np.testing.assert_allclose(thesis_image_jacobian(robot, q, rig), num, rtol=1e-6, atol=1e-3)


# --------------------------------------------------------------------------------------------
# placement rule [V §3.2]
# --------------------------------------------------------------------------------------------
def test_placement_rule_reproduces_table_4_3(robot):
    rig = thesis_placement(robot, robot.qhome, camera_two_x=0.5)
    ref = CameraRig.thesis()
    for a, b in zip(rig, ref):
        np.testing.assert_allclose(a.position, b.position, atol=1e-12)
        np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-12)
    q0 = robot.qhome + np.array([0.2, -0.1, 0.3])
    x0 = robot.fk(q0)[:3, 3]
    c1, c2 = thesis_placement(robot, q0, clearance=1.2)
    oc1, oc2 = c1.image_plane_point, c2.image_plane_point
    assert (oc1[0], oc1[2]) == pytest.approx((x0[0], x0[2]))  # on the start x, z
    assert oc1[1] == pytest.approx(0.711 + 1.2) and oc2[2] == pytest.approx(0.711 + 1.2)
    assert oc2[1] == 0.0 and oc2[0] == pytest.approx(x0[0])
    np.testing.assert_allclose(c1.project(x0), c1.principal_point, atol=1e-9)  # start at the image centre


# --------------------------------------------------------------------------------------------
# MuJoCo mapping
# --------------------------------------------------------------------------------------------
def test_mujoco_cameras_match(robot):
    rig = CameraRig.thesis(math.radians(22.5), resolution=(1224, 1026))
    model = rig.to_model(robot)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert (model.vis.global_.offwidth, model.vis.global_.offheight) == (1224, 1026)
    for i, cam in enumerate(rig):
        assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) == cam.name
        np.testing.assert_allclose(data.cam_xpos[i], cam.position, atol=1e-12)
        np.testing.assert_allclose(data.cam_xmat[i].reshape(3, 3), cam.rotation, atol=1e-9)
        assert tuple(model.cam_resolution[i]) == cam.resolution
        np.testing.assert_allclose(model.cam_sensorsize[i], cam.sensor_size, rtol=1e-6)
        np.testing.assert_allclose(model.cam_intrinsic[i], [0.012, 0.012, 0, 0], atol=1e-9)
    # write_intrinsics/window_intrinsics round trip: a window's compiled intrinsics
    win = rig[0].window(100, 50, 64, 48)
    m2 = CameraRig([win]).to_model(robot)
    np.testing.assert_allclose(m2.cam_intrinsic[0], window_intrinsics(rig[0], 100, 50, 64, 48)[2],
                               rtol=1e-6, atol=1e-12)


def test_add_to_existing_xml(robot):
    from mjmanip.model.crs_a465 import asset_xml

    rig = CameraRig.thesis()
    model = mujoco.MjModel.from_xml_string(rig.add_to_xml(asset_xml()))
    assert model.ncam == 2 and model.vis.global_.offwidth >= 2452 and model.vis.global_.offheight >= 1026


def test_window_is_a_crop():
    cam = CameraRig.thesis(0.3)[0]
    win = cam.window(1000, 400, 64, 64)
    X = workspace_points(20)
    np.testing.assert_allclose(win.project(X), cam.project(X) - [1000, 400], atol=1e-9)
    assert win.resolution == (64, 64)


def test_project_sphere_against_sampled_silhouette():
    cam = CameraRig.thesis()[0]
    r = 0.01
    for c in ([0.406, 0.0, 0.305], [0.95, -0.2, 0.52], [-0.1, 0.1, 0.52]):
        c = np.array(c)
        assert cam.in_image(cam.project(c))
        uv, area = cam.project_sphere(c, r)
        # silhouette: tangent points of the cone from the pinhole, projected
        v = c - cam.position
        dist = np.linalg.norm(v)
        n = v / dist
        a = np.cross(n, [0, 0, 1.0])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        beta = math.asin(r / dist)
        phi = np.linspace(0, 2 * np.pi, 4000, endpoint=False)[:, None]
        rays = math.cos(beta) * n + math.sin(beta) * (np.cos(phi) * a + np.sin(phi) * b)
        poly = cam.project(cam.position + rays).astype(np.float64)
        M = cv2.moments(poly.astype(np.float32).reshape(-1, 1, 2))
        assert abs(area - M["m00"]) / area < 1e-5
        np.testing.assert_allclose(uv, [M["m10"] / M["m00"], M["m01"] / M["m00"]], atol=2e-4)
        assert np.linalg.norm(uv - cam.project(c)) < 0.06  # the bias of using the centre's projection


def test_project_behind_camera_is_nan():
    cam = CameraRig.thesis()[0]
    assert np.all(np.isnan(cam.project([0.4, 2.5, 0.3])))
    assert cam.in_image(cam.project([0.406, 0, 0.305]), margin=100)
    assert not cam.in_image(cam.project([0.406, 0, 0.9]))


# --------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------
GOOD = dict(name="c", position=(0, 1, 0), direction=(0, -1, 0))


@pytest.mark.parametrize("change, param, what", [
    (dict(focal_length=-0.012), "focal_length", "positive finite length"),
    (dict(focal_length=0.0), "focal_length", "positive finite length"),
    (dict(focal_length=float("nan")), "focal_length", "positive finite length"),
    (dict(pixel_density=0), "pixel_density", "positive finite number of pixels per metre"),
    (dict(resolution=(0, 480)), "resolution", "positive integers"),
    (dict(resolution=(640.5, 480)), "resolution", "positive integers"),
    (dict(resolution=(640,)), "resolution", "positive integers"),
    (dict(position=(0, float("nan"), 0)), "position", "finite"),
    (dict(position=(0, 1)), "position", "shape (3,)"),
    (dict(direction=(0, 0, 0)), "direction", "non-zero"),
    (dict(direction=(0, 0, -1)), "up", "parallel"),
    (dict(roll=float("inf")), "roll", "finite angle"),
    (dict(principal_point=(float("nan"), 1)), "principal_point", "finite"),
    (dict(name="bad name"), "name", "letters, digits"),
])
def test_camera_rejects_bad_input(change, param, what):
    with pytest.raises(ValueError) as exc:
        Camera(**{**GOOD, **change})
    msg = str(exc.value)
    assert param in msg and what in msg and "got" in msg


def test_other_bad_input(robot):
    cam = Camera(**GOOD)
    with pytest.raises(ValueError, match="unique"):
        CameraRig([cam, cam])
    with pytest.raises(ValueError, match="at least one"):
        CameraRig([])
    with pytest.raises(ValueError, match="clearance must be a positive"):
        thesis_placement(robot, robot.qhome, clearance=-1.0)
    with pytest.raises(ValueError, match="theta1 must be a finite angle"):
        CameraRig.thesis(float("nan"))
    with pytest.raises(ValueError, match="camera one .* must look along −y"):
        ThesisCameraParams.from_rig(CameraRig([cam.replace(direction=(1, 0, 0)), CameraRig.thesis()[1]]))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\)"):
        thesis_image_coords([1.0, 2.0], CameraRig.thesis())
    with pytest.raises(ValueError, match="radius must be a positive"):
        cam.project_sphere((0, 0, 0), 0.0)
    with pytest.raises(ValueError, match="x0 must be an integer"):
        cam.window(1.5, 0, 8, 8)
    assert isinstance(cam.mjcf_element(), ET.Element)


# --------------------------------------------------------------------------------------------
# calibration in OpenCV's convention
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("theta1", [0.0, math.radians(22.5)])
def test_calibration_reproduces_cv2_projectpoints_of_the_marker(theta1):
    """K, R, t of both thesis cameras (camera one rolled or not): cv2.projectPoints of the
    marker's world position equals the camera's projection minus half a pixel (OpenCV puts pixel
    centres at integers), to 1e-6 px, at 20 arm poses."""
    import cv2
    import mujoco

    from mjmanip.model import robots

    rig = CameraRig.thesis(theta1=theta1)
    robot = robots.crs_a465()
    model = rig.to_model(robot)
    data = mujoco.MjData(model)
    gid = model.geom("ee_marker").id
    rng = np.random.default_rng(3)
    cal = rig.calibration()
    assert list(cal) == list(rig.names)
    for q in robot.qhome + rng.uniform(-0.3, 0.3, (20, 3)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        p = data.geom_xpos[gid].copy()
        for cam in rig:
            c = cal[cam.name]
            uv_cv, _ = cv2.projectPoints(p[None], c.rvec, c.t, c.K, c.dist)
            np.testing.assert_allclose(uv_cv.reshape(2), cam.project(p) - 0.5, atol=1e-6)
            np.testing.assert_allclose(c.project(p), uv_cv.reshape(2), atol=1e-6)
    c = cal[rig[0].name]
    assert c.K.shape == (3, 3) and c.resolution == rig[0].resolution and not c.dist.any()
    np.testing.assert_allclose(c.R @ c.R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(c.position, rig[0].position, atol=1e-12)
    np.testing.assert_allclose(c.P @ np.r_[p, 1.0] / (c.P @ np.r_[p, 1.0])[2], np.r_[c.project(p), 1.0], atol=1e-9)
    assert set(c.as_dict()) == {"name", "K", "R", "t", "rvec", "resolution", "dist"}
