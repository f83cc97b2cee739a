"""Evaluating designs on a task: :class:`DesignProblem` (a design space on a task, with the
evaluation settings), :class:`DesignEvaluator` and :func:`evaluate_population` (any
``concurrent.futures.Executor``). Per batch of designs: IK for every task pose (damped least
squares over designs × poses × starts at once, or the thesis' EvoNorm IK), the indices at the
solutions from MuJoCo's J and M, and the QEP; docs/design.md gives the decisions (IK branch, QEP,
aggregate, units).
"""
from __future__ import annotations

import math
import numbers
import os
import uuid
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..kinematics.dls import dls_solve, ik_target
from ..kinematics.ik import IKSolver
from ..kinematics.index_evaluator import IndexEvaluator
from ..kinematics.indices import INDICES, verdict_indices
from ..model.dh import DHRobot
from ..util.checks import choice, number
from .editor import ModelEditor, ModelState, SlotModel
from .fitness import _log_score, default_weights
from .reach import reached
from .space import DesignSpace

__all__ = ["SLOTS", "DesignProblem", "Evaluation", "DesignEvaluator", "evaluate_population", "evaluate_robot"]

#: Slot-model sizes of :class:`DesignEvaluator`: configurations per MuJoCo pass (a pass uses the
#: smallest that holds it, so that one design per call, and the last LM iterations of a batch
#: with few rows left, do not pay for 64 robots).
SLOTS = (8, 16, 32, 64)


@dataclass(frozen=True, eq=False)
class DesignProblem:
    """A design space on a task, with the evaluation settings.

    Parameters
    ----------
    space : the :class:`DesignSpace`.
    task : (P, 3) positions (orientation free) or (P, 6) poses (x, y, z, μ, β, γ), m and rad
        (:mod:`mjmanip.model.tasks`). Position tasks use the 3 position rows of J, pose tasks all 6.
    indices : index names from :data:`mjmanip.kinematics.indices.INDICES`; default the thesis'
        six, homogenised where the task rows or the template's joints mix units
        (:func:`~mjmanip.kinematics.indices.verdict_indices`).
    ik : ``"dls"`` (default; damped least squares, vectorised) or ``"evonorm"`` (the thesis' IK,
        :meth:`mjmanip.kinematics.ik.IKSolver.solve_evonorm` on the edited model, ``evonorm_ik`` keywords).
    branch : ``"first"`` or ``"best"`` (see the module docstring).
    n_starts : random starts per pose when the warm start fails (and for ``branch="best"``).
    tol_position, tol_orientation : IK convergence, m and rad.
    max_iter : LM iterations per start.
    ik_seed : seed of the random IK starts (the same starts for every design, so results do not
        depend on how a population is split between workers).
    aggregate : ``"mean"`` or ``"worst"`` of each index over the poses (the thesis' AV).
    qep_orientation_weight : w_o, m/rad, of the orientation term of the QEP.
    branch_weights : weights of the index score that ranks branches (default
        :data:`~mjmanip.design.fitness.DEFAULT_WEIGHTS` on ``indices``).
    evonorm_ik : keywords of :meth:`~mjmanip.kinematics.ik.IKSolver.solve_evonorm` for ``ik="evonorm"``.
    """

    space: DesignSpace
    task: np.ndarray
    indices: tuple[str, ...] | None = None
    ik: str = "dls"
    branch: str = "first"
    n_starts: int = 8
    tol_position: float = 1e-7
    tol_orientation: float = 1e-7
    max_iter: int = 100
    ik_seed: int = 0
    aggregate: str = "mean"
    qep_orientation_weight: float = 1.0
    branch_weights: Mapping[str, float] | None = None
    evonorm_ik: Mapping[str, Any] | None = None
    token: str = field(default_factory=lambda: uuid.uuid4().hex, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.space, DesignSpace):
            raise ValueError(f"space must be a DesignSpace, got {type(self.space).__name__}")
        try:
            task = np.array(self.task, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"task must be a numeric (P, 3) or (P, 6) array, got {self.task!r}") from None
        if task.ndim != 2 or task.shape[1] not in (3, 6) or len(task) == 0 or not np.all(np.isfinite(task)):
            raise ValueError(f"task must be a finite (P, 3) (positions) or (P, 6) (x, y, z, μ, β, γ) array with "
                             f"P >= 1, got shape {task.shape}")
        task.setflags(write=False)
        object.__setattr__(self, "task", task)
        prismatic = [k == "P" for k in self.space.kinds]
        names = (verdict_indices("position" if task.shape[1] == 3 else "pose", prismatic)
                 if self.indices is None else tuple(self.indices))
        bad = [nm for nm in names if nm not in INDICES]
        if not names or bad or len(set(names)) != len(names):
            raise ValueError(f"indices must be distinct names from INDICES ({', '.join(INDICES)}), got {list(names)}")
        object.__setattr__(self, "indices", names)
        choice(self.ik, "ik", ("dls", "evonorm"))
        choice(self.branch, "branch", ("first", "best"))
        choice(self.aggregate, "aggregate", ("mean", "worst"))
        number(self.n_starts, "n_starts", integer=True, minimum=1)
        number(self.max_iter, "max_iter", integer=True, minimum=1)
        number(self.ik_seed, "ik_seed", integer=True, minimum=0)
        for nm in ("tol_position", "tol_orientation", "qep_orientation_weight"):
            number(getattr(self, nm), nm, positive=True)
        w = default_weights(names) if self.branch_weights is None else dict(self.branch_weights)
        for k, v in w.items():
            if k not in INDICES or not (isinstance(v, numbers.Real) and math.isfinite(v) and v >= 0):
                raise ValueError(f"branch_weights must map index names to finite weights >= 0, got {k!r}: {v!r}")
        object.__setattr__(self, "branch_weights", w)
        object.__setattr__(self, "evonorm_ik", dict(self.evonorm_ik or {}))

    @property
    def rows(self) -> str:
        return "position" if self.task.shape[1] == 3 else "pose"

    @property
    def n_poses(self) -> int:
        return len(self.task)


