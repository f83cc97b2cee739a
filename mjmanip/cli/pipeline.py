"""``mjmanip pipeline``: design a robot for a task, then servo it through the waypoints
(:mod:`mjmanip.pipeline`)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..pipeline import PipelineConfig, run_pipeline
from ..util.journal import RunJournal
from .common import CliError, add_json, add_measurement, nonneg_int, positive_float, resumed_args, say_for

__all__ = ["add_parser", "add_pipeline_options", "pipeline_config", "cmd_pipeline", "pipeline_outcome"]


def add_pipeline_options(p: argparse.ArgumentParser, *, task_default: str | None) -> None:
    p.add_argument("--task", default=task_default,
                   help="weld-line (default), tube-weld, or a task file (.toml; .yaml with PyYAML)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="EvoNorm seed (default 0)")
    p.add_argument("--population", type=int, default=None, help="EvoNorm population (quick 60, else 100)")
    p.add_argument("--generations", type=int, default=None, help="EvoNorm generations (quick 30, else 100)")
    p.add_argument("--fitness", choices=("weighted", "discriminant"), default=None,
                   help="design fitness (default: the task file's, else weighted)")
    p.add_argument("--robots", default=None,
                   help="comma-separated robots to compare: designed, crs_a465, the task kind's predefined robots "
                        "and robot files (paths); default on the thesis' tasks all but robot files, on a task file "
                        "designed,crs_a465")
    add_measurement(p, default="rendered")
    p.add_argument("--time-limit", type=positive_float, default=None,
                   help="simulated seconds allowed per waypoint (quick 10, else 20)")
    p.add_argument("--no-video", action="store_true", help="skip the MP4 of the designed robot's camera views")
    p.add_argument("--no-progress", action="store_true", help="no progress bars on standard error")


def pipeline_config(args: argparse.Namespace, *, quick: bool):
    robots_sel = None
    if args.robots:
        robots_sel = tuple(r.strip() for r in args.robots.split(",") if r.strip())
    try:
        return PipelineConfig(task=args.task, quick=quick, seed=args.seed, population=args.population,
                              generations=args.generations, fitness=args.fitness, robots=robots_sel,
                              measurement=args.measurement, time_limit_s=args.time_limit, video=not args.no_video,
                              progress=not args.no_progress, co_design=getattr(args, "co_design", False),
                              optimizer=getattr(args, "optimizer", "evonorm"),
                              scheduler=getattr(args, "scheduler", None), workers=getattr(args, "workers", 1),
                              co_population=getattr(args, "co_population", None),
                              co_generations=getattr(args, "co_generations", None),
                              nested_gains=getattr(args, "nested_gains", None),
                              nested_budget=getattr(args, "nested_budget", None),
                              co_nested_budget=getattr(args, "co_nested_budget", None),
                              co_motors=getattr(args, "co_motors", True))
    except ValueError as exc:  # a bad task file names its field; a bad option names itself
        msg = str(exc)
        if msg.startswith("co-design"):
            raise CliError(f"--co-design: {msg}") from None
        for opt in ("robots", "fitness", "measurement", "co_population", "co_generations", "population", "generations",
                    "seed", "optimizer", "workers", "nested_budget", "co_nested_budget"):
            if msg.startswith(opt):
                raise CliError(f"--{opt.replace('_', '-')}: {msg}") from None
        if msg.startswith("time_limit_s"):
            raise CliError(f"--time-limit: {msg}") from None
        raise CliError(f"--task: {msg}") from None


#: The options that decide a pipeline's results: a resumed run must have the same.
RESULT_OPTIONS = ("task", "quick", "seed", "population", "generations", "fitness", "robots", "measurement",
                  "time_limit", "co_design", "optimizer", "co_population", "co_generations", "nested_gains",
                  "nested_budget", "co_nested_budget", "co_motors")


def cmd_pipeline(args: argparse.Namespace) -> dict:
    if args.resume is not None:
        args = resumed_args(args, "pipeline")
    if args.out is None:
        raise CliError("--out is required (or --resume DIR)")
    config = pipeline_config(args, quick=args.quick)
    say = say_for(args)
    opts = {k: (None if getattr(args, k, None) is None else str(getattr(args, k))) for k in RESULT_OPTIONS}
    if args.resume is None:
        journal = RunJournal.start(args.out, opts | {"argv": [a for a in args.argv if a != "pipeline"]})
    else:
        journal = RunJournal.start(args.out, opts | {"argv": args.recorded_argv}, resume=True)
    try:
        report = run_pipeline(config, args.out, say=say, units=journal.units)
    except KeyboardInterrupt:
        print("pipeline interrupted: the design's generations"
              + (", the co-design's generations and validation runs" if args.co_design else "")
              + f" and every finished servo run are kept in "
              f"{journal.directory}; resume with: mjmanip pipeline --resume {args.out}", file=sys.stderr, flush=True)
        raise
    say("")
    say((Path(args.out) / "report.md").read_text().split("\n## Decisions")[0].split("## Comparison")[-1].strip())
    say(f"\nreport: {Path(args.out) / 'report.md'} (and report.json, the designed MJCF, figures) in {args.out}; "
        f"{report['wall_time_s']:.0f} s")
    return report


def pipeline_outcome(report: dict) -> str | None:
    """Why a pipeline run is incomplete (for exit status 3), or None: a requested robot refused (out of
    reach, occluded, too few joints…), or its servo stopped by a safety rule. A waypoint not reached
    within ``--time-limit`` is a measured result (the comparison's "reached" column), not a failure."""
    robots = report.get("robots") or []
    problems = []
    for r in robots:
        if r.get("refused"):
            problems.append(f"{r['name']} refused: {r['refused']}")
            continue
        sm = (r.get("servo") or {}).get("summary") or {}
        if sm.get("stop_reason"):
            problems.append(f"{r['name']} stopped after {sm.get('waypoints_reached')}/{sm.get('goals')} waypoints: "
                            f"{sm['stop_reason']}")
    if not problems:
        return None
    more = f" (and {len(problems) - 1} more robot(s); see the report)" if len(problems) > 1 else ""
    return problems[0] + more


def add_parser(sub) -> None:
    pp = sub.add_parser("pipeline", help="design a robot for a task, then servo it through the waypoints")
    pp.add_argument("--out", default=None, help="output folder (report, figures, MJCF, video, the journal)")
    pp.add_argument("--resume", type=Path, default=None, metavar="DIR",
                    help="continue the interrupted pipeline in DIR (the design from its last generation, the robots "
                         "not yet servoed); its options unless given again: those that change the results must match")
    pp.add_argument("--quick", action="store_true",
                    help="small budgets: under five minutes on 2 cores (fifteen with --co-design)")
    add_pipeline_options(pp, task_default="weld-line")
    pp.add_argument("--co-design", action="store_true",
                    help="also co-design a robot with its servo loop and cameras in the fitness (position tasks)")
    pp.add_argument("--optimizer", choices=("evonorm", "cmaes"), default="evonorm",
                    help="the co-design's optimiser (default evonorm, the thesis')")
    pp.add_argument("--scheduler", default=None,
                    help="dask scheduler address (e.g. tcp://10.0.0.5:8786) to evaluate co-design candidates on")
    pp.add_argument("--co-population", type=int, default=None,
                    help="the co-design's surrogate population (quick 16, else 32; at least 4, its seeds)")
    pp.add_argument("--co-generations", type=int, default=None,
                    help="the co-design's surrogate generations (quick 10, else 25; at least 1)")
    pp.add_argument("--workers", type=int, default=2,
                    help="local worker processes for co-design candidates (default 2, as bench servo-suite; 1: serial)")
    pp.add_argument("--nested-gains", action=argparse.BooleanOptionalAction, default=None,
                    help="also servo every robot with its own gains (Kp, k1 searched on its closed loop under the "
                         "same voltage/overshoot/visibility constraints) beside the transferred ones (default: with "
                         "--co-design)")
    pp.add_argument("--nested-budget", type=int, default=None,
                    help="closed-loop runs of the nested gain search per robot (quick 12, else 16)")
    pp.add_argument("--co-nested-budget", type=int, default=None,
                    help="with --co-design: score every candidate with its own nested gains from this many runs "
                         "(default 4; 0: the transferred gains)")
    pp.add_argument("--co-motors", action=argparse.BooleanOptionalAction, default=True,
                    help="with --co-design: the motors (gear per joint, motor size) in the decision vector too "
                         "(default; --no-co-motors: the motor rule's)")
    add_json(pp)
    pp.set_defaults(func=cmd_pipeline, outcome=pipeline_outcome)
