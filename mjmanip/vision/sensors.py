"""What the servo loop reads: the tool's image features in both cameras, rendered or closed-form.

``measure(data) -> (y, visible)`` gives the features of
:class:`mjmanip.vision.features.ImageFeatures` and their visibility (NaN where not seen), and
leaves the frame in ``frame_uv`` / ``frame_visible`` (first marker) and ``marker_uv`` /
``marker_visible`` (every marker): :class:`ClosedFormSensor` projects the marker centres,
:class:`RenderedSensor` segments rendered ROI windows (:mod:`mjmanip.vision.camera_sensor`),
:class:`ChannelSensor` passes either through a :class:`~mjmanip.vision.channel.FrameChannel`.
:data:`MEASUREMENTS` names the two ways of measuring for every ``measurement`` option.
"""
from __future__ import annotations

import math
from typing import Sequence

import mujoco
import numpy as np

from .camera_sensor import CameraSensor, RigSensor
from .cameras import CameraRig
from .channel import FrameChannel
from .features import ImageFeatures, image_point, marker_in_frame
from .segmentation import Measurement

__all__ = ["MEASUREMENTS", "CameraSensor", "RigSensor", "ClosedFormSensor", "RenderedSensor", "ChannelSensor"]

#: Where the camera measurement comes from: ``"rendered"`` — rendered, segmented frames
#: (:class:`RenderedSensor`); ``"closed-form"`` — the closed-form pinhole projection of the marker
#: centres (:class:`ClosedFormSensor`). Every ``measurement=`` parameter and ``--measurement`` option.
MEASUREMENTS = ("rendered", "closed-form")


def _marker_ids(model: mujoco.MjModel, marker_geom: "str | Sequence[str]", where: str) -> list[int]:
    names = [marker_geom] if isinstance(marker_geom, str) else list(marker_geom)
    if not names:
        raise ValueError(f"{where}: marker_geom must name at least one geom")
    ids = []
    for name in names:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if gid < 0:
            raise ValueError(f"{where}: no geom named {name!r}")
        ids.append(gid)
    return ids


