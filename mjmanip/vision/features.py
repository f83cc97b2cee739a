"""The image features a controller sees, from each camera's image of the marker, and the one rule
that says whether a camera sees the marker.

The thesis' image point [V 2.49]: ``y = (y1, y2, y3)`` = camera one's column and row, camera two's
row; camera two's column ``y'1`` is the coordinate the thesis discards [V 2.38] (figures and the
environment's observation carry it). All in continuous image coordinates
(:mod:`mjmanip.vision.cameras`).

Visibility: a camera sees the marker when its whole image disc lies inside the frame with one
pixel to spare — the closed-form counterpart of the segmentation's rule that a blob touching the
image border is not a measurement (:func:`mjmanip.vision.segmentation.assess`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["image_point", "feature_visibility", "y1_prime", "marker_in_frame"]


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


def marker_in_frame(u: float, v: float, radius_px: float, width: int, height: int) -> bool:
    """True when a marker disc of ``radius_px`` centred at (u, v) lies inside a ``width`` × ``height``
    image with at least one pixel to spare on every side."""
    r = radius_px + 1.0
    return bool(r <= u <= width - r and r <= v <= height - r)
