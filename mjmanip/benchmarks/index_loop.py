"""Do the design thesis' indices predict the closed loop? (``mjmanip bench index-loop``; docs/codesign.md)

    mjmanip bench index-loop [--quick] [--designs N] [--budget B] [--seed S] [--workers N]
                             [--resume DIR] --out DIR

Random designs of the weld line's design space (angular3's free DH parameters and masses, drawn
uniformly in its bounds, seeded) that reach every waypoint are each set up as the pipeline sets a
robot up (closed-form cameras by the placement rule, the CRS-motor rule, the gain transfer) and
given their own nested gains (:func:`mjmanip.plant.gains.nested_gains`, ``--budget`` closed-loop
runs). Per design: every index of the design thesis (raw and homogenised, means over the task's
configurations), the weighted index fitness the index design minimises (referenced to angular3),
and the closed loop's time per waypoint, overshoot, peak |v| and Cartesian error. The report is
Spearman's ρ between each index and the time per waypoint (with nested and with transferred gains),
and a figure. Each design is one unit of the run, kept in ``DIR/journal`` as it finishes. Writes
``DIR/index_loop.json``, ``DIR/index_loop.md`` and ``DIR/index_loop.png``.
"""
from __future__ import annotations

import argparse
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from mjmanip.codesign.search import spearman
from mjmanip.design.case_studies import WELD_FREE
from mjmanip.design.evaluator import evaluate_robot
from mjmanip.design.fitness import DEFAULT_WEIGHTS, WeightedSumFitness
from mjmanip.design.space import DesignSpace
from mjmanip.kinematics.indices import HOMOGENIZED_INDICES, INDICES, THESIS_INDICES
from mjmanip.model import robots
from mjmanip.model.tasks import WELD_LINE
from mjmanip.plant.gains import nested_gains
from mjmanip.plant.setup import prepare
from mjmanip.util.files import check_output_dir
from mjmanip.util.jsonio import write_json

from .common import check_scheduler, parse_run, run_journaled, start_journal

__all__ = ["main", "draw_designs", "study", "correlations", "table_markdown", "plot_index_loop", "INDEX_NAMES"]

#: The indices correlated: the thesis' six (FM ≡ 1/KM left out) and their homogenised twins.
INDEX_NAMES = tuple(n for n in THESIS_INDICES + HOMOGENIZED_INDICES if not n.startswith("fm"))
#: IK random starts per waypoint when a design is set up (the co-design's).
N_STARTS = 8


def _space() -> DesignSpace:
    return DesignSpace(robots.angular3(), WELD_FREE["angular3"], name="random")


def draw_designs(n: int, seed: int, *, max_draws: int | None = None) -> tuple[list[list[float]], int]:
    """The first ``n`` uniform draws of the weld line's design space (``seed``) that reach every
    waypoint (the pipeline's reach check); returns them and how many draws it took."""
    space = _space()
    bounds = space.bounds.reshape(-1, 2)
    rng = np.random.default_rng(seed)
    out, draws = [], 0
    limit = max_draws or 50 * n
    while len(out) < n and draws < limit:
        x = rng.uniform(bounds[:, 0], bounds[:, 1])
        draws += 1
        s = prepare("draw", "random design", "random", space.decode(x), WELD_LINE, measurement="closed-form",
                    n_starts=N_STARTS)
        if s.refused is None:
            out.append(x.tolist())
    return out, draws


@lru_cache(maxsize=1)
def _reference_fitness() -> WeightedSumFitness:
    """The weighted index fitness referenced to angular3 (once per process)."""
    return WeightedSumFitness.from_evaluation(evaluate_robot(robots.angular3(), WELD_LINE, branch="best",
                                                             n_starts=N_STARTS))


def _score(sc) -> dict:
    return {"time_per_waypoint_s": sc.time_per_waypoint_s, "feasible": sc.feasible, "violations": sc.violations,
            "reached": sc.waypoints_reached, "goals": sc.goals, "peak_v": sc.peak_v,
            "worst_overshoot_px": sc.worst_overshoot_px, "worst_cartesian_mm": sc.worst_cartesian_mm}


