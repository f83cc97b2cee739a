"""The co-design search: an ask/tell optimiser on the surrogate, then validation.

1. Every generation the optimiser proposes a population; each candidate is scored by the
   surrogate — the closed loop over the task's first steps only
   (:func:`~mjmanip.codesign.evaluate.evaluate_candidate` ``horizon="short"``) — through any
   ``concurrent.futures.Executor`` (a dask cluster through ``Client.get_executor()``), and the
   optimiser is told the :class:`~mjmanip.codesign.fitness.CoDesignFitness`.
2. The best ``finalists`` distinct candidates, and a sample of the archive spread over its fitness
   range, are re-run over the whole task (``horizon="full"``); the surrogate's Spearman rank
   correlation with the full metric (time per waypoint) over that set is reported. The whole task
   then ranks that set by the full fitness, and its best ``finalists`` are the finalists from here
   on: the surrogate sees two steps, so a pick of its whose later steps are slow or inaccurate gives
   way to a sampled candidate the whole task finds better.
3. With ``render_finalists`` (the pipeline's rendered measurement) the finalists are run over the whole
   task once more with rendered, segmented camera frames (``horizon="rendered"``, set up as the
   pipeline's comparison sets them up), and the chosen design is the finalist with the best
   rendered fitness among those that reach every waypoint; otherwise the best closed-form full
   fitness decides (the best full fitness if none reaches every waypoint). Closed-form cameras
   see through the robot and see a marker of any size: a finalist whose marker the robot hides
   at some waypoint, or whose marker is too small to segment, fails its rendered run and is not
   chosen. The pipeline then servoes the chosen design with rendered cameras; only those
   validated numbers are results.

Every evaluation is deterministic (closed-form cameras, seeded IK; rendered frames from the same
renderer), so a search gives the same result serially and through any executor whose workers
render with the same OpenGL (the rendered validation runs where the executor puts it).

With ``journal`` (a folder) each finished unit is kept as it finishes, atomically: every generation
(``gen_0003.pkl``: its population, fitness and scores, the optimiser's state after it — its
generator included — and the best fitness so far) and every validation run (``full_0005.pkl``,
``rendered_0002.pkl``); a search given the folder of an interrupted one continues from there to
the result an uninterrupted one gives. A worker process that dies has its candidates run again on
a fresh pool (:func:`mjmanip.util.parallel.run_units`); one that kills that pool too is scored
infeasible with the reason.
"""
from __future__ import annotations

import dataclasses
import math
import pickle
import time
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..design.fitness import pareto_front
from ..kinematics.indices import INDICES
from ..util.checks import number
from ..util.files import atomic_write_bytes, atomic_write_text
from ..util.journal import differences
from ..util.jsonio import dumps, read_json
from ..util.parallel import pool_like, run_units
from ..util.progress import advance, progress_bar
from .evaluate import CoDesignProblem, ServoScore, evaluate_candidate
from .fitness import CoDesignFitness
from .optimizers import make_optimizer
from .space import Candidate

__all__ = ["CoDesignResult", "co_design", "evaluate_many", "spearman"]


