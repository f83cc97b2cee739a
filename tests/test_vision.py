"""Rendered marker measurement: segmentation vs closed-form projection, the thesis model vs
MuJoCo, region of interest vs full frame, not-visible paths, renderer lifecycle, video output.

Full 2452×1026 frames cost ~0.06–0.1 s on llvmpipe, so most measurements use the ROI mode (its
pixels are the full frame's, test_roi_matches_full_frame) and only a handful render full frames.
"""
from __future__ import annotations

import math
import os
import time
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from mjmanip.vision import gl
from mjmanip.vision.cameras import CameraRig
from mjmanip.vision.thesis_model import thesis_image_coords
from mjmanip.model.mjcf import MARKER_RADIUS
from mjmanip.model.robots import crs_a465
from mjmanip.vision.video import SideBySideVideo, compose, snapshot
from mjmanip.vision.features import image_point
from mjmanip.vision.segmentation import find_marker, marker_weight
from mjmanip.vision.sensors import CameraSensor, RigSensor

RNG = np.random.default_rng(505)
N_POSES = 50


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


@pytest.fixture(scope="module")
def robot():
    return crs_a465()


class Scene:
    """A rig, its model with a movable occluder box, data and sensors."""

    def __init__(self, robot, rig: CameraRig):
        occ = ET.Element("geom", {"name": "occluder", "type": "box", "pos": "0 -5 -5", "size": "0.01 0.01 0.01",
                                  "rgba": "0.2 0.55 0.25 1", "contype": "0", "conaffinity": "0"})
        self.robot, self.rig = robot, rig
        self.model = rig.to_model(robot, worldbody_extra=[occ])
        self.data = mujoco.MjData(self.model)
        self.occluder = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "occluder")
        self.sensor = RigSensor(self.model, rig)

    def pose(self, q):
        self.data.qpos[:] = q
        mujoco.mj_forward(self.model, self.data)
        return self.data.site_xpos[0].copy()

    def place_occluder(self, pos, half_size):
        self.model.geom_pos[self.occluder] = pos
        self.model.geom_size[self.occluder] = half_size
        mujoco.mj_forward(self.model, self.data)

    def close(self):
        self.sensor.close()


@pytest.fixture(scope="module")
def thesis_scenes(robot):
    scenes = {th: Scene(robot, CameraRig.thesis(math.radians(th))) for th in (0.0, 22.5)}
    yield scenes
    for s in scenes.values():
        s.close()


@pytest.fixture(scope="module")
def small(robot):
    """640×480 (the thesis' third resolution, Table 4.2): cheap full frames."""
    s = Scene(robot, CameraRig.thesis(resolution=(640, 480)))
    yield s
    s.close()


def random_poses(scene: Scene, n: int, margin: float = 40.0):
    """Random reachable poses (within the joint limits) with the marker well inside both images."""
    lo = scene.robot.qhome + np.array([-0.35, -0.45, -0.5])
    hi = scene.robot.qhome + np.array([0.35, 0.45, 0.5])
    lim = scene.robot.qlim
    out = []
    while len(out) < n:
        q = np.clip(RNG.uniform(lo, hi), lim[:, 0], lim[:, 1])
        if q[1] + q[2] < -0.75:  # forearm pointing down > ~48°: its capsule hides the marker from above
            continue
        x = scene.robot.fk(q)[:3, 3]
        if all(c.in_image(c.project(x), margin) for c in scene.rig):
            out.append(q)
    return out


# --------------------------------------------------------------------------------------------
# the rendered marker
# --------------------------------------------------------------------------------------------
def test_marker_renders_pure_and_unique(thesis_scenes):
    s = thesis_scenes[0.0]
    s.pose(s.robot.qhome)
    for sensor in s.sensor.sensors:
        img = sensor.render(s.data)
        w = marker_weight(img)
        pure = np.all(img == (255, 0, 255), axis=-1)
        expected = sensor.expected_area(s.data)
        assert pure.sum() > 0.9 * expected  # emissive + unlit: the marker's interior is exactly magenta
        blob = find_marker(img)
        x0, y0, bw, bh = blob.bbox
        outside = w.copy()
        outside[y0:y0 + bh, x0:x0 + bw] = 0
        assert outside.max() < 26  # no other pixel of marker colour anywhere in the scene
        assert blob.pieces == 1 and abs(blob.area / expected - 1) < 0.02


