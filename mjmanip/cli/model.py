"""``mjmanip model``: the MJCF of a predefined robot or of a robot file (:mod:`mjmanip.model.mjcf`)."""
from __future__ import annotations

import argparse
import sys

from .common import add_json, robot_arg, say_for

__all__ = ["add_parser", "cmd_model"]


def cmd_model(args: argparse.Namespace) -> dict:
    robot = robot_arg(args.robot, args.variant)
    if args.out:
        path = robot.save_mjcf(args.out)
        say_for(args)(f"wrote {path}")
        return {"path": str(path), "robot": robot.name, "joints": robot.kinds}
    if args.json:
        return {"robot": robot.name, "joints": robot.kinds, "mjcf": robot.to_mjcf()}
    sys.stdout.write(robot.to_mjcf())
    return {}


def add_parser(sub) -> None:
    m = sub.add_parser("model", help="emit the MJCF of a predefined robot or of a robot file")
    m.add_argument("robot", help="a predefined robot name or a robot file (.toml)")
    m.add_argument("--variant", choices=["thesis", "physical"], help="CRS A465 variant")
    m.add_argument("--out", help="write to this file instead of standard output")
    add_json(m)
    m.set_defaults(func=cmd_model)
