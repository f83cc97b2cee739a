"""Regenerate ``design_reference.npz`` for tests/test_design_reference.py — only for an intended
change of the evaluator's results (say which in the commit).

    python tests/data/make_design_reference.py [--redraw] [PATH]

By default the stored inputs (each problem's 40 decision vectors ``x`` and the warm start
``warm``) are kept and the outputs re-evaluated with the installed mjmanip. ``--redraw`` draws a
new set of inputs of the same kind (the code of the original draw was not kept; its warm start is
reproduced exactly): the seed robot's decision vector (clipped into the bounds) first, then 39
perturbations of it by N(0, σ²), σ = 12 % (3-DOF) / 7 % (6-DOF) of the bound widths, numpy seed
7, clipped; warm-started from the seed's own IK solutions. Check that the test's premises still
hold after a redraw (some unreached poses, fewer than a quarter).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import mjmanip  # noqa: F401
from mjmanip import design as D
from mjmanip.model import robots
from mjmanip.model.tasks import TUBE_WELD, WELD_LINE

PI = np.pi
#: the two benchmark problems: template, task, free parameters with their bounds
PROBLEMS = {
    "three": (robots.angular3, WELD_LINE,
              {"d?": (0, 3), "a?": (0, 3.5), "alpha?": (-PI, PI), "m[xyz]?": (-3, 3), "m?": (0.5, 3)}),
    "six": (robots.fanuc_arc_mate_100, TUBE_WELD,
            {"d?": (0, 0.8), "a?": (0, 0.8), "alpha?": (-PI, PI), "m[xyz]?": (-0.3, 0.3), "m?": (0.5, 8)}),
}
SIGMA = {"three": 0.12, "six": 0.07}
#: the Evaluation fields stored per problem
FIELDS = ("q", "values", "success", "position_error", "orientation_error", "aggregate", "qep")


def problem(key: str) -> D.DesignProblem:
    ctor, task, free = PROBLEMS[key]
    return D.DesignProblem(D.DesignSpace(ctor(), free), task)


def draw_inputs(key: str, k: int = 40) -> tuple[np.ndarray, np.ndarray]:
    pr = problem(key)
    lo, hi = pr.space.bounds.T
    x0 = pr.space.encode(PROBLEMS[key][0](), clip=True)
    rng = np.random.default_rng(7)
    X = np.vstack([x0, np.clip(x0 + rng.normal(0.0, SIGMA[key] * (hi - lo), size=(k - 1, len(x0))), lo, hi)])
    warm = D.DesignEvaluator(pr).evaluate(x0[None]).q[0]
    return X, warm


def main(argv: list[str]) -> None:
    redraw = "--redraw" in argv
    args = [a for a in argv if a != "--redraw"]
    path = Path(args[0]) if args else Path(__file__).with_name("design_reference.npz")
    old = np.load(path) if path.exists() and not redraw else None
    data = {}
    for key in PROBLEMS:
        X, warm = draw_inputs(key) if old is None else (old[f"{key}_x"], old[f"{key}_warm"])
        ev = D.DesignEvaluator(problem(key)).evaluate(X, warm)
        data.update({f"{key}_x": X, f"{key}_warm": warm, **{f"{key}_{f}": getattr(ev, f) for f in FIELDS}})
    np.savez_compressed(path, **data)
    print(path)


if __name__ == "__main__":
    main(sys.argv[1:])
