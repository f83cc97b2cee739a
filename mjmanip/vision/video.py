"""Side-by-side camera views with OpenCV overlays: PNG snapshots and MP4 video (imageio-ffmpeg).

Overlays (drawn after scaling, so they stay crisp): the current centroid of each camera (green
cross, one per marker; red text with the reason when a marker is not visible), the desired image
points (yellow circles) and the trail of past visible centroids (cyan). Points are continuous image coordinates
(:mod:`mjmanip.vision.cameras`); OpenCV draws at pixel-centre indices, hence the ``− 0.5``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from .segmentation import Measurement

__all__ = ["compose", "snapshot", "SideBySideVideo"]

_SHIFT = 4  # OpenCV fixed-point bits: sub-pixel drawing
_GREEN, _YELLOW, _CYAN, _RED, _WHITE = (40, 230, 40), (255, 220, 0), (0, 220, 255), (255, 60, 60), (255, 255, 255)
_BACKGROUND = (24, 24, 24)


def _pt(uv, scale: float) -> tuple[int, int]:
    return (int(round((uv[0] * scale - 0.5) * (1 << _SHIFT))), int(round((uv[1] * scale - 0.5) * (1 << _SHIFT))))


def _check_frames(frames: Sequence[np.ndarray]) -> None:
    if len(frames) == 0:
        raise ValueError("frames must contain at least one RGB image, got none")
    for i, f in enumerate(frames):
        if not (isinstance(f, np.ndarray) and f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3):
            raise ValueError(
                f"frames[{i}] must be an RGB uint8 array (H, W, 3), got shape {getattr(f, 'shape', None)} "
                f"dtype {getattr(f, 'dtype', None)}"
            )


def _text(img: np.ndarray, text: str, org: tuple[int, int], font: float, colour, thick: int) -> None:
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, font, thick)
    x, y = org
    roi = img[max(y - h - 4, 0):y + base + 2, max(x - 4, 0):x + w + 4]
    roi[:] = (roi * 0.35).astype(np.uint8)  # darken behind the text so it reads on any background
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, font, colour, thick, cv2.LINE_AA)


def _overlay(img: np.ndarray, scale: float, *, measurement, desired, trail, label: str | None) -> None:
    one = 1 << _SHIFT
    thick = max(1, int(round(1.5 * scale + 0.5)))
    ring = max(6, int(round(36 * scale)))  # desired-point circle radius: clear of the marker
    arm_in, arm_out = max(4, int(round(28 * scale))), max(8, int(round(60 * scale)))  # cross with a gap
    font = 0.35 + 0.6 * scale
    if trail is not None and len(trail) > 1:
        pts = np.array([_pt(p, scale) for p in trail], np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [pts], False, _CYAN, thick, cv2.LINE_AA, _SHIFT)
    if desired is not None:
        for d in np.atleast_2d(np.asarray(desired, dtype=float)):  # one (u, v) per marker
            if np.all(np.isfinite(d)):
                cv2.circle(img, _pt(d, scale), ring * one, _YELLOW, thick, cv2.LINE_AA, _SHIFT)
    line_h = int(28 * font) + 6
    if label:
        _text(img, label, (8, line_h), font, _WHITE, 1)
    if measurement is None:
        return
    ms = list(measurement) if isinstance(measurement, (list, tuple)) else [measurement]
    for m in ms:
        if m is not None and m.visible:
            u, v = _pt(m.centroid, scale)
            for du, dv in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                cv2.line(img, (u + du * arm_in * one, v + dv * arm_in * one),
                         (u + du * arm_out * one, v + dv * arm_out * one), _GREEN, thick, cv2.LINE_AA, _SHIFT)
    hidden = [(j, m) for j, m in enumerate(ms) if m is not None and not m.visible]
    if len(ms) == 1:
        m = ms[0]
        text = (f"centroid ({m.centroid[0]:.2f}, {m.centroid[1]:.2f}) px" if m.visible
                else f"not visible: {m.reason}")
    elif not hidden:
        text = f"{len(ms)} markers visible"
    else:
        j, m = hidden[0]
        text = f"{len(ms) - len(hidden)}/{len(ms)} visible; marker {j + 1}: {m.reason}"
    _text(img, text, (8, 2 * line_h), font, _RED if hidden else _GREEN, 1)


def compose(
    frames: Sequence[np.ndarray],
    *,
    scale: float = 0.5,
    measurements: Sequence[Measurement | None] | None = None,
    desired: Sequence | None = None,
    trails: Sequence | None = None,
    labels: Sequence[str] | None = None,
    gap: int = 8,
) -> np.ndarray:
    """The frames side by side (RGB uint8), each scaled by ``scale``, with overlays.

    ``measurements`` (a Measurement, or one per marker), ``desired`` ((u, v), or (k, 2) for k
    markers), ``trails`` ((k, 2) points) and ``labels`` are optional and, when given, one entry (or
    None) per frame.
    """
    _check_frames(frames)
    if not (np.isfinite(scale) and 0 < scale <= 4):
        raise ValueError(f"compose: scale must be in (0, 4], got {scale}")
    n = len(frames)
    for key, seq in (("measurements", measurements), ("desired", desired), ("trails", trails), ("labels", labels)):
        if seq is not None and len(seq) != n:
            raise ValueError(f"compose: {key} must have one entry per frame ({n}), got {len(seq)}")
    tiles = []
    for i, f in enumerate(frames):
        h, w = f.shape[:2]
        size = (max(1, int(round(w * scale))), max(1, int(round(h * scale))))
        interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
        tile = np.ascontiguousarray(cv2.resize(f, size, interpolation=interp))
        _overlay(tile, scale,
                 measurement=None if measurements is None else measurements[i],
                 desired=None if desired is None else desired[i],
                 trail=None if trails is None else trails[i],
                 label=None if labels is None else labels[i])
        tiles.append(tile)
    H = max(t.shape[0] for t in tiles)
    parts = []
    for i, t in enumerate(tiles):
        if i:
            parts.append(np.full((H, gap, 3), _BACKGROUND, np.uint8))
        parts.append(cv2.copyMakeBorder(t, 0, H - t.shape[0], 0, 0, cv2.BORDER_CONSTANT, value=_BACKGROUND))
    return np.hstack(parts)


def snapshot(path: str | Path, frames: Sequence[np.ndarray], **compose_kwargs) -> Path:
    """Write :func:`compose` of ``frames`` to a PNG file (parent folders created); returns the path."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"snapshot: path must end in .png, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    img = compose(frames, **compose_kwargs)
    if not cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise OSError(f"snapshot: could not write {path}")
    return path


