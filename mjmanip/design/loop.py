"""The design loop: EvoNorm [D §3.3] (:class:`mjmanip.optim.evonorm.EvoNorm`, ask/tell) on a
:class:`~mjmanip.design.evaluator.DesignProblem`, with seeding ("sembrado" [D §3.3.1]) and
population evaluation through any ``concurrent.futures.Executor``."""
from __future__ import annotations

import math
import pickle
import time
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..kinematics.indices import INDICES
from ..model.dh import DHRobot
from ..optim.evonorm import EvoNorm, EvoNormHistory
from ..util.checks import choice
from ..util.files import atomic_write_bytes
from .evaluator import DesignProblem, Evaluation, evaluate_population
from .fitness import DiscriminantFitness, WeightedSumFitness, pareto_front
from .reach import REACH_TOLERANCE_M

__all__ = ["DesignResult", "design"]


@dataclass
class DesignResult:
    """Outcome of :func:`design`.

    Attributes
    ----------
    x, robot : the best design and its :class:`DHRobot`.
    fun : its fitness; evaluation : its one-design :class:`Evaluation`.
    history : the EvoNorm :class:`~mjmanip.optim.evonorm.EvoNormHistory`; best_qep : (nit,) QEP of the
        best design after each generation.
    nfev, nit, stop_reason, seconds : budget used, wall time.
    fitness : the fitness object (its ``best`` holds the final BV_k for the discriminant method).
    archive_x, archive_qep, archive_aggregate, archive_f : every evaluated design.
    seed_clipped : seed parameters clipped into the bounds, ``{name: (value, clipped)}``.
    """

    problem: DesignProblem
    x: np.ndarray
    robot: DHRobot
    fun: float
    evaluation: Evaluation
    history: EvoNormHistory
    best_qep: np.ndarray
    nfev: int
    nit: int
    stop_reason: str
    seconds: float
    fitness: Any
    archive_x: np.ndarray
    archive_qep: np.ndarray
    archive_aggregate: np.ndarray
    archive_f: np.ndarray
    seed_clipped: dict

    def pareto(self, indices: Sequence[str] | None = None, *, qep_max: float = REACH_TOLERANCE_M ** 2) -> np.ndarray:
        """Archive rows that reach the task (QEP <= qep_max, default the reach tolerance squared: every
        pose within :data:`~mjmanip.design.reach.REACH_TOLERANCE_M`) and are non-dominated on ``indices``
        (each turned into a minimisation); default: the problem's indices but FM. FM is left out
        because FM ≡ 1/KM, so with both every design with a different KM would be non-dominated."""
        names = self.problem.indices
        if indices is None:
            indices = tuple(nm for nm in names if nm not in ("fm", "fm_h"))
        bad = [nm for nm in indices if nm not in names]
        if bad or not indices:
            raise ValueError(f"indices must be evaluated indices ({', '.join(names)}), got {list(indices)}")
        feas = np.flatnonzero(self.archive_qep <= qep_max)
        if feas.size == 0:
            return feas
        cols = [names.index(nm) for nm in indices]
        F = self.archive_aggregate[np.ix_(feas, cols)].copy()
        for j, nm in enumerate(indices):
            if INDICES[nm].better == "higher":
                F[:, j] = -F[:, j]
        return feas[pareto_front(F)]


def _settings(problem: DesignProblem, fitness, *rest) -> dict:
    """What a checkpoint must have been written with to be continued: the problem and the settings."""
    pr = problem
    return {"task": pr.task.tolist(), "space": [(p.name, p.lower, p.upper) for p in pr.space.parameters if p.free]
            + [repr(pr.space.template), pr.space.inertia],
            "indices": list(pr.indices), "ik": (pr.ik, pr.branch, pr.n_starts, pr.ik_seed, pr.aggregate),
            "fitness": fitness if isinstance(fitness, str) else getattr(fitness, "name", repr(fitness)),
            "run": [None if r is None else (r.tolist() if isinstance(r, np.ndarray) else r) for r in rest]}


def _restore(checkpoint, settings: dict):
    with open(checkpoint, "rb") as f:
        saved = pickle.load(f)  # a file this loop wrote (the run's own output folder)
    if saved["settings"] != settings:
        diff = [k for k in settings if saved["settings"].get(k) != settings[k]]
        raise ValueError(f"checkpoint {checkpoint}: written by a design of another problem or settings "
                         f"(different: {', '.join(diff)}); remove it or run with the same settings")
    return saved["state"]


def _seeds(space, x0) -> tuple[np.ndarray | None, dict]:
    """The seeds' decision vectors ("sembrado" [D §3.3.1]) — robots encoded with their parameters
    clipped into the bounds (and which were clipped), or vectors checked — or None."""
    clipped: dict = {}
    if x0 is None:
        return None, clipped
    seeds = [x0] if isinstance(x0, DHRobot) else list(x0) if not isinstance(x0, np.ndarray) else None
    if seeds is not None and all(isinstance(r, DHRobot) for r in seeds):
        for r in seeds:
            clipped.update(space.clipped(r))
        return np.array([space.encode(r, clip=True, strict=False) for r in seeds]), clipped
    return np.atleast_2d(space.check(x0, "x0")), clipped