@dataclass(frozen=True)
class CoDesignResult:
    """Outcome of :func:`co_design`.

    Attributes
    ----------
    x, candidate : the chosen decision vector and its robot + camera keywords.
    full : the chosen design's full-task :class:`ServoScore` (closed-form cameras).
    rendered : its rendered full-task score (None without ``render_finalists``).
    archive_x, archive_f, archive : every surrogate evaluation (in order), its fitness and score.
    validated_x, validated_short, validated_full : the validation set with both scores, ranked by
        the full-task fitness (the first ``finalists`` are the finalists).
    validated_rendered : the finalists' rendered full-task scores (empty without ``render_finalists``).
    chosen_on : which runs the choice was made on, ``"rendered"`` or ``"closed-form"`` (no
        rendering, or no finalist reached every waypoint in its rendered run).
    spearman : the surrogate's rank correlation with the full time per waypoint over the
        validation set (feasible candidates), and ``n`` used; with rendered finalists also
        ``rho_rendered`` / ``n_rendered`` (surrogate against the rendered full time over the
        finalists) and ``rho_closed_form_rendered`` (closed-form full against rendered full).
    pareto : indices into the archive of its non-dominated candidates (surrogate time vs the
        Pareto index, every waypoint of the short run reached).
    pareto_index : the index of the Pareto set, e.g. ``"km"``.
    optimizer, seed, generations, nfev, seconds : how the search ran.
    history_best_f : best surrogate fitness after each generation.
    """

    x: np.ndarray
    candidate: Candidate
    full: ServoScore
    rendered: ServoScore | None
    archive_x: np.ndarray
    archive_f: np.ndarray
    archive: tuple[ServoScore, ...]
    validated_x: np.ndarray
    validated_short: tuple[ServoScore, ...]
    validated_full: tuple[ServoScore, ...]
    validated_rendered: tuple[ServoScore, ...]
    chosen_on: str
    spearman: dict
    pareto: np.ndarray
    pareto_index: str
    optimizer: str
    seed: int
    generations: int
    nfev: int
    seconds: float
    history_best_f: np.ndarray

    def summary(self) -> dict:
        """A JSON-friendly digest."""
        return {"optimizer": self.optimizer, "seed": self.seed, "generations": self.generations, "nfev": self.nfev,
                "seconds": self.seconds, "x": self.x.tolist(), "cameras": self.candidate.cameras,
                "motors": None if self.candidate.motors is None else self.candidate.motors.as_dict(),
                "full": self.full.as_dict(), "rendered": None if self.rendered is None else self.rendered.as_dict(),
                "chosen_on": self.chosen_on,
                "spearman": self.spearman, "pareto_index": self.pareto_index,
                "pareto_size": int(len(self.pareto)), "history_best_f": self.history_best_f.tolist(),
                "validated": self._validated_rows()}

    def _validated_rows(self) -> list[dict]:
        """One row per validated candidate; the finalists' rows also carry their rendered run."""
        rows = []
        for i, (s, f) in enumerate(zip(self.validated_short, self.validated_full)):
            row = {"short_time_s": s.time_per_waypoint_s, "full_time_s": f.time_per_waypoint_s,
                   "full_all_reached": f.all_reached, "lens_fraction": s.camera.get("lens_fraction"),
                   "full_worst_cartesian_mm": f.worst_cartesian_mm, "predicted_cartesian_mm": s.predicted_cartesian_mm}
            if i < len(self.validated_rendered):
                r = self.validated_rendered[i]
                row.update(rendered_time_s=r.time_per_waypoint_s, rendered_all_reached=r.all_reached,
                           rendered_worst_cartesian_mm=r.worst_cartesian_mm, rendered_failure=r.reason or r.stop_reason)
            rows.append(row)
        return rows


def _job(args: tuple[CoDesignProblem, np.ndarray, str]) -> ServoScore:
    problem, x, horizon = args
    return evaluate_candidate(problem, x, horizon)


def evaluate_many(problem: CoDesignProblem, X, horizon: str, executor: Executor | None = None,
                  on_done: Callable[[int], None] | None = None, *, done: dict[int, ServoScore] | None = None,
                  on_result: Callable[[int, ServoScore], None] | None = None) -> list[ServoScore]:
    """:func:`evaluate_candidate` of every row of X, serially or through ``executor`` (in order);
    ``on_done(k)`` after the k-th result. ``done`` (row → score, e.g. from a journal) are not run
    again; ``on_result(i, score)`` as each finishes. A process pool whose worker dies is replaced
    for the rows it had not finished (:func:`mjmanip.util.parallel.run_units`); a row that kills
    its worker twice is scored infeasible with the reason."""
    jobs = [(problem, np.asarray(x, float), horizon) for x in np.atleast_2d(X)]
    count = [len(done or {})]

    def finished(i: int, r: ServoScore) -> None:
        if on_result is not None:
            on_result(i, r)
        count[0] += 1
        if on_done is not None:
            on_done(count[0])

    def failed(job, exc: BaseException) -> ServoScore:
        return ServoScore(False, job[2], reason=f"not evaluated: its worker process died twice ({exc})")

    return run_units(_job, jobs, executor=executor, done=done, on_result=finished, on_failure=failed)


