"""EvoNorm against CMA-ES on the co-design problem, at equal evaluation budgets, over seeds.

    python -m mjmanip.benchmarks.codesign [--seeds 1 2 3] [--population 16] [--generations 10]
                                          [--optimizers evonorm,cmaes] [--finalists 8] [--sample 8]
                                          [--workers 1] [--out DIR | --resume DIR] [--json FILE]

The problem is the pipeline's (:func:`mjmanip.codesign.run.run_co_design`): the 3-DOF angular arm's
weld-line design space plus the two camera parameters, the two-step surrogate, the finalists
validated over the whole weld line with closed-form cameras. Per optimiser and seed it reports
the best surrogate fitness, the chosen design's full-task time per waypoint (validated), whether
it reaches every waypoint, the surrogate's Spearman ρ and the wall time; then the mean over seeds
and the ratio CMA-ES / EvoNorm. Writes ``DIR/results.json`` and ``DIR/results.md``, and keeps
every finished search (a row) and, within the one running, every generation and validation run
in ``DIR/journal/`` (docs/long_runs.md); ``--resume DIR`` continues an interrupted run.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from mjmanip.codesign.optimizers import OPTIMIZERS
from mjmanip.codesign.run import run_co_design
from mjmanip.design.case_studies import default_design
from mjmanip.design.task_file import load_task
from mjmanip.util.files import check_output_dir
from mjmanip.util.journal import RunJournal
from mjmanip.util.jsonio import write_json
from mjmanip.util.parallel import executor_for
from mjmanip.util.signals import interrupt_status, sigterm_as_interrupt

from .common import parse_run, start_journal

__all__ = ["main", "compare", "table"]


def _key(optimizer: str, seed: int) -> str:
    return f"{optimizer}_seed{seed}"


def compare(seeds, population: int, generations: int, workers: int = 1, *, optimizers=OPTIMIZERS,
            finalists: int = 8, sample: int = 8, journal: RunJournal | None = None) -> list[dict]:
    """One row per optimiser × seed (in that order). With ``journal``, a finished search's row is
    kept there as it finishes (and taken from there, not run again), and the search running keeps
    its generations and validation runs in ``journal.units/OPTIMIZER_seedN/``."""
    task = load_task("weld-line")
    spec = default_design(task)
    kept = {} if journal is None else journal.finished()
    rows = []
    with executor_for(workers) as ex:
        for optimizer in optimizers:
            for seed in seeds:
                key = _key(optimizer, seed)
                if key in kept:
                    rows.append(kept[key])
                    print(f"{optimizer:8s} seed {seed}: kept from the interrupted run", flush=True)
                    continue
                t0 = time.perf_counter()
                res = run_co_design(spec, task.waypoints, optimizer=optimizer, seed=seed, quick=True,
                                    population=population, generations=generations, executor=ex, progress=False,
                                    finalists=finalists, sample=sample,
                                    journal=None if journal is None else journal.units / key)
                rows.append({"optimizer": optimizer, "seed": seed, "nfev": res.nfev,
                             "best_surrogate_f": float(np.min(res.archive_f)),
                             "full_time_per_waypoint_s": res.full.time_per_waypoint_s,
                             "all_reached": res.full.all_reached, "spearman": res.spearman["rho"],
                             "x": res.x.tolist(), "history_best_f": res.history_best_f.tolist(),
                             "wall_s": time.perf_counter() - t0})
                if journal is not None:
                    journal.record(key, rows[-1])
                print(f"{optimizer:8s} seed {seed}: best surrogate f {rows[-1]['best_surrogate_f']:.4f}, "
                      f"full {res.full.time_per_waypoint_s:.3f} s/waypoint, reached {res.full.all_reached}, "
                      f"ρ {res.spearman['rho']:.2f}, {rows[-1]['wall_s']:.0f} s", flush=True)
    return rows


def table(rows: list[dict]) -> str:
    lines = ["| optimizer | seed | evaluations | best surrogate fitness | full time / waypoint (s) | all reached | "
             "Spearman ρ | wall (s) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['optimizer']} | {r['seed']} | {r['nfev']} | {r['best_surrogate_f']:.4f} | "
                     f"{r['full_time_per_waypoint_s']:.3f} | {'yes' if r['all_reached'] else 'no'} | "
                     f"{r['spearman']:.2f} | {r['wall_s']:.0f} |")
    means = {}
    for opt in dict.fromkeys(r["optimizer"] for r in rows):
        sel = [r for r in rows if r["optimizer"] == opt]
        means[opt] = (np.mean([r["best_surrogate_f"] for r in sel]),
                      np.mean([r["full_time_per_waypoint_s"] for r in sel]))
        lines.append(f"| {opt}, mean | | | {means[opt][0]:.4f} | {means[opt][1]:.3f} | | | |")
    if "cmaes" in means and "evonorm" in means:
        lines.append(f"\nCMA-ES / EvoNorm: surrogate fitness {means['cmaes'][0] / means['evonorm'][0]:.3f}, "
                     f"validated time per waypoint {means['cmaes'][1] / means['evonorm'][1]:.3f} (lower is better).")
    return "\n".join(lines)


def _count(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {value}")
        return value
    return parse


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="mjmanip bench codesign", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=_count(0), nargs="+", default=[1, 2, 3])
    ap.add_argument("--population", type=_count(2), default=16, help="surrogate population (default 16)")
    ap.add_argument("--generations", type=_count(1), default=10, help="surrogate generations (default 10)")
    ap.add_argument("--optimizers", default=",".join(OPTIMIZERS),
                    help=f"comma-separated, of {', '.join(OPTIMIZERS)} (default both)")
    ap.add_argument("--finalists", type=_count(1), default=8,
                    help="best distinct candidates validated over the whole task (default 8)")
    ap.add_argument("--sample", type=_count(0), default=8,
                    help="more candidates validated, spread over the archive, for the rank correlation (default 8)")
    ap.add_argument("--workers", type=_count(1), default=1, help="worker processes (default 1: serial)")
    ap.add_argument("--quick", action="store_true", help="one seed, 8 × 4")
    ap.add_argument("--out", type=Path, default=Path("out/bench_codesign"),
                    help="output folder: results.json, results.md and the journal (default out/bench_codesign)")
    ap.add_argument("--resume", type=Path, default=None, metavar="DIR",
                    help="continue the interrupted run in DIR (its journal): the searches it finished are kept, the "
                         "one it was running continues from its last generation; alone, it takes the options the "
                         "run was started with")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    return ap


def main(argv=None) -> int:
    ap = _parser()
    args = parse_run(ap, argv, "codesign benchmark")
    optimizers = [o.strip() for o in args.optimizers.split(",") if o.strip()]
    bad = [o for o in optimizers if o not in OPTIMIZERS]
    if bad or not optimizers:
        ap.error(f"--optimizers: name one or more of {', '.join(OPTIMIZERS)}, got {args.optimizers!r}")
    seeds, pop, gens = (args.seeds[:1], 8, 4) if args.quick else (args.seeds, args.population, args.generations)
    config = {"seeds": seeds, "population": pop, "generations": gens, "optimizers": optimizers,
              "finalists": args.finalists, "sample": args.sample}
    try:
        check_output_dir(args.out)
        journal = start_journal(args, config, argv)
    except ValueError as exc:
        ap.error(str(exc))
    n = len(optimizers) * len(seeds)
    t0 = time.perf_counter()
    try:
        with sigterm_as_interrupt():
            rows = compare(seeds, pop, gens, args.workers, optimizers=optimizers, finalists=args.finalists,
                           sample=args.sample, journal=journal)
    except KeyboardInterrupt as exc:
        finished = journal.finished()
        rows = [finished[_key(o, s)] for o in optimizers for s in seeds if _key(o, s) in finished]
        _write(args, rows, config, partial=True)
        if rows:
            print(table(rows))
        print(f"\ncodesign benchmark interrupted: {len(rows)} of {n} searches finished, and the generations of the "
              f"one running, kept in {args.out / 'journal'}; resume with: mjmanip bench codesign --resume {args.out}",
              file=sys.stderr, flush=True)
        return interrupt_status(exc)
    _write(args, rows, config, partial=False, wall_s=time.perf_counter() - t0)
    print(table(rows))
    print(f"\nwrote {args.out / 'results.json'} and results.md", file=sys.stderr)
    return 0


def _write(args, rows: list[dict], config: dict, *, partial: bool, wall_s: float | None = None) -> None:
    doc = {"rows": rows, "config": config, "partial": partial}
    if wall_s is not None:
        doc["wall_s"] = wall_s
    write_json(args.out / "results.json", doc, indent=2)
    head = "Partial: the searches that finished; resume to complete the table.\n\n" if partial else ""
    (args.out / "results.md").write_text(head + (table(rows) if rows else "(no search finished)") + "\n")
    if args.json:
        write_json(args.json, {"rows": rows, "partial": partial}, indent=2)


if __name__ == "__main__":
    raise SystemExit(main())
