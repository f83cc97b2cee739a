"""What the servo loop reads: the marker's image point in both cameras, rendered or closed-form.

Rendered sensors (:class:`CameraSensor`, :class:`RigSensor`): one persistent
:class:`mujoco.Renderer` per camera, segmentation by :func:`mjmanip.vision.segmentation.find_marker`.
A region-of-interest mode renders only a small window around a predicted image point, by giving the
MuJoCo camera the intrinsics of :meth:`mjmanip.vision.cameras.Camera.window` for that render; the
window's pixels are those of the full frame (up to an occasional edge pixel differing by one MSAA
sample), so the centroid agrees with full-frame measurement to < 0.01 px, at a fraction of the cost.

Loop sensors — ``measure(data) -> (y, visible)``, the image point y of
:func:`mjmanip.vision.features.image_point` and its per-coordinate visibility, NaN where not
visible: :class:`ClosedFormSensor` (closed-form projection of the marker centre),
:class:`RenderedSensor` (rendered frames, ROI windows tracking the marker) and
:class:`PerturbedSensor` (noise, dropped frames, a camera blackout on top of either).
"""
from __future__ import annotations

import contextlib
import math
from typing import Sequence

import mujoco
import numpy as np

from . import gl, roi
from .cameras import Camera, CameraRig
from .features import feature_visibility, image_point, marker_in_frame
from .segmentation import MIN_AREA_RATIO, Measurement, assess, find_marker

__all__ = ["CameraSensor", "RigSensor", "ClosedFormSensor", "RenderedSensor", "PerturbedSensor"]


# --------------------------------------------------------------------------------------------
# sensors
# --------------------------------------------------------------------------------------------
def _check_renderer_internals(r: mujoco.Renderer) -> None:
    # ROI rendering draws into the existing renderer's buffer with its scene and context
    # (mujoco.Renderer has no public API for a viewport); fail loudly if a release renames them.
    for key in ("_scene", "_scene_option", "_mjr_context", "_gl_context"):
        if not hasattr(r, key):
            raise RuntimeError(
                f"mujoco.Renderer {mujoco.__version__} has no attribute {key!r}; region-of-interest "
                "rendering in mjmanip.vision needs updating for this MuJoCo version"
            )