def _settings(problem: CoDesignProblem, fitness: CoDesignFitness, **run) -> dict:
    """What a journal must have been written with to be continued (plain JSON values)."""
    sp = problem.space
    prob = {f.name: getattr(problem, f.name) for f in dataclasses.fields(problem) if f.name != "space"}
    prob["task"] = np.asarray(problem.task).tolist()
    fit = {f.name: getattr(fitness, f.name) for f in dataclasses.fields(fitness)}
    fit["reference"] = dict(fit["reference"])
    return {"problem": prob, "space": {"names": list(sp.names), "bounds": sp.bounds.tolist(),
                                       "template": repr(sp.design.template)},
            "fitness": fit, **{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in run.items()}}


class _Executor:
    """The search's executor; if a worker death broke it (a process pool), the fresh pool
    :func:`~mjmanip.util.parallel.run_units` needed once is made once for the rest of the search."""

    def __init__(self, executor: Executor | None) -> None:
        self.given, self.own = executor, None

    def get(self) -> Executor | None:
        if self.own is None and getattr(self.given, "_broken", False) and (make := pool_like(self.given)):
            self.own = make()
        return self.own or self.given

    def close(self) -> None:
        if self.own is not None:
            self.own.shutdown(wait=True)


class _Journal:
    """The search's units in a folder (module docstring): ``search.json`` (its settings), then one
    pickle per finished generation or validation run, each written atomically."""

    def __init__(self, folder: str | Path | None, settings: dict) -> None:
        self.folder = None if folder is None else Path(folder)
        if self.folder is None:
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / "search.json"
        if path.is_file():
            diff = differences(read_json(path), settings)
            if diff:
                raise ValueError(f"co-design journal {self.folder}: written by a search with other settings ("
                                 + "; ".join(diff) + "); remove it or search with the same settings")
        else:
            atomic_write_text(path, dumps(settings, indent=1) + "\n")

    def _file(self, kind: str, i: int) -> Path:
        return self.folder / f"{kind}_{i:04d}.pkl"

    def load(self, kind: str, i: int):
        if self.folder is None or not self._file(kind, i).is_file():
            return None
        with open(self._file(kind, i), "rb") as f:
            return pickle.load(f)  # written by this search, in the run's own folder

    def save(self, kind: str, i: int, value) -> None:
        if self.folder is not None:
            atomic_write_bytes(self._file(kind, i), pickle.dumps(value))

    def runs(self, kind: str, X: np.ndarray) -> dict[int, ServoScore]:
        """The validation runs of ``kind`` kept for the rows of X (each checked against its row)."""
        kept = {}
        for i, x in enumerate(X):
            unit = self.load(kind, i)
            if unit is not None:
                if not np.array_equal(unit["x"], x):
                    raise ValueError(f"co-design journal {self.folder}: {kind} run {i} was of another candidate; "
                                     "remove the folder or search with the same settings")
                kept[i] = unit["score"]
        return kept

    def keep_run(self, kind: str, X: np.ndarray) -> Callable[[int, ServoScore], None]:
        return lambda i, score: self.save(kind, i, {"x": X[i], "score": score})


def spearman(a, b) -> float:
    """Spearman's rank correlation of two samples (scipy), NaN with fewer than 3 pairs or when
    either sample is constant (no ranking to correlate: e.g. every time the same frame count)."""
    from scipy.stats import spearmanr

    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.ptp(a[ok]) == 0 or np.ptp(b[ok]) == 0:
        return math.nan
    return float(spearmanr(a[ok], b[ok]).statistic)


def _pairs(a: tuple[ServoScore, ...], b: tuple[ServoScore, ...]) -> int:
    """How many candidates have a finite time per waypoint in both score lists."""
    return int(sum(1 for s, f in zip(a, b) if np.isfinite(s.time_per_waypoint_s) and np.isfinite(f.time_per_waypoint_s)))


def _pareto(scores: list[ServoScore], index: str) -> np.ndarray:
    rows = [i for i, s in enumerate(scores) if s.all_reached and index in s.indices]
    if not rows:
        return np.zeros(0, int)
    sign = 1.0 if INDICES[index].better == "lower" else -1.0
    F = np.array([[scores[i].time_per_waypoint_s, sign * scores[i].indices[index]] for i in rows])
    return np.array(rows)[pareto_front(F)]