@dataclass(frozen=True)
class Evaluation:
    """Evaluation of k designs on the P task poses.

    Attributes
    ----------
    x : (k, dim) decision vectors.
    q : (k, P, n) IK solutions.
    position_error : (k, P) ‖p* − p‖, m.
    orientation_error : (k, P) rotation angle of R* Rᵀ, rad (zeros for position tasks).
    success : (k, P) whether the IK converged (its tolerances, ``tol_position`` and ``tol_orientation``).
    reached : (k, P) whether the pose is reached (:func:`mjmanip.design.reach.reached`: within the
        reach tolerances, what the reports and the pipeline judge by).
    qep_pose : (k, P) squared error per pose; qep : (k,) their sum.
    names : index names; values : (k, P, len(names)); aggregate : (k, len(names)) over the poses.
    jacobian : (k, P, 6, n) full geometric Jacobians ``[v; ω]`` at q; mass : (k, P, n, n) M(q).
    """

    x: np.ndarray
    q: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    success: np.ndarray
    qep_pose: np.ndarray
    qep: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray
    aggregate: np.ndarray
    jacobian: np.ndarray
    mass: np.ndarray

    def __len__(self) -> int:
        return len(self.x)

    @property
    def reached(self) -> np.ndarray:
        return reached(self.position_error, self.orientation_error)

    def row(self, k: int) -> "Evaluation":
        """Design k as a one-design Evaluation."""
        return Evaluation(**{f: (getattr(self, f) if f == "names" else getattr(self, f)[k:k + 1])
                             for f in self.__dataclass_fields__})

    def index(self, name: str) -> np.ndarray:
        """(k, P) values of one index."""
        return self.values[..., self.names.index(name)]

    @staticmethod
    def concat(parts: Sequence["Evaluation"]) -> "Evaluation":
        if len(parts) == 1:
            return parts[0]
        return Evaluation(**{f: (parts[0].names if f == "names" else np.concatenate([getattr(p, f) for p in parts]))
                             for f in Evaluation.__dataclass_fields__})


