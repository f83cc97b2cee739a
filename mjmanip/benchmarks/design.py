"""Benchmark of the design evaluation: in-place model editing against recompilation and RTB.

    python -m mjmanip.benchmarks.design [--n 200] [--repeat 3] [--workers 2] [--no-full-run]

Design evaluations per second on one EvoNorm-like population of N designs, 3-DOF on the weld line
and 6-DOF on the tube weld: :class:`mjmanip.design.DesignEvaluator` in place against
:class:`RecompilingEvaluator` (an MJCF per design), IKSolver + IndexEvaluator and Robotics Toolbox;
then full EvoNorm runs. Prints markdown tables; rows and results: docs/design.md (*Benchmark*).
"""
from __future__ import annotations

import argparse
import os
import time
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
    args = ap.parse_args(argv)
    if args.n < 10 or args.repeat < 1:
        ap.error("--n must be >= 10 and --repeat >= 1")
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
