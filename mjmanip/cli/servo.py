"""``mjmanip servo``: the vision thesis' experiments on the CRS A465 (:mod:`mjmanip.servo.experiments`),
or a custom goal or start (the pipeline's loop, :func:`mjmanip.plant.servo_waypoints`)."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ..control.gains import THESIS_Y_GOAL
from ..control.sampling import SAMPLINGS
from ..plant import crs_experiment, servo_waypoints
from ..servo.experiments import ServoConfig, run_servo
from ..servo.figures import write_outputs
from ..util.jsonio import dumps, write_json
from ..util.progress import advance, progress_bar
from .common import CliError, add_json, add_measurement, finite_float, positive_float, say_for

__all__ = ["add_parser", "cmd_servo"]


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
    if args.start is not None:
        return _servo_from_start(args, test, theta1, say)
    kw = {} if args.goal is None else {"y_goal": tuple(args.goal)}
    try:
        cfg = ServoConfig(test=test, sampling=args.sampling, output=args.output,
                          measurement=args.measurement, seconds=args.seconds,
                          control_period=args.control_period, boundary_layer=args.boundary_layer,
                          theta1=theta1, noise_px=args.noise, **kw)
    except ValueError as exc:
        raise CliError(str(exc).replace("ServoConfig: ", "--").replace("y_goal", "goal")) from None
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


def _servo_from_start(args, test: str, theta1: float | None, say) -> dict:
    """A custom start (and goal) on the CRS A465: the pipeline's loop with the thesis law (n = 3:
    exactly [V 3.1]), the thesis gains and the Table 4.3 cameras."""
    if args.sampling == "thesis" or args.output != "torque" or args.control_period or args.boundary_layer or args.noise:
        raise CliError("--start: a custom start runs the pipeline's loop, which supports --sampling continuous|multirate "
                       "with the torque reading only (no --control-period, --boundary-layer, --noise)")
    goal = tuple(args.goal) if args.goal is not None else THESIS_Y_GOAL
    try:
        setup = crs_experiment(args.start, goal, theta1=theta1 if theta1 is not None else (0.0 if test == "one" else math.radians(22.5)))
    except ValueError as exc:
        raise CliError(f"--start/--goal: {exc}") from None
    video = None if (args.measurement != "rendered" or args.no_video) else Path(args.out) / "cameras.mp4"
    bar = progress_bar(args.seconds, "servo", unit="sim s", enabled=not args.no_progress)
    run = servo_waypoints(setup, measurement=args.measurement, sampling=args.sampling, time_limit_s=args.seconds,
                          hold_s=args.seconds, video=video, video_fps=args.video_fps, progress=bar)
    bar.close()
    w = run.waypoints[0].__dict__ if run.waypoints else {}
    result = {"start_rad": list(args.start), "goal_px": list(goal), "start_px": setup.goals_px[0].tolist(),
              "goal_point_m": setup.waypoints[1].tolist(), **w, "summary": run.summary}
    path = write_json(Path(args.out) / "summary.json", result, indent=2)
    np.savez_compressed(Path(args.out) / "log.npz", **run.log)
    say(dumps({k: result.get(k) for k in ("final_error_px", "cartesian_error_m", "overshoot_px", "peak_control")},
              indent=None))
    say(f"wrote {path}")
    return result


def add_parser(sub) -> None:
    s = sub.add_parser("servo", help="the vision thesis' experiments on the CRS A465 (or a custom goal/start)")
    s.add_argument("--test", choices=("one", "two"), default=None, help="thesis test (camera-one angle 0 / 22.5°)")
    s.add_argument("--goal", type=finite_float, nargs=3, metavar=("Y1", "Y2", "Y3"), help="custom goal, px")
    s.add_argument("--start", type=finite_float, nargs=3, metavar=("Q1", "Q2", "Q3"), help="custom start, rad")
    s.add_argument("--sampling", choices=tuple(SAMPLINGS), default="continuous")
    s.add_argument("--output", choices=("torque", "volts"), default="torque",
                   help="read the law's output as torque (÷16.95 → volts, default) or as volts")
    add_measurement(s, default="rendered")
    s.add_argument("--seconds", type=positive_float, default=20.0, help="simulated time (s)")
    s.add_argument("--control-period", type=positive_float, default=None, help="controller period override (s)")
    s.add_argument("--boundary-layer", type=float, default=0.0, help="sgn boundary layer (px/s)")
    s.add_argument("--theta1", type=finite_float, default=None, help="physical camera-one angle, degrees")
    s.add_argument("--noise", type=float, default=0.0, help="pixel noise std (px)")
    s.add_argument("--no-video", action="store_true")
    s.add_argument("--video-fps", type=positive_float, default=10.0)
    s.add_argument("--no-progress", action="store_true")
    s.add_argument("--out", required=True)
    add_json(s)
    s.set_defaults(func=cmd_servo)