def test_link_geometry_clears_the_marker(thesis_scenes):
    s = thesis_scenes[0.0]
    m, d = s.model, s.data
    s.pose(s.robot.qhome)
    gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ee_marker")
    c = d.geom_xpos[gid]
    for g in range(m.ngeom):
        if g == gid or m.geom_bodyid[g] == 0:
            continue
        axial = m.geom_type[g] in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER)
        half = m.geom_size[g, 1] if axial else 0
        axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
        t = np.clip(np.dot(c - d.geom_xpos[g], axis), -half, half)
        gap = np.linalg.norm(c - (d.geom_xpos[g] + t * axis)) - m.geom_size[g, 0]  # to the geom's surface
        assert gap > MARKER_RADIUS, mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)


# --------------------------------------------------------------------------------------------
# (1) segmentation vs closed-form projection, 50 random poses at 2452×1026
# --------------------------------------------------------------------------------------------
def test_segmentation_matches_projection(thesis_scenes):
    s = thesis_scenes[0.0]
    errors = {c.name: [] for c in s.rig}
    to_outline = {c.name: [] for c in s.rig}  # vs the exact centroid of the sphere's elliptical image
    for q in random_poses(s, N_POSES):
        x = s.pose(q)
        predicted = [c.project(x) + RNG.uniform(-6, 6, 2) for c in s.rig]
        for cam, m in zip(s.rig, s.sensor.segment(s.data, predicted)):
            assert m.visible and not m.partial and m.roi is not None and not m.fallback, m
            errors[cam.name].append(np.linalg.norm(m.centroid - cam.project(x)))
            to_outline[cam.name].append(np.linalg.norm(m.centroid - cam.project_sphere(x, MARKER_RADIUS)[0]))
    for name, e in errors.items():
        e, o = np.array(e), np.array(to_outline[name])
        print(f"\n{name}: segmented centroid vs projection of the marker centre over {len(e)} poses: "
              f"mean {e.mean():.4f} px, max {e.max():.4f} px (vs the sphere's image centroid: "
              f"mean {o.mean():.4f}, max {o.max():.4f} px)")
        assert e.max() < 0.5
        assert e.mean() < 0.1


# --------------------------------------------------------------------------------------------
# (2) the thesis model (2.43) vs the rendered images, θ1 = 0 and 22.5°
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("theta1", [0.0, 22.5], ids=["theta1=0", "theta1=22.5deg"])
def test_thesis_model_matches_rendering(thesis_scenes, theta1):
    s = thesis_scenes[theta1]
    err = []
    for q in random_poses(s, 15):
        x = s.pose(q)
        y_model = thesis_image_coords(x, s.rig)
        meas = s.sensor.segment(s.data, [c.project(x) for c in s.rig])
        y, ok = image_point([m.uv for m in meas]), all(m.visible for m in meas)
        assert ok
        err.append(np.abs(y - y_model))
    err = np.array(err)
    print(f"\nθ1 = {theta1}°: |y − (2.43)| mean {err.mean(0).round(4)} max {err.max(0).round(4)} px (y1, y2, y3)")
    assert err.max() < 0.1


def test_principal_point_convention(robot):
    """An off-centre principal point renders where Camera.project says (sign of MuJoCo's `principal`)."""
    base = CameraRig.thesis(resolution=(320, 240))[0]
    cam = base.replace(principal_point=(160 + 37.25, 120 - 21.5))
    rig = CameraRig([cam])
    model = rig.to_model(robot)
    data = mujoco.MjData(model)
    data.qpos[:] = robot.qhome + [0.02, 0.03, -0.04]
    mujoco.mj_forward(model, data)
    with CameraSensor(model, cam) as sensor:
        m = sensor.segment(data)
    assert m.visible
    assert np.linalg.norm(m.centroid - cam.project(data.site_xpos[0])) < 0.1