def _aggregate(values: np.ndarray, names: Sequence[str], how: str) -> np.ndarray:
    """(k, P, m) → (k, m): mean, or the worst value (max for "lower", min for "higher")."""
    if how == "mean":
        with np.errstate(invalid="ignore"):
            return np.mean(values, axis=1)
    out = np.empty((values.shape[0], len(names)))
    for c, nm in enumerate(names):
        out[:, c] = values[..., c].max(axis=1) if INDICES[nm].better == "lower" else values[..., c].min(axis=1)
    return out


class DesignEvaluator:
    """Evaluates batches of designs of a :class:`DesignProblem` on its task (not thread-safe).

    For ``ik="dls"`` :func:`mjmanip.kinematics.dls.dls_solve` iterates every (design, pose, start) at once, the
    linear algebra batched over the whole population; its kinematics callback computes the
    configurations on :class:`SlotModel` s (sizes :data:`SLOTS`): up to 64 configurations, each
    on its own design, per ``mj_kinematics`` + ``mj_comPos`` call. For ``ik="evonorm"`` an
    :class:`~mjmanip.kinematics.ik.IKSolver` built once on the :class:`ModelEditor` model (explicit
    ``q_range`` and ``orientation_weight``, so nothing it caches goes stale) solves each pose with
    the model edited in place per design. The indices come from
    :meth:`mjmanip.kinematics.index_evaluator.IndexEvaluator.values_from` on MuJoCo's J and M at the solutions.
    """

    def __init__(self, problem: DesignProblem) -> None:
        if not isinstance(problem, DesignProblem):
            raise ValueError(f"problem must be a DesignProblem, got {type(problem).__name__}")
        self.problem = problem
        self.editor = ModelEditor(problem.space)
        self.model, self.data = self.editor.model, self.editor.data
        m = self.model
        self.n = n = m.nv
        self.site_id = self.editor.site_id
        self.pose_task = problem.rows == "pose"
        tg = [ik_target(t, name=f"task[{i}]") for i, t in enumerate(problem.task)]
        self.tp = np.array([t.position for t in tg])
        self.tR = np.array([t.rotation for t in tg]) if self.pose_task else None
        limits = IKSolver(m)  # joint limits, and the LM orientation weight (m/rad) of the template, then fixed
        self.q_range = self._sampling_box(limits)
        self.lm_weight = limits.orientation_weight
        self.ik_solver = IKSolver(m, q_range=self.q_range, orientation_weight=self.lm_weight)
        rng = np.random.default_rng(problem.ik_seed)
        lo, hi = self.q_range[:, 0], self.q_range[:, 1]
        self.starts = rng.uniform(lo, hi, size=(problem.n_starts * len(tg), n)).reshape(len(tg), problem.n_starts, n)
        self.slot_models = tuple(SlotModel(problem.space, s) for s in SLOTS)
        self.indices = IndexEvaluator(m, rows=problem.rows, indices=problem.indices)
        scored = tuple(nm for nm in problem.indices if problem.branch_weights.get(nm, 0.0))
        self.branch_indices = IndexEvaluator(m, rows=problem.rows, indices=scored) if scored else None

    def _sampling_box(self, limits: IKSolver) -> np.ndarray:
        """(n, 2) box of the random IK starts: the joint limits, [−π, π] for unlimited hinges, and for
        unlimited slides ± the longest chain the bounds allow (not the template's length)."""
        sp = self.problem.space
        reach = sum(max(abs(sp._values[k]), abs(np.nan_to_num(sp._lower[k])), abs(np.nan_to_num(sp._upper[k])))
                    for k in range(len(sp.all_names)) if sp._field(k) in ("a", "d"))
        span = max(reach, 1e-3)
        lo = np.where(limits.limited, limits.lower, np.where(limits.revolute, -np.pi, -span))
        hi = np.where(limits.limited, limits.upper, np.where(limits.revolute, np.pi, span))
        return np.stack([lo, hi], axis=1)

    # -- MuJoCo passes (the seam where a benchmark swaps in recompiled models) ---------------------
    def _prepare(self, X: np.ndarray) -> Any:
        """What :meth:`_kinematics` needs for the designs X (k, dim): their :class:`ModelState`."""
        return self.editor.states(X)

    def _kinematics(self, st: Any, owner: np.ndarray, Q: np.ndarray, *, mass: bool = False):
        """Site positions (C, 3), rotations (C, 3, 3), full Jacobians (C, 6, n) [and M (C, n, n)] of
        configurations Q (C, n) of designs ``owner`` (C,), on the smallest slot model that holds
        them (the largest, in chunks, when none does)."""
        sm = next((s for s in self.slot_models if s.slots >= len(Q)), self.slot_models[-1])
        return sm.kinematics(st, owner, Q, mass=mass)

    # -- IK ------------------------------------------------------------------------------------------
    def _qep(self, pe, oe):
        return pe ** 2 + ((self.problem.qep_orientation_weight * oe) ** 2 if self.pose_task else 0.0)

    def _dls(self, st: Any, owner: np.ndarray, pose: np.ndarray, Q: np.ndarray, group: np.ndarray | None):
        """:func:`mjmanip.kinematics.dls.dls_solve` of configurations Q of designs ``owner`` at task poses ``pose``;
        returns q, position and orientation errors (zeros for position tasks), convergence."""
        pr, s = self.problem, self.ik_solver
        res = dls_solve(lambda Qc, rows: self._kinematics(st, owner[rows], Qc)[:3], Q, self.tp[pose],
                        self.tR[pose] if self.pose_task else None, lower=s.lower, upper=s.upper, wrap=s.wrap,
                        orientation_weight=self.lm_weight, tol_position=pr.tol_position,
                        tol_orientation=pr.tol_orientation, max_iter=pr.max_iter, group=group)
        oe = res.orientation_error if self.pose_task else np.zeros(len(Q))
        return res.q, res.position_error, oe, res.converged

    def _branch_score(self, J6: np.ndarray, M: np.ndarray) -> np.ndarray:
        """Index score (lower is better) of candidate solutions J6 (..., c, 6, n), M (..., c, n, n)."""
        bi = self.branch_indices
        if bi is None:
            return np.zeros(J6.shape[:-2])
        return _log_score(bi.values_from(J6, M), bi.names, self.problem.branch_weights)

    def _ik_dls(self, st: Any, K: int, Q0: np.ndarray | None):
        pr = self.problem
        Pn, n, S = pr.n_poses, self.n, pr.n_starts
        owner = np.repeat(np.arange(K), Pn)
        pose = np.tile(np.arange(Pn), K)
        q = np.zeros((K * Pn, n))
        pe = np.full(K * Pn, np.inf)
        oe = np.zeros(K * Pn)
        ok = np.zeros(K * Pn, bool)
        if Q0 is not None:
            q, pe, oe, ok = self._dls(st, owner, pose, Q0.reshape(K * Pn, n).copy(), None)
        best = pr.branch == "best"
        need = np.flatnonzero(~ok) if not best else np.arange(K * Pn)
        if need.size == 0:
            return q.reshape(K, Pn, n), pe.reshape(K, Pn), oe.reshape(K, Pn), ok.reshape(K, Pn)
        grp = np.repeat(np.arange(need.size), S)
        o2, p2 = owner[need][grp], pose[need][grp]
        Qs = self.starts[p2, np.tile(np.arange(S), need.size)]
        q2, pe2, oe2, ok2 = self._dls(st, o2, p2, Qs, None if best else grp)
        cost2 = self._qep(pe2, oe2)
        if best:  # candidates: the warm-start result and every start; rank converged ones by index score
            cand_q = np.concatenate([q[need][:, None], q2.reshape(need.size, S, n)], axis=1)
            cand_ok = np.concatenate([ok[need][:, None], ok2.reshape(need.size, S)], axis=1)
            cand_pe = np.concatenate([pe[need][:, None], pe2.reshape(need.size, S)], axis=1)
            cand_oe = np.concatenate([oe[need][:, None], oe2.reshape(need.size, S)], axis=1)
            own = np.repeat(owner[need], S + 1)
            _, _, J6, M = self._kinematics(st, own, cand_q.reshape(-1, n), mass=True)
            score = self._branch_score(J6.reshape(need.size, S + 1, 6, n), M.reshape(need.size, S + 1, n, n))
            score = np.where(cand_ok, score, np.inf)
            resid = np.where(np.isfinite(cand_pe), self._qep(cand_pe, cand_oe), np.inf)
            pick = np.where(cand_ok.any(axis=1), np.argmin(score, axis=1), np.argmin(resid, axis=1))
            r = np.arange(need.size)
            q[need], pe[need], oe[need], ok[need] = cand_q[r, pick], cand_pe[r, pick], cand_oe[r, pick], cand_ok[r, pick]
        else:
            c2 = np.where(ok2, cost2, np.inf).reshape(need.size, S)
            r2 = cost2.reshape(need.size, S)
            anyok = ok2.reshape(need.size, S).any(axis=1)
            pick = np.where(anyok, np.argmin(c2, axis=1), np.argmin(r2, axis=1))
            sel = np.arange(need.size) * S + pick
            prev = np.where(np.isfinite(pe[need]), self._qep(pe[need], oe[need]), np.inf)
            take = anyok | (cost2[sel] < prev)
            idx = need[take]
            q[idx], pe[idx], oe[idx], ok[idx] = q2[sel[take]], pe2[sel[take]], oe2[sel[take]], ok2[sel[take]]
        return q.reshape(K, Pn, n), pe.reshape(K, Pn), oe.reshape(K, Pn), ok.reshape(K, Pn)

    def _ik_evonorm(self, st: ModelState, K: int, Q0: np.ndarray | None):
        pr = self.problem
        Pn, n = pr.n_poses, self.n
        q = np.zeros((K, Pn, n))
        pe = np.zeros((K, Pn))
        oe = np.zeros((K, Pn))
        ok = np.zeros((K, Pn), bool)
        kw = {"seed": pr.ik_seed, "tol_position": pr.tol_position, "tol_orientation": pr.tol_orientation,
              **pr.evonorm_ik}
        for k in range(K):
            self.editor.apply(st, k)
            for p in range(Pn):
                q0 = None
                if Q0 is not None:
                    q0 = np.clip(Q0[k, p], self.q_range[:, 0], self.q_range[:, 1])
                res = self.ik_solver.solve_evonorm(pr.task[p], q0=q0, **kw)
                q[k, p], pe[k, p], ok[k, p] = res.q, res.position_error, res.success
                oe[k, p] = res.orientation_error or 0.0
        return q, pe, oe, ok

    # -- evaluation ----------------------------------------------------------------------------------
    def evaluate(self, X, Q0=None) -> Evaluation:
        """Evaluate designs ``X`` (k, dim) (or (dim,)).

        ``Q0`` : (P, n) or (k, P, n) warm-start joint solutions (e.g. the best design's), or None
        (random starts only). Deterministic: a design's result depends only on its own x and Q0.
        """
        pr = self.problem
        X = np.atleast_2d(pr.space.check(X))
        K, Pn, n = len(X), pr.n_poses, self.n
        if Q0 is not None:
            Q0 = np.array(Q0, dtype=float)
            if Q0.shape == (Pn, n):
                Q0 = np.broadcast_to(Q0, (K, Pn, n)).copy()
            if Q0.shape != (K, Pn, n) or not np.all(np.isfinite(Q0)):
                raise ValueError(f"Q0 must be a finite ({Pn}, {n}) or ({K}, {Pn}, {n}) array of joint solutions, "
                                 f"got shape {Q0.shape}")
        st = self._prepare(X)
        q, pe, oe, ok = (self._ik_dls if pr.ik == "dls" else self._ik_evonorm)(st, K, Q0)
        _, _, J6, M = self._kinematics(st, np.repeat(np.arange(K), Pn), q.reshape(K * Pn, n), mass=True)
        J6, M = J6.reshape(K, Pn, 6, n), M.reshape(K, Pn, n, n)
        vals = self.indices.values_from(J6, M)  # homogenised indices: L fitted per design
        qp = self._qep(pe, oe)
        return Evaluation(x=X, q=q, position_error=pe, orientation_error=oe, success=ok, qep_pose=qp,
                          qep=qp.sum(axis=1), names=pr.indices, values=vals,
                          aggregate=_aggregate(vals, pr.indices, pr.aggregate), jacobian=J6, mass=M)


