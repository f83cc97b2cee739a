"""Observers of the servo loop (:class:`~mjmanip.servo.protocols.LoopObserver`): they watch a run
without changing it."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["VideoObserver"]


class VideoObserver:
    """Both camera views with the measured and the desired image points, ``fps`` frames per
    simulated second, into a :class:`~mjmanip.vision.video.SideBySideVideo` (a rendered sensor's
    frames). The desired point is the law's y_d: the thesis' (y1, y2, y3) drawn as (y1, y2) in
    camera one and (y'1, y3) in camera two, or each marker's (u, v) for stacked features."""

    renders = True

    def __init__(self, video, fps: float = 10.0) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"VideoObserver: fps must be a finite number > 0, got {fps!r}")
        self.video, self.fps = video, float(fps)
        self._next = 0.0

    def start(self, loop, t0: float) -> None:
        self._next = float(t0)

    def after_step(self, loop, t: float) -> None:
        if t >= self._next - 1e-9:
            self._frame(loop, t)
            self._next += 1.0 / self.fps

    def _frame(self, loop, t: float) -> None:
        sensor = loop.sensor
        frames = sensor.render(loop.data)
        yd = getattr(loop.servo.law, "y_d", None)
        feats = sensor.features
        if feats.style == "stacked":
            desired = None
            if yd is not None and len(yd) == feats.m:  # y_d per camera and marker, (u, v)
                desired = [np.full((feats.k, 2), np.nan) for _ in range(feats.c)]
                for i, (c, j, a) in enumerate(feats.source):
                    desired[c][j, a] = yd[i]
            self.video.add(frames, t, measurements=sensor.last_markers, desired=desired)
            return
        ms = sensor.last
        u2 = math.nan  # camera two's column of the desired point: where the marker is seen (y'1)
        if ms is not None and np.isfinite(ms[1].centroid[0]):
            u2 = float(ms[1].centroid[0])
        elif loop.truth is not None:
            u2 = loop.truth.true_y(loop.data)[1]
        desired = None if yd is None or len(yd) < 3 else [(yd[0], yd[1]), (u2, yd[2])]
        self.video.add(frames, t, measurements=ms, desired=desired)