# --------------------------------------------------------------------------------------------
# (3) region of interest
# --------------------------------------------------------------------------------------------
def test_roi_matches_full_frame(thesis_scenes):
    s = thesis_scenes[22.5]
    worst = 0.0
    for q in random_poses(s, 3):
        s.pose(q)
        full = s.sensor.segment(s.data)
        roi = s.sensor.segment(s.data, [m.centroid + RNG.uniform(-8, 8, 2) for m in full])
        for a, b in zip(full, roi):
            assert a.visible and b.visible and a.roi is None and b.roi is not None and not b.fallback
            worst = max(worst, float(np.abs(a.centroid - b.centroid).max()))
            assert b.area == pytest.approx(a.area, rel=1e-3)  # rarely, one edge pixel differs by an MSAA sample
    print(f"\nROI vs full frame: max |Δ| = {worst:.2e} px")
    assert worst < 0.05


def test_culled_window_pixels_equal_unculled(thesis_scenes):
    """Leaving the geoms outside a window out of its render — and the skybox out of a window the
    floor fills — changes no pixel (the floor, the links, an occluder half across the window)."""
    from mjmanip.vision import roi

    s = thesis_scenes[0.0]
    r = s.sensor[0]._live()
    culled_any = filled = 0
    try:
        for k, q in enumerate(random_poses(s, 4)):
            x = s.pose(q)
            if k == 3:  # an occluder across camera one's view of the marker
                s.place_occluder([x[0] + 0.03, 1.0, x[2]], [0.02, 0.005, 0.02])
            ms = s.sensor.segment(s.data)
            windows = []
            for sensor, m in zip(s.sensor.sensors, ms):
                side = sensor.roi_side(sensor.expected_area(s.data))
                windows.append((sensor.cam_id, sensor.camera, *sensor.roi_origin(m.centroid, side), side, side))
                culled_any += int(roi.outside_window(s.model, s.data, sensor.camera, windows[-1][2:]).sum())
                filled += int(roi.plane_fills_window(s.model, s.data, sensor.camera, windows[-1][2:]))
            on = roi.render_windows(r, s.data, windows, s.sensor._cameras)
            off = roi.render_windows(r, s.data, windows, s.sensor._cameras, cull=False)
            for a, b in zip(on, off):
                assert np.array_equal(a, b)
    finally:
        s.place_occluder([0, -5, -5], [0.01, 0.01, 0.01])
    assert culled_any > 0 and filled > 0  # the test culled geoms and left the skybox out somewhere


def test_batched_windows_match_one_render_per_camera(thesis_scenes):
    """Both cameras' windows in one render pass measure what one render per camera does."""
    s = thesis_scenes[22.5]
    worst = 0.0
    for q in random_poses(s, 6):
        s.pose(q)
        predicted = [m.centroid + RNG.uniform(-8, 8, 2) for m in s.sensor.segment(s.data)]
        both = s.sensor.segment(s.data, predicted)
        one = [sensor.segment(s.data, p) for sensor, p in zip(s.sensor.sensors, predicted)]
        for a, b in zip(both, one):
            assert a.visible and b.visible and a.roi == b.roi and not a.fallback and not b.fallback
            worst = max(worst, float(np.abs(a.centroid - b.centroid).max()))
    assert worst < 0.01


