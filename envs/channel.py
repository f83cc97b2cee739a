"""What stands between the cameras and the controller: pixel noise, dropped frames and latency
(``VisualServo-v0``'s ``pixel_noise_px``, ``drop_prob``, ``latency_frames``; the servo benchmark's
measurement families). With every setting at zero it passes frames through untouched.

Per frame: a dropped frame (probability ``drop_prob``) sees nothing in either camera; a seen
coordinate gets Gaussian noise of ``pixel_noise_px`` (σ, px); and the controller receives the frame
taken ``latency_frames`` frames earlier. The episode's first frame — the one a controller
initialises from at reset — is never dropped, and the frames "taken" before it are copies of it
(the arm is at rest before the episode starts), so latency delays the motion and nothing else.
Seeded from the environment's generator at every reset, so episodes stay reproducible.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from mjmanip.util.checks import number

__all__ = ["ImageChannel"]


class ImageChannel:
    """Noise, drops and latency on per-camera frames ``(uv (2, 2), seen (2,))``."""

    def __init__(self, *, pixel_noise_px: float = 0.0, drop_prob: float = 0.0, latency_frames: int = 0) -> None:
        self.pixel_noise_px = number(pixel_noise_px, "pixel_noise_px", nonneg=True, what="a standard deviation in px >= 0")
        self.drop_prob = number(drop_prob, "drop_prob", nonneg=True, maximum=1.0, what="a probability in [0, 1]")
        self.latency_frames = number(latency_frames, "latency_frames", integer=True, minimum=0,
                                     what="a whole number of frames >= 0")
        self.rng = np.random.default_rng(0)
        self._queue: deque = deque()
        self._first = True
        self.dropped = 0

    @property
    def active(self) -> bool:
        return bool(self.pixel_noise_px or self.drop_prob or self.latency_frames)

    def reset(self, rng: np.random.Generator) -> None:
        """A new episode: a fresh generator drawn from ``rng``, an empty latency queue."""
        self.rng = np.random.default_rng(int(rng.integers(2**63 - 1)))
        self._queue.clear()
        self._first = True
        self.dropped = 0

    def __call__(self, uv: np.ndarray, seen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        uv, seen = np.array(uv, float), np.array(seen, bool)
        if not self.active:
            return uv, seen
        first, self._first = self._first, False
        if self.drop_prob and self.rng.random() < self.drop_prob and not first:
            self.dropped += 1
            seen[:] = False
        if self.pixel_noise_px:
            uv = uv + self.rng.normal(0.0, self.pixel_noise_px, uv.shape)
        uv = np.where(seen[:, None], uv, np.nan)
        if first:  # the frames before the episode: the same rest pose
            self._queue.extend((uv.copy(), seen.copy()) for _ in range(self.latency_frames))
        self._queue.append((uv, seen))
        return self._queue.popleft()
