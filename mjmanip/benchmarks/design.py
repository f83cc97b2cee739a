"""Benchmark of the design evaluation: in-place model editing against recompilation and RTB, and
the quality of the 6-DOF design against another version of the package.

    python -m mjmanip.benchmarks.design [--n 200] [--repeat 3] [--workers 2] [--no-full-run]
    python -m mjmanip.benchmarks.design --against OLD_TREE [--seeds 5] [--repeat 10]

Design evaluations per second on one EvoNorm-like population of N designs, 3-DOF on the weld line
and 6-DOF on the tube weld: :class:`mjmanip.design.DesignEvaluator` in place against
:class:`RecompilingEvaluator` (an MJCF per design), IKSolver + IndexEvaluator and Robotics Toolbox;
then full EvoNorm runs. ``--against`` runs this file's 6-DOF rate and quality measurements in two
processes, one on this package and one on the package under OLD_TREE (e.g. a ``git worktree`` of an
earlier commit), side by side (:func:`compare`). Prints markdown tables; rows and results:
docs/design.md (*Benchmark*).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from concurrent.futures import ProcessPoolExecutor
from typing import Callable

import numpy as np

import mjmanip  # noqa: F401
import mujoco
from mjmanip import design as D
from mjmanip.kinematics.ik import IKSolver
from mjmanip.kinematics.index_evaluator import IndexEvaluator
from mjmanip.kinematics.indices import (condition_number, dynamic_isotropy, dynamic_manipulability,
                                        force_manipulability, kinematic_manipulability, min_singular_value)
from mjmanip.kinematics.site import site_kinematics
from mjmanip.model import robots
from mjmanip.model.mjcf import to_mjcf, to_model
from mjmanip.model.tasks import TUBE_WELD, WELD_LINE
from mjmanip.model.transforms import rpy_to_matrix
from mjmanip.design.reach import REACH_TOLERANCE_M
from mjmanip.util.jsonio import dumps, write_json

PI = np.pi
PROBLEMS = {
    "3-DOF (angular3, weld line)": (robots.angular3, WELD_LINE,
                                    {"d?": (0, 3), "a?": (0, 3.5), "alpha?": (-PI, PI), "m[xyz]?": (-3, 3), "m?": (0.5, 3)}),
    "6-DOF (FANUC seed, tube weld)": (robots.fanuc_arc_mate_100, TUBE_WELD,
                                      {"d?": (0, 0.8), "a?": (0, 0.8), "alpha?": (-PI, PI), "m[xyz]?": (-0.3, 0.3),
                                       "m?": (0.5, 8)}),
}
BATCH_MJCF = "MJCF per design, batch"
SINGLE_MJCF = "MJCF per design, one design per call"


class RecompilingEvaluator(D.DesignEvaluator):
    """:class:`~mjmanip.design.DesignEvaluator` with a freshly compiled MJCF model per design.

    Only the source of a design's model differs (``_prepare`` / ``_kinematics``): decode →
    ``to_model`` → ``MjData`` per design, then :func:`mjmanip.kinematics.site.site_kinematics` on each
    design's own model (one switch per design and pass, no edit). The IK (batched over designs ×
    poses × starts), the indices and the QEP are the same code.
    """

    def _prepare(self, X):
        space = self.problem.space
        return [(m, mujoco.MjData(m)) for m in (to_model(space.decode(x), scene=False) for x in X)]

    def _kinematics(self, models, owner, Q, *, mass=False):
        C, n = Q.shape
        out = (np.empty((C, 3)), np.empty((C, 3, 3)), np.empty((C, 6, n)), np.empty((C, n, n)) if mass else None)
        cuts = (np.flatnonzero(owner[1:] != owner[:-1]) + 1).tolist()
        for a, b in zip([0] + cuts, cuts + [C]):  # runs of one design's configurations
            model, data = models[owner[a]]
            site_kinematics(model, data, self.site_id, Q[a:b], mass=mass,
                            out=tuple(None if x is None else x[a:b] for x in out))
        return out


def population(space, robot, n, seed=0):
    b = space.bounds
    x0 = space.encode(robot, clip=True)
    rng = np.random.default_rng(seed)
    X = np.clip(x0 + 0.05 * (b[:, 1] - b[:, 0]) * rng.standard_normal((n, space.dim)), b[:, 0], b[:, 1])
    X[0] = x0
    return X


def rtb_evaluator(space, task, warm) -> Callable[[np.ndarray], None]:
    import roboticstoolbox as rtb
    from spatialmath import SE3

    pose = task.shape[1] == 6
    targets = []
    for t in task:
        T = np.eye(4)
        T[:3, 3] = t[:3]
        if pose:
            T[:3, :3] = rpy_to_matrix(t[3:])
        targets.append(SE3(T, check=False))
    mask = None if pose else np.array([1, 1, 1, 0, 0, 0], float)
    rows = slice(0, 6) if pose else slice(0, 3)

    def run(X):
        for x in X:
            r = space.decode(x)
            links = [rtb.RevoluteDH(d=l.d, a=l.a, alpha=l.alpha, offset=l.offset, flip=l.flip, m=l.mass, r=l.com,
                                    I=np.asarray(l.inertia)) for l in r.links]
            rr = rtb.DHRobot(links, base=SE3(np.asarray(r.base), check=False), tool=SE3(np.asarray(r.tool), check=False))
            Q = [rr.ik_LM(T, q0=warm[p], mask=mask, ilimit=100, slimit=8, tol=1e-14)[0] for p, T in enumerate(targets)]
            J = np.array([rr.jacob0(q)[rows] for q in Q])
            M = np.array([rr.inertia(q) for q in Q])
            for f in (condition_number, kinematic_manipulability, force_manipulability, min_singular_value):
                f(J)
            dynamic_manipulability(J, M)
            dynamic_isotropy(M)

    return run


def recompile_cost(space, X) -> dict[str, float]:
    """Milliseconds per design of each step of a recompilation (min of 3)."""
    def best(fn):
        return min(timeit(fn) for _ in range(3)) / len(X) * 1e3

    def timeit(fn):
        t = time.perf_counter()
        fn()
        return time.perf_counter() - t

    robots_ = [space.decode(x) for x in X]
    xmls = [to_mjcf(r, scene=False) for r in robots_]
    models = [mujoco.MjModel.from_xml_string(s) for s in xmls]
    return {"decode": best(lambda: [space.decode(x) for x in X]),
            "to_mjcf": best(lambda: [to_mjcf(r, scene=False) for r in robots_]),
            "compile": best(lambda: [mujoco.MjModel.from_xml_string(s) for s in xmls]),
            "MjData": best(lambda: [mujoco.MjData(m) for m in models])}


def bench_problem(label, ctor, task, free, n, repeat):
    robot = ctor()
    space = D.DesignSpace(robot, free)
    problem = D.DesignProblem(space, task)
    X = population(space, robot, n)
    ev = D.DesignEvaluator(problem)
    rc = RecompilingEvaluator(problem)
    warm = ev.evaluate(X[:1]).q[0]
    same = ev.evaluate(X, warm), rc.evaluate(X, warm)
    agree = float(np.mean(np.isclose(same[0].values, same[1].values, rtol=1e-6, atol=0)))

    def naive(Xs):
        for x in Xs:
            model = to_model(space.decode(x), scene=False)
            solver = IKSolver(model, q_range=ev.q_range, orientation_weight=ev.lm_weight)
            idx = IndexEvaluator(model, rows=problem.rows, indices=problem.indices)
            idx.values(np.array([r.q for r in solver.solve_batch(task, q0=warm, n_starts=8)]))

    rows: dict[str, Callable[[np.ndarray], object]] = {
        "in place, batch": lambda Xs: ev.evaluate(Xs, warm),
        "in place, one design per call": lambda Xs: [ev.evaluate(x[None], warm) for x in Xs],
        BATCH_MJCF: lambda Xs: rc.evaluate(Xs, warm),
        SINGLE_MJCF: lambda Xs: [rc.evaluate(x[None], warm) for x in Xs],
        "MJCF per design, IKSolver + IndexEvaluator": naive,
        "RTB DHRobot per design, ik_LM": rtb_evaluator(space, task, warm),
    }
    for fn in rows.values():
        fn(X[:2])  # warm-up (imports, caches)
    best = {name: np.inf for name in rows}
    for _ in range(repeat):  # interleaved, so a load spike hits every row alike
        for name, fn in rows.items():
            t = time.perf_counter()
            fn(X)
            best[name] = min(best[name], time.perf_counter() - t)
    out = {name: n / dt for name, dt in best.items()}
    for name, r in out.items():
        print(f"  {label} / {name}: {r:.0f} evals/s", flush=True)
    cost = recompile_cost(space, X[:50])
    print(f"  {label}: recompilation per design " + ", ".join(f"{k} {v:.2f} ms" for k, v in cost.items())
          + f"; in-place and recompiled evaluations agree on {100 * agree:.1f} % of the index values (rtol 1e-6)",
          flush=True)
    return out, cost, agree


def full_run(workers):
    ctor, task, free = PROBLEMS["6-DOF (FANUC seed, tube weld)"]
    robot = ctor()
    res = {}
    for fit in ("weighted", "discriminant"):
        for w in (1, workers) if workers > 1 else (1,):
            problem = D.DesignProblem(D.DesignSpace(robot, free), task)
            ex = ProcessPoolExecutor(w) if w > 1 else None
            try:
                t = time.perf_counter()
                r = D.design(problem, fitness=fit, pop_size=100, generations=100, seed=0, x0=robot, executor=ex)
                dt = time.perf_counter() - t
            finally:
                if ex is not None:
                    ex.shutdown()
            res[(fit, w)] = (dt, r.nfev, float(r.evaluation.qep[0]))
            print(f"  full run {fit}, {w} process(es): {dt:.1f} s, QEP {r.evaluation.qep[0]:.2g}", flush=True)
    return res


# --------------------------------------------------------------------------------------------
# quality of the 6-DOF design, and old against new side by side
# --------------------------------------------------------------------------------------------
SIX = "6-DOF (FANUC seed, tube weld)"
#: The quality check's runs: the tube-weld design (FANUC seed and bounds, weighted fitness),
#: population 100 × 100, these EvoNorm seeds.
QUALITY_SEEDS = (0, 1, 2, 3, 4)
#: Relative difference of two best fitnesses below which they are the same: the index values a
#: fitness rests on are fixed to ~1e-12 relative (the characteristic lengths to round-off).
FITNESS_RTOL = 1e-9


def quality_run(seed: int, pop_size: int = 100, generations: int = 100) -> dict:
    """One tube-weld design (:data:`PROBLEMS` 6-DOF, weighted fitness, seeded with the FANUC): its
    best fitness, the best design's QEP and reached poses, evaluations, wall time. Uses only API
    every version of the package has, so :func:`compare` can run it on an older one."""
    ctor, task, free = PROBLEMS[SIX]
    robot = ctor()
    problem = D.DesignProblem(D.DesignSpace(robot, free), task)
    t = time.perf_counter()
    res = D.design(problem, fitness="weighted", pop_size=pop_size, generations=generations, seed=seed, x0=robot)
    dt = time.perf_counter() - t
    ev = res.evaluation
    return {"seed": seed, "best_fitness": float(res.fun), "qep": float(ev.qep[0]),
            "reached": [bool(v) for v in ev.reached[0]], "nfev": int(res.nfev), "seconds": dt,
            "reaching_evaluated": int(np.sum(res.archive_qep <= REACH_TOLERANCE_M ** 2))}


def quality_summary(runs: list[dict]) -> dict:
    """Over the seeds: the median best fitness, how often each pose is reached by the best
    design, the median and largest QEP, evaluations per second."""
    return {"median_best_fitness": float(np.median([r["best_fitness"] for r in runs])),
            "reached_per_pose": np.sum([r["reached"] for r in runs], axis=0).tolist(),
            "median_qep": float(np.median([r["qep"] for r in runs])), "max_qep": float(max(r["qep"] for r in runs)),
            "evals_per_s": float(sum(r["nfev"] for r in runs) / sum(r["seconds"] for r in runs)), "seeds": len(runs)}


def quality_verdict(new: dict, old: dict, qep_floor: float) -> dict:
    """The project's rule (issue 29): the best fitness no worse at the median (to
    :data:`FITNESS_RTOL`), every pose reached as often, the QEP no worse — at the median, or within
    ``qep_floor``, what the IK tolerances allow (P (tol_p² + tol_o²)): below it a QEP is where the
    solver's last step landed."""
    f_new, f_old = new["median_best_fitness"], old["median_best_fitness"]
    checks = {"fitness": f_new <= f_old + FITNESS_RTOL * abs(f_old),
              "reach": all(a >= b for a, b in zip(new["reached_per_pose"], old["reached_per_pose"])),
              "qep": new["median_qep"] <= max(old["median_qep"], qep_floor)}
    return {**checks, "passed": all(checks.values())}