class CameraSensor:
    """Marker measurements from one MuJoCo camera, through one persistent renderer.

    Parameters
    ----------
    model : compiled model holding a camera named ``camera.name`` with ``camera``'s intrinsics
        (e.g. from :meth:`mjmanip.cameras.CameraRig.to_model`); its offscreen buffer must hold the
        camera's resolution.
    camera : the camera's physical description.
    marker_geom : name of the marker geom (its pose and radius give the expected blob area).
    roi_size : minimum side of the (square) region-of-interest window, px. The window grows to the
        expected marker diameter + 2 × ``roi_margin`` when the marker appears larger.
    roi_margin : how far (px) the prediction may be off and the marker still fit in the window.
    min_area_ratio : blob area below this fraction of the expected area → occluded.
    check_area : use the expected area at all (False: only border and split tests).

    The renderer is created once, here, and freed by :meth:`close` (idempotent) or by leaving a
    ``with`` block. Not thread-safe: a region-of-interest render temporarily rewrites the camera's
    intrinsics in ``model`` (restored before returning).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        camera: Camera,
        *,
        marker_geom: str = "ee_marker",
        roi_size: int = 64,
        roi_margin: int = 12,
        min_area_ratio: float = MIN_AREA_RATIO,
        check_area: bool = True,
    ) -> None:
        self._renderer: mujoco.Renderer | None = None
        if not isinstance(camera, Camera):
            raise ValueError(f"CameraSensor: camera must be a mjmanip.cameras.Camera, got {type(camera).__name__}")
        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera.name)
        if cid < 0:
            names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
            raise ValueError(f"CameraSensor: the model has no camera named {camera.name!r}; it has {names}")
        W, H = camera.resolution
        if tuple(model.cam_resolution[cid]) != (W, H):
            raise ValueError(
                f"CameraSensor({camera.name}): model camera resolution {tuple(model.cam_resolution[cid])} "
                f"differs from the Camera's {(W, H)}; build the model from the same Camera"
            )
        if W > model.vis.global_.offwidth or H > model.vis.global_.offheight:
            raise ValueError(
                f"CameraSensor({camera.name}): resolution {(W, H)} exceeds the offscreen buffer "
                f"{(model.vis.global_.offwidth, model.vis.global_.offheight)} (use CameraRig.to_mjcf)"
            )
        intr = (camera.focal_length, camera.focal_length, *camera.principal_offset())
        if not np.allclose(model.cam_intrinsic[cid], intr, rtol=1e-5, atol=1e-9) or (
                model.cam_bodyid[cid] == 0 and not np.allclose(model.cam_pos[cid], camera.position, atol=1e-9)):
            raise ValueError(
                f"CameraSensor({camera.name}): the model's camera (pos {model.cam_pos[cid].tolist()}, intrinsic "
                f"{model.cam_intrinsic[cid].tolist()}) differs from the Camera's (pos {camera.position.tolist()}, "
                f"intrinsic {list(intr)}); build the model from the same Camera (CameraRig.to_mjcf)"
            )
        if isinstance(roi_size, (bool, np.bool_)) or not float(roi_size).is_integer() or not 8 <= roi_size <= min(W, H):
            raise ValueError(
                f"CameraSensor({camera.name}): roi_size must be an integer number of pixels in "
                f"[8, {min(W, H)}], got {roi_size!r}"
            )
        if isinstance(roi_margin, (bool, np.bool_)) or not float(roi_margin).is_integer() or roi_margin < 0:
            raise ValueError(
                f"CameraSensor({camera.name}): roi_margin must be a non-negative integer number of pixels, "
                f"got {roi_margin!r}"
            )
        if not (0.0 < min_area_ratio <= 1.0):
            raise ValueError(f"CameraSensor({camera.name}): min_area_ratio must be in (0, 1], got {min_area_ratio}")
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, marker_geom)
        if gid < 0:
            raise ValueError(f"CameraSensor({camera.name}): the model has no marker geom named {marker_geom!r}")
        self.model = model
        self.camera = camera
        self.cam_id = cid
        self.marker_id = gid
        self.marker_radius = float(model.geom_size[gid, 0])
        self.marker_rgba = tuple(float(v) for v in model.mat_rgba[model.geom_matid[gid]]) \
            if model.geom_matid[gid] >= 0 else tuple(float(v) for v in model.geom_rgba[gid])
        self.roi_size = int(roi_size)
        self.roi_margin = int(roi_margin)
        self.min_area_ratio = float(min_area_ratio)
        self.check_area = bool(check_area)
        self.frame = 0
        self.info: gl.RendererInfo = gl.renderer_info()
        self._renderer = mujoco.Renderer(model, height=H, width=W)
        _check_renderer_internals(self._renderer)
        cam = mujoco.MjvCamera()
        cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, cid
        self._cameras = {cid: cam}
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0

    # -- lifecycle ---------------------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        return self._renderer is None

    def close(self) -> None:
        """Free the renderer's OpenGL resources (idempotent)."""
        r, self._renderer = self._renderer, None
        if r is not None:
            r.close()

    def __enter__(self) -> "CameraSensor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # last resort; call close() or use ``with``
        with contextlib.suppress(Exception):
            self.close()

    def _live(self) -> mujoco.Renderer:
        if self._renderer is None:
            raise RuntimeError(f"CameraSensor({self.camera.name}) is closed")
        return self._renderer

    # -- rendering ---------------------------------------------------------------------------------
    def render(self, data: mujoco.MjData) -> np.ndarray:
        """The full RGB frame (H, W, 3) of the current state of ``data``."""
        r = self._live()
        r.update_scene(data, self.cam_id)
        return r.render()

    def roi_side(self, expected_area: float | None) -> int:
        """Side of the ROI window for a marker of ``expected_area`` px² (a multiple of 8)."""
        W, H = self.camera.resolution
        side = self.roi_size
        if expected_area is not None:
            need = 2.0 * math.sqrt(expected_area / math.pi) + 2 * self.roi_margin + 2
            side = max(side, 8 * math.ceil(need / 8))
        return int(min(side, W, H))

    def roi_origin(self, predicted, side: int | None = None) -> tuple[int, int]:
        """Top-left pixel (x0, y0) of the ROI window of ``side`` px (default ``roi_size``) centred on
        ``predicted`` (u, v), kept inside the image."""
        W, H = self.camera.resolution
        s = self.roi_size if side is None else int(side)
        x0 = min(max(math.floor(predicted[0] - s / 2 + 0.5), 0), W - s)
        y0 = min(max(math.floor(predicted[1] - s / 2 + 0.5), 0), H - s)
        return int(x0), int(y0)

    def render_window(self, data: mujoco.MjData, x0: int, y0: int, w: int | None = None,
                      h: int | None = None) -> np.ndarray:
        """Only the pixel window ``[x0, x0+w) × [y0, y0+h)`` of the full frame (default
        ``roi_size`` square), rendered at the cost of a w × h image. The pixels are the full
        frame's, except that now and then one edge pixel differs by one MSAA sample (rasterisation
        round-off of the shifted frustum)."""
        w = self.roi_size if w is None else int(w)
        h = self.roi_size if h is None else int(h)
        W, H = self.camera.resolution
        if not (0 <= x0 and 0 <= y0 and w > 0 and h > 0 and x0 + w <= W and y0 + h <= H):
            raise ValueError(
                f"CameraSensor({self.camera.name}).render_window: window ({x0}, {y0}, {w}, {h}) must lie "
                f"inside the {W}x{H} image"
            )
        return roi.render_windows(self._live(), data, [(self.cam_id, self.camera, x0, y0, w, h)], self._cameras)[0]

    # -- measuring ---------------------------------------------------------------------------------
    def _expected_image(self, data: mujoco.MjData) -> tuple[np.ndarray, float] | None:
        """Exact image (centroid, area px²) of the unoccluded marker at its pose in ``data``, or
        None when it cannot be imaged (behind the camera)."""
        try:
            return self.camera.project_sphere(data.geom_xpos[self.marker_id], self.marker_radius)
        except ValueError:
            return None

    def expected_area(self, data: mujoco.MjData) -> float | None:
        """Area (px²) of the unoccluded marker at its pose in ``data`` (None if behind the camera).

        The sensor knows the marker's radius and, from the model state, its distance — what a real
        set-up would know from the marker size and the workspace depth.
        """
        image = self._expected_image(data)
        return None if image is None else image[1]

    def _outside(self, image: tuple[np.ndarray, float] | None) -> bool:
        """True when the marker's image disc lies wholly outside the frame (or behind the camera):
        nothing of it can be seen, so there is nothing to render."""
        if image is None:
            return True
        (u, v), area = image
        r = math.sqrt(area / math.pi) + 1.0
        W, H = self.camera.resolution
        return u < -r or v < -r or u > W + r or v > H + r

    def measure(self, data: mujoco.MjData, predicted=None, *, frame: int | None = None) -> Measurement:
        """Measure the marker in the current state of ``data``.

        Parameters
        ----------
        predicted : expected (u, v) of the marker, e.g. the last visible centroid. Given and finite,
            only a ``roi_size`` window around it is rendered; if the marker is not found complete
            inside that window (missing, or touching a window edge that is not the image border),
            the full frame is measured instead (``fallback=True``). None: full frame.
        frame : frame id to record (default: the sensor's counter).

        A marker whose image lies wholly outside the frame is reported "out of view" without
        rendering (a full-frame search would cost ~70 ms at 2452 × 1026 on a CPU rasteriser).
        """
        done, window, kw = self._plan(data, predicted, frame)
        if done is not None:
            return done
        img = None if window is None else self.render_window(data, *window[2:])
        return self._finish(data, img, window, kw)

    def _plan(self, data: mujoco.MjData, predicted, frame: int | None):
        """The first half of :meth:`measure`: (a finished "out of view" measurement or None, the
        ROI window to render (:data:`mjmanip.vision.roi.Window`) or None for a full frame, the
        keywords of :func:`~mjmanip.vision.segmentation.assess`)."""
        self._live()
        fid = self.frame if frame is None else int(frame)
        self.frame += 1
        t = float(data.time)
        image = self._expected_image(data)
        expected = None if image is None else image[1]  # sizes the ROI; judges occlusion if check_area
        kw = dict(camera=self.camera.name, frame=fid, time=t, expected_area=expected if self.check_area else None,
                  min_area_ratio=self.min_area_ratio)
        if self._outside(image):
            return (Measurement(self.camera.name, np.full(2, np.nan), 0.0, False, False, fid, t,
                                kw["expected_area"], None, False, "out of view"), None, kw)
        if predicted is not None and np.all(np.isfinite(np.asarray(predicted, dtype=float))):
            side = self.roi_side(expected)
            x0, y0 = self.roi_origin(predicted, side)
            return None, (self.cam_id, self.camera, x0, y0, side, side), kw
        return None, None, kw

    def _finish(self, data: mujoco.MjData, img: np.ndarray | None, window, kw: dict) -> Measurement:
        """The second half of :meth:`measure`: segment the window's pixels ``img`` (or, with no
        window or a marker not complete in it, the full frame)."""
        fallback = False
        if window is not None:
            x0, y0, side = window[2], window[3], window[4]
            blob = find_marker(img, rgba=self.marker_rgba, offset=(x0, y0), full_size=self.camera.resolution)
            if blob is not None and not (blob.touches_edge and not blob.touches_border):
                return assess(blob, roi=(x0, y0, side, side), **kw)
            fallback = True
        blob = find_marker(self.render(data), rgba=self.marker_rgba)
        return assess(blob, fallback=fallback, **kw)