def _generations(problem: CoDesignProblem, fitness: CoDesignFitness, opt, generations: int, journal: "_Journal",
                 runner: "_Executor", bar, callback, t0: float):
    """The surrogate search: the generations ``journal`` kept from an interrupted search, then the
    rest, each kept as it finishes. Returns the optimiser, the archive (X, f per generation, the
    scores), the best fitness after each generation and the kept generations' wall time."""
    space = problem.space
    arch_x, arch_f, arch_s, best = [], [], [], []
    before = 0.0  # the wall time of the generations kept from an interrupted search
    g = 0
    while g < generations and (kept := journal.load("gen", g)) is not None:
        arch_x.append(kept["X"])
        arch_f.append(kept["f"])
        arch_s.extend(kept["scores"])
        opt, best, before = kept["optimizer"], kept["best"], kept["seconds"]
        g += 1
        advance(bar, g, note=f"best {best[-1]:.3g} (kept)")
    for g in range(g, generations):
        X = np.clip(opt.ask(), space.bounds[:, 0], space.bounds[:, 1])
        scores = evaluate_many(problem, X, "short", runner.get())
        f = np.array([fitness(s) for s in scores])
        opt.tell(X, f)
        arch_x.append(X)
        arch_f.append(f)
        arch_s.extend(scores)
        best.append(float(np.min(np.concatenate(arch_f))))
        journal.save("gen", g, {"X": X, "f": f, "scores": scores, "optimizer": opt, "best": list(best),
                                "seconds": before + time.perf_counter() - t0})
        advance(bar, g + 1, note=f"best {best[-1]:.3g}")
        if callback is not None:
            callback(g, X, f)
    return opt, arch_x, arch_f, arch_s, best, before


def _validation_set(AX: np.ndarray, AF: np.ndarray, finalists: int, sample: int) -> tuple[list[int], int]:
    """Archive rows to run over the whole task: the best distinct finalists, then a sample spread
    over the fitness range; and how many of them are finalists."""
    order = np.argsort(np.where(np.isfinite(AF), AF, np.inf), kind="stable")
    picked: list[int] = []
    for i in order:
        if len(picked) == finalists or not np.isfinite(AF[i]):
            break
        if all(not np.allclose(AX[i], AX[j], rtol=0, atol=1e-12) for j in picked):
            picked.append(int(i))
    n_fin = len(picked)
    rest = [int(i) for i in order if np.isfinite(AF[i]) and int(i) not in picked]
    if rest and sample:
        picked += [rest[int(k)] for k in np.unique(np.linspace(0, len(rest) - 1, min(sample, len(rest))).round())]
    return picked, n_fin


def _validate(problem: CoDesignProblem, X: np.ndarray, horizon: str, runner, journal, label: str,
              progress: bool) -> tuple[ServoScore, ...]:
    """The candidates ``X`` over ``horizon`` ("full" or "rendered"), each run kept in the journal as it
    finishes and those it kept not run again, with a progress bar."""
    bar = progress_bar(len(X), label, unit="run", enabled=progress)
    kept = journal.runs(horizon, X)
    advance(bar, len(kept))
    out = tuple(evaluate_many(problem, X, horizon, runner.get(), on_done=lambda k: advance(bar, k), done=kept,
                              on_result=journal.keep_run(horizon, X)))
    bar.close()
    return out