def qep_floor(problem: D.DesignProblem) -> float:
    """P (tol_p² + (w_o tol_o)²): the most a QEP of a design whose IK converged at every pose can be."""
    return problem.n_poses * (problem.tol_position ** 2 + (problem.qep_orientation_weight * problem.tol_orientation) ** 2)


def _six_dof_problem() -> D.DesignProblem:
    ctor, task, free = PROBLEMS[SIX]
    return D.DesignProblem(D.DesignSpace(ctor(), free), task)


def _worker(argv: list[str]) -> None:
    """A measurement process of :func:`compare` (this file loaded by path, the package from
    PYTHONPATH): ``rate N`` answers each line on standard input with one timed evaluation of the
    N-design 6-DOF population; ``quality SEED...`` prints one :func:`quality_run` per seed (JSON)."""
    print(dumps({"package": str(Path(D.__file__).resolve().parents[2])}, indent=None), flush=True)
    if argv[0] == "rate":
        ctor, task, free = PROBLEMS[SIX]
        robot = ctor()
        problem = D.DesignProblem(D.DesignSpace(robot, free), task)
        X = population(problem.space, robot, int(argv[1]))
        ev = D.DesignEvaluator(problem)
        warm = ev.evaluate(X[:1]).q[0]
        ev.evaluate(X[:2], warm)  # warm-up
        for _ in sys.stdin:
            t = time.perf_counter()
            r = ev.evaluate(X, warm)
            print(dumps({"seconds": time.perf_counter() - t, "reached": int(r.reached.sum())}, indent=None), flush=True)
    else:
        for seed in argv[1:]:
            print(dumps(quality_run(int(seed)), indent=None), flush=True)