class RigSensor:
    """One :class:`CameraSensor` per camera of a rig, closed together.

    Parameters
    ----------
    model : model with the rig's cameras (:meth:`CameraRig.to_model`).
    rig : the cameras.
    **kwargs : passed to every :class:`CameraSensor`.
    """

    def __init__(self, model: mujoco.MjModel, rig: CameraRig, **kwargs) -> None:
        self.sensors: list[CameraSensor] = []
        self.rig = rig
        try:
            for cam in rig:
                self.sensors.append(CameraSensor(model, cam, **kwargs))
        except BaseException:
            self.close()
            raise
        self._cameras = {cid: cam for sensor in self.sensors for cid, cam in sensor._cameras.items()}

    def __len__(self) -> int:
        return len(self.sensors)

    def __getitem__(self, key: int | str) -> CameraSensor:
        if isinstance(key, str):
            return self.sensors[self.rig.names.index(key)]
        return self.sensors[key]

    @property
    def info(self) -> gl.RendererInfo:
        return gl.renderer_info()

    def measure(self, data: mujoco.MjData, predicted: Sequence | None = None) -> list[Measurement]:
        """Measure with every camera; ``predicted`` is None or one (u, v)/None per camera. The ROI
        windows of all cameras are rendered in one pass (:func:`mjmanip.vision.roi.render_windows`;
        the same pixels as one render per camera, at about 0.7 of the cost)."""
        if predicted is None:
            predicted = [None] * len(self.sensors)
        if len(predicted) != len(self.sensors):
            raise ValueError(f"RigSensor.measure: predicted must have one entry per camera "
                             f"({len(self.sensors)}), got {len(predicted)}")
        plans = [s._plan(data, p, None) for s, p in zip(self.sensors, predicted)]
        pending = [(s, w) for s, (done, w, _) in zip(self.sensors, plans) if done is None and w is not None]
        windows = [w for _, w in pending]
        host = self.sensors[0]._live()
        if windows and roi.fits(host, windows):
            images = roi.render_windows(host, data, windows, self._cameras)
        else:  # too wide for one buffer side by side: one render per window
            images = [s.render_window(data, *w[2:]) for s, w in pending]
        out, k = [], 0
        for s, (done, w, kw) in zip(self.sensors, plans):
            if done is not None:
                out.append(done)
                continue
            img = None
            if w is not None:
                img, k = images[k], k + 1
            out.append(s._finish(data, img, w, kw))
        return out

    def render(self, data: mujoco.MjData) -> list[np.ndarray]:
        """The full frame of every camera."""
        return [s.render(data) for s in self.sensors]

    def close(self) -> None:
        """Close every sensor (idempotent)."""
        for s in self.sensors:
            s.close()

    @property
    def closed(self) -> bool:
        return all(s.closed for s in self.sensors)

    def __enter__(self) -> "RigSensor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# loop sensors: measure(data) -> (y, visible)
