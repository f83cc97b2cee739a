"""Metrics of a servo run: settling, overshoot, errors, the thesis' gain condition (3.46).

Definitions (docs/control.md): ``final_error_px`` = ‖ỹ‖ = ‖y − y_f‖ at the end,
``final_tracking_error_px`` = ‖Δy‖ = ‖y − y_d‖, with y the true (noise-free, closed-form) image
point of the marker. Settling time of a coordinate: the first time after which |y_i − y_f,i| stays
within :data:`SETTLING_BAND_PX` (5 px) until the end of the run; None when it is not within the band
at the end. Overshoot: the largest excursion of y_i past y_f,i in the direction of the step (0 if
none).
"""
from __future__ import annotations

import math

import numpy as np

from ..vision.cameras import CameraRig

__all__ = ["SETTLING_BAND_PX", "settling_time", "overshoot", "condition_346"]

#: Settling band, px (per image coordinate and for ‖ỹ‖); also the pipeline's switching tolerance.
SETTLING_BAND_PX = 5.0


def settling_time(t: np.ndarray, err: np.ndarray, band: float = SETTLING_BAND_PX) -> float | None:
    """First time after which |err| stays ≤ band to the end (None if not within it at the end)."""
    if len(err) == 0 or not np.isfinite(err[-1]) or abs(err[-1]) > band:
        return None
    outside = np.nonzero(~(np.abs(err) <= band))[0]
    return float(t[0]) if len(outside) == 0 else float(t[min(outside[-1] + 1, len(t) - 1)])


def overshoot(y: np.ndarray, y_goal: np.ndarray) -> list[float]:
    """Per coordinate, the largest excursion of y (k, m) past ``y_goal`` in the direction of the
    step from y[0] (0 if none)."""
    direction = np.sign(y_goal - y[0])
    return [float(max(0.0, np.nanmax(direction[i] * (y[:, i] - y_goal[i])))) for i in range(y.shape[1])]


def condition_346(x: np.ndarray, rig: CameraRig) -> np.ndarray:
    """(2/√5) d1²/d2 − d_m of [V 3.46] at tool positions x (..., 3): positive where the proof's
    gain condition holds (d_m = max(|x − o_c11|, |y − o_c22|, |z − o_c13|); d1, d2 = min/max of the
    depths o_c12 − y − λ, o_c23 − z − λ)."""
    x = np.asarray(x, dtype=float)
    oc1, oc2 = rig[0].image_plane_point, rig[1].image_plane_point
    lam = rig[0].focal_length
    dm = np.maximum.reduce([np.abs(x[..., 0] - oc1[0]), np.abs(x[..., 1] - oc2[1]), np.abs(x[..., 2] - oc1[2])])
    e1, e2 = np.abs(oc1[1] - x[..., 1] - lam), np.abs(oc2[2] - x[..., 2] - lam)
    d1, d2 = np.minimum(e1, e2), np.maximum(e1, e2)
    return 2.0 / math.sqrt(5.0) * d1 * d1 / d2 - dm
