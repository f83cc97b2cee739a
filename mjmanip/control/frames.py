"""The latest camera frame as a controller holds it between frames.

:class:`LatestFrame` is the one holder of the image point a sampled law, an environment's external
control and an environment's observation see: each coordinate keeps the value and the time of its
last sighting (a zero-order hold per coordinate [V §3.4]), and :meth:`LatestFrame.lost_time` is how
long the least recently seen coordinate has been out of sight.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["LatestFrame"]


class LatestFrame:
    """Held coordinates and their last sightings, for ``m`` image coordinates.

    ``reset(y0, t0)`` starts from the first frame (a non-finite coordinate is held as 0 until it is
    seen); ``update(t, y, visible)`` takes a frame, ``visible`` one flag for every coordinate or one
    per coordinate, and a coordinate is taken only where it is visible and finite. The values are
    Python floats inside: a few coordinates a frame cost less than numpy's per-call overhead on the
    environments' step.
    """

    __slots__ = ("_held", "_seen", "seen_min", "frames")

    def __init__(self, m: int) -> None:
        if not (isinstance(m, int) and m >= 1):
            raise ValueError(f"LatestFrame: m must be an integer >= 1 (image coordinates), got {m!r}")
        self._held = [0.0] * m
        self._seen = [0.0] * m
        self.seen_min = 0.0  # min(_seen), kept as frames arrive
        self.frames = 0

    def __len__(self) -> int:
        return len(self._held)

    def reset(self, y0, t0: float = 0.0) -> None:
        y0 = np.asarray(y0, dtype=float)
        if y0.shape != (len(self._held),):
            raise ValueError(f"LatestFrame.reset: y0 must have shape ({len(self._held)},), got {y0.shape}")
        self._held = np.where(np.isfinite(y0), y0, 0.0).tolist()
        self._seen = [float(t0)] * len(self._held)  # "lost" counts from the start
        self.seen_min = float(t0)
        self.frames = 1

    def update(self, t: float, y, visible) -> None:
        yl = y.tolist() if isinstance(y, np.ndarray) else list(map(float, y))
        if len(yl) != len(self._held):
            raise ValueError(f"LatestFrame.update: y must have {len(self._held)} coordinates, got {len(yl)}")
        if isinstance(visible, np.ndarray) and visible.ndim:  # one flag per coordinate (what the sensors give)
            vl = visible.tolist()
        elif isinstance(visible, (list, tuple)):
            vl = list(map(bool, visible))
        else:  # one flag for every coordinate
            vl = [bool(visible)] * len(yl)
        t = float(t)
        if all(vl) and all(map(math.isfinite, yl)):  # every coordinate seen
            self._held, self._seen, self.seen_min = yl, [t] * len(yl), t
        else:
            held, seen = self._held, self._seen
            for i, (yi, vi) in enumerate(zip(yl, vl)):
                if vi and math.isfinite(yi):
                    held[i] = yi
                    seen[i] = t
            self.seen_min = min(seen)
        self.frames += 1

    @property
    def held(self) -> np.ndarray:
        """The image point held from each coordinate's last sighting."""
        return np.array(self._held)

    @held.setter
    def held(self, y) -> None:  # a restored state (linearisation), not a frame
        self._held = np.asarray(y, dtype=float).reshape(len(self._held)).tolist()

    @property
    def values(self) -> tuple[float, ...]:
        """The held values as Python floats (the environments' per-step reads, without numpy)."""
        return tuple(self._held)

    @property
    def last_seen(self) -> np.ndarray:
        """Time of each coordinate's last sighting, s."""
        return np.array(self._seen)

    @last_seen.setter
    def last_seen(self, times) -> None:
        self._seen = np.asarray(times, dtype=float).reshape(len(self._seen)).tolist()
        self.seen_min = min(self._seen)

    def lost_time(self, t: float) -> float:
        """How long (s) the least recently seen coordinate has not been seen at time ``t``."""
        return float(t) - self.seen_min