def co_design(problem: CoDesignProblem, fitness: CoDesignFitness, *, optimizer: str = "evonorm",
              pop_size: int = 16, generations: int = 8, seed: int = 0, x0=None, finalists: int = 8,
              sample: int = 8, pareto_index: str | None = None, executor: Executor | None = None,
              render_finalists: bool = False, progress: bool = True, label: str = "co-design",
              callback: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
              journal: str | Path | None = None) -> CoDesignResult:
    """Run the search (module docstring).

    Parameters
    ----------
    problem, fitness : what is evaluated and how it is scored.
    optimizer : ``"evonorm"`` or ``"cmaes"``; pop_size × generations surrogate evaluations.
    x0 : seed decision vector(s) (the first also starts CMA-ES).
    finalists, sample : sizes of the validation set (full-task runs).
    render_finalists : also run the finalists with rendered cameras and choose on those runs
        (module docstring).
    pareto_index : the index of the Pareto set (default: KM of the problem's index set).
    callback : ``callback(g, X, f)`` after generation g (not for the generations kept in ``journal``).
    journal : a folder each finished generation and validation run is kept in, and continued
        from (module docstring); one written by a search with other settings is refused
        (ValueError naming the differences).
    """
    number(generations, "generations", integer=True, minimum=1)
    number(finalists, "finalists", integer=True, minimum=1)
    number(sample, "sample", integer=True, minimum=0)
    space = problem.space
    X0 = None if x0 is None else np.atleast_2d(space.check(x0, "x0"))
    pidx = pareto_index or next((n for n in problem.indices if n.startswith("km")), problem.indices[0])
    if pidx not in problem.indices:
        raise ValueError(f"pareto_index must be one of the problem's indices {problem.indices}, got {pidx!r}")
    runner = _Executor(executor)
    try:
        t0 = time.perf_counter()
        journal = _Journal(journal, _settings(problem, fitness, optimizer=optimizer, pop_size=pop_size,
                                              generations=generations, seed=seed, x0=X0, finalists=finalists,
                                              sample=sample, render_finalists=render_finalists, pareto_index=pidx))
        opt = make_optimizer(optimizer, space.bounds, pop_size=pop_size, seed=seed, x0=X0)
        bar = progress_bar(generations, f"{label} ({optimizer})", unit="gen", enabled=progress)
        opt, arch_x, arch_f, arch_s, best, before = _generations(problem, fitness, opt, generations, journal, runner,
                                                                 bar, callback, t0)
        bar.close()
        AX, AF = np.concatenate(arch_x), np.concatenate(arch_f)
        picked, n_fin = _validation_set(AX, AF, finalists, sample)
        if not picked:
            raise ValueError("co_design: no feasible candidate was found (every one was refused by the pipeline: "
                             f"e.g. {next((s.reason for s in arch_s if s.reason), 'unknown')})")
        VX = AX[picked]
        vshort = tuple(arch_s[i] for i in picked)
        vfull = _validate(problem, VX, "full", runner, journal, f"{label} validation", progress)
        # the whole task re-ranks the validation set: the finalists (rendered next, and chosen among) are
        # its best by the full-task fitness, which sees every step's accuracy — a surrogate pick whose
        # later steps are slow or inaccurate gives way to a sampled candidate the whole task finds better
        rank = sorted(range(len(VX)), key=lambda i: (fitness(vfull[i]), i))
        VX, vshort, vfull = VX[rank], tuple(vshort[i] for i in rank), tuple(vfull[i] for i in rank)

        def times(scores):
            return [s.time_per_waypoint_s for s in scores]

        rho = {"rho": spearman(times(vshort), times(vfull)), "n": _pairs(vshort, vfull),
               "metric": "time per waypoint: the first steps (surrogate) vs every step (full), closed-form cameras"}
        fin = list(range(n_fin))
        vrend: tuple[ServoScore, ...] = ()
        if render_finalists:
            vrend = _validate(problem, VX[:n_fin], "rendered", runner, journal, f"{label} rendered validation",
                              progress)
            rho.update(rho_rendered=spearman(times(vshort[:n_fin]), times(vrend)),
                       n_rendered=_pairs(vshort[:n_fin], vrend),
                       rho_closed_form_rendered=spearman(times(vfull[:n_fin]), times(vrend)))
        # the choice: the best rendered fitness among the finalists that reach every waypoint rendered,
        # else (none does, or no rendering) the best closed-form one among those that reach it so
        options = ([("rendered", vrend)] if vrend else []) + [("closed-form", vfull[:n_fin])]
        chosen_on, judged, pool = next(((name, sc, [i for i in fin if sc[i].all_reached]) for name, sc in options
                                        if any(sc[i].all_reached for i in fin)), ("closed-form", vfull[:n_fin], fin))
        k = min(pool, key=lambda i: fitness(judged[i]))
        return CoDesignResult(
            x=VX[k].copy(), candidate=space.decode(VX[k]), full=vfull[k], rendered=vrend[k] if vrend else None,
            archive_x=AX, archive_f=AF, archive=tuple(arch_s), validated_x=VX, validated_short=vshort,
            validated_full=vfull, validated_rendered=vrend, chosen_on=chosen_on, spearman=rho,
            pareto=_pareto(list(arch_s), pidx), pareto_index=pidx, optimizer=optimizer, seed=int(seed),
            generations=int(generations), nfev=int(opt.nfev), seconds=before + time.perf_counter() - t0,
            history_best_f=np.array(best))
    finally:
        runner.close()