def test_roi_fallback(small):
    s = small
    x = s.pose(s.robot.qhome + [0.05, -0.05, 0.08])
    sensor = s.sensor[0]
    full = sensor.segment(s.data)
    true_uv = sensor.camera.project(x)
    for predicted in ([600.0, 40.0],                       # far off: nothing in the window
                      true_uv + [sensor.roi_side(full.expected_area) / 2, 0]):  # marker across the window edge
        m = sensor.segment(s.data, predicted)
        assert m.fallback and m.roi is None and m.visible
        np.testing.assert_allclose(m.centroid, full.centroid, atol=1e-9)
    m = sensor.segment(s.data, [np.nan, np.nan])  # no usable prediction: full frame, not a fallback
    assert m.roi is None and not m.fallback and m.visible


@pytest.mark.benchmark  # a wall-clock ratio: not in the default run (mjmanip bench vision measures it too)
def test_roi_is_20x_faster(thesis_scenes):
    s = thesis_scenes[0.0]
    sensor = s.sensor[0]
    s.pose(s.robot.qhome)
    uv = sensor.segment(s.data).centroid

    def best(fn, n):
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return min(ts)

    t_full = best(lambda: sensor.segment(s.data), 3)
    t_roi = best(lambda: sensor.segment(s.data, uv), 30)
    print(f"\nfull frame {1e3 * t_full:.1f} ms, ROI {1e3 * t_roi:.2f} ms: {t_full / t_roi:.0f}×")
    assert t_full / t_roi >= 20


# --------------------------------------------------------------------------------------------
# (4) not visible: out of view, occluded, cut by the border
# --------------------------------------------------------------------------------------------
def _assert_not_visible(m, *, partial: bool, reason: str):
    assert not m.visible and m.partial == partial, m
    assert reason in m.reason, m.reason
    assert np.all(np.isnan(m.uv))


def test_out_of_view(small):
    s = small
    x = s.pose(s.robot.qhome + [0, 0, 0.4])  # forearm raised: marker above camera one's image
    assert not s.rig[0].in_image(s.rig[0].project(x))
    sensor = s.sensor[0]
    before = sensor.frame
    m = sensor.segment(s.data)
    _assert_not_visible(m, partial=False, reason="out of view")
    assert m.area == 0.0 and np.all(np.isnan(m.centroid)) and m.frame == before
    m = sensor.segment(s.data, [320.0, 240.0])  # a stale prediction changes nothing: no render at all
    _assert_not_visible(m, partial=False, reason="out of view")
    assert not m.fallback and m.roi is None and m.frame == before + 1
    # the shortcut is right: the full frame really has no marker pixel
    assert find_marker(sensor.render(s.data), rgba=sensor.marker_rgba) is None


def test_occluded(small):
    s = small
    x = s.pose(s.robot.qhome)
    sensor = s.sensor[0]  # camera one looks along −y: put boxes at y = 1.0, between it and the marker
    depth_ratio = (s.rig[0].position[1] - 1.0) / (s.rig[0].position[1] - x[1])
    try:
        s.place_occluder([x[0], 1.0, x[2]], [0.05, 0.005, 0.05])  # fully in front
        _assert_not_visible(sensor.segment(s.data), partial=False, reason="not found")
        s.place_occluder([x[0] + 0.05, 1.0, x[2]], [0.05, 0.005, 0.05])  # covers half
        _assert_not_visible(sensor.segment(s.data), partial=True, reason="occluded")
        edge = x[0] + 0.5 * MARKER_RADIUS * depth_ratio  # cuts a 20 % segment off the disc
        s.place_occluder([edge + 0.05, 1.0, x[2]], [0.05, 0.005, 0.05])
        m = sensor.segment(s.data, sensor.camera.project(x))
        _assert_not_visible(m, partial=True, reason="occluded")
        assert 0.7 < m.area / m.expected_area < 0.9
        s.place_occluder([x[0], 1.0, x[2]], [0.05, 0.005, 0.0008])  # thin bar across: two pieces
        _assert_not_visible(sensor.segment(s.data), partial=True, reason="split")
        s.place_occluder([x[0] + 0.2, 1.0, x[2]], [0.05, 0.005, 0.05])  # beside the line of sight
        assert sensor.segment(s.data).visible
    finally:
        s.place_occluder([0, -5, -5], [0.01, 0.01, 0.01])