_WORKER_CACHE: dict[str, DesignEvaluator] = {}


def _evaluator_for(problem: DesignProblem) -> DesignEvaluator:
    ev = _WORKER_CACHE.get(problem.token)
    if ev is None:
        if len(_WORKER_CACHE) >= 4:
            _WORKER_CACHE.pop(next(iter(_WORKER_CACHE)))
        ev = _WORKER_CACHE[problem.token] = DesignEvaluator(problem)
    return ev


def _evaluate_chunk(args: tuple[DesignProblem, np.ndarray, np.ndarray | None]) -> Evaluation:
    problem, X, Q0 = args
    return _evaluator_for(problem).evaluate(X, Q0)


def evaluate_population(problem: DesignProblem, X, Q0=None, *, executor: Executor | None = None,
                        n_chunks: int | None = None) -> Evaluation:
    """Evaluate designs X (k, dim), serially or split into ``n_chunks`` through ``executor``.

    Any :class:`concurrent.futures.Executor` works — a ``ProcessPoolExecutor`` (each worker process
    builds one :class:`DesignEvaluator` per problem and keeps it), a ``ThreadPoolExecutor`` (little
    gain: MuJoCo and numpy release the GIL only in short stretches), or a dask.distributed cluster
    through ``Client.get_executor()``. The result does not depend on the executor or the split.
    """
    if executor is not None and not isinstance(executor, Executor):
        raise ValueError(f"executor must be a concurrent.futures.Executor (dask: client.get_executor()), "
                         f"got {type(executor).__name__}")
    X = np.atleast_2d(problem.space.check(X))
    if executor is None:
        return _evaluator_for(problem).evaluate(X, Q0)
    if n_chunks is None:
        n_chunks = getattr(executor, "_max_workers", None) or os.cpu_count() or 1
    n_chunks = number(n_chunks, "n_chunks", integer=True, minimum=1)
    K = len(X)
    Q0 = None if Q0 is None else np.array(Q0, dtype=float)
    if Q0 is not None and Q0.ndim == 2:
        Q0 = np.broadcast_to(Q0, (K,) + Q0.shape).copy()
    bounds = np.linspace(0, K, min(n_chunks, K) + 1).round().astype(int)
    jobs = [(problem, X[a:b], None if Q0 is None else Q0[a:b]) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    return Evaluation.concat(list(executor.map(_evaluate_chunk, jobs)))


def evaluate_robot(robot: DHRobot, task, **problem_kwargs) -> Evaluation:
    """Evaluate one fixed robot on a task (a design space with nothing free, its own inertias);
    keywords as :class:`DesignProblem` (e.g. ``branch="best", n_starts=32``)."""
    space = DesignSpace(robot, {}, inertia="scaled", name=robot.name)
    return DesignEvaluator(DesignProblem(space, task, **problem_kwargs)).evaluate(np.zeros((1, 0)))
