"""``mjmanip calibrate``: calibrate the rig's two cameras from rendered ChArUco boards
(:mod:`mjmanip.vision.calibrate`) and compare the estimate with the true rig.

    mjmanip calibrate --out DIR [--board 9x6] [--square-mm 35] [--poses 40] [--noise-px 0]
                      [--source rendered|closed-form] [--resolution 2452x1026]
                      [--perturb-mm 0] [--perturb-deg 0] [--focal-error 0] [--seed 0]

Writes DIR/<camera>.yaml (OpenCV FileStorage: camera_matrix, distortion_coefficients, R, t, rvec,
reprojection RMS, the errors against the true camera) and DIR/calibration.json (every camera's K,
dist, R, t, RMS and errors, and the settings). The board poses are planned on the nominal (thesis)
rig; ``--perturb-mm/--perturb-deg/--focal-error`` move, turn and rescale the true cameras first
(:func:`mjmanip.servobench.scenarios.perturbed_rig`), so the calibration must find them.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from ..util.jsonio import write_json
from .common import CliError, add_json, nonneg_int, say_for
from .render import parse_resolution

__all__ = ["add_parser", "cmd_calibrate", "parse_board"]


def parse_board(text: str) -> tuple[int, int]:
    """argparse type: ``COLSxROWS`` squares, each >= 3."""
    try:
        c, r = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"board must look like 9x6 (squares: columns x rows), got {text!r}") from None
    if c < 3 or r < 3:
        raise argparse.ArgumentTypeError(f"board needs at least 3 x 3 squares, got {text!r}")
    return c, r


def cmd_calibrate(args: argparse.Namespace) -> dict:
    from ..servobench.scenarios import perturbed_rig
    from ..vision.calibrate import Board, calibrate_rig, calibration_errors, write_opencv_yaml
    from ..vision.cameras import CameraRig

    say = say_for(args)
    for name in ("noise_px", "perturb_mm", "perturb_deg", "focal_error", "square_mm"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v >= 0) or (name == "square_mm" and v <= 0):
            raise CliError(f"--{name.replace('_', '-')} must be a finite number {'> 0' if name == 'square_mm' else '>= 0'}"
                           f", got {v}")
    if args.poses < 3:
        raise CliError(f"--poses must be at least 3 (cv2.calibrateCamera), got {args.poses}")
    try:
        board = Board(squares=args.board, square_m=args.square_mm / 1000.0, marker_m=0.75 * args.square_mm / 1000.0)
    except ValueError as exc:
        raise CliError(f"--board: {exc}") from None
    nominal = CameraRig.thesis(resolution=tuple(args.resolution))
    rng = np.random.default_rng(10_007 * args.seed + 3)
    truth = perturbed_rig(nominal, args.perturb_mm / 1000.0, args.perturb_deg, args.focal_error, rng)
    t0 = time.perf_counter()
    try:
        est = calibrate_rig(truth, poses=args.poses, board=board, source=args.source, noise_px=args.noise_px,
                            seed=args.seed, plan_rig=nominal)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    wall = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cameras = {}
    for name, e in est.items():
        errors = calibration_errors(e.calibration, truth[name].calibration())
        path = out / f"{name}.yaml"
        write_opencv_yaml(path, e, errors)
        cameras[name] = {**e.calibration.as_dict(), "reprojection_rms_px": e.rms_px,
                         "world_reprojection_rms_px": e.world_rms_px, "views": e.views, "corners": e.corners,
                         "errors": errors, "true": truth[name].calibration().as_dict(), "yaml": str(path)}
        say(f"{name}: {e.views} views, {e.corners} corners, RMS {e.rms_px:.3f} px; f {e.calibration.K[0, 0]:.2f}/"
            f"{e.calibration.K[1, 1]:.2f} px ({100 * errors['fx_rel']:+.3f} %/{100 * errors['fy_rel']:+.3f} %), "
            f"principal point {errors['cx_px']:+.2f}/{errors['cy_px']:+.2f} px, position {errors['position_mm']:.2f} mm, "
            f"orientation {errors['rotation_deg']:.4f}° off — wrote {path}")
    result = {"board": {"squares": list(board.squares), "square_m": board.square_m, "marker_m": board.marker_m,
                        "dictionary": board.dictionary},
              "poses": args.poses, "source": args.source, "noise_px": args.noise_px, "seed": args.seed,
              "resolution": list(args.resolution),
              "perturbation": {"offset_mm": args.perturb_mm, "rotation_deg": args.perturb_deg,
                               "focal_error": args.focal_error},
              "cameras": cameras, "wall_s": wall}
    result["json"] = str(write_json(out / "calibration.json", result))
    say(f"wrote {result['json']} ({wall:.1f} s)")
    return result


def add_parser(sub) -> None:
    from ..vision.calibrate import SOURCES

    p = sub.add_parser("calibrate", help="calibrate the two cameras from rendered ChArUco boards (OpenCV)")
    p.add_argument("--out", required=True, type=Path, help="output folder (one .yaml per camera, calibration.json)")
    p.add_argument("--board", type=parse_board, default=(9, 6),
                   help="ChArUco board squares, COLSxROWS (default 9x6; markers 3/4 of a square, DICT_5X5_100)")
    p.add_argument("--square-mm", type=float, default=35.0, help="side of a board square, mm (default 35)")
    p.add_argument("--poses", type=nonneg_int, default=40, help="board poses per camera (default 40; at least 3)")
    p.add_argument("--noise-px", type=float, default=0.0,
                   help="Gaussian noise σ added to every detected corner, px (default 0)")
    p.add_argument("--source", choices=SOURCES, default="rendered",
                   help="rendered: MuJoCo renders, OpenCV ChArUco detection (default); closed-form: the corners' "
                        "closed-form projection")
    p.add_argument("--resolution", type=parse_resolution, default=(2452, 1026),
                   help="both cameras' resolution WxH (default the thesis' 2452x1026)")
    p.add_argument("--perturb-mm", type=float, default=0.0,
                   help="move each true camera this far (random direction) before calibrating, mm (default 0)")
    p.add_argument("--perturb-deg", type=float, default=0.0,
                   help="turn each true camera this much (random axis) before calibrating, degrees (default 0)")
    p.add_argument("--focal-error", type=float, default=0.0,
                   help="the true focal lengths × (1 + this) before calibrating (default 0)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of the board poses, noise and perturbation")
    add_json(p)
    p.set_defaults(func=cmd_calibrate)