class SideBySideVideo:
    """MP4 (H.264) writer of the camera views side by side, timed by simulation time.

    Parameters
    ----------
    path : output ``.mp4`` file (parent folders created).
    fps : video frame rate. ``None``: from simulation time, 1 / (time between the first two
        frames added). Each added frame fills the video slots up to its simulation time (so the
        video plays in real time whatever the rate of :meth:`add`); frames arriving faster than
        ``fps`` are dropped.
    scale, labels : as :func:`compose`.
    trail_length : number of past visible centroids drawn per camera.
    quality : imageio-ffmpeg quality, 0–10.
    """

    def __init__(self, path: str | Path, *, fps: float | None = None, scale: float = 0.5,
                 labels: Sequence[str] | None = None, trail_length: int = 300, quality: int = 7) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ValueError(f"SideBySideVideo: path must end in .mp4, got {str(path)!r}")
        if fps is not None and not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"SideBySideVideo: fps must be a positive frame rate or None, got {fps}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = None if fps is None else float(fps)
        self.scale, self.labels, self.trail_length, self.quality = scale, labels, int(trail_length), int(quality)
        self.frames_written = 0
        self._writer = None
        self._t0: float | None = None
        self._pending: tuple[np.ndarray, float] | None = None
        self._trails: list[list] | None = None
        self._size: tuple[int, int] | None = None
        self._closed = False
        self._hold: bytes | None = None
        self._last = -np.inf

    def _open(self, img: np.ndarray) -> None:
        import imageio_ffmpeg

        h, w = img.shape[:2]
        self._size = (w + (-w) % 16, h + (-h) % 16)  # H.264 wants multiples of 16: pad, don't rescale
        self._writer = imageio_ffmpeg.write_frames(str(self.path), self._size, fps=self.fps, quality=self.quality,
                                                   codec="libx264", macro_block_size=16)
        self._writer.send(None)

    def _emit(self, img: np.ndarray, t: float) -> None:
        if self._writer is None:
            self._open(img)
        w, h = self._size
        img = cv2.copyMakeBorder(img, 0, h - img.shape[0], 0, w - img.shape[1], cv2.BORDER_CONSTANT, value=_BACKGROUND)
        slot = int(round((t - self._t0) * self.fps))
        buf = np.ascontiguousarray(img).tobytes()
        # the last frame holds until this one's simulation time; a frame whose slot is already
        # written is dropped (it still becomes the frame that holds)
        while self._hold is not None and self.frames_written < slot:
            self._writer.send(self._hold)
            self.frames_written += 1
        if self.frames_written == slot:
            self._writer.send(buf)
            self.frames_written += 1
        self._hold = buf

    def add(self, frames: Sequence[np.ndarray], time: float, *, measurements: Sequence | None = None,
            desired: Sequence | None = None) -> None:
        """Add the camera frames rendered at simulation ``time`` (s, non-decreasing)."""
        if self._closed:
            raise RuntimeError(f"SideBySideVideo({self.path}) is closed")
        _check_frames(frames)
        time = float(time)
        if not np.isfinite(time):
            raise ValueError(f"SideBySideVideo.add: time must be a finite simulation time, got {time}")
        if self._t0 is None:
            self._t0 = time
        elif time < self._last:
            raise ValueError(f"SideBySideVideo.add: time must not decrease, got {time} after {self._last}")
        self._last = time
        if self._trails is None:
            self._trails = [[] for _ in frames]
        if measurements is not None:
            for tr, m in zip(self._trails, measurements):
                m = m[0] if isinstance(m, (list, tuple)) else m  # the trail follows the first marker
                if m is not None and m.visible:
                    tr.append(np.array(m.centroid))
                    del tr[:-self.trail_length]
        img = compose(frames, scale=self.scale, measurements=measurements, desired=desired,
                      trails=[list(t) for t in self._trails], labels=self._labels(len(frames), time))
        if self.fps is None:
            if self._pending is None:
                self._pending = (img, time)
                return
            dt = time - self._pending[1]
            if dt <= 0:
                return
            self.fps = 1.0 / dt
        if self._pending is not None:
            self._emit(*self._pending)
            self._pending = None
        self._emit(img, time)

    def _labels(self, n: int, t: float) -> list[str]:
        base = list(self.labels) if self.labels is not None else [f"camera {i + 1}" for i in range(n)]
        return [f"{b}   t = {t:.2f} s" for b in base]

    @property
    def duration(self) -> float:
        """Length of the video written so far, s."""
        return 0.0 if not self.fps else self.frames_written / self.fps

    def close(self) -> None:
        """Finish the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._pending is not None:
            self.fps = self.fps or 22.0
            self._emit(*self._pending)
            self._pending = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> "SideBySideVideo":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
