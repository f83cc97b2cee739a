"""Inter-frame image prediction from the joint encoders — the ``multirate`` design's predictor.

:class:`FramePredictor` predicts the image features between camera frames from the tool point(s)
through the law's own forward kinematics, with an uncalibrated image Jacobian learnt online by
Broyden's rank-one update (partial frames included); :class:`mjmanip.control.sampled.SampledServo`
drives it under the ``multirate`` sampling (docs/control.md §2).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..util.checks import number

__all__ = ["FramePredictor"]


class FramePredictor:
    """Inter-frame image prediction ``ŷ_m(t) = y_k + M̂ (p(t) − p_k)``.

    ``p(t)`` is the tool point (or the stacked marker points) that the image features follow, from
    the encoders through the law's own forward kinematics, and ``y_k, p_k`` the last frame and p at
    its capture. M̂ (m × d, px/m), the cameras' image Jacobian, is unknown (uncalibrated): it starts
    from ``M0`` (default 0, i.e. a plain hold) and is corrected at each complete frame by Broyden's
    rank-one update ``M̂ += g (Δy − M̂ Δp) Δpᵀ / (Δpᵀ Δp)`` over the displacement since the last
    complete frame, when ``‖Δp‖ ≥ min_step``. It is exact along the direction of motion, which is the
    direction the prediction needs. Coordinates not visible in a frame keep their prediction. In a
    partial frame (some coordinates hidden — a marker behind the robot) each visible row of M̂ is
    updated on its own, over the displacement since the last frame that showed that coordinate, so
    the estimate keeps learning while a marker is hidden.

    Parameters
    ----------
    point : callable ``p(q) -> (d,)``: the tool point(s) the features follow, world frame, m.
    gain : Broyden step g (0 < g ≤ 1).
    min_step : smallest ‖Δp‖ (m) between complete frames that updates M̂.
    M0 : M̂(0), (m, d) px/m (default zeros; its shape is then set by the first frame).
    blend_time : time constant (s) with which a frame's correction enters (0: at once).
    dt : the encoder sampling period (the physics step), s.
    """

    def __init__(self, point: Callable[[np.ndarray], np.ndarray], *, gain: float = 1.0, min_step: float = 1e-3,
                 M0=None, blend_time: float = 0.0, dt: float = 1e-3) -> None:
        if not callable(point):
            raise ValueError(f"FramePredictor: point must be a callable p(q) -> (d,), got {type(point).__name__}")
        self.point = point
        self.gain = number(gain, "gain", where="FramePredictor", positive=True)
        self.min_step = number(min_step, "min_step", where="FramePredictor", nonneg=True)
        if M0 is not None:
            M0 = np.array(M0, dtype=float)
            if M0.ndim != 2 or not np.isfinite(M0).all():
                raise ValueError(f"FramePredictor: M0 must be a finite (m, d) matrix, got shape {M0.shape}")
        self.M0 = M0
        self.M = None if M0 is None else M0.copy()
        self.updates = 0
        self.blend_time = number(blend_time, "blend_time", where="FramePredictor", nonneg=True)
        dt = number(dt, "dt", where="FramePredictor", positive=True)
        self._blend = 1.0 - math.exp(-dt / self.blend_time) if self.blend_time > 0 else 1.0

    def reset(self, q0, y0) -> None:
        """Start at encoder reading ``q0`` with the frame ``y0`` (px)."""
        self.p_prev = np.array(self.point(np.asarray(q0, dtype=float)), dtype=float)
        y0 = np.array(y0, dtype=float)
        if y0.ndim != 1 or not np.isfinite(y0).all():
            raise ValueError(f"FramePredictor.reset: y0 must be finite image coordinates, got {y0}")
        m, d = len(y0), len(self.p_prev)
        if self.M0 is not None and self.M0.shape != (m, d):
            raise ValueError(f"FramePredictor: M0 must have shape ({m}, {d}) for {m} image coordinates and a "
                             f"{d}-vector of tool points, got {self.M0.shape}")
        self.y_anchor = y0
        self.disp = np.zeros(d)        # p(t) − p_k
        self.disp_valid = np.zeros(d)  # p(t) − p at the last complete frame
        self.y_valid = y0.copy()
        self.pending = np.zeros(m)     # frame correction not yet applied (blend_time > 0)
        self.M = np.zeros((m, d)) if self.M0 is None else self.M0.copy()
        self.updates = 0
        self.P_valid = np.tile(self.p_prev, (m, 1))  # p at each coordinate's last sighting
        self._partial = False  # a partial frame since the last complete one

    def propagate(self, q: np.ndarray) -> None:
        """One encoder sample."""
        if self.blend_time > 0:
            step = self._blend * self.pending
            self.y_anchor += step
            self.pending -= step
        p = np.array(self.point(q), dtype=float)  # a copy: the callable may hand out its own buffer
        dp = p - self.p_prev
        self.disp += dp
        self.disp_valid += dp
        self.p_prev = p

    def predict(self) -> np.ndarray:
        """The predicted image point now (px)."""
        return self.y_anchor + self.M.dot(self.disp)

    def correct(self, y: np.ndarray, visible: np.ndarray) -> None:
        """A frame: ``y`` (px, NaN allowed where not ``visible``) and a per-coordinate mask."""
        pred = self.predict()
        if visible.all() and not self._partial:
            dp = self.disp_valid
            n2 = float(dp @ dp)
            if n2 > 0 and math.sqrt(n2) >= self.min_step:
                dy = y - self.y_valid
                self.M += self.gain * np.outer(dy - self.M @ dp, dp) / n2  # Broyden
                self.updates += 1
            self.y_valid = y.copy()
            self.disp_valid = np.zeros_like(dp)
            self.P_valid[:] = self.p_prev
        elif visible.any():
            self._rows(y, visible)
            if visible.all():
                self._partial = False
                self.disp_valid = np.zeros_like(self.disp_valid)
        if self.blend_time > 0:  # no jump: the correction enters over ~blend_time
            self.pending = np.where(visible, y - pred + self.pending, self.pending)
            self.y_anchor = pred
        else:
            self.y_anchor = np.where(visible, y, pred)
            self.pending = np.zeros_like(self.pending)
        self.disp = np.zeros_like(self.disp)

    def _rows(self, y: np.ndarray, visible: np.ndarray) -> None:
        """Broyden row by row for the visible coordinates, each over the displacement since its
        own last sighting."""
        self._partial = True
        rows = np.flatnonzero(visible)
        dp = self.p_prev - self.P_valid[rows]  # (r, d)
        n2 = np.einsum("ij,ij->i", dp, dp)
        ok = (n2 > 0) & (np.sqrt(n2) >= self.min_step)
        if ok.any():
            r, dp, n2 = rows[ok], dp[ok], n2[ok]
            resid = (y[r] - self.y_valid[r]) - np.einsum("ij,ij->i", self.M[r], dp)
            self.M[r] += self.gain * resid[:, None] * dp / n2[:, None]
            self.updates += 1
        self.y_valid = self.y_valid.copy()
        self.y_valid[rows] = y[rows]
        self.P_valid[rows] = self.p_prev

    def get_state(self) -> np.ndarray:
        """[y_anchor (m), p − p_k (d), p_prev (d), pending (m)]: the states of the linearised
        prediction (M̂ frozen)."""
        return np.concatenate([self.y_anchor, self.disp, self.p_prev, self.pending])

    def set_state(self, state) -> None:
        state = np.asarray(state, dtype=float)
        m, d = len(self.y_anchor), len(self.disp)
        self.y_anchor, self.disp = state[:m].copy(), state[m:m + d].copy()
        self.p_prev, self.pending = state[m + d:m + 2 * d].copy(), state[m + 2 * d:].copy()

    @property
    def state_size(self) -> int:
        return 2 * (len(self.y_anchor) + len(self.disp))
