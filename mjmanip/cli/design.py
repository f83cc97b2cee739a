"""``mjmanip design``: a case study of the design thesis [D ch. 4], or a design for a task
(:mod:`mjmanip.design.case_studies`)."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..design import case_studies
from ..design.task_file import load_task
from .common import CliError, add_json

__all__ = ["add_arguments", "check_arguments", "add_parser", "cmd_design", "main"]


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``mjmanip design`` / ``scripts/design.py``."""
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--case", choices=sorted(case_studies.CASES), help="a case study of [D] ch. 4")
    what.add_argument("--task", help="design for a task: weld-line, tube-weld or a task file (.toml)")
    ap.add_argument("--seed", type=int, default=0, help="EvoNorm seed (the IK starts use a fixed seed)")
    ap.add_argument("--quick", action="store_true", help="population 40 × 25 generations, 16 IK starts for tables")
    ap.add_argument("--fitness", default="both", choices=("both", "discriminant", "weighted"))
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                    help="worker processes for the population evaluation (<= 1: serial)")
    ap.add_argument("--no-render", action="store_true", help="skip the MuJoCo renders")
    ap.add_argument("--out", required=True, type=Path)


def check_arguments(args) -> str | None:
    """Why the parsed options cannot run (a message naming the option), or None."""
    if args.seed < 0:
        return f"--seed must be >= 0, got {args.seed}"
    if args.task is not None:
        try:
            args.task_obj = load_task(args.task)
        except ValueError as exc:
            return f"--task: {exc}"
    return None


def cmd_design(args: argparse.Namespace) -> dict:
    problem = check_arguments(args)
    if problem:
        raise CliError(problem)
    return case_studies.run(args)


def add_parser(sub) -> None:
    g = sub.add_parser("design", help="a case study of the design thesis, or a design for a task")
    add_arguments(g)
    g.add_argument("--no-progress", action="store_true")
    add_json(g)
    g.set_defaults(func=cmd_design)


def main(argv: list[str] | None = None) -> int:
    """``scripts/design.py``'s entry point."""
    ap = argparse.ArgumentParser(description=case_studies.__doc__.split("\n\n")[0])
    add_arguments(ap)
    args = ap.parse_args(argv)
    problem = check_arguments(args)
    if problem:
        ap.error(problem)
    case_studies.run(args)
    return 0