def study(unit: dict) -> dict:
    """One design: its indices, weighted index fitness and closed loop with nested gains (a JSON record)."""
    space = _space()
    robot = space.decode(np.asarray(unit["x"], float), name=f"design_{unit['k']}")
    s = prepare(robot.name, "random design", "random", robot, WELD_LINE, measurement="closed-form", n_starts=N_STARTS)
    if s.refused is not None:
        return {"k": unit["k"], "refused": s.refused}
    _, rec = nested_gains(s, budget=unit["budget"], measurement="closed-form")
    ev = evaluate_robot(robot, WELD_LINE, branch="best", n_starts=N_STARTS)
    return {"k": unit["k"], "x": unit["x"], "indices": {n: float(np.mean(s.indices[n])) for n in INDEX_NAMES},
            "weighted_fitness": float(_reference_fitness()(ev)[0]), "motors_k": s.motors.k.tolist(),
            "masses": [l.mass for l in robot.links], "log2_factors": rec.log2_factors,
            "nested": _score(rec.chosen), "transferred": _score(rec.transferred), "runs": len(rec.evaluations),
            "seconds": rec.seconds}


def _failed(unit: dict, exc: BaseException) -> dict:
    return {"k": unit["k"], "failed": f"{type(exc).__name__}: {exc}"}


def _reaches(r: dict, which: str) -> bool:
    return r[which]["reached"] == r[which]["goals"] > 0


def correlations(records: list[dict]) -> dict:
    """Spearman ρ of each index and of the weighted fitness against the time per waypoint, over the
    designs whose gains reach every waypoint: with nested gains (all of those, and those meeting every
    constraint) and with the transferred ones. An index that is better when higher predicts the loop
    when ρ < 0 (a better index, a shorter time); one better when lower, when ρ > 0."""
    ok = [r for r in records if "indices" in r]
    sets = {"nested": [r for r in ok if _reaches(r, "nested")],
            "nested_feasible": [r for r in ok if r["nested"]["feasible"]],
            "transferred": [r for r in ok if _reaches(r, "transferred")]}
    out = {"n": {k: len(v) for k, v in sets.items()}, "designs": len(ok), "rho": {}}
    for name in (*INDEX_NAMES, "weighted_fitness"):
        row = {}
        for key, rs in sets.items():
            t = [r["nested" if key.startswith("nested") else "transferred"]["time_per_waypoint_s"] for r in rs]
            v = [r["weighted_fitness"] if name == "weighted_fitness" else r["indices"][name] for r in rs]
            row[key] = spearman(v, t)
        out["rho"][name] = row
    nested = sets["nested"]
    out["rho_overshoot"] = {n: spearman([r["indices"][n] for r in ok], [r["nested"]["worst_overshoot_px"] for r in ok])
                            for n in INDEX_NAMES}
    out["rho_nested_transferred"] = spearman([r["transferred"]["time_per_waypoint_s"] for r in nested],
                                             [r["nested"]["time_per_waypoint_s"] for r in nested])
    return out


def _better(name: str) -> str:
    return "lower" if name == "weighted_fitness" else INDICES[name].better


def table_markdown(records: list[dict], corr: dict, meta: str) -> str:
    """The correlation table: ρ(index, time per waypoint) per index and gain set."""
    n = corr["n"]
    lines = [f"Index–loop correlation: {meta}", "",
             f"| index (better) | ρ, nested gains (n = {n['nested']}) | ρ, nested, every constraint met "
             f"(n = {n['nested_feasible']}) | ρ, transferred gains (n = {n['transferred']}) | ρ with the overshoot |",
             "|---|---|---|---|---|"]
    for name, row in corr["rho"].items():
        over = corr["rho_overshoot"].get(name, math.nan)
        lines.append(f"| {name} ({_better(name)}) | {row['nested']:+.2f} | {row['nested_feasible']:+.2f} | "
                     f"{row['transferred']:+.2f} | {'—' if name == 'weighted_fitness' else f'{over:+.2f}'} |")
    lines += ["", f"ρ of the transferred-gain time with the nested-gain time: {corr['rho_nested_transferred']:+.2f}"]
    return "\n".join(lines)