def test_the_area_floor_allows_a_small_markers_rasterisation():
    """The occlusion floor is the ratio for markers of 9.6 px radius or more, lower below (a rim of
    RIM_PX px): a 3 px marker at 0.93 of its area is whole, at 0.9 occluded; a 20 px one at 0.97
    is occluded as before."""
    from mjmanip.vision.segmentation import MIN_AREA_RATIO, RIM_PX, Blob, area_floor, assess

    def blob_at(r_px, ratio):
        A = math.pi * r_px ** 2
        return Blob(np.array([50.0, 50.0]), ratio * A, (40, 40, 20, 20), False, False, 1), A

    for r in (9.6, 12.0, 20.0, 80.0):
        assert area_floor(math.pi * r * r) == pytest.approx(MIN_AREA_RATIO * math.pi * r * r, rel=1e-12)
    assert area_floor(math.pi * 9.0) == pytest.approx(math.pi * 9.0 * (1 - 2 * RIM_PX / 3.0), rel=1e-12)
    assert area_floor(0.0) == 0.0
    for r, ratio, visible in ((3.0, 0.93, True), (3.0, 0.90, False), (20.0, 0.97, False), (20.0, 0.98, True)):
        b, A = blob_at(r, ratio)
        m = assess(b, camera="c", frame=1, time=0.0, expected_area=A)
        assert m.visible == visible and (visible or m.reason.startswith("occluded")), (r, ratio, m.reason)


def test_small_unoccluded_markers_are_visible(small):
    """A marker 2–6 px in radius, anywhere in the image: its segmented area scatters by several
    per cent under rasterisation, and none of it reads as an occlusion (the 0.975 ratio alone
    flagged about 1 in 8 of these)."""
    from mjmanip.vision.segmentation import MIN_AREA_RATIO

    s = small
    cam = s.rig[0]
    rng = np.random.default_rng(3)
    gid = mujoco.mj_name2id(s.model, mujoco.mjtObj.mjOBJ_GEOM, "ee_marker")
    r0 = float(s.model.geom_size[gid, 0])
    depth = cam.depth(s.pose(s.robot.qhome)[None])[0]
    below, seen = 0, 0
    try:
        for r_px in (2.0, 3.0, 4.0, 6.0):
            s.model.geom_size[gid, 0] = r_px * depth / cam.focal_pixels  # the sensor reads the radius once
            with CameraSensor(s.model, cam) as sensor:
                for _ in range(12):
                    x = s.pose(s.robot.qhome + rng.uniform(-0.15, 0.15, 3))
                    m = sensor.segment(s.data, cam.project(x))
                    if m.reason == "cut by the image border":
                        continue
                    seen += 1
                    assert m.visible, (r_px, m.reason)
                    below += m.area < MIN_AREA_RATIO * m.expected_area
    finally:
        s.model.geom_size[gid, 0] = r0
        mujoco.mj_forward(s.model, s.data)
    assert seen >= 40 and below >= 1  # the case the rim allowance is for did occur


def test_self_occlusion_by_the_forearm(thesis_scenes):
    """Seen from above, a forearm pointing down by ~50° or more hides part of the marker behind its
    capsule's rounded end: reported as occluded before the centroid shifts by 0.3 px."""
    s = thesis_scenes[0.0]
    sensor = s.sensor[1]
    for dq3, visible in ((-0.8, True), (-0.87, False), (-1.0, False)):
        x = s.pose(s.robot.qhome + [0, 0, dq3])
        m = sensor.segment(s.data, sensor.camera.project(x))
        assert m.visible == visible, m
        if visible:
            assert np.linalg.norm(m.centroid - sensor.camera.project_sphere(x, MARKER_RADIUS)[0]) < 0.05
        else:
            assert m.partial and "occluded" in m.reason


