"""``mjmanip design``: a case study of the design thesis [D ch. 4], or a design for a task
(:mod:`mjmanip.design.case_studies`)."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..design import case_studies
from ..design.task_file import load_task
from .common import CliError, add_json

__all__ = ["add_arguments", "check_arguments", "add_parser", "cmd_design", "design_outcome"]


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``mjmanip design`` (and ``scripts/design.py``, which runs it)."""
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--case", choices=sorted(case_studies.CASES), help="a case study of [D] ch. 4")
    what.add_argument("--task", help="design for a task: weld-line, tube-weld or a task file (.toml)")
    ap.add_argument("--seed", type=int, default=0, help="EvoNorm seed (the IK starts use a fixed seed)")
    ap.add_argument("--quick", action="store_true", help="population 40 × 25 generations, 16 IK starts for tables")
    ap.add_argument("--fitness", default=None, choices=("both", "discriminant", "weighted"),
                    help="EvoNorm fitness: the discriminant or the weighted one of [D], or both (default: a task "
                         "file's design.fitness, weighted unless it says otherwise, as the pipeline; both for a case)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                    help="worker processes for the population evaluation (<= 1: serial)")
    ap.add_argument("--no-render", action="store_true", help="skip the MuJoCo renders")
    ap.add_argument("--out", required=True, type=Path,
                    help="output folder (results.json, tables.md, figures, the designed MJCF)")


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


def design_outcome(doc: dict) -> str | None:
    """Why a design run is incomplete (for exit status 3), or None: a waypoint that a designed robot
    does not reach (every robot's, in a case with no designed robot)."""
    robots = doc.get("robots") or []
    asked = [r for r in robots if r.get("kind") == "designed"] or robots
    for r in asked:
        if r.get("reached", True):
            continue
        missed = [(p + 1, float(m)) for p, (ok, m) in enumerate(zip(r["reached_per_pose"], r["miss_m"])) if not ok]
        if not missed:
            continue
        p, m = missed[0]
        more = f" (and {len(missed) - 1} more waypoint(s))" if len(missed) > 1 else ""
        who = f"{r.get('label') or r.get('name')}: " if len(asked) > 1 or r.get("kind") != "designed" else ""
        return f"{who}waypoint {p} not reached (miss {m:.2g} m){more}"
    return None


def add_parser(sub) -> None:
    g = sub.add_parser("design", help="a case study of the design thesis, or a design for a task")
    add_arguments(g)
    g.add_argument("--no-progress", action="store_true", help="no progress bars on standard error")
    add_json(g)
    g.set_defaults(func=cmd_design, outcome=design_outcome)
