"""Rendered measurements of the tool's markers: one camera (:class:`CameraSensor`) or a rig of them
(:class:`RigSensor`), each through one persistent :class:`mujoco.Renderer`, each marker segmented by
its own colour (:func:`mjmanip.vision.segmentation.find_marker`) with its own visibility.

In region-of-interest mode only a small window around each marker's predicted image point is
rendered (:meth:`mjmanip.vision.cameras.Camera.window`), and a rig renders all its windows in one
pass (:func:`mjmanip.vision.roi.render_windows`). Accuracy and cost: docs/vision.md §3, §7.
"""
from __future__ import annotations

import contextlib
import math
from typing import Sequence

import mujoco
import numpy as np

from . import gl, roi
from .cameras import Camera, CameraRig
from .features import FRAME_MARGIN_PX, frame_margin
from .segmentation import MIN_AREA_RATIO, Measurement, assess, find_marker

__all__ = ["CameraSensor", "RigSensor"]


# --------------------------------------------------------------------------------------------
# sensors
# --------------------------------------------------------------------------------------------
def _model_camera(model: mujoco.MjModel, camera: Camera) -> int:
    """The id of ``camera`` in ``model``, checked to be the same camera (resolution, offscreen
    buffer, intrinsics, position) — a model built from it (``CameraRig.to_mjcf``)."""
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
    return cid


def _markers(model: mujoco.MjModel, camera: Camera, names: list, given) -> list[tuple[int, float, tuple]]:
    """(geom id, radius, rgba) of each marker geom ``names``, which must exist and have distinct colours
    (each is segmented by its own)."""
    if not names or not all(isinstance(n, str) for n in names):
        raise ValueError(f"CameraSensor({camera.name}): marker_geom must be a geom name or a non-empty list of "
                         f"them, got {given!r}")
    markers = []
    for name in names:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if gid < 0:
            raise ValueError(f"CameraSensor({camera.name}): the model has no marker geom named {name!r}")
        rgba = tuple(float(v) for v in (model.mat_rgba[model.geom_matid[gid]] if model.geom_matid[gid] >= 0
                                        else model.geom_rgba[gid]))
        markers.append((gid, float(model.geom_size[gid, 0]), rgba))
    colours = [m[2][:3] for m in markers]
    if len(set(colours)) != len(colours):
        raise ValueError(f"CameraSensor({camera.name}): the markers {names} must have distinct colours (each is "
                         f"segmented by its own), got {colours}")
    return markers


