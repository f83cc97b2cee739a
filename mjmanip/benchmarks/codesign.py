"""EvoNorm against CMA-ES on the co-design problem, at equal evaluation budgets, over seeds.

    python -m mjmanip.benchmarks.codesign [--seeds 1 2 3] [--population 16] [--generations 10]
                                          [--workers 1] [--json FILE]

The problem is the pipeline's (:func:`mjmanip.codesign.run.run_co_design`): the 3-DOF angular arm's
weld-line design space plus the two camera parameters, the two-step surrogate, the finalists
validated over the whole weld line with closed-form cameras. Per optimiser and seed it reports
the best surrogate fitness, the chosen design's full-task time per waypoint (validated), whether
it reaches every waypoint, the surrogate's Spearman ρ and the wall time; then the mean over seeds
and the ratio CMA-ES / EvoNorm.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from mjmanip.codesign.run import executor_for, run_co_design
from mjmanip.design.case_studies import default_design
from mjmanip.design.task_file import load_task
from mjmanip.util.jsonio import write_json

__all__ = ["main", "compare"]


def compare(seeds, population: int, generations: int, workers: int = 1) -> list[dict]:
    task = load_task("weld-line")
    spec = default_design(task)
    rows = []
    with executor_for(None, workers) as ex:
        for optimizer in ("evonorm", "cmaes"):
            for seed in seeds:
                t0 = time.perf_counter()
                res = run_co_design(spec, task.waypoints, optimizer=optimizer, seed=seed, quick=True,
                                    population=population, generations=generations, executor=ex, progress=False)
                rows.append({"optimizer": optimizer, "seed": seed, "nfev": res.nfev,
                             "best_surrogate_f": float(np.min(res.archive_f)),
                             "full_time_per_waypoint_s": res.full.time_per_waypoint_s,
                             "all_reached": res.full.all_reached, "spearman": res.spearman["rho"],
                             "wall_s": time.perf_counter() - t0})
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
    for opt in ("evonorm", "cmaes"):
        sel = [r for r in rows if r["optimizer"] == opt]
        means[opt] = (np.mean([r["best_surrogate_f"] for r in sel]), np.mean([r["full_time_per_waypoint_s"] for r in sel]))
        lines.append(f"| {opt}, mean | | | {means[opt][0]:.4f} | {means[opt][1]:.3f} | | | |")
    lines.append(f"\nCMA-ES / EvoNorm: surrogate fitness {means['cmaes'][0] / means['evonorm'][0]:.3f}, "
                 f"validated time per waypoint {means['cmaes'][1] / means['evonorm'][1]:.3f} (lower is better).")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--population", type=int, default=16)
    ap.add_argument("--generations", type=int, default=10)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="one seed, 8 × 4")
    ap.add_argument("--json", default=None, help="write the rows to this file")
    args = ap.parse_args(argv)
    seeds, pop, gens = (args.seeds[:1], 8, 4) if args.quick else (args.seeds, args.population, args.generations)
    rows = compare(seeds, pop, gens, args.workers)
    print(table(rows))
    if args.json:
        write_json(args.json, {"rows": rows}, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
