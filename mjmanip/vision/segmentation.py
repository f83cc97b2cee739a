"""End-effector marker segmentation with OpenCV, and the validity of a measurement.

:func:`find_marker` finds the emissive marker of :mod:`mjmanip.model.mjcf` by its colour: a per-pixel
marker weight that approximates the pixel's coverage (:func:`marker_weight`), a threshold, and the
blob's weighted moments, which give its sub-pixel centroid (continuous image coordinates,
:mod:`mjmanip.vision.cameras`) and area. :func:`assess` makes the :class:`Measurement`: ``visible``
only for a complete, unoccluded marker; a blob cut by the image border, split, or too small is
``partial`` and not a measurement. Nothing here raises on such frames. Rules: docs/vision.md §3.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..model.mjcf import MARKER_RGBA

__all__ = ["WEIGHT_THRESHOLD", "MIN_AREA_RATIO", "RIM_PX", "area_floor", "Blob", "Measurement", "marker_weight",
           "find_marker", "assess"]

#: Pixels with a marker weight above this (0–1) belong to the blob.
WEIGHT_THRESHOLD = 0.1
#: A blob whose area is below this fraction of the expected one is reported as occluded. Unoccluded
#: markers measure 0.985–0.994 of it; at 0.975 an undetected occlusion shifts the centroid ≤ 0.3 px
#: (docs/vision.md §3).
MIN_AREA_RATIO = 0.975
#: A small marker's area scatters more under rasterisation than a large one's: unoccluded markers
#: of 1.5–8 px radius measured down to 0.914–0.978 of the expected area, as if a rim up to 0.09 px
#: wide were lost (0.1 px up to 16 px radius; docs/vision.md §3). A rim this wide is allowed on
#: top of the ratio, so the floor is ``min(ratio, 1 − 2 RIM_PX / r)``: lower only for markers under
#: 2 RIM_PX / (1 − ratio) = 9.6 px radius, where an occlusion it misses moves the centroid by about
#: 2 RIM_PX = 0.24 px at most.
RIM_PX = 0.12


def area_floor(expected_area: float, min_area_ratio: float = MIN_AREA_RATIO) -> float:
    """Smallest blob area (px²) of an unoccluded marker whose exact image area is
    ``expected_area``: ``expected × min(min_area_ratio, 1 − 2 RIM_PX / r)``, r = √(expected / π)."""
    r = math.sqrt(expected_area / math.pi) if expected_area > 0 else math.inf
    return expected_area * min(min_area_ratio, 1.0 - 2.0 * RIM_PX / r)


# --------------------------------------------------------------------------------------------
# segmentation
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Blob:
    """The marker blob found in an image (or a window of it).

    Attributes
    ----------
    centroid : (u, v), continuous coordinates of the *full* image (the window offset applied).
    area : coverage-weighted area, px².
    bbox : (x0, y0, w, h) of the blob's pixels (weight above the threshold), full-image pixel indices.
    touches_edge : the blob touches the edge of the array it was found in.
    touches_border : the blob touches the border of the full image.
    pieces : number of separate blobs of marker colour (> 1: split, e.g. by an occluder).
    """

    centroid: np.ndarray
    area: float
    bbox: tuple[int, int, int, int]
    touches_edge: bool
    touches_border: bool
    pieces: int


@functools.lru_cache(maxsize=16)
def _channels(rgb: tuple[float, float, float]) -> tuple[tuple[int, ...], tuple[int, ...]]:
    return tuple(i for i in range(3) if rgb[i] == 1), tuple(i for i in range(3) if rgb[i] == 0)


def _colour_channels(rgba) -> tuple[tuple[int, ...], tuple[int, ...]]:
    rgb = tuple(float(v) for v in np.asarray(rgba, dtype=float).ravel()[:3])
    if len(rgb) != 3 or not all(v in (0.0, 1.0) for v in rgb) or not 0 < sum(rgb) < 3:
        raise ValueError(
            f"marker colour must be a pure colour (each RGB channel 0 or 1, not all equal), got {rgb}"
        )
    return _channels(rgb)


def marker_weight(image: np.ndarray, rgba=MARKER_RGBA) -> np.ndarray:
    """Per-pixel marker weight of an RGB uint8 image, uint8 0–255 (255 = the pure marker colour).

    ``min(on channels) − max(off channels)``, saturated at 0: for a pixel blending the marker with a
    grey background it is the marker's coverage of the pixel.
    """
    if not (isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3):
        shape = getattr(image, "shape", None)
        dtype = getattr(image, "dtype", None)
        raise ValueError(f"image must be an RGB uint8 array of shape (H, W, 3), got shape {shape} dtype {dtype}")
    on, off = _colour_channels(rgba)
    ch = cv2.split(image)
    hi = ch[on[0]]
    for i in on[1:]:
        hi = cv2.min(hi, ch[i])
    lo = ch[off[0]]
    for i in off[1:]:
        lo = cv2.max(lo, ch[i])
    return cv2.subtract(hi, lo)


def find_marker(
    image: np.ndarray,
    *,
    rgba=MARKER_RGBA,
    offset: tuple[int, int] = (0, 0),
    full_size: tuple[int, int] | None = None,
    threshold: float = WEIGHT_THRESHOLD,
) -> Blob | None:
    """Find the marker in an RGB image (or a window of one); ``None`` when no pixel has its colour.

    Parameters
    ----------
    image : RGB uint8 array (H, W, 3).
    offset : (x0, y0) of the window in the full image (0, 0 for a full frame).
    full_size : (W, H) of the full image, for the border test (default: the image's own size).
    threshold : marker weight (0–1) above which a pixel belongs to the blob.

    Notes
    -----
    The largest 8-connected blob is kept; its mask is dilated by one pixel so that faint
    antialiased edge pixels also contribute their (fractional) weight to the moments.
    """
    if not (0.0 < threshold < 1.0):
        raise ValueError(f"find_marker: threshold must be a marker weight in (0, 1), got {threshold}")
    w8 = marker_weight(image, rgba)
    H, W = w8.shape
    FW, FH = (W, H) if full_size is None else full_size
    ox, oy = int(offset[0]), int(offset[1])
    _, mask = cv2.threshold(w8, int(round(threshold * 255)), 1, cv2.THRESH_BINARY)
    pts = cv2.findNonZero(mask)
    if pts is None:
        return None
    bx, by, bw, bh = cv2.boundingRect(pts)
    # work in the blob's bounding box (+1 px for the dilation): cheap on full frames
    x0, y0 = max(bx - 1, 0), max(by - 1, 0)
    x1, y1 = min(bx + bw + 1, W), min(by + bh + 1, H)
    sub = mask[y0:y1, x0:x1]
    _, labels, stats, _ = cv2.connectedComponentsWithStats(sub, connectivity=8)
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    pieces = int(np.count_nonzero(stats[1:, cv2.CC_STAT_AREA] >= 2))
    comp = cv2.dilate((labels == k).astype(np.uint8), np.ones((3, 3), np.uint8))
    weights = w8[y0:y1, x0:x1].astype(np.float32) * (comp.astype(np.float32) / 255.0)
    M = cv2.moments(weights)
    if M["m00"] <= 0:
        return None
    cu = M["m10"] / M["m00"] + 0.5 + x0 + ox  # moments of pixel indices → continuous coords
    cv = M["m01"] / M["m00"] + 0.5 + y0 + oy
    left, top = int(stats[k, cv2.CC_STAT_LEFT]) + x0, int(stats[k, cv2.CC_STAT_TOP]) + y0
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    right, bottom = left + bw, top + bh
    touches_edge = bool(left == 0 or top == 0 or right == W or bottom == H)
    touches_border = bool(left + ox == 0 or top + oy == 0 or right + ox == FW or bottom + oy == FH)
    return Blob(
        centroid=np.array([cu, cv]),
        area=float(M["m00"]),
        bbox=(left + ox, top + oy, bw, bh),
        touches_edge=touches_edge,
        touches_border=touches_border,
        pieces=pieces,
    )


# --------------------------------------------------------------------------------------------
# measurement
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Measurement:
    """One camera's measurement of the marker.

    Attributes
    ----------
    camera : camera name.
    centroid : (u, v) in continuous image coordinates; NaN when nothing was found. For a
        ``partial`` blob it is the centroid of the visible part (biased — do not use it).
    area : coverage-weighted blob area, px² (0 when nothing was found).
    visible : True only for a complete, unoccluded marker: the only case to use ``centroid``.
    partial : a blob was found but is cut by the image border, split, or smaller than expected.
    frame : frame counter of the sensor (increments on every measurement).
    time : simulation time of the rendered state, s.
    expected_area : the area of the unoccluded marker at its current pose, px² (None if unknown).
    roi : (x0, y0, w, h) of the rendered window, or None for a full frame.
    fallback : a region-of-interest attempt failed and this is the full-frame measurement.
    reason : ``"ok"`` or why the marker is not visible.
    """

    camera: str
    centroid: np.ndarray
    area: float
    visible: bool
    partial: bool
    frame: int
    time: float
    expected_area: float | None = None
    roi: tuple[int, int, int, int] | None = None
    fallback: bool = False
    reason: str = "ok"

    @property
    def uv(self) -> np.ndarray:
        """The centroid when visible, else NaN (never a stale or biased value)."""
        return self.centroid if self.visible else np.full(2, np.nan)


def assess(
    blob: Blob | None,
    *,
    camera: str,
    frame: int,
    time: float,
    expected_area: float | None = None,
    min_area_ratio: float = MIN_AREA_RATIO,
    roi: tuple[int, int, int, int] | None = None,
    fallback: bool = False,
) -> Measurement:
    """Turn a :func:`find_marker` result into a :class:`Measurement` (the validity rules of the
    module docstring)."""
    if blob is None:
        return Measurement(camera, np.full(2, np.nan), 0.0, False, False, frame, time,
                           expected_area, roi, fallback, "not found (out of view or fully occluded)")
    reason = "ok"
    if blob.touches_border:
        reason = "cut by the image border"
    elif blob.pieces > 1:
        reason = f"split in {blob.pieces} pieces (occluded)"
    elif expected_area is not None and blob.area < (floor := area_floor(expected_area, min_area_ratio)):
        reason = (f"occluded: area {blob.area:.0f} px² < {floor / expected_area:.3g} × expected "
                  f"{expected_area:.0f} px²")
    ok = reason == "ok"
    return Measurement(camera, blob.centroid, blob.area, ok, not ok, frame, time, expected_area, roi,
                       fallback, reason)
