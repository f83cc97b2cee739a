"""Co-design as a pipeline step (``mjmanip pipeline --co-design``): the search on the task's design
table (the same template and bounds as the index design) plus the cameras, seeded with the
template and the index-designed robot; its outputs (the trade-off figure, the search summary).
"""
from __future__ import annotations

import math
from concurrent.futures import Executor
from pathlib import Path

import numpy as np

from ..design.space import DesignSpace
from ..design.task_file import DesignSpec
from ..kinematics.indices import verdict_indices
from ..model.dh import DHRobot
from .evaluate import CoDesignProblem, evaluate_candidate
from .fitness import CoDesignFitness
from .search import CoDesignResult, co_design
from .space import CoDesignSpace

__all__ = ["co_design_budget", "run_co_design", "plot_tradeoff"]


def co_design_budget(quick: bool) -> tuple[int, int]:
    """(population, generations) of the surrogate search: quick 16 × 10, else 32 × 25."""
    return (16, 10) if quick else (32, 25)


def run_co_design(spec: DesignSpec, waypoints: np.ndarray, *, designed: DHRobot | None = None,
                  optimizer: str = "evonorm", seed: int = 0, quick: bool = True, time_limit_s: float = 10.0,
                  population: int | None = None, generations: int | None = None,
                  executor: Executor | None = None, render_finalists: bool = False,
                  progress: bool = True, nested_budget: int = 0, finalists: int = 8, sample: int = 8,
                  journal: str | Path | None = None, motors: bool = False) -> CoDesignResult:
    """Co-design a robot for a position task from ``spec`` (template, bounds, pins): the search of
    :func:`mjmanip.codesign.search.co_design` on the template's design space plus the cameras,
    seeded with the template (and ``designed``, the index-designed robot), its index terms and
    its Cartesian accuracy referenced to the template's (with the placement rule's cameras, over
    the whole task). ``render_finalists``: choose among the finalists on rendered runs set up as
    the pipeline sets up its comparison (its IK starts: 16 with ``quick``, else 32). ``nested_budget``
    > 0: every candidate (and the reference) is servoed with its own nested gains from that many
    closed-loop runs (:class:`~mjmanip.codesign.evaluate.CoDesignProblem`). ``finalists``,
    ``sample``: the validation set (:func:`~mjmanip.codesign.search.co_design`). ``journal``: a
    folder the search keeps each finished generation and validation run in, and continues from
    (the reference run is deterministic and made again). ``motors``: the motors in the decision vector
    too (:class:`~mjmanip.codesign.space.CoDesignSpace`; the seeds start from the rule's)."""
    W = np.asarray(waypoints, float)
    if W.shape[1] != 3:
        raise ValueError("co-design servoes position tasks: its surrogate runs the one-marker law, and a pose task "
                         "(x, y, z, μ, β, γ) needs the three-marker tool of mjmanip.plant.pose, not co-designed "
                         "yet; use a position task")
    space = CoDesignSpace(DesignSpace(spec.template, spec.free, pin=spec.pin, name=f"{spec.template.name}_codesign"),
                          motors=motors)
    indices = verdict_indices("position", [k == "P" for k in spec.template.kinds])
    problem = CoDesignProblem(space, W, indices, time_limit_s=time_limit_s, validation_starts=16 if quick else 32,
                              nested_budget=nested_budget)
    # seeds: the template and the index-designed robot, each with the rule's cameras and with the
    # widest lens allowed (the two ends of the image-scale trade-off)
    wide = {"lens_fraction": space.bound("lens_fraction")[0]} if "lens_fraction" in space.camera_free else {}
    x0 = [space.encode(spec.template), space.encode(spec.template, wide)]
    if designed is not None:
        x0 += [space.encode(designed), space.encode(designed, wide)]
    ref = evaluate_candidate(problem, x0[0], "full")  # the template with the rule's cameras, the whole task
    fitness = CoDesignFitness(indices, reference=ref.indices if ref.feasible else {},
                              reference_cartesian_mm=ref.worst_cartesian_mm if ref.feasible else None)
    pop, gens = co_design_budget(quick)
    return co_design(problem, fitness, optimizer=optimizer, pop_size=population or pop,
                     generations=generations or gens, seed=seed, x0=np.array(x0), executor=executor,
                     render_finalists=render_finalists, progress=progress, finalists=finalists, sample=sample,
                     journal=journal)


def plot_tradeoff(result: CoDesignResult, path: Path, *, chosen_full_time: float | None = None) -> Path:
    """Servo time (surrogate) against the Pareto index over the search's last generation and the
    whole archive's Pareto front, with the chosen design marked (its surrogate point, and its
    full-task time when given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    idx = result.pareto_index
    scores = result.archive
    pop = len(result.archive_x) // max(result.generations, 1)
    last = range(len(scores) - pop, len(scores))

    def pts(rows):
        rows = [i for i in rows if scores[i].all_reached and idx in scores[i].indices]
        return (np.array([scores[i].indices[idx] for i in rows]), np.array([scores[i].time_per_waypoint_s for i in rows]))

    fig, ax = plt.subplots(figsize=(5.2, 3.6), dpi=90)
    xa, ya = pts(range(len(scores)))
    ax.scatter(xa, ya, s=8, color="0.75", label="every candidate (surrogate)")
    xl, yl = pts(last)
    ax.scatter(xl, yl, s=16, color="C0", label="last generation")
    xp, yp = pts(result.pareto)
    order = np.argsort(xp)
    ax.plot(xp[order], yp[order], "-o", ms=4, color="C3", label="Pareto front")
    k = int(np.flatnonzero(np.all(np.isclose(result.archive_x, result.x), axis=1))[0])
    s = scores[k]
    if idx in s.indices:
        ax.scatter([s.indices[idx]], [s.time_per_waypoint_s], marker="*", s=160, color="C2", zorder=5,
                   label="chosen (surrogate)")
        if chosen_full_time is not None and math.isfinite(chosen_full_time):
            ax.scatter([s.indices[idx]], [chosen_full_time], marker="D", s=50, color="C2", zorder=5,
                       label="chosen, full task (rendered)")
    ax.set_xlabel(f"{idx} (mean over the task)")
    ax.set_ylabel("time per waypoint (s)")
    ax.set_title(f"co-design ({result.optimizer}, seed {result.seed}): servo time vs {idx}", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
