"""Both camera views of a robot: a PNG snapshot at its home pose and an MP4 of a scripted motion
(``mjmanip render``, ``scripts/render_views.py``).

    mjmanip render [ROBOT | FILE.toml] --out DIR [--theta1 22.5] [--resolution 2452x1026] [--no-video]

Writes DIR/views_home.png (both views side by side, measured centroid and the initial image point
overlaid) and DIR/views_motion.mp4 (a sinusoidal joint motion about home, measured at the thesis'
22 frames/s with region-of-interest tracking, trail overlaid). The CRS A465 gets the cameras of
[V Table 4.3]; other robots are given cameras by the placement rule of [V §3.2]
(:func:`mjmanip.vision.thesis_model.thesis_placement`).
"""
from __future__ import annotations

from typing import Sequence

import mujoco
import numpy as np

from ..model.dh import DHRobot
from ..util.progress import advance, progress_bar
from .cameras import THESIS_RESOLUTION, CameraRig
from .camera_sensor import RigSensor
from .thesis_model import thesis_placement
from .video import SideBySideVideo, snapshot

__all__ = ["LABELS", "default_rig", "render_snapshot", "render_motion"]

LABELS = ("camera one (y1, y2)", "camera two (y'1, y3)")


def default_rig(robot: DHRobot, theta1: float = 0.0, resolution: tuple[int, int] = THESIS_RESOLUTION) -> CameraRig:
    """The thesis rig of [V Table 4.3] for the CRS A465, else the placement rule at the robot's home."""
    if robot.name in ("crs_a465", "crs_a465_physical"):
        return CameraRig.thesis(theta1, resolution=resolution)
    return thesis_placement(robot, np.array(robot.qhome), theta1=theta1, resolution=resolution)


def render_snapshot(sensor: RigSensor, model: mujoco.MjModel, data: mujoco.MjData, rig: CameraRig, q, path,
                    *, scale: float = 0.5, desired: Sequence | None = None):
    """Render both views at ``q`` into the PNG ``path``; returns (path, measurements — per camera,
    one, or one per marker for a multi-marker sensor)."""
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    frames = sensor.render(data)
    meas = sensor.segment(data) if sensor.n_markers == 1 else sensor.segment_markers(data)
    if desired is None:
        desired = [c.project(data.site_xpos[model.site("ee").id]) for c in rig]
    png = snapshot(path, frames, scale=scale, measurements=meas, desired=desired, labels=LABELS)
    return png, meas


def render_motion(sensor: RigSensor, model: mujoco.MjModel, data: mujoco.MjData, q0, path, *, seconds: float = 4.0,
                  fps: float = 22.0, scale: float = 0.5, desired: Sequence | None = None,
                  progress: bool = True) -> SideBySideVideo:
    """An MP4 of a sinusoidal joint motion about ``q0`` (amplitudes 0.15/0.12/0.2 rad on the first
    three joints, the rest still), measured at ``fps`` with ROI tracking; returns the closed video."""
    n = int(round(seconds * fps))
    nj = len(q0)
    amp = np.zeros(nj)
    freq = np.zeros(nj)
    amp[:3], freq[:3] = np.array([0.15, 0.12, 0.2])[: min(3, nj)], np.array([0.25, 0.4, 0.5])[: min(3, nj)]
    data.qpos[:] = q0
    mujoco.mj_forward(model, data)
    predicted = [m.uv for m in sensor.segment(data)]
    bar = progress_bar(seconds, "render", unit="s", enabled=progress)
    with SideBySideVideo(path, fps=fps, scale=scale, labels=LABELS) as video:
        for k in range(n + 1):
            t = k / fps
            data.time = t
            data.qpos[:] = q0 + amp * np.sin(2 * np.pi * freq * t)
            mujoco.mj_forward(model, data)
            meas = sensor.segment(data, predicted)
            predicted = [m.uv if m.visible else p for m, p in zip(meas, predicted)]
            video.add(sensor.render(data), t, measurements=meas, desired=desired)
            advance(bar, t)
    bar.close()
    return video