def _fitness(problem: DesignProblem, fitness, X0: np.ndarray | None):
    """The fitness object of ``fitness`` (a name or a callable); the weighted sum referenced to the first seed."""
    if isinstance(fitness, str):
        choice(fitness, "fitness", ("discriminant", "weighted"))
        if fitness == "discriminant":
            return DiscriminantFitness(problem.indices)
        return (WeightedSumFitness.from_evaluation(evaluate_population(problem, X0[:1]))
                if X0 is not None else WeightedSumFitness())
    if callable(fitness):
        return fitness
    raise ValueError(f"fitness must be 'discriminant', 'weighted' or a callable, got {fitness!r}")


def design(
    problem: DesignProblem,
    *,
    fitness: str | Callable[[Evaluation], np.ndarray] = "discriminant",
    pop_size: int = 100,
    generations: int | None = 100,
    max_evals: int | None = None,
    target: float | None = None,
    seed: int | None = 0,
    x0: DHRobot | Sequence[DHRobot] | np.ndarray | None = None,
    sigma_mode: str = "std",
    select_frac: float = 0.25,
    executor: Executor | None = None,
    n_chunks: int | None = None,
    callback: Callable[[EvoNorm, Evaluation, Evaluation], bool | None] | None = None,
    checkpoint: str | Path | None = None,
) -> DesignResult:
    """Design a robot with EvoNorm [D §3.3] on ``problem``.

    Parameters
    ----------
    fitness : ``"discriminant"`` (:class:`DiscriminantFitness`, the thesis), ``"weighted"``
        (:class:`WeightedSumFitness` referenced to the first seed, or unreferenced without a
        seed), or a callable ``f(Evaluation) -> (k,)`` called once per generation, in order.
    pop_size, generations, max_evals, target, seed, sigma_mode, select_frac : EvoNorm settings
        (:class:`mjmanip.optim.evonorm.EvoNorm`).
    x0 : seed robot(s) ("sembrado" [D §3.3.1]) or decision vectors; robots are encoded with their
        parameters clipped into the bounds (reported in ``seed_clipped``).
    executor, n_chunks : evaluate each population through an Executor (:func:`evaluate_population`).
    callback : ``callback(es, evaluation, best)`` after every generation, with the generation's
        evaluation and the best design so far (a one-design :class:`Evaluation`); True stops the run.
    checkpoint : a file the loop's whole state is written to after every generation (atomically);
        when it exists at the start, the run continues from it — to the result an uninterrupted run
        gives (the optimiser's generator is part of the state) — provided it was written by a run of
        the same problem and settings (else ValueError naming what differs).

    Notes
    -----
    Every generation's designs are warm-started from the IK solutions of the best design so far
    (random starts are the fallback), and scored by the fitness in population order after the whole
    population is evaluated, so serial and executor runs give the same result.
    """
    if not isinstance(problem, DesignProblem):
        raise ValueError(f"problem must be a DesignProblem, got {type(problem).__name__}")
    space = problem.space
    if space.dim == 0:
        raise ValueError("problem.space has no free parameter: nothing to design (use evaluate_robot)")
    t_start = time.perf_counter()
    X0, clipped = _seeds(space, x0)
    fit = _fitness(problem, fitness, X0)
    es = EvoNorm(space.bounds, pop_size=pop_size, select_frac=select_frac, seed=seed, x0=X0,
                 sigma_mode=sigma_mode, generations=generations, max_evals=max_evals, target=target)
    warm = None
    best_f, best_ev = math.inf, None
    arch_x, arch_q, arch_a, arch_f, best_qep = [], [], [], [], []
    settings = _settings(problem, fitness, pop_size, generations, max_evals, target, seed, X0, sigma_mode, select_frac)
    if checkpoint is not None and Path(checkpoint).is_file():
        es, fit, warm, best_f, best_ev, (arch_x, arch_q, arch_a, arch_f, best_qep) = _restore(checkpoint, settings)
    reason = ""
    while not (reason := es.stop()):
        X = es.ask()
        if es.max_evals is not None:
            X = X[: es.max_evals - es.nfev]
        ev = evaluate_population(problem, X, warm, executor=executor, n_chunks=n_chunks)
        f = np.asarray(fit(ev), dtype=float)
        if f.shape != (len(X),):
            raise ValueError(f"fitness must return shape ({len(X)},), got {f.shape}")
        es.tell(X, f)
        fz = np.where(np.isnan(f), np.inf, f)
        i = int(np.argmin(fz))  # EvoNorm's rule: the first minimum, kept only if strictly better
        if best_ev is None or fz[i] < best_f:
            best_f, best_ev = float(fz[i]), ev.row(i)
            warm = best_ev.q[0]
        arch_x.append(X)
        arch_q.append(ev.qep)
        arch_a.append(ev.aggregate)
        arch_f.append(f)
        best_qep.append(float(best_ev.qep[0]))
        if checkpoint is not None:
            atomic_write_bytes(checkpoint, pickle.dumps({"settings": settings, "state": (
                es, fit, warm, best_f, best_ev, (arch_x, arch_q, arch_a, arch_f, best_qep))}))
        if callback is not None and callback(es, ev, best_ev):
            reason = "callback"
            break
    assert best_ev is not None and np.array_equal(es.best_x, best_ev.x[0])
    return DesignResult(
        problem=problem, x=best_ev.x[0].copy(), robot=space.decode(best_ev.x[0]), fun=best_f, evaluation=best_ev,
        history=es.history, best_qep=np.array(best_qep), nfev=es.nfev, nit=es.generation, stop_reason=reason,
        seconds=time.perf_counter() - t_start, fitness=fit, archive_x=np.concatenate(arch_x),
        archive_qep=np.concatenate(arch_q), archive_aggregate=np.concatenate(arch_a),
        archive_f=np.concatenate(arch_f), seed_clipped=clipped)