def test_cut_by_border(small):
    s = small
    cam = s.rig[0]
    q = s.robot.qhome.copy()
    # raise the forearm until the marker centre is 5 px below the top border of camera one
    for _ in range(40):
        v = cam.project(s.robot.fk(q)[:3, 3])[1]
        dv = (cam.project(s.robot.fk(q + [0, 0, 1e-6])[:3, 3])[1] - v) / 1e-6
        q[2] -= (v - 5.0) / dv
    s.pose(q)
    m = s.sensor[0].segment(s.data)
    _assert_not_visible(m, partial=True, reason="border")
    assert m.area < 0.7 * m.expected_area


# --------------------------------------------------------------------------------------------
# (5) renderer lifecycle
# --------------------------------------------------------------------------------------------
def test_sensor_lifecycle(robot):
    rig = CameraRig.thesis(resolution=(64, 64))
    model = rig.to_model(robot)
    data = mujoco.MjData(model)
    data.qpos[:] = robot.qhome
    mujoco.mj_forward(model, data)
    info = gl.renderer_info()
    with CameraSensor(model, rig[0]) as sensor:  # warm-up (driver state, allocator pools)
        assert sensor.info == info and sensor.info.renderer
        assert sensor.segment(data).visible
    assert sensor.closed
    sensor.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        sensor.segment(data)
    rss0 = _rss_mb()
    for _ in range(8):
        s = CameraSensor(model, rig[0])
        s.segment(data)
        s.close()
        s.close()
    grown = _rss_mb() - rss0
    # an open renderer holds ~20 MB on llvmpipe: 8 leaked ones would show as > 100 MB
    assert grown < 40, f"RSS grew by {grown:.0f} MB over 8 create/close cycles"
    rs = RigSensor(model, rig)
    rs.close()
    rs.close()
    assert rs.closed


# --------------------------------------------------------------------------------------------
# (6) bad input
# --------------------------------------------------------------------------------------------
def test_sensor_bad_input(small, robot):
    m = small.model
    with pytest.raises(ValueError, match="no camera named 'nope'"):
        CameraSensor(m, small.rig[0].replace(name="nope"))
    with pytest.raises(ValueError, match="roi_size must be an integer number of pixels"):
        CameraSensor(m, small.rig[0], roi_size=4)
    with pytest.raises(ValueError, match="resolution .* differs"):
        CameraSensor(m, small.rig[0].replace(resolution=(320, 240)))
    with pytest.raises(ValueError, match="min_area_ratio must be in"):
        CameraSensor(m, small.rig[0], min_area_ratio=0)
    with pytest.raises(ValueError, match="must be an RGB uint8 array"):
        find_marker(np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match="pure colour"):
        find_marker(np.zeros((4, 4, 3), np.uint8), rgba=(0.5, 0, 1, 1))
    with pytest.raises(ValueError, match="must lie inside"):
        small.sensor[0].render_window(small.data, 620, 0, 64, 64)
    assert find_marker(np.zeros((8, 8, 3), np.uint8)) is None


def test_find_marker_subpixel_on_synthetic_disc():
    """Moments + 0.5: a disc drawn at a known sub-pixel centre is found there."""
    import cv2

    img = np.zeros((120, 160, 3), np.uint8)
    centre = (71.3, 52.8)  # continuous coordinates
    shift = 8
    big = np.zeros((120 * 8, 160 * 8), np.uint8)  # 8× supersampled coverage
    cv2.circle(big, tuple(int(round((c * 8 - 0.5) * (1 << shift))) for c in centre), 15 * 8 << shift, 255, -1,
               cv2.LINE_8, shift)
    cov = cv2.resize(big, (160, 120), interpolation=cv2.INTER_AREA)
    img[..., 0] = img[..., 2] = cov
    blob = find_marker(img)
    np.testing.assert_allclose(blob.centroid, centre, atol=0.01)
    assert blob.area == pytest.approx(math.pi * 15**2, rel=0.01)