def plot_index_loop(records: list[dict], corr: dict, path) -> None:
    """One panel per index (and the weighted fitness): the index against the time per waypoint with
    nested gains, designs meeting every constraint filled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    names = [n for n in (*INDEX_NAMES, "weighted_fitness") if not n.endswith("_h") or n == "cn_h"]
    rs = [r for r in records if "indices" in r and _reaches(r, "nested")]
    cols = 4
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 2.6 * rows), dpi=100, squeeze=False)
    t = np.array([r["nested"]["time_per_waypoint_s"] for r in rs])
    feas = np.array([r["nested"]["feasible"] for r in rs], bool)
    for ax, name in zip(axes.flat, names):
        v = np.array([r["weighted_fitness"] if name == "weighted_fitness" else r["indices"][name] for r in rs])
        ax.scatter(v[~feas], t[~feas], s=8, facecolors="none", edgecolors="C0", lw=0.6, label="a constraint violated")
        ax.scatter(v[feas], t[feas], s=8, color="C1", label="every constraint met")
        if name != "weighted_fitness" and np.all(v > 0):
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())  # decades only: the minor labels overlap
        ax.set_title(f"{name} ({_better(name)} better): ρ = {corr['rho'][name]['nested']:+.2f}", fontsize=8)
        ax.set_ylabel("s / waypoint (nested gains)", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=6)
    fig.suptitle(f"{len(rs)} random weld-line designs with their own nested gains (closed-form cameras)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="mjmanip bench index-loop", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/index_loop"),
                    help="output folder: index_loop.json, index_loop.md, index_loop.png and the journal")
    ap.add_argument("--quick", action="store_true", help="12 designs, 4 gain runs each")
    ap.add_argument("--designs", type=int, default=None, help="designs that reach the task (default 240; quick 12)")
    ap.add_argument("--budget", type=int, default=None, help="nested gain runs per design (default 8; quick 4)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the design draws (default 0)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes, one design each (default 2)")
    ap.add_argument("--scheduler", default=None, help="dask scheduler address, e.g. tcp://10.0.0.5:8786")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar on standard error")
    ap.add_argument("--resume", type=Path, default=None, metavar="DIR",
                    help="continue the interrupted run in DIR: its finished designs are kept")
    return ap


def _write(args, records: list[dict], units: list[dict], draws: int, wall: float, partial: bool) -> str:
    corr = correlations(records)
    meta = (f"{len(records)} of {len(units)} designs reaching the weld line (of {draws} uniform draws, seed "
            f"{args.seed}), nested gains from {units[0]['budget']} closed-loop runs each, closed-form cameras, "
            f"{wall:.0f} s wall" + (" (interrupted: partial)" if partial else ""))
    text = table_markdown(records, corr, meta)
    write_json(args.out / "index_loop.json", {"records": records, "correlations": corr, "meta": meta,
                                              "partial": partial, "wall_s": wall, "draws": draws,
                                              "weights": {n: DEFAULT_WEIGHTS.get(n, 0.0) for n in THESIS_INDICES}})
    (args.out / "index_loop.md").write_text(text + "\n")
    if any("indices" in r for r in records):
        plot_index_loop(records, corr, args.out / "index_loop.png")
    return text


def main(argv=None) -> int:
    ap = _parser()
    args = parse_run(ap, argv, "index-loop run")
    n = args.designs or (12 if args.quick else 240)
    budget = args.budget or (4 if args.quick else 8)
    if n < 3 or budget < 1:
        ap.error(f"--designs must be at least 3 and --budget at least 1, got {n} and {budget}")
    check_scheduler(ap, args.scheduler)
    try:
        check_output_dir(args.out)
    except ValueError as exc:
        ap.error(str(exc))
    X, draws = draw_designs(n, args.seed)
    if len(X) < n:
        ap.error(f"only {len(X)} of {draws} draws reach the weld line; ask for fewer --designs")
    units = [{"k": k, "x": x, "budget": budget} for k, x in enumerate(X)]
    try:
        journal = start_journal(args, {"designs": n, "budget": budget, "seed": args.seed, "draws": draws}, argv)
    except ValueError as exc:
        ap.error(str(exc))
    return run_journaled(args, journal, units, study, _failed, what="index-loop", unit="design",
                         write=lambda recs, wall, partial: _write(args, recs, units, draws, wall, partial),
                         command="mjmanip bench index-loop",
                         wrote=f"{args.out / 'index_loop.json'}, index_loop.md, index_loop.png",
                         failure=lambda r: f"design {r['k']} failed: {r['failed']}")

if __name__ == "__main__":
    raise SystemExit(main())