class ClosedFormSensor:
    """y by closed-form projection of the marker centres (no rendering; occlusion not modelled).

    A camera sees a marker when its whole image disc is inside the frame
    (:func:`mjmanip.vision.features.marker_in_frame`).

    Parameters
    ----------
    model : compiled model with the marker geom(s) (their radii size the image discs).
    rig : the cameras (two: the thesis' front and overhead).
    marker_geom : the marker geom's name, or several names (a multi-marker tool).
    features : the feature layout (default :class:`ImageFeatures` for the markers and cameras).
    """

    measurement = "closed-form"  # which of MEASUREMENTS this sensor is

    def __init__(self, model: mujoco.MjModel, rig: CameraRig, marker_geom: "str | Sequence[str]" = "ee_marker",
                 *, features: ImageFeatures | None = None) -> None:
        self.rig = rig
        self.gids = _marker_ids(model, marker_geom, "ClosedFormSensor")
        self.gid = self.gids[0]
        self.k = len(self.gids)
        self.features = features or ImageFeatures(self.k, len(rig))
        if (self.features.k, self.features.c) != (self.k, len(rig)):
            raise ValueError(f"ClosedFormSensor: features {self.features!r} do not match {self.k} marker(s) and "
                             f"{len(rig)} camera(s)")
        self._thesis = self.features.style == "thesis"  # one marker, the thesis' y: the scalar path
        self.radius = float(model.geom_size[self.gid, 0])
        self.radii = [float(model.geom_size[g, 0]) for g in self.gids]
        # per camera, as Python floats (two cameras: scalar arithmetic beats numpy's per-call cost)
        self._cams = [tuple(float(v) for v in (*c.position.tolist(), *c.rotation.T.ravel().tolist(), c.focal_pixels,
                                               *c.principal_point, *c.resolution)) for c in rig]
        self.uv = np.zeros((len(rig), 2))
        self.last = None  # no rendered measurements
        self._frame_uv = np.full((len(rig), 2), np.nan)  # the latest frame, per camera
        self._frame_visible = np.zeros(len(rig), dtype=bool)
        #: the latest frame of the thesis' features as Python values — ((u, v) of camera one, (u, v) of
        #: camera two, seen by one, seen by two), NaN where not seen — or None (stacked features,
        #: or no frame yet). ``frame_uv`` and ``frame_visible`` are built from it when read.
        self.frame_points: tuple | None = None
        self._marker_uv = np.full((len(rig), self.k, 2), np.nan)
        self._marker_visible = np.zeros((len(rig), self.k), dtype=bool)
        self._data: mujoco.MjData | None = None
        self._xpos = np.zeros(3)

    @property
    def frame_uv(self) -> np.ndarray:
        """The latest frame's first-marker centroid per camera (cams, 2), NaN where not seen."""
        if self.frame_points is not None:
            return np.array(self.frame_points[:2])
        return self._frame_uv

    @property
    def frame_visible(self) -> np.ndarray:
        """The latest frame's first-marker visibility per camera (cams,)."""
        if self.frame_points is not None:
            return np.array(self.frame_points[2:])
        return self._frame_visible

    @property
    def marker_uv(self) -> np.ndarray:
        """The latest frame's centroids per camera and marker (cams, k, 2), NaN where not seen."""
        return self.frame_uv[:, None] if self._thesis else self._marker_uv

    @property
    def marker_visible(self) -> np.ndarray:
        """The latest frame's visibility per camera and marker (cams, k)."""
        return self.frame_visible[:, None] if self._thesis else self._marker_visible

    def _project(self, p, r: float | None = None) -> tuple[list[tuple[float, float]], list[bool]]:
        # Camera.project's pinhole model in Python scalars: 2.6 us for both cameras against 46 us
        # through numpy, 18 % of a closed-form environment step (tests/test_vision.py checks they agree)
        px, py, pz = p.tolist() if isinstance(p, np.ndarray) else (float(v) for v in p)
        r = self.radius if r is None else r
        out, vis = [], []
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
        (first) marker there (cams,)."""
        out, vis = self._project(p)
        self.uv = np.array(out)
        return self.uv, np.array(vis)

    def project_markers(self, points) -> tuple[np.ndarray, np.ndarray]:
        """(u, v) of the marker centres ``points`` (k, 3) per camera (cams, k, 2) and whether each
        camera sees each marker (cams, k)."""
        pts = np.asarray(points, dtype=float).reshape(self.k, 3)
        per = [self._project(pts[j], self.radii[j]) for j in range(self.k)]
        uv = np.array([[per[j][0][i] for j in range(self.k)] for i in range(len(self._cams))])
        vis = np.array([[per[j][1][i] for j in range(self.k)] for i in range(len(self._cams))])
        return uv, vis

    def marker_position(self, data: mujoco.MjData) -> np.ndarray:
        return data.geom_xpos[self.gid]

    def measure(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        if not self._thesis:
            uv, vis = self.project_markers(data.geom_xpos[self.gids])
            self._marker_uv = np.where(vis[..., None], uv, np.nan)
            self._marker_visible = vis
            self._frame_uv, self._frame_visible = self._marker_uv[:, 0], vis[:, 0]
            y = self.features.from_uv(uv)
            v = self.features.visibility(vis)
            return np.where(v, y, np.nan), v
        if data is not self._data:  # a view of this data's marker position (MjData arrays never move)
            self._data, self._xpos = data, data.geom_xpos[self.gid]
        ((u1, v1), (u2, v2)), (a, b) = self._project(self._xpos)
        nan = math.nan
        if not a:
            u1 = v1 = nan
        if not b:
            u2 = v2 = nan
        self.frame_points = ((u1, v1), (u2, v2), a, b)
        return np.array((u1, v1, v2)), np.array((a, a, b))  # y = (y1, y2, y3) [V 2.49]

    def true_y(self, data: mujoco.MjData) -> tuple[np.ndarray, float]:
        """The noise-free features and camera two's column y'1 of the first marker (whatever the
        visibility; y'1 is NaN for stacked features, which hold it)."""
        if not self._thesis:
            uv, _ = self.project_markers(data.geom_xpos[self.gids])
            return self.features.from_uv(uv), math.nan
        uv, _ = self.project(data.geom_xpos[self.gid])
        return image_point(uv), float(uv[1, 0])

    def close(self) -> None:
        """Nothing to free (the interface of the rendered sensors)."""


class RenderedSensor:
    """y from rendered, segmented frames (:class:`RigSensor`), each camera rendering only a
    region-of-interest window around each marker's predicted image point.

    Parameters
    ----------
    model, rig : the scene and its cameras.
    roi_size, roi_margin : window size and margin (:class:`CameraSensor`).
    predict : where the windows go: ``"track"`` (default) — a constant-velocity extrapolation of
        each marker's last two centroids in each camera; ``"projection"`` — the closed-form
        projection of the marker centres (the windows only; the measurement is the segmentation's);
        ``"none"`` — full frames.
    rig_sensor : an existing :class:`RigSensor` of the same model, rig and markers to measure with.
    marker_geom : the marker geom, or several (a multi-marker tool; segmented by their colours).
    features : the feature layout (default :class:`ImageFeatures` for the markers and cameras).

    ``last`` holds the latest frame's :class:`~mjmanip.vision.segmentation.Measurement` of the first
    marker per camera (``last_markers``: ``[camera][marker]``); ``renders`` and ``fallbacks`` count
    renders (one per camera and marker) and ROI misses (full-frame re-renders).
    """

    measurement = "rendered"  # which of MEASUREMENTS this sensor is

    def __init__(self, model: mujoco.MjModel, rig: CameraRig, *, roi_size: int = 96, roi_margin: int = 24,
                 predict: str = "track", rig_sensor: "RigSensor | None" = None,
                 marker_geom: "str | Sequence[str]" = "ee_marker", features: ImageFeatures | None = None) -> None:
        if predict not in ("track", "projection", "none"):
            raise ValueError(f"RenderedSensor: predict must be 'track', 'projection' or 'none', got {predict!r}")
        self.rig = rig
        self.predict = predict
        self._markers = _marker_ids(model, marker_geom, "RenderedSensor")
        self.k = len(self._markers)
        names = [marker_geom] if isinstance(marker_geom, str) else list(marker_geom)
        if rig_sensor is not None and rig_sensor.sensors[0].marker_names != names:
            raise ValueError(f"RenderedSensor: rig_sensor measures {rig_sensor.sensors[0].marker_names}, not {names}")
        self.rig_sensor = rig_sensor or RigSensor(model, rig, roi_size=roi_size, roi_margin=roi_margin,
                                                  marker_geom=names)
        self._own = rig_sensor is None
        self.features = features or ImageFeatures(self.k, len(rig))
        if (self.features.k, self.features.c) != (self.k, len(rig)):
            raise ValueError(f"RenderedSensor: features {self.features!r} do not match {self.k} marker(s) and "
                             f"{len(rig)} camera(s)")
        self._hist: list[list[list[tuple[float, np.ndarray]]]] = [[[] for _ in range(self.k)] for _ in rig]
        self.last: list[Measurement] | None = None
        self.last_markers: list[list[Measurement]] | None = None
        self.frame_uv = np.full((len(rig), 2), np.nan)
        self.frame_visible = np.zeros(len(rig), dtype=bool)
        self.marker_uv = np.full((len(rig), self.k, 2), np.nan)
        self.marker_visible = np.zeros((len(rig), self.k), dtype=bool)
        self.renders = 0
        self.fallbacks = 0

    def _predict(self, i: int, j: int, t: float):
        h = self._hist[i][j]
        if not h:
            return None
        if len(h) == 1 or h[-1][0] <= h[-2][0]:
            return h[-1][1]
        (t0, c0), (t1, c1) = h[-2], h[-1]
        return c1 + (c1 - c0) * ((t - t1) / (t1 - t0))

    def measure(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        t = float(data.time)
        cams = range(len(self._hist))
        if self.predict == "track":
            predicted = [[self._predict(i, j, t) for j in range(self.k)] for i in cams]
        elif self.predict == "projection":
            uv = self.rig.project(data.geom_xpos[self._markers])  # (cams, k, 2)
            predicted = [list(uv[i]) for i in cams]
        else:
            predicted = None
        ms = self.rig_sensor.segment_markers(data, predicted)
        self.renders += len(ms) * self.k
        for i, row in enumerate(ms):
            for j, m in enumerate(row):
                self.fallbacks += int(m.fallback)
                if m.visible:
                    self._hist[i][j] = (self._hist[i][j] + [(t, np.array(m.centroid))])[-2:]
                else:
                    self._hist[i][j] = []
        self.last_markers = ms
        self.last = [row[0] for row in ms]
        self.marker_uv = np.array([[m.uv for m in row] for row in ms])
        self.marker_visible = np.array([[m.visible for m in row] for row in ms])
        self.frame_uv, self.frame_visible = self.marker_uv[:, 0], self.marker_visible[:, 0]
        return self.features.from_uv(self.marker_uv), self.features.visibility(self.marker_visible)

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


class ChannelSensor:
    """A loop sensor seen through a :class:`~mjmanip.vision.channel.FrameChannel` (noise, dropped
    frames, latency, a camera blackout): each frame's per-camera marker points go through the
    channel, and the features are formed from what comes out."""

    def __init__(self, inner, channel: FrameChannel) -> None:
        self.inner, self.channel = inner, channel

    @property
    def dropped(self) -> int:
        return self.channel.dropped

    def measure(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        self.inner.measure(data)
        uv, seen = self.channel(self.inner.marker_uv, self.inner.marker_visible, float(data.time))
        feats = self.inner.features
        vis = feats.visibility(seen)
        return np.where(vis, feats.from_uv(uv), np.nan), vis

    def __getattr__(self, name):  # everything else is the inner sensor's (features, render, true_y, …)
        return getattr(self.inner, name)