# --------------------------------------------------------------------------------------------
class ClosedFormSensor:
    """y by closed-form projection of the marker centre (no rendering; occlusion not modelled).

    A camera sees the marker when its whole image disc is inside the frame
    (:func:`mjmanip.vision.features.marker_in_frame`).

    Parameters
    ----------
    model : compiled model with the marker geom (its radius sizes the image disc).
    rig : the cameras (two: the thesis' front and overhead).
    marker_geom : name of the marker geom.
    """

    def __init__(self, model: mujoco.MjModel, rig: CameraRig, marker_geom: str = "ee_marker") -> None:
        self.rig = rig
        self.gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, marker_geom)
        if self.gid < 0:
            raise ValueError(f"ClosedFormSensor: no geom named {marker_geom!r}")
        self.radius = float(model.geom_size[self.gid, 0])
        # per camera, as Python floats (two cameras: scalar arithmetic beats numpy's per-call cost)
        self._cams = [(*c.position.tolist(), *c.rotation.T.ravel().tolist(), c.focal_pixels, *c.principal_point,
                       *c.resolution) for c in rig]
        self.uv = np.zeros((len(rig), 2))
        self.last = None  # no rendered measurements
        self.frame_uv = np.full((len(rig), 2), np.nan)  # the latest frame, per camera
        self.frame_visible = np.zeros(len(rig), dtype=bool)

    def _project(self, p) -> tuple[list[tuple[float, float]], list[bool]]:
        px, py, pz = p.tolist() if isinstance(p, np.ndarray) else (float(v) for v in p)
        r, out, vis = self.radius, [], []
        for x0, y0, z0, a0, a1, a2, b0, b1, b2, c0, c1, c2, f, cx, cy, W, H in self._cams:
            dx, dy, dz = px - x0, py - y0, pz - z0
            d = -(c0 * dx + c1 * dy + c2 * dz)  # depth along the viewing direction
            if d <= r:
                out.append((math.nan, math.nan))
                vis.append(False)
                continue
            u = cx + f * (a0 * dx + a1 * dy + a2 * dz) / d
            v = cy - f * (b0 * dx + b1 * dy + b2 * dz) / d
            out.append((u, v))
            vis.append(marker_in_frame(u, v, f * r / d, W, H))
        return out, vis

    def project(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, v) of the world point ``p`` per camera (cams, 2) and whether each camera sees the
        marker there (cams,)."""
        out, vis = self._project(p)
        self.uv = np.array(out)
        return self.uv, np.array(vis)

    def marker_position(self, data: mujoco.MjData) -> np.ndarray:
        return data.geom_xpos[self.gid]

    def measure(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        out, vis = self._project(data.geom_xpos[self.gid])
        nan = (math.nan, math.nan)
        self.frame_uv = np.array([uv if seen else nan for uv, seen in zip(out, vis)])
        self.frame_visible = np.array(vis)
        (u1, v1), (_, v2) = out[0], out[1]  # y = (y1, y2, y3) [V 2.49]
        a, b = vis[0], vis[1]
        return (np.array([u1 if a else math.nan, v1 if a else math.nan, v2 if b else math.nan]),
                np.array([a, a, b]))

    def true_y(self, data: mujoco.MjData) -> tuple[np.ndarray, float]:
        """The noise-free y and camera two's column y'1 (whatever the visibility)."""
        uv, _ = self.project(data.geom_xpos[self.gid])
        return image_point(uv), float(uv[1, 0])

    def close(self) -> None:
        """Nothing to free (the interface of the rendered sensors)."""


class RenderedSensor:
    """y from rendered, segmented frames (:class:`RigSensor`), each camera rendering only a
    region-of-interest window around a predicted image point.

    Parameters
    ----------
    model, rig : the scene and its cameras.
    roi_size, roi_margin : window size and margin (:class:`CameraSensor`).
    predict : where the window goes: ``"track"`` (default) — a constant-velocity extrapolation of
        each camera's last two centroids; ``"projection"`` — the closed-form projection of the
        marker centre (the window only; the measurement is the segmentation's); ``"none"`` — full
        frames.
    rig_sensor : an existing :class:`RigSensor` of the same model and rig to measure with.

    ``last`` holds the latest frame's :class:`~mjmanip.vision.segmentation.Measurement` per camera,
    ``frame_uv``/``frame_visible`` its centroids and flags; ``renders`` and ``fallbacks`` count
    renders and ROI misses (full-frame re-renders).
    """

    def __init__(self, model: mujoco.MjModel, rig: CameraRig, *, roi_size: int = 96, roi_margin: int = 24,
                 predict: str = "track", rig_sensor: "RigSensor | None" = None) -> None:
        if predict not in ("track", "projection", "none"):
            raise ValueError(f"RenderedSensor: predict must be 'track', 'projection' or 'none', got {predict!r}")
        self.rig = rig
        self.predict = predict
        self.rig_sensor = rig_sensor or RigSensor(model, rig, roi_size=roi_size, roi_margin=roi_margin)
        self._own = rig_sensor is None
        self._marker = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ee_marker")
        self._hist: list[list[tuple[float, np.ndarray]]] = [[] for _ in rig]
        self.last: list[Measurement] | None = None
        self.frame_uv = np.full((len(rig), 2), np.nan)
        self.frame_visible = np.zeros(len(rig), dtype=bool)
        self.renders = 0
        self.fallbacks = 0

    def _predict(self, i: int, t: float):
        h = self._hist[i]
        if not h:
            return None
        if len(h) == 1 or h[-1][0] <= h[-2][0]:
            return h[-1][1]
        (t0, c0), (t1, c1) = h[-2], h[-1]
        return c1 + (c1 - c0) * ((t - t1) / (t1 - t0))

    def measure(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        t = float(data.time)
        if self.predict == "track":
            predicted = [self._predict(i, t) for i in range(len(self._hist))]
        elif self.predict == "projection":
            predicted = list(self.rig.project(data.geom_xpos[self._marker]))
        else:
            predicted = None
        ms = self.rig_sensor.measure(data, predicted)
        self.renders += len(ms)
        for i, m in enumerate(ms):
            self.fallbacks += int(m.fallback)
            if m.visible:
                self._hist[i] = (self._hist[i] + [(t, np.array(m.centroid))])[-2:]
            else:
                self._hist[i] = []
        self.last = ms
        self.frame_uv = np.array([m.uv for m in ms])
        self.frame_visible = np.array([m.visible for m in ms])
        return image_point(self.frame_uv), feature_visibility(self.frame_visible)

    def set_rig(self, rig: CameraRig) -> None:
        """The cameras moved (same names and intrinsics, e.g. camera one rolled between episodes)."""
        self.rig = self.rig_sensor.rig = rig
        for sensor, cam in zip(self.rig_sensor.sensors, rig):
            sensor.camera = cam

    def render(self, data: mujoco.MjData) -> list[np.ndarray]:
        """The full frame of every camera (for video)."""
        return self.rig_sensor.render(data)

    def close(self) -> None:
        if self._own:
            self.rig_sensor.close()


class PerturbedSensor:
    """A loop sensor with Gaussian pixel noise on every coordinate, randomly dropped frames (both
    cameras) and a camera blackout ``(camera index, t_start, t_end)``; seeded."""

    def __init__(self, inner, *, noise_px: float = 0.0, drop_prob: float = 0.0, blackout=None, seed: int = 0) -> None:
        self.inner, self.noise_px, self.drop_prob, self.blackout = inner, noise_px, drop_prob, blackout
        self.rng = np.random.default_rng(seed)
        self.dropped = 0

    def measure(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        y, vis = self.inner.measure(data)
        vis = vis.copy()
        if self.drop_prob and self.rng.random() < self.drop_prob:
            self.dropped += 1
            vis[:] = False
        if self.blackout is not None:
            cam, t0, t1 = self.blackout
            if t0 <= data.time < t1:
                vis[[0, 1] if cam == 0 else [2]] = False
        if self.noise_px:
            y = y + self.rng.normal(0.0, self.noise_px, 3)
        return np.where(vis, y, np.nan), vis

    def __getattr__(self, name):
        return getattr(self.inner, name)