class CameraSensor:
    """Marker measurements from one MuJoCo camera, through one persistent renderer.

    Parameters
    ----------
    model : compiled model holding a camera named ``camera.name`` with ``camera``'s intrinsics
        (e.g. from :meth:`mjmanip.vision.cameras.CameraRig.to_model`); its offscreen buffer must hold the
        camera's resolution.
    camera : the camera's physical description.
    marker_geom : name of the marker geom (its pose and radius give the expected blob area), or the
        names of several (a multi-marker tool, :class:`mjmanip.model.markers.ToolMarkers`): each is
        segmented by its own colour; ``segment(..., marker=j)`` segments the j-th.
    roi_size : minimum side of the (square) region-of-interest window, px. The window grows to the
        expected marker diameter + 2 × ``roi_margin`` when the marker appears larger.
    roi_margin : how far (px) the prediction may be off and the marker still fit in the window.
    min_area_ratio : blob area below this fraction of the expected area → occluded (a lower
        fraction for markers under 9.6 px radius: :func:`~mjmanip.vision.segmentation.area_floor`).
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
        marker_geom: "str | Sequence[str]" = "ee_marker",
        roi_size: int = 64,
        roi_margin: int = 12,
        min_area_ratio: float = MIN_AREA_RATIO,
        check_area: bool = True,
    ) -> None:
        self._renderer: mujoco.Renderer | None = None
        if not isinstance(camera, Camera):
            raise ValueError(f"CameraSensor: camera must be a mjmanip.vision.Camera, got {type(camera).__name__}")
        cid = _model_camera(model, camera)
        W, H = camera.resolution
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
        names = [marker_geom] if isinstance(marker_geom, str) else list(marker_geom)
        markers = _markers(model, camera, names, marker_geom)
        self.model = model
        self.camera = camera
        self.cam_id = cid
        self.marker_names = names
        self._markers = markers  # (geom id, radius, rgba) per marker
        self.marker_id, self.marker_radius, self.marker_rgba = markers[0]
        self.roi_size = int(roi_size)
        self.roi_margin = int(roi_margin)
        self.min_area_ratio = float(min_area_ratio)
        self.check_area = bool(check_area)
        self.frame = 0
        self.info: gl.RendererInfo = gl.renderer_info()
        self._renderer = mujoco.Renderer(model, height=H, width=W)
        roi.renderer_internals(self._renderer)  # fails early, naming what a new MuJoCo renamed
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
    @property
    def n_markers(self) -> int:
        return len(self._markers)

    def _expected_image(self, data: mujoco.MjData, marker: int = 0) -> tuple[np.ndarray, float] | None:
        """Exact image (centroid, area px²) of the unoccluded marker at its pose in ``data``, or
        None when it cannot be imaged (behind the camera)."""
        gid, radius, _ = self._markers[marker]
        try:
            return self.camera.project_sphere(data.geom_xpos[gid], radius)
        except ValueError:
            return None

    def expected_area(self, data: mujoco.MjData, marker: int = 0) -> float | None:
        """Area (px²) of the unoccluded marker at its pose in ``data`` (None if behind the camera).

        The sensor knows the marker's radius and, from the model state, its distance — what a real
        set-up would know from the marker size and the workspace depth.
        """
        image = self._expected_image(data, marker)
        return None if image is None else image[1]

    def _outside(self, image: tuple[np.ndarray, float] | None) -> bool:
        """True when the marker's image disc lies wholly outside the frame (or behind the camera):
        nothing of it can be seen, so there is nothing to render."""
        if image is None:
            return True
        (u, v), area = image
        W, H = self.camera.resolution  # the disc's far edge more than the rule's margin beyond a border
        return frame_margin(float(u), float(v), -math.sqrt(area / math.pi), W, H) < -FRAME_MARGIN_PX

    def segment(self, data: mujoco.MjData, predicted=None, *, frame: int | None = None,
                marker: int = 0) -> Measurement:
        """Measure one marker (default the first) in the current state of ``data``.

        Parameters
        ----------
        predicted : expected (u, v) of the marker, e.g. the last visible centroid. Given and finite,
            only a ``roi_size`` window around it is rendered; if the marker is not found complete
            inside that window (missing, or touching a window edge that is not the image border),
            the full frame is measured instead (``fallback=True``). None: full frame.
        frame : frame id to record (default: the sensor's counter).
        marker : which of the sensor's markers.

        A marker whose image lies wholly outside the frame is reported "out of view" without
        rendering (a full-frame search would cost ~70 ms at 2452 × 1026 on a CPU rasteriser).
        """
        if not (isinstance(marker, int) and 0 <= marker < len(self._markers)):
            raise ValueError(f"CameraSensor({self.camera.name}).segment: marker must be an index in "
                             f"[0, {len(self._markers)}), got {marker!r}")
        done, window, kw = self._plan(data, predicted, self._next_frame(frame), marker)
        if done is not None:
            return done
        img = None if window is None else self.render_window(data, *window[2:])
        return self._finish(data, img, window, kw, marker)

    def _next_frame(self, frame: int | None) -> int:
        self._live()
        fid = self.frame if frame is None else int(frame)
        self.frame += 1
        return fid

    def _plan(self, data: mujoco.MjData, predicted, fid: int, marker: int = 0):
        """The first half of :meth:`segment`: (a finished "out of view" measurement or None, the
        ROI window to render (:data:`mjmanip.vision.roi.Window`) or None for a full frame, the
        keywords of :func:`~mjmanip.vision.segmentation.assess`)."""
        t = float(data.time)
        image = self._expected_image(data, marker)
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

    def _finish(self, data: mujoco.MjData, img: np.ndarray | None, window, kw: dict, marker: int = 0,
                full: dict | None = None) -> Measurement:
        """The second half of :meth:`segment`: segment the window's pixels ``img`` (or, with no
        window or a marker not complete in it, the full frame — rendered once per state when
        ``full``, a cache the caller keeps for one frame, is given)."""
        rgba = self._markers[marker][2]
        fallback = False
        if window is not None:
            x0, y0, side = window[2], window[3], window[4]
            blob = find_marker(img, rgba=rgba, offset=(x0, y0), full_size=self.camera.resolution)
            if blob is not None and not (blob.touches_edge and not blob.touches_border):
                return assess(blob, roi=(x0, y0, side, side), **kw)
            fallback = True
        if full is None:
            frame_img = self.render(data)
        else:
            frame_img = full.get(self.cam_id)
            if frame_img is None:
                frame_img = full[self.cam_id] = self.render(data)
        blob = find_marker(frame_img, rgba=rgba)
        return assess(blob, fallback=fallback, **kw)


class RigSensor:
    """One :class:`CameraSensor` per camera of a rig, closed together.

    Parameters
    ----------
    model : model with the rig's cameras (:meth:`CameraRig.to_model`).
    rig : the cameras.
    **kwargs : passed to every :class:`CameraSensor` (``marker_geom``: one marker or several).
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

    @property
    def n_markers(self) -> int:
        return self.sensors[0].n_markers

    def segment(self, data: mujoco.MjData, predicted: Sequence | None = None) -> list[Measurement]:
        """Measure the first marker with every camera; ``predicted`` is None or one (u, v)/None per
        camera. The ROI windows of all cameras are rendered in one pass
        (:func:`mjmanip.vision.roi.render_windows`; the same pixels as one render per camera, at
        about 0.7 of the cost)."""
        if predicted is None:
            predicted = [None] * len(self.sensors)
        if len(predicted) != len(self.sensors):
            raise ValueError(f"RigSensor.segment: predicted must have one entry per camera "
                             f"({len(self.sensors)}), got {len(predicted)}")
        return [ms[0] for ms in self._segment(data, [[p] for p in predicted], 1)]

    def segment_markers(self, data: mujoco.MjData, predicted: Sequence | None = None) -> list[list[Measurement]]:
        """Measure every marker with every camera: ``[camera][marker]``; ``predicted`` is None or, per
        camera, one (u, v)/None per marker. Every window of every camera is rendered in one pass
        when they fit the offscreen buffer side by side (else one render per window); a full frame,
        when a marker is not found in its window, is rendered once per camera."""
        k = self.n_markers
        if predicted is None:
            predicted = [[None] * k for _ in self.sensors]
        if len(predicted) != len(self.sensors) or any(len(p) != k for p in predicted):
            raise ValueError(f"RigSensor.segment_markers: predicted must hold, per camera ({len(self.sensors)}), one "
                             f"(u, v) or None per marker ({k})")
        return self._segment(data, predicted, k)

    def _segment(self, data: mujoco.MjData, predicted, k: int) -> list[list[Measurement]]:
        plans = []
        for s, preds in zip(self.sensors, predicted):
            fid = s._next_frame(None)
            plans.append([s._plan(data, preds[j], fid, j) for j in range(k)])
        pending = [(s, w) for s, ps in zip(self.sensors, plans) for done, w, _ in ps if done is None and w is not None]
        windows = [w for _, w in pending]
        if windows:
            host = self.sensors[0]._live()
            if roi.fits(host, windows):
                images = roi.render_windows(host, data, windows, self._cameras)
            else:  # too wide for one buffer side by side: one render per window
                images = [s.render_window(data, *w[2:]) for s, w in pending]
        full: dict = {}
        out, n = [], 0
        for s, ps in zip(self.sensors, plans):
            row = []
            for j, (done, w, kw) in enumerate(ps):
                if done is not None:
                    row.append(done)
                    continue
                img = None
                if w is not None:
                    img, n = images[n], n + 1
                row.append(s._finish(data, img, w, kw, j, full))
            out.append(row)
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
