"""Benchmark: damped-least-squares IK vs EvoNorm IK on the thesis tasks ([D ch. 4]).

    python -m mjmanip.benchmarks.ik [--seeds 10] [--quick] [--doc FILE] [--no-write]

Each task point of every (robot, task) case and seed is solved by :meth:`IKSolver.solve`,
:meth:`IKSolver.solve_batch`, :meth:`IKSolver.solve_many` and :meth:`IKSolver.solve_evonorm`
(populations 60 and 200). The table and a reachability table are printed and, unless ``--quick`` or
``--no-write``, written between the BENCH markers of ``--doc`` (default docs/ik.md, *Benchmark*).
"""
from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import numpy as np

import mjmanip
from mjmanip.kinematics.ik import IKSolver
from mjmanip.model import robots
from mjmanip.model.tasks import TUBE_WELD as TASK_B, WELD_LINE as TASK_A

CASES = [  # (robot, task label, targets)
    ("angular3", "A (position)", TASK_A),
    ("scara", "A (position)", TASK_A),
    ("angular6", "A (position)", TASK_A),
    ("fanuc_arc_mate_100", "B (pose)", TASK_B),
    ("angular6 on the floor", "B (pose)", TASK_B),
]
METHODS = ("DLS", "DLS batch", "DLS warm", "EvoNorm p60", "EvoNorm p200")
TOL = 1e-7


def checkout_doc() -> Path | None:
    """``docs/ik.md`` next to the imported package when it exists (a source checkout), else None."""
    path = Path(mjmanip.__file__).resolve().parents[1] / "docs" / "ik.md"
    return path if path.is_file() else None


def build(name: str):
    if name == "angular6 on the floor":  # 3 m up (the thesis' mounting) it cannot reach the tube
        return robots.angular6(base_height=0.0)
    return robots.get(name)


def run_method(solver: IKSolver, method: str, targets: np.ndarray, seed: int):
    t0 = time.perf_counter()
    if method == "DLS":
        res = [solver.solve(t, seed=seed * 100 + i, tol_position=TOL, tol_orientation=TOL)
               for i, t in enumerate(targets)]
    elif method == "DLS batch":  # target i gets seed seed * 100 + i, as in "DLS"
        res = solver.solve_batch(targets, seed=seed * 100, tol_position=TOL, tol_orientation=TOL)
    elif method == "DLS warm":
        res = solver.solve_many(targets, seed=seed, tol_position=TOL, tol_orientation=TOL)
    else:
        pop, gens = (60, 400) if method == "EvoNorm p60" else (200, 150)
        res = [solver.solve_evonorm(t, pop_size=pop, generations=gens, seed=seed * 100 + i,
                                    tol_position=TOL, tol_orientation=TOL) for i, t in enumerate(targets)]
    return res, (time.perf_counter() - t0) / len(targets)


def fmt(x: float) -> str:
    return "—" if x is None or not np.isfinite(x) else (f"{x:.1e}" if x < 0.01 or x >= 1000 else f"{x:.3g}")


def benchmark(seeds: int) -> tuple[str, float]:
    start = time.perf_counter()
    lines = ["| robot | task | method | success | median pos. error (m) | median orient. error (rad) "
             "| worst pos. error (m) | median evals / solve | time / solve (ms) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, task, targets in CASES:
        solver = IKSolver(build(name))
        for method in METHODS:
            ok, pe, oe, nfev, times = 0, [], [], [], []
            for s in range(seeds):
                res, dt = run_method(solver, method, targets, s)
                times.append(dt)
                for r in res:
                    ok += r.success
                    pe.append(r.position_error)
                    nfev.append(r.nfev)
                    if r.orientation_error is not None:
                        oe.append(r.orientation_error)
            total = seeds * len(targets)
            lines.append(f"| {name} | {task} | {method} | {ok}/{total} | {fmt(np.median(pe))} | "
                         f"{fmt(np.median(oe)) if oe else '—'} | {fmt(np.max(pe))} | {int(np.median(nfev))} | "
                         f"{1e3 * np.median(times):.2f} |")
    return "\n".join(lines), time.perf_counter() - start


def reachability() -> str:
    """Which robot reaches which task point (DLS, 32 starts, all branches)."""
    tasks = [("A position", TASK_A), ("B position", TASK_B[:, :3]), ("B pose", TASK_B)]
    lines = ["| robot | " + " | ".join(f"task {t}" for t, _ in tasks) + " | branches at A3 / B3 |",
             "|---|" + "---|" * len(tasks) + "---|"]
    for name in ("angular3", "scara", "angular6", "fanuc_arc_mate_100", "puma560"):
        solver = IKSolver(build(name))
        cells = []
        branches = []
        for label, targets in tasks:
            res = [solver.solve(t, n_starts=32, all_branches=True) for t in targets]
            reached = "".join("●" if r.success else "○" for r in res)
            miss = [r for r in res if not r.success]
            note = ""
            if miss:
                pe = max(r.position_error for r in miss)
                oe = max((r.orientation_error or 0.0) for r in miss)
                note = f", best miss {fmt(min(r.position_error for r in miss))} m" if pe > TOL else ""
                if oe > TOL:
                    note += f", orient. error ≥ {fmt(min(r.orientation_error for r in miss))} rad"
            cells.append(f"{reached} ({sum(r.success for r in res)}/5{note})")
            if label != "B position":
                k = len(res[2].solutions)
                branches.append("—" if not res[2].success else (f"{k} (redundant: a continuum)" if k == 32 else str(k)))
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {' / '.join(branches)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="3 seeds, print only")
    ap.add_argument("--doc", type=Path, default=None,
                    help="markdown file to write the tables into (default: docs/ik.md of the source checkout, "
                         "if the package is imported from one; otherwise only print)")
    ap.add_argument("--no-write", action="store_true", help="do not update the doc (docs/ik.md or --doc)")
    args = ap.parse_args(argv)
    seeds = 3 if args.quick else args.seeds
    table, wall = benchmark(seeds)
    reach = reachability()
    header = (f"{seeds} seeds × 5 task points per case; tolerance {TOL:g} m / {TOL:g} rad; "
              f"wall time {wall:.0f} s (single thread).")
    block = f"{header}\n\n{table}\n\nReachability (DLS, 32 starts; ● reached, ○ not):\n\n{reach}\n"
    print(block)
    if args.quick or args.no_write:
        return 0
    doc = args.doc or checkout_doc()
    if doc is None:
        print("no docs/ik.md next to the package (not a source checkout): printed only; give --doc FILE to "
              "write one", file=sys.stderr)
        return 0
    text = doc.read_text() if doc.exists() else ""
    begin, end = "<!-- BENCH:BEGIN (generated by scripts/bench_ik.py) -->", "<!-- BENCH:END -->"
    if begin in text and end in text:
        text = re.sub(re.escape(begin) + ".*?" + re.escape(end), lambda _: f"{begin}\n{block}{end}", text,
                      flags=re.S)
    else:
        text += f"\n{begin}\n{block}{end}\n"
    doc.write_text(text)
    print(f"wrote {doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
