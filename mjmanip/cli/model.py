"""``mjmanip model``: the MJCF (:mod:`mjmanip.model.mjcf`) or URDF (:mod:`mjmanip.model.urdf`) of a
predefined robot or of a robot file."""
from __future__ import annotations

import argparse
import sys

from .common import add_json, robot_arg, say_for

__all__ = ["add_parser", "cmd_model"]


def cmd_model(args: argparse.Namespace) -> dict:
    robot = robot_arg(args.robot, args.variant)
    urdf = args.format == "urdf"
    if args.out:
        path = robot.save_urdf(args.out) if urdf else robot.save_mjcf(args.out)
        say_for(args)(f"wrote {path}")
        return {"path": str(path), "robot": robot.name, "joints": robot.kinds, "format": args.format}
    text = robot.to_urdf() if urdf else robot.to_mjcf()
    if args.json:
        return {"robot": robot.name, "joints": robot.kinds, args.format: text}
    sys.stdout.write(text)
    return {}


def add_parser(sub) -> None:
    m = sub.add_parser("model", help="emit the MJCF or URDF of a predefined robot or of a robot file")
    m.add_argument("robot", help="a predefined robot name or a robot file (.toml)")
    m.add_argument("--variant", choices=["thesis", "physical"], help="CRS A465 variant")
    m.add_argument("--format", choices=["mjcf", "urdf"], default="mjcf",
                   help="MJCF (default; the full model) or URDF (kinematics, inertia, limits; no armature or motors)")
    m.add_argument("--out", help="write to this file instead of standard output (.xml for MJCF, .urdf for URDF)")
    add_json(m)
    m.set_defaults(func=cmd_model)
