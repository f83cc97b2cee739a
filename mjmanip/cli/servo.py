"""``mjmanip servo``: the vision thesis' experiments on the CRS A465 (:mod:`mjmanip.servo.experiments`),
from the thesis' start or a custom one, to its goal or a custom one — every option for every start."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..control.sampling import SAMPLINGS
from ..servo.experiments import ServoConfig, run_servo
from ..servo.figures import write_outputs
from ..util.jsonio import dumps
from ..util.progress import advance, progress_bar
from .common import CliError, add_json, add_measurement, finite_float, positive_float, say_for

__all__ = ["add_parser", "cmd_servo", "servo_outcome"]


def cmd_servo(args: argparse.Namespace) -> dict:
    say = say_for(args)
    if args.test is None and args.goal is None and args.start is None:
        raise CliError("--test: give --test one|two, or a custom --goal Y1 Y2 Y3 (px) and/or --start Q1 Q2 Q3 (rad)")
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise CliError(f"--seconds: must be a positive number, got {args.seconds}")
    test = args.test or "one"
    theta1 = None if args.theta1 is None else math.radians(args.theta1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    kw = {} if args.goal is None else {"y_goal": tuple(args.goal)}
    if args.start is not None:
        kw["q_start"] = tuple(args.start)
    try:
        cfg = ServoConfig(test=test, sampling=args.sampling, output=args.output,
                          measurement=args.measurement, seconds=args.seconds,
                          control_period=args.control_period, boundary_layer=args.boundary_layer,
                          theta1=theta1, pixel_noise_px=args.pixel_noise, **kw)
    except ValueError as exc:
        raise CliError(str(exc).replace("ServoConfig: ", "--").replace("y_goal", "goal").replace("q_start", "start").replace("pixel_noise_px", "pixel-noise")) from None
    video = None if (args.measurement != "rendered" or args.no_video) else out / "cameras.mp4"
    bar = progress_bar(args.seconds, f"servo test {test}", unit="sim s", enabled=not args.no_progress)
    result = run_servo(cfg, video=video, video_fps=args.video_fps, progress=lambda t: advance(bar, t))
    bar.close()
    path = write_outputs(result, out)
    s = result.summary
    keys = ("final_error_px", "final_tracking_error_px", "settling_time_s", "overshoot_px", "peak_voltage_v",
            "diverged", "sim_time_s", "wall_time_s")
    say(dumps({k: s[k] for k in keys}, indent=None))
    if s.get("message"):
        say(s["message"])
    say(f"wrote {path}" + (f" and {video}" if video else ""))
    return s


def servo_outcome(summary: dict) -> str | None:
    """Why a servo run is incomplete (for exit status 3), or None: the loop stopped (a safety stop:
    ``diverged``, ``stop_reason``) before its goal. A run that used its ``--seconds`` without settling
    is a result (its final error says how far it got), not a failure."""
    if not (summary.get("diverged") or summary.get("stop_reason")):
        return None
    err = summary.get("final_error_px")
    at = "" if err is None else f"; final error {err:.3g} px"
    return f"stopped before the goal: {summary.get('stop_reason') or 'diverged'}{at}"


def add_parser(sub) -> None:
    s = sub.add_parser("servo", help="the vision thesis' experiments on the CRS A465 (or a custom goal/start)")
    s.add_argument("--test", choices=("one", "two"), default=None, help="thesis test (camera-one angle 0 / 22.5°)")
    s.add_argument("--goal", type=finite_float, nargs=3, metavar=("Y1", "Y2", "Y3"), help="custom goal, px")
    s.add_argument("--start", type=finite_float, nargs=3, metavar=("Q1", "Q2", "Q3"), help="custom start, rad")
    s.add_argument("--sampling", choices=tuple(SAMPLINGS), default="continuous",
                   help="camera and controller sampling: continuous (every step, default), thesis (45 ms "
                        "frames, 50 ms law) or multirate (45 ms frames, 1 kHz law with encoder prediction)")
    s.add_argument("--output", choices=("torque", "volts"), default="torque",
                   help="read the law's output as torque (÷16.95 → volts, default) or as volts")
    add_measurement(s, default="rendered")
    s.add_argument("--seconds", type=positive_float, default=20.0, help="simulated time (s)")
    s.add_argument("--control-period", type=positive_float, default=None, help="controller period override (s)")
    s.add_argument("--boundary-layer", type=float, default=0.0, help="sgn boundary layer (px/s)")
    s.add_argument("--theta1", type=finite_float, default=None, help="physical camera-one angle, degrees")
    s.add_argument("--pixel-noise", type=float, default=0.0,
                   help="Gaussian noise σ on each seen image coordinate, px (the frame channel's pixel_noise_px)")
    s.add_argument("--no-video", action="store_true", help="skip the MP4 of the camera views (rendered measurement)")
    s.add_argument("--video-fps", type=positive_float, default=10.0,
                   help="frames per simulated second of the video (default 10)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar on standard error")
    s.add_argument("--out", required=True, help="output folder (summary.json, figures, the video)")
    add_json(s)
    s.set_defaults(func=cmd_servo, outcome=servo_outcome)