def _spawn(tree: Path, *args: str) -> subprocess.Popen:
    loader = ("import importlib.util, sys; s = importlib.util.spec_from_file_location('_bench_design', sys.argv[1]); "
              "m = importlib.util.module_from_spec(s); s.loader.exec_module(m); m._worker(sys.argv[2:])")
    env = {**os.environ, "PYTHONPATH": str(tree)}
    p = subprocess.Popen([sys.executable, "-c", loader, __file__, *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                         text=True, env=env, cwd=tempfile.gettempdir())  # neither tree in the cwd
    head = json.loads(p.stdout.readline())
    if Path(head["package"]) != tree.resolve():
        p.kill()
        raise RuntimeError(f"the process meant for {tree} imported mjmanip from {head['package']}")
    return p


def compare(against: str | Path, *, n: int = 200, repeat: int = 10, seeds=QUALITY_SEEDS) -> dict:
    """This package against the one under ``against``, side by side: the 6-DOF evaluations per
    second (two processes evaluating the same N designs, one evaluation each in turn, ``repeat``
    rounds: the best and the median of the per-round ratios) and the quality runs of ``seeds``
    (both processes at once, so they share the machine's load)."""
    trees = {"old": Path(against), "new": Path(D.__file__).resolve().parents[2]}
    procs = {k: _spawn(t, "rate", str(n)) for k, t in trees.items()}
    times: dict[str, list[float]] = {k: [] for k in procs}
    reached = {}
    try:
        for _ in range(repeat):
            for k, p in procs.items():
                p.stdin.write("go\n")
                p.stdin.flush()
                out = json.loads(p.stdout.readline())
                times[k].append(out["seconds"])
                reached[k] = out["reached"]
    finally:
        for p in procs.values():
            p.stdin.close()
            p.wait()
    t_old, t_new = np.array(times["old"]), np.array(times["new"])
    rate = {"old_best": n / t_old.min(), "new_best": n / t_new.min(), "old_median": n / np.median(t_old),
            "new_median": n / np.median(t_new), "ratio_best": t_old.min() / t_new.min(),
            "ratio_median_of_rounds": float(np.median(t_old / t_new)), "reached_old": reached["old"],
            "reached_new": reached["new"], "population": n, "rounds": repeat}
    runs = {}
    procs = {k: _spawn(t, "quality", *map(str, seeds)) for k, t in trees.items()}
    for k, p in procs.items():
        runs[k] = [json.loads(line) for line in p.stdout]
        p.wait()
    summary = {k: quality_summary(v) for k, v in runs.items()}
    verdict = quality_verdict(summary["new"], summary["old"], qep_floor(_six_dof_problem()))
    return {"trees": {k: str(v) for k, v in trees.items()}, "rate": rate, "runs": runs, "summary": summary,
            "verdict": verdict}


def compare_tables(res: dict) -> list[str]:
    """Markdown lines of a :func:`compare` result: the rates, each seed's run, the verdict."""
    r, s = res["rate"], res["summary"]
    lines = [f"6-DOF evaluations/s, {r['population']} designs, old and new evaluating in turn, {r['rounds']} rounds:", "",
             "| | old | new | new / old |", "|---|---|---|---|",
             f"| best round | {r['old_best']:.0f} | {r['new_best']:.0f} | {r['ratio_best']:.2f} |",
             f"| median round | {r['old_median']:.0f} | {r['new_median']:.0f} | {r['ratio_median_of_rounds']:.2f} (median of the rounds' ratios) |",
             f"| (design, pose) pairs reached | {r['reached_old']} | {r['reached_new']} | |", "",
             f"Quality, tube weld, weighted fitness, 100 × 100, seeds {', '.join(str(x['seed']) for x in res['runs']['new'])}:", "",
             "| seed | old best fitness | new best fitness | old QEP (m²) | new QEP (m²) | old reached | new reached | old evals/s | new evals/s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for a, b in zip(res["runs"]["old"], res["runs"]["new"]):
        lines.append(f"| {a['seed']} | {a['best_fitness']:.6g} | {b['best_fitness']:.6g} | {a['qep']:.3g} | {b['qep']:.3g} | "
                     f"{sum(a['reached'])}/{len(a['reached'])} | {sum(b['reached'])}/{len(b['reached'])} | "
                     f"{a['nfev'] / a['seconds']:.0f} | {b['nfev'] / b['seconds']:.0f} |")
    v = res["verdict"]
    f_old, f_new = s["old"]["median_best_fitness"], s["new"]["median_best_fitness"]
    lines += ["", f"Median best fitness old {f_old:.6g}, new {f_new:.6g}, new − old {f_new - f_old:.2g} "
                  f"({'no worse' if v['fitness'] else 'WORSE'}); poses reached per pose over the seeds old "
                  f"{s['old']['reached_per_pose']}, new {s['new']['reached_per_pose']} ({'as often' if v['reach'] else 'LESS OFTEN'}); "
                  f"median QEP old {s['old']['median_qep']:.3g}, new {s['new']['median_qep']:.3g} m² "
                  f"({'no worse' if v['qep'] else 'WORSE'}); quality check {'passed' if v['passed'] else 'FAILED'}."]
    return lines


def quality_rows(against: str | Path, quick: bool = False) -> list[dict]:
    """The ``design_quality_6dof`` row: :func:`compare` with the package under ``against``; value 1
    when the quality check passes (--quick: 3 seeds, 4 rate rounds)."""
    res = compare(against, repeat=4 if quick else 10, seeds=QUALITY_SEEDS[:3] if quick else QUALITY_SEEDS)
    print("\n".join("  " + line for line in compare_tables(res)), flush=True)
    s, v, r = res["summary"], res["verdict"], res["rate"]
    return [{"name": "design_quality_6dof",
             "what": f"6-DOF tube-weld design quality, weighted fitness, 100 × 100, {s['new']['seeds']} seeds, "
                     f"against {against}: 1 if the check passes",
             "value": float(v["passed"]), "unit": "check passed", "anchor": f"the package under {against}",
             "anchor_value": 1.0, "ratio": r["ratio_median_of_rounds"],
             "ratio_is": "6-DOF evaluations/s, this package / the other, median of interleaved rounds",
             "checks": v, "summary": s, "rate": r}]


def rate_table(results) -> list[str]:
    labs = list(results)
    short = [lab.split(" (")[0] for lab in labs]
    head = ([f"{s}: evals/s" for s in short] + [f"{s}: × vs MJCF batch" for s in short]
            + [f"{s}: × vs MJCF one by one" for s in short])
    lines = ["| evaluation | " + " | ".join(head) + " |", "|---" * (1 + len(head)) + "|"]
    for name in results[labs[0]][0]:
        cells = [f"{results[l][0][name]:.0f}" for l in labs]
        cells += [f"{results[l][0][name] / results[l][0][BATCH_MJCF]:.1f}" for l in labs]
        cells += [f"{results[l][0][name] / results[l][0][SINGLE_MJCF]:.1f}" for l in labs]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "| recompilation per design (ms) | " + " | ".join(results[labs[0]][1]) + " | total |",
              "|---" * (2 + len(results[labs[0]][1])) + "|"]
    for s, l in zip(short, labs):
        cost = results[l][1]
        lines.append(f"| {s} | " + " | ".join(f"{v:.2f}" for v in cost.values()) + f" | {sum(cost.values()):.2f} |")
    return lines


def rows(quick: bool = False) -> list[dict]:
    """This benchmark's rows for ``mjmanip bench all``: design evaluations per second in place
    (batch) for the 3-DOF and 6-DOF problems, against recompiling an MJCF per design (batch) and
    against Robotics Toolbox, all measured on the same population in this run."""
    n, repeat = (60, 2) if quick else (200, 3)
    out = []
    for (label, spec), key in zip(PROBLEMS.items(), ("3dof", "6dof")):
        rates, _, agree = bench_problem(label, *spec, n, repeat)
        for name, anchor in (("", BATCH_MJCF), ("_vs_rtb", "RTB DHRobot per design, ik_LM")):
            out.append({"name": f"design_evals_{key}{name}", "what": f"design evaluation in place, batch — {label}",
                        "value": rates["in place, batch"], "unit": "evaluations/s", "anchor": anchor,
                        "anchor_value": rates[anchor], "ratio": rates["in place, batch"] / rates[anchor],
                        "population": n, "index_values_agree_with_recompiled": agree})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=200, help="population size for the rate measurements")
    ap.add_argument("--repeat", type=int, default=3, help="runs per row (the best counts)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--no-full-run", action="store_true", help="skip the full EvoNorm runs")
    ap.add_argument("--against", metavar="TREE", help="compare the 6-DOF rate and design quality with the package "
                    "under TREE (e.g. a git worktree of an earlier commit), side by side")
    ap.add_argument("--seeds", type=int, default=len(QUALITY_SEEDS), help="quality runs per tree with --against")
    ap.add_argument("--json", metavar="FILE", help="with --against: write the comparison as JSON")
    args = ap.parse_args(argv)
    if args.n < 10 or args.repeat < 1:
        ap.error("--n must be >= 10 and --repeat >= 1")
    if args.against:
        if not (Path(args.against) / "mjmanip" / "__init__.py").is_file():
            ap.error(f"--against: {args.against} holds no mjmanip package")
        res = compare(args.against, n=args.n, repeat=args.repeat, seeds=tuple(range(args.seeds)))
        print("\n".join(compare_tables(res)))
        if args.json:
            write_json(args.json, res)
        return 0
    t0 = time.perf_counter()
    results = {lab: bench_problem(lab, *spec, args.n, args.repeat) for lab, spec in PROBLEMS.items()}
    runs = {} if args.no_full_run else full_run(args.workers)
    lines = rate_table(results)
    if runs:
        lines += ["", "| full EvoNorm run, 6-DOF tube weld, 100 × 100 | processes | evaluations | wall time (s) | "
                      "QEP of the best (m²) |", "|---|---|---|---|---|"]
        for (fit, w), (dt, nfev, qep) in runs.items():
            lines.append(f"| {fit} fitness | {w} | {nfev} | {dt:.1f} | {qep:.2g} |")
    print()
    print(f"{os.cpu_count()} CPUs (shared); load average at the end {os.getloadavg()[0]:.2f}; "
          f"total {time.perf_counter() - t0:.0f} s\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
