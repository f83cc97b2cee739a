"""What stands between the cameras and the controller: pixel noise, dropped frames, latency and a
camera blackout — one channel for the environments (``VisualServo-v0``'s ``pixel_noise_px``,
``drop_prob``, ``latency_frames``), the servo benchmark's measurement families and the thesis
experiments (:class:`~mjmanip.servo.experiments.ServoConfig`). With every setting at zero it passes
frames through untouched.

Per frame: a dropped frame (probability ``drop_prob``) sees nothing in any camera; a camera in its
blackout ``(camera, t_start, t_end)`` sees nothing for t in [t_start, t_end); a seen coordinate
gets Gaussian noise of ``pixel_noise_px`` (σ, px); and the controller receives the frame taken
``latency_frames`` frames earlier. The first frame after :meth:`FrameChannel.reset` — the one a
controller initialises from — is never dropped, and the frames "taken" before it are copies of it
(the arm is at rest before the start), so latency delays the motion and nothing else.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..util.checks import number

__all__ = ["FrameChannel"]


class FrameChannel:
    """Noise, drops, latency and a blackout on per-camera frames ``(uv (c, …, 2), seen (c, …))``.

    ``seed`` seeds the generator until :meth:`reset` draws a fresh one from another generator
    (an environment's, so that episodes stay reproducible)."""

    def __init__(self, *, pixel_noise_px: float = 0.0, drop_prob: float = 0.0, latency_frames: int = 0,
                 blackout: tuple | None = None, seed: int = 0) -> None:
        self.pixel_noise_px = number(pixel_noise_px, "pixel_noise_px", nonneg=True, what="a standard deviation in px >= 0")
        self.drop_prob = number(drop_prob, "drop_prob", nonneg=True, maximum=1.0, what="a probability in [0, 1]")
        self.latency_frames = number(latency_frames, "latency_frames", integer=True, minimum=0,
                                     what="a whole number of frames >= 0")
        if blackout is not None:
            ok = (isinstance(blackout, (tuple, list)) and len(blackout) == 3 and isinstance(blackout[0], int)
                  and blackout[0] >= 0 and all(isinstance(v, (int, float)) and math.isfinite(v) for v in blackout[1:])
                  and blackout[1] < blackout[2])
            if not ok:
                raise ValueError(f"blackout must be (camera index >= 0, t_start, t_end) with t_start < t_end, "
                                 f"got {blackout!r}")
            blackout = (int(blackout[0]), float(blackout[1]), float(blackout[2]))
        self.blackout = blackout
        self.rng = np.random.default_rng(seed)
        self._queue: deque = deque()
        self._first = True
        self.dropped = 0

    @property
    def active(self) -> bool:
        return bool(self.pixel_noise_px or self.drop_prob or self.latency_frames or self.blackout)

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """A new run: a fresh generator drawn from ``rng`` (None: keep this one), an empty queue."""
        if rng is not None:
            self.rng = np.random.default_rng(int(rng.integers(2**63 - 1)))
        self._queue.clear()
        self._first = True
        self.dropped = 0

    def __call__(self, uv: np.ndarray, seen: np.ndarray, t: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The frame the controller receives for the frame ``(uv, seen)`` taken at time ``t``
        (``t`` needed only with a blackout); unseen coordinates are NaN."""
        uv, seen = np.array(uv, float), np.array(seen, bool)
        if not self.active:
            return uv, seen
        first, self._first = self._first, False
        if self.drop_prob and self.rng.random() < self.drop_prob and not first:
            self.dropped += 1
            seen[:] = False
        if self.blackout is not None:
            cam, t0, t1 = self.blackout
            if t is None:
                raise ValueError("FrameChannel: a blackout needs the frame's time t")
            if cam >= len(seen):
                raise ValueError(f"FrameChannel: blackout camera {cam} does not exist (the frames have {len(seen)} "
                                 f"cameras, 0 … {len(seen) - 1})")
            if t0 <= t < t1:
                seen[cam] = False
        if self.pixel_noise_px:
            uv = uv + self.rng.normal(0.0, self.pixel_noise_px, uv.shape)
        uv = np.where(seen[..., None], uv, np.nan)
        if first:  # the frames before the start: the same rest pose
            self._queue.extend((uv.copy(), seen.copy()) for _ in range(self.latency_frames))
        self._queue.append((uv, seen))
        return self._queue.popleft()