# --------------------------------------------------------------------------------------------
# video and snapshots
# --------------------------------------------------------------------------------------------
def test_snapshot_and_video(tmp_path, small):
    import imageio.v2
    import imageio.v3 as iio

    s = small
    s.pose(s.robot.qhome)
    frames = s.sensor.render(s.data)
    meas = s.sensor.segment(s.data)
    desired = [c.principal_point for c in s.rig]
    img = compose(frames, scale=0.25, measurements=meas, desired=desired, labels=["one", "two"])
    assert img.shape == (120, 2 * 160 + 8, 3)
    png = snapshot(tmp_path / "views.png", frames, scale=0.25, measurements=meas, desired=desired)
    assert iio.imread(png).shape == img.shape
    small_frames = [f[::8, ::8].copy() for f in frames]  # 80×60: cheap to encode
    with SideBySideVideo(tmp_path / "v.mp4", fps=None, scale=1.0) as video:
        for k in range(6):
            video.add(small_frames, 0.1 * k, measurements=meas)  # simulation time → 10 fps
        video.add(small_frames, 0.5 + 1e-3, measurements=meas)  # too soon: dropped
        video.add(small_frames, 0.9, measurements=meas)  # 0.6–0.8 hold the last frame
    assert video.fps == pytest.approx(10.0) and video.frames_written == 10
    with pytest.raises(RuntimeError, match="closed"):
        video.add(small_frames, 1.0)
    reader = imageio.v2.get_reader(tmp_path / "v.mp4", format="ffmpeg")
    try:
        assert reader.count_frames() == 10 and reader.get_meta_data()["fps"] == pytest.approx(10.0)
    finally:
        reader.close()
    with pytest.raises(ValueError, match="must end in .png"):
        snapshot(tmp_path / "x.jpg", frames)


# --------------------------------------------------------------------------------------------
# (5) one visibility rule: the closed-form sensors agree with the rendered, segmented one
# --------------------------------------------------------------------------------------------
def test_closed_form_and_rendered_visibility_agree_across_the_image_border(small):
    """Sweeping the marker across the borders of both images (joint 1 turns it through camera
    one's left border and camera two's top and bottom ones): wherever the closed-form
    disc is more than a pixel away from the rule's margin and the robot does not hide the marker,
    the closed-form sensor's visibility (:func:`mjmanip.vision.features.marker_in_frame`) is the
    rendered segmentation's."""
    from mjmanip.vision.sensors import ClosedFormSensor

    s = small
    closed = ClosedFormSensor(s.model, s.rig)
    agree = disagree_far = 0
    seen = {True: 0, False: 0}
    for q1 in np.linspace(-1.2, 1.2, 241):
        s.pose(s.robot.qhome + [q1, 0.0, 0.0])
        ms = s.sensor.segment(s.data)
        uv, vis = closed.project(s.data.geom_xpos[closed.gid])
        for k, cam in enumerate(s.rig):
            d = cam.depth(s.data.geom_xpos[closed.gid])
            r = cam.focal_pixels * closed.radius / d
            W, H = cam.resolution
            edge = min(uv[k, 0] - r, W - uv[k, 0] - r, uv[k, 1] - r, H - uv[k, 1] - r)  # disc to the border, px
            if abs(edge - 1.0) <= 1.0:
                continue  # within a pixel of the rule's margin: antialiasing decides
            if ms[k].reason.startswith(("occluded", "split")):
                continue  # the robot hides the marker: the closed form does not model occlusion
            if bool(ms[k].visible) == bool(vis[k]):
                agree += 1
            else:
                disagree_far += 1
            seen[bool(vis[k])] += 1
    assert disagree_far == 0 and agree > 300
    assert seen[True] > 50 and seen[False] > 50  # both sides of the border were visited


