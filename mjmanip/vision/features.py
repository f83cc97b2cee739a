"""The image features a controller sees, from each camera's image of the marker(s), and the one
rule that says whether a camera sees a marker.

One marker: the thesis' image point ``y = (y1, y2, y3)`` [V 2.49] (:func:`image_point`; camera
two's column y'1, discarded by the thesis [V 2.38], is :func:`y1_prime`). Several markers:
:class:`ImageFeatures` stacks each marker's (u, v) in each camera and gives the image map G a law
assumes. A camera sees a marker when its whole image disc is inside the frame with a pixel to spare
(:func:`marker_in_frame`), the closed-form counterpart of :func:`mjmanip.vision.segmentation.assess`.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["image_point", "feature_visibility", "y1_prime", "FRAME_MARGIN_PX", "frame_margin", "marker_in_frame",
           "ImageFeatures", "camera_axes"]

_CAMERA_NAMES = ("camera one", "camera two", "camera three", "camera four")


def image_point(uv) -> np.ndarray:
    """y = (y1, y2, y3) from per-camera image points ``uv`` (..., 2, 2) = ((u1, v1), (u2, v2))."""
    uv = np.asarray(uv, dtype=float)
    if uv.shape[-2:] != (2, 2):
        raise ValueError(f"image_point: uv must have shape (..., 2, 2) (two cameras' (u, v)), got {uv.shape}")
    return np.stack([uv[..., 0, 0], uv[..., 0, 1], uv[..., 1, 1]], axis=-1)


def feature_visibility(camera_visible) -> np.ndarray:
    """Per-coordinate visibility of y (..., 3) from per-camera flags (..., 2)."""
    v = np.asarray(camera_visible, dtype=bool)
    return np.stack([v[..., 0], v[..., 0], v[..., 1]], axis=-1)


def y1_prime(uv) -> np.ndarray:
    """y'1, camera two's column, from per-camera image points (..., 2, 2)."""
    return np.asarray(uv, dtype=float)[..., 1, 0]


#: the visibility rule's spare pixels: a marker is seen when its whole image disc lies this far
#: inside the frame (the segmentation's blobs touching the border are discarded)
FRAME_MARGIN_PX = 1.0


def frame_margin(u, v, radius_px, width: float, height: float):
    """The one visibility rule's measure: the signed distance (px) from the image disc of radius
    ``radius_px`` centred at (u, v) to the nearest border of a ``width`` × ``height`` image —
    positive with the whole disc inside; a negative radius measures the disc's far edge, so
    ``frame_margin(u, v, -r, W, H) < -m`` says the disc lies wholly outside, beyond ``m`` px.
    Scalars or arrays (broadcast); NaN where (u, v) is NaN."""
    left, right = u - radius_px, width - u - radius_px
    top, bottom = v - radius_px, height - v - radius_px
    if isinstance(left, float) and isinstance(top, float):  # the sensors' per-frame path: builtin min is ~20x numpy's
        return min(left, right, top, bottom) if left == left and top == top else math.nan
    return np.minimum(np.minimum(left, right), np.minimum(top, bottom))


def marker_in_frame(u: float, v: float, radius_px: float, width: int, height: int,
                    margin: float = FRAME_MARGIN_PX) -> bool:
    """True when a marker disc of ``radius_px`` centred at (u, v) lies inside a ``width`` × ``height``
    image with at least ``margin`` pixels to spare on every side (:func:`frame_margin`)."""
    return bool(frame_margin(float(u), float(v), float(radius_px), width, height) >= margin)


def camera_axes(rotation) -> np.ndarray:
    """(2, 3): the world directions in which a camera's u and v grow — its x axis and minus its
    up axis (``rotation`` world ← camera, :class:`mjmanip.vision.cameras.Camera`). An orthographic,
    unit-scale view of the camera: its orientation, nothing of its focal length, position or depth."""
    R = np.asarray(rotation, dtype=float)
    return np.vstack([R[:, 0], -R[:, 1]])


class ImageFeatures:
    """The feature vector a law sees, from k markers imaged by c cameras.

    ``style="thesis"`` (one marker, two cameras): the thesis' y = (y1, y2, y3) [V 2.49].
    ``style="stacked"``: every marker's (u, v) in every camera, marker-major — coordinates
    ``4j + 2i`` and ``4j + 2i + 1`` (two cameras) are marker j's u and v in camera i; m = 2ck.
    The default is the thesis' y for one marker and two cameras, stacked otherwise.
    """

    def __init__(self, n_markers: int = 1, n_cameras: int = 2, style: str | None = None) -> None:
        if not (isinstance(n_markers, int) and n_markers >= 1):
            raise ValueError(f"ImageFeatures: n_markers must be an integer >= 1, got {n_markers!r}")
        if not (isinstance(n_cameras, int) and 1 <= n_cameras <= len(_CAMERA_NAMES)):
            raise ValueError(f"ImageFeatures: n_cameras must be an integer in [1, {len(_CAMERA_NAMES)}], "
                             f"got {n_cameras!r}")
        thesis_ok = n_markers == 1 and n_cameras == 2
        style = ("thesis" if thesis_ok else "stacked") if style is None else style
        if style not in ("thesis", "stacked"):
            raise ValueError(f"ImageFeatures: style must be 'thesis' or 'stacked', got {style!r}")
        if style == "thesis" and not thesis_ok:
            raise ValueError(f"ImageFeatures: the thesis' y is one marker in two cameras, not {n_markers} marker(s) "
                             f"in {n_cameras} camera(s); use style='stacked'")
        self.k, self.c, self.style = n_markers, n_cameras, style
        if style == "thesis":
            src = [(0, 0, 0), (0, 0, 1), (1, 0, 1)]  # (camera, marker, axis)
            self.groups = [np.arange(3)]
        else:
            src = [(i, j, a) for j in range(n_markers) for i in range(n_cameras) for a in range(2)]
            self.groups = [np.arange(2 * g, 2 * g + 2) for g in range(n_markers * n_cameras)]
        self.source = src
        self.m = len(src)
        self._cam = np.array([s[0] for s in src])
        self._mark = np.array([s[1] for s in src])
        self._axis = np.array([s[2] for s in src])

    def __repr__(self) -> str:
        return f"ImageFeatures(n_markers={self.k}, n_cameras={self.c}, style={self.style!r})"

    def from_uv(self, uv) -> np.ndarray:
        """The features (..., m) from image points ``uv`` (..., c, k, 2)."""
        uv = np.asarray(uv, dtype=float)
        if uv.shape[-3:] != (self.c, self.k, 2):
            raise ValueError(f"ImageFeatures.from_uv: uv must have shape (..., {self.c}, {self.k}, 2) (cameras, "
                             f"markers, (u, v)), got {uv.shape}")
        return uv[..., self._cam, self._mark, self._axis]

    def visibility(self, visible) -> np.ndarray:
        """Per-coordinate visibility (..., m) from per-camera, per-marker flags (..., c, k)."""
        v = np.asarray(visible, dtype=bool)
        if v.shape[-2:] != (self.c, self.k):
            raise ValueError(f"ImageFeatures.visibility: visible must have shape (..., {self.c}, {self.k}), "
                             f"got {v.shape}")
        return v[..., self._cam, self._mark]

    def camera_of(self, i: int) -> int:
        return int(self._cam[i])

    def describe(self, indices, marker_names=None) -> str:
        """Which markers in which cameras the coordinates ``indices`` are (for messages)."""
        pairs = sorted({(int(self._mark[i]), int(self._cam[i])) for i in indices})
        if self.k == 1:
            return " and ".join(sorted({_CAMERA_NAMES[c] for _, c in pairs}))
        names = marker_names or [f"marker {j + 1}" for j in range(self.k)]
        return ", ".join(f"{names[j]} in {_CAMERA_NAMES[c]}" for j, c in pairs)

    def relative_weighting(self, beta: float, keep=None) -> np.ndarray:
        """T (m, m), symmetric positive definite: per camera and image axis, the mean of the markers'
        coordinates kept and their deviations from it weighted by ``beta``. Where the markers'
        image points move together the tool translates; where they move apart it turns — and a
        turn moves them by the markers' spread times the angle, far less than a translation of the
        tool's size, so a law weighting both alike converges on the orientation tens of times more
        slowly. ``T G`` as a law's image map rebalances them (:func:`mjmanip.control.laws.marker_law`).
        ``keep`` (bool, m): the weighting of those coordinates alone (means over the kept markers;
        the others' rows and columns zero) — the law with some markers lost."""
        if not (isinstance(beta, (int, float)) and np.isfinite(beta) and beta > 0):
            raise ValueError(f"ImageFeatures.relative_weighting: beta must be a positive number, got {beta!r}")
        keep = np.ones(self.m, dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
        if keep.shape != (self.m,):
            raise ValueError(f"ImageFeatures.relative_weighting: keep must have shape ({self.m},), got {keep.shape}")
        T = np.zeros((self.m, self.m))
        for c in range(self.c):
            for a in range(2):
                idx = [i for i, (cc, _, aa) in enumerate(self.source) if cc == c and aa == a and keep[i]]
                if not idx:
                    continue
                mean = np.full((len(idx), len(idx)), 1.0 / len(idx))
                T[np.ix_(idx, idx)] = mean + beta * (np.eye(len(idx)) - mean)
        return T

    def image_map(self, rotations) -> np.ndarray:
        """G (m, 3k): the map from the markers' stacked velocities to the features' a law assumes,
        built from the cameras' orientations alone (``rotations``: one world ← camera matrix per
        camera; :func:`camera_axes`) — no focal length, position or depth. For the thesis' y it is
        the thesis' R_θ [V 2.45] when the rotations are the thesis cameras' (camera one rolled by
        θ1)."""
        rots = list(rotations)
        if len(rots) != self.c:
            raise ValueError(f"ImageFeatures.image_map: need one rotation per camera ({self.c}), got {len(rots)}")
        axes = [camera_axes(R) for R in rots]
        G = np.zeros((self.m, 3 * self.k))
        for i, (c, j, a) in enumerate(self.source):
            G[i, 3 * j:3 * j + 3] = axes[c][a]
        return G
