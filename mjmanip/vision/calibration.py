"""Camera calibration in OpenCV's convention, for users who want a calibrated baseline (the
thesis' controller needs none [V ch. 3]; a classical IBVS or PBVS controller does).

OpenCV's pinhole model: a world point ``X`` maps to camera coordinates ``x_c = R X + t`` (x right,
y *down*, z forward — MuJoCo's camera frame with y and z flipped), then to pixels
``(u, v, 1) ∝ K x_c`` with ``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]``. OpenCV puts the *centre*
of pixel ``[i, j]`` at ``(j, i)``; :mod:`mjmanip.vision.cameras` puts it at ``(j + 0.5, i + 0.5)``
(continuous coordinates from the image corner). So ``K``'s principal point here is mjmanip's
minus half a pixel, and ``cv2.projectPoints(X, rvec, t, K, dist)`` equals
``camera.project(X) − 0.5`` (``tests/test_cameras.py``: to 1e-6 px). The images MuJoCo renders have
no lens distortion: ``dist`` is zero.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

if TYPE_CHECKING:  # pragma: no cover
    from .cameras import Camera

__all__ = ["CameraCalibration", "calibration", "OPENCV_PIXEL_OFFSET"]

#: OpenCV's pixel coordinates minus mjmanip's: pixel centres at integers against half-integers.
OPENCV_PIXEL_OFFSET = -0.5

#: Camera frame: OpenCV's axes expressed in MuJoCo's (x kept, y and z flipped).
_CV_FROM_MJ = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraCalibration:
    """One camera's calibration in OpenCV's convention (module docstring).

    Attributes
    ----------
    name : the camera's name (the MJCF ``<camera>``).
    K : 3×3 intrinsic matrix, pixels (OpenCV pixel centres).
    R : 3×3 rotation world → camera (OpenCV axes).
    t : (3,) translation world → camera, m (``x_c = R X + t``).
    resolution : (width, height) px.
    dist : (5,) distortion coefficients (k1, k2, p1, p2, k3): zeros, MuJoCo renders none.
    """

    name: str
    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    resolution: tuple[int, int]
    dist: np.ndarray

    @property
    def rvec(self) -> np.ndarray:
        """R as a Rodrigues rotation vector (what ``cv2.projectPoints`` takes)."""
        return Rotation.from_matrix(np.array(self.R)).as_rotvec()  # a copy: SciPy 1.15.0 refuses read-only arrays

    @property
    def P(self) -> np.ndarray:
        """3×4 projection matrix K [R | t]."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def position(self) -> np.ndarray:
        """The camera's optical centre in world coordinates, m (−Rᵀ t)."""
        return -self.R.T @ self.t

    def project(self, points) -> np.ndarray:
        """World points (..., 3) → OpenCV pixel coordinates (..., 2) (NaN behind the camera)."""
        p = np.asarray(points, dtype=float)
        if p.shape[-1:] != (3,):
            raise ValueError(f"CameraCalibration({self.name}): points must have shape (..., 3), got {p.shape}")
        xc = p @ self.R.T + self.t
        z = xc[..., 2:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (xc @ self.K.T)[..., :2] / np.where(z > 0, z, np.nan)
        return uv

    def as_dict(self) -> dict:
        """Plain lists, e.g. for JSON."""
        return {"name": self.name, "K": self.K.tolist(), "R": self.R.tolist(), "t": self.t.tolist(),
                "rvec": self.rvec.tolist(), "resolution": list(self.resolution), "dist": self.dist.tolist()}


def calibration(camera: "Camera") -> CameraCalibration:
    """The OpenCV calibration of a :class:`~mjmanip.vision.cameras.Camera` (exact: it is the
    camera's own model, not an estimate)."""
    f = camera.focal_pixels
    cx, cy = camera.principal_point
    K = np.array([[f, 0.0, cx + OPENCV_PIXEL_OFFSET], [0.0, f, cy + OPENCV_PIXEL_OFFSET], [0.0, 0.0, 1.0]])
    R = _CV_FROM_MJ @ camera.rotation.T  # rotation is world ← camera (MuJoCo axes)
    t = -R @ np.asarray(camera.position, dtype=float)
    for a in (K, R, t):
        a.setflags(write=False)
    dist = np.zeros(5)
    dist.setflags(write=False)
    return CameraCalibration(camera.name, K, R, t, tuple(int(v) for v in camera.resolution), dist)