def test_closed_form_thesis_path_is_the_general_projection(small):
    """The closed-form sensor's one-marker, two-camera path (Python scalars, the environments' hot
    path) gives what its general projection gives, bit for bit, across the image borders:
    the frame's (u, v) and flags (``frame_points``, and ``frame_uv``/``frame_visible`` built from
    them), and y = (y1, y2, y3) with NaN where a camera does not see the marker."""
    from mjmanip.vision.sensors import ClosedFormSensor

    s = small
    closed = ClosedFormSensor(s.model, s.rig)
    flags = set()
    for q1 in np.linspace(-1.2, 1.2, 97):
        s.pose(s.robot.qhome + [q1, 0.0, 0.0])
        y, vis = closed.measure(s.data)
        uv, seen = closed.project(s.data.geom_xpos[closed.gid])
        (u1, v1), (u2, v2), a, b = closed.frame_points
        assert type(a) is bool and type(b) is bool and [a, b] == seen.tolist()
        expect = np.where(seen[:, None], uv, np.nan)
        np.testing.assert_array_equal(closed.frame_uv, expect)
        np.testing.assert_array_equal(np.array([[u1, v1], [u2, v2]]), expect)
        np.testing.assert_array_equal(closed.frame_visible, seen)
        np.testing.assert_array_equal(y, [expect[0, 0], expect[0, 1], expect[1, 1]])
        np.testing.assert_array_equal(vis, [a, a, b])
        flags.add((a, b))
    assert len(flags) >= 2  # seen and not seen both visited


def test_one_visibility_rule_for_points_discs_and_the_far_edge():
    """frame_margin is the rule every visibility check uses: marker_in_frame, Camera.in_image,
    the camera sensor's 'wholly outside' and the co-design's visibility margin."""
    from mjmanip.vision.cameras import Camera
    from mjmanip.vision.features import FRAME_MARGIN_PX, frame_margin, marker_in_frame

    W, H = 640, 480
    assert frame_margin(100.0, 50.0, 10.0, W, H) == 40.0  # the top border is nearest
    assert frame_margin(-12.0, 50.0, -10.0, W, H) == -2.0  # far edge 2 px beyond the left border
    uv = np.array([[100.0, 50.0], [np.nan, 10.0], [639.0, 240.0]])
    m = frame_margin(uv[:, 0], uv[:, 1], np.array([10.0, 1.0, 0.0]), W, H)
    assert m[0] == 40.0 and np.isnan(m[1]) and m[2] == 1.0
    assert math.isnan(frame_margin(50.0, math.nan, 1.0, W, H)) and math.isnan(frame_margin(math.nan, 5.0, 1.0, W, H))
    # a disc is seen with FRAME_MARGIN_PX to spare, exactly at the boundary included
    r = 5.0
    assert marker_in_frame(r + FRAME_MARGIN_PX, 100, r, W, H) and not marker_in_frame(r + 0.999, 100, r, W, H)
    assert not marker_in_frame(100, math.nan, r, W, H)
    cam = Camera("c", (0.0, -2.0, 0.5), (0.0, 1.0, 0.0), resolution=(W, H))
    pts = np.array([[3.0, 4.0], [2.9, 240.0], [np.nan, 100.0], [320.0, H - 3.0]])
    np.testing.assert_array_equal(cam.in_image(pts, margin=3.0), [True, False, False, True])


def test_the_closed_form_sensor_projects_as_its_cameras_do(small):
    """One projection: the sensor's scalar path is Camera.project (and the visibility rule) to
    float64 round-off in another order of operations (1e-9 px)."""
    from mjmanip.vision.features import marker_in_frame
    from mjmanip.vision.sensors import ClosedFormSensor

    s = small
    closed = ClosedFormSensor(s.model, s.rig)
    for q1 in np.linspace(-1.2, 1.2, 25):
        s.pose(s.robot.qhome + [q1, 0.3 * q1, 0.0])
        p = s.data.geom_xpos[closed.gid].copy()
        uv, seen = closed.project(p)
        for i, cam in enumerate(s.rig):
            expect = cam.project(p)
            np.testing.assert_allclose(uv[i], expect, rtol=0, atol=1e-9)
            r = cam.focal_pixels * closed.radius / cam.depth(p)
            assert seen[i] == marker_in_frame(*expect, r, *cam.resolution)
