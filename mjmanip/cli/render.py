"""``mjmanip render``: a snapshot and a motion video of a robot's two camera views
(:mod:`mjmanip.vision.views`).

    mjmanip render [ROBOT | FILE.toml] --out DIR [--theta1 22.5] [--resolution 2452x1026] [--no-video]

Writes DIR/views_home.png and DIR/views_motion.mp4.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from ..model.dh import DHRobot
from ..vision.cameras import THESIS_RESOLUTION
from ..vision.sensors import RigSensor
from ..vision.views import default_rig, render_motion, render_snapshot
from .common import CliError, add_json, robot_arg, say_for

__all__ = ["parse_resolution", "add_arguments", "check_arguments", "run", "add_parser", "cmd_render", "main"]


def parse_resolution(text: str) -> tuple[int, int]:
    """argparse type: ``WxH`` with positive integers."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"resolution must look like 2452x1026, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"resolution must be positive, got {text!r}")
    return w, h


def add_arguments(ap: argparse.ArgumentParser, *, robot_choices: Sequence[str] | None = None) -> None:
    """The options of ``mjmanip render`` / ``scripts/render_views.py``."""
    if robot_choices is not None:
        ap.add_argument("--robot", default="crs_a465", choices=sorted(robot_choices),
                        help="a predefined robot (default crs_a465)")
    ap.add_argument("--out", required=True, type=Path, help="output folder")
    ap.add_argument("--theta1", type=float, default=0.0, help="camera one's roll θ1, degrees (thesis: 0 or 22.5)")
    ap.add_argument("--resolution", type=parse_resolution, default=THESIS_RESOLUTION, help="WxH (default 2452x1026)")
    ap.add_argument("--seconds", type=float, default=4.0, help="length of the motion video, s")
    ap.add_argument("--fps", type=float, default=22.0, help="camera frame rate, frames per simulated second")
    ap.add_argument("--scale", type=float, default=0.5, help="scale of each view in the outputs")
    ap.add_argument("--no-video", action="store_true", help="only the snapshot")


def check_arguments(args) -> str | None:
    """Why the parsed options cannot run (naming the option), or None."""
    for name in ("seconds", "fps", "scale"):
        v = getattr(args, name)
        if not (np.isfinite(v) and v > 0):
            return f"--{name} must be a positive number, got {v}"
    if not np.isfinite(args.theta1):
        return f"--theta1 must be a finite angle in degrees, got {args.theta1}"
    return None


def run(robot: DHRobot, args, *, say=print) -> dict:
    """Render ``robot``'s views as the options say; returns a summary (paths, centroids, timings)."""
    q0 = np.array(robot.qhome)
    rig = default_rig(robot, np.deg2rad(args.theta1), tuple(args.resolution))
    model = rig.to_model(robot)
    data = mujoco.MjData(model)
    summary: dict = {"robot": robot.name, "cameras": [c.name for c in rig]}
    with RigSensor(model, rig) as sensor:
        say(str(sensor.info))
        desired = [c.project(robot.fk(q0)[:3, 3]) for c in rig]  # the initial image point
        png, meas = render_snapshot(sensor, model, data, rig, q0, Path(args.out) / "views_home.png",
                                    scale=args.scale, desired=desired)
        summary["snapshot"] = str(png)
        summary["centroids_px"] = [m.centroid.tolist() for m in meas]
        summary["visible"] = [bool(m.visible) for m in meas]
        say(f"wrote {png}: " + ", ".join(f"{m.camera} centroid ({m.centroid[0]:.3f}, {m.centroid[1]:.3f}) px"
                                         for m in meas))
        if not args.no_video:
            t_start = time.perf_counter()
            path = Path(args.out) / "views_motion.mp4"
            video = render_motion(sensor, model, data, q0, path, seconds=args.seconds, fps=args.fps,
                                  scale=args.scale, desired=desired, progress=not getattr(args, "no_progress", False))
            summary.update(video=str(path), video_frames=video.frames_written, video_fps=video.fps)
            say(f"wrote {path}: {video.frames_written} frames at {video.fps:g} fps "
                f"({video.duration:.2f} s) in {time.perf_counter() - t_start:.1f} s")
    return summary


def main(argv: list[str] | None = None) -> int:
    """``scripts/render_views.py``'s entry point (predefined robots by name)."""
    from ..model import robots

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_arguments(ap, robot_choices=robots.ROBOTS)
    args = ap.parse_args(argv)
    problem = check_arguments(args)
    if problem:
        ap.error(problem)
    run(robots.get(args.robot), args)
    return 0


def cmd_render(args: argparse.Namespace) -> dict:
    problem = check_arguments(args)
    if problem:
        raise CliError(problem)
    return run(robot_arg(args.robot), args, say=say_for(args))


def add_parser(sub) -> None:
    r = sub.add_parser("render", help="snapshot and video of a robot's two camera views")
    r.add_argument("robot", nargs="?", default="crs_a465", help="a predefined robot name or a robot file (default crs_a465)")
    add_arguments(r)
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_json(r)
    r.set_defaults(func=cmd_render)
