"""``mjmanip design``: a case study of the design thesis [D ch. 4], or a design for a task
(:mod:`mjmanip.design.case_studies`)."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..design import case_studies
from ..design.task_file import load_task
from ..util.journal import RunJournal
from .common import CliError, add_json, resumed_args

__all__ = ["add_arguments", "check_arguments", "add_parser", "cmd_design", "design_outcome"]


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``mjmanip design`` (and ``scripts/design.py``, which runs it)."""
    what = ap.add_mutually_exclusive_group()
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
    ap.add_argument("--out", type=Path, default=None,
                    help="output folder (results.json, tables.md, figures, the designed MJCF, the journal)")
    ap.add_argument("--resume", type=Path, default=None, metavar="DIR",
                    help="continue the interrupted design in DIR from its last generation (the options it was "
                         "started with, unless given again: those that change the result must match)")


def check_arguments(args) -> str | None:
    """Why the parsed options cannot run (a message naming the option), or None."""
    if args.case is None and args.task is None:
        return "give --case or --task (or --resume DIR)"
    if args.out is None:
        return "--out is required (or --resume DIR)"
    if args.seed < 0:
        return f"--seed must be >= 0, got {args.seed}"
    if args.task is not None:
        try:
            args.task_obj = load_task(args.task)
        except ValueError as exc:
            return f"--task: {exc}"
    return None


#: The options that decide a design's result: a resumed run must have the same.
RESULT_OPTIONS = ("case", "task", "seed", "quick", "fitness")


def cmd_design(args: argparse.Namespace) -> dict:
    if args.resume is not None:
        args = resumed_args(args, "design")
    problem = check_arguments(args)
    if problem:
        raise CliError(problem)
    config = {k: (None if getattr(args, k) is None else str(getattr(args, k))) for k in RESULT_OPTIONS}
    if args.resume is None:
        journal = RunJournal.start(args.out, config | {"argv": [a for a in args.argv if a != "design"]})
    else:
        journal = RunJournal.start(args.out, config | {"argv": args.recorded_argv}, resume=True)
    args.checkpoints = journal.units
    try:
        return case_studies.run(args)
    except KeyboardInterrupt:
        print(f"design interrupted: every finished generation is kept in {journal.directory}; resume with: "
              f"mjmanip design --resume {args.out}", file=sys.stderr, flush=True)
        raise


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
