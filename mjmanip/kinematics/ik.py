"""Inverse kinematics on MuJoCo's kinematics of the site ``ee`` [D §2.2.2].

:class:`IKSolver` compiles a robot's model once. :meth:`IKSolver.solve` runs damped least squares
(:func:`mjmanip.kinematics.dls.dls_solve`) from several seeded starts and collects the distinct
branches, :meth:`IKSolver.solve_batch` does many targets in one batch and
:meth:`IKSolver.solve_evonorm` is the thesis' EvoNorm IK; all return an :class:`IKResult`. Targets: a
position (3,), position + RPY ``(x, y, z, μ, β, γ)`` with ``R = Rz(γ) Ry(β) Rx(μ)`` [D p. 11], or a
4x4 transform; metres and radians. Details: docs/ik.md.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Iterable, Sequence

import mujoco
import numpy as np

from ..model.dh import DHRobot
from ..optim.evonorm import minimize as evonorm_minimize
from ..util.checks import number
from .dls import IKTarget, dls_solve, ik_target, pose_error
from .site import serial_site_model, site_kinematics

__all__ = ["IKSolution", "IKResult", "IKSolver", "solve_ik", "solve_ik_evonorm"]


@dataclass(frozen=True)
class IKSolution:
    """One converged joint configuration."""

    q: np.ndarray
    position_error: float
    orientation_error: float | None
    iterations: int


@dataclass(frozen=True)
class IKResult:
    """Outcome of an IK solve.

    Attributes
    ----------
    q : (n,) best configuration found (the best converged one, else the least-residual one).
    success : whether ``q`` meets both tolerances.
    status : ``"converged"`` or ``"unreachable"`` (no start/run converged: ``q`` and the residuals
        are then the best found — for a target beyond reach, the closest the arm gets).
    position_error : ‖p* − p(q)‖, m.
    orientation_error : rotation angle of R* R(q)ᵀ, rad; ``None`` for a position target.
    iterations : LM iterations (DLS) or generations (EvoNorm) of the run that produced ``q``.
    nfev : forward-kinematics evaluations, all starts/runs together.
    solutions : distinct converged configurations, best residual first (IK branches).
    n_starts : starts (DLS) or runs (EvoNorm) tried.
    method : ``"dls"`` or ``"evonorm"``.
    target : the parsed target.
    message : a human-readable summary.
    """

    q: np.ndarray
    success: bool
    status: str
    position_error: float
    orientation_error: float | None
    iterations: int
    nfev: int
    solutions: tuple[IKSolution, ...]
    n_starts: int
    method: str
    target: IKTarget
    message: str

    @property
    def unreachable(self) -> bool:
        return not self.success


# --------------------------------------------------------------------------------------------
# solver
# --------------------------------------------------------------------------------------------
class IKSolver:
    """IK for one robot on one compiled MuJoCo model (no recompilation per call).

    Parameters
    ----------
    robot : a :class:`~mjmanip.model.dh.DHRobot` or a compiled ``mujoco.MjModel`` (hinge/slide joints).
    site : the end-effector site.
    orientation_weight : w in m/rad, weighting orientation against position in the pose error
        ``e = [p* − p; w · log(R* Rᵀ)]`` (world frame; ``log`` the rotation vector) of the
        least-squares cost; success needs ``‖p* − p‖ <= tol_position`` and, for a pose target, the
        rotation angle of ``R* Rᵀ`` ``<= tol_orientation``, whatever ``w`` is. Default: the RMS
        lever arm of the revolute joints at the home pose (the robot's own length scale), at least
        0.1 m.
    q_range : (n, 2) sampling box for random starts and the EvoNorm search. Default: the joint
        limits; unlimited revolute joints [−π, π]; unlimited prismatic joints ± the chain length.

    Notes
    -----
    Per iteration and start the kinematics cost is ``mj_kinematics`` + ``mj_comPos`` +
    ``mj_jacSite`` (:func:`site_kinematics`, a few µs); the linear algebra is batched over the
    starts (and over the targets with :meth:`solve_batch`). The solver owns one ``MjData`` and is
    not thread-safe. It reads joint limits and lengths from the model at construction: after
    editing the model in place call :meth:`refresh`.
    """

    def __init__(self, robot: DHRobot | mujoco.MjModel, *, site: str = "ee",
                 orientation_weight: float | None = None, q_range=None) -> None:
        self.robot, self.model, self.site_id = serial_site_model(robot, site)
        m = self.model
        self.n = m.nv
        self.data = mujoco.MjData(m)
        self._q_range_arg = q_range
        self._weight_arg = (None if orientation_weight is None
                            else number(orientation_weight, "orientation_weight", positive=True))
        self.refresh()

    def refresh(self) -> None:
        """Re-read from the model what the solver derived from it: joint limits, ``chain_length``,
        and ``q_range`` / ``orientation_weight`` unless they were given explicitly.

        Call after editing the model in place (e.g. :meth:`mjmanip.design.ModelEditor.set`); the
        solver then behaves like one constructed on a fresh compile of the edited robot.
        """
        m, n = self.model, self.n
        jid = m.dof_jntid
        self.revolute = m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE
        self.limited = limited = m.jnt_limited[jid].astype(bool)
        self.lower = np.where(limited, m.jnt_range[jid, 0], -np.inf)
        self.upper = np.where(limited, m.jnt_range[jid, 1], np.inf)
        self.wrap = self.revolute & ~limited  # unlimited hinges are reported in [-π, π)
        self.chain_length = float(np.sum(np.linalg.norm(m.body_pos, axis=1)) + np.linalg.norm(m.site_pos[self.site_id]))
        if self._q_range_arg is None:
            span = max(self.chain_length, 1e-3)
            lo = np.where(limited, self.lower, np.where(self.revolute, -np.pi, -span))
            hi = np.where(limited, self.upper, np.where(self.revolute, np.pi, span))
            self.q_range = np.stack([lo, hi], axis=1)
        else:
            try:
                r = np.array(self._q_range_arg, dtype=float)
            except (TypeError, ValueError):
                r = np.zeros(0)
            if r.shape != (n, 2) or not np.all(np.isfinite(r)) or np.any(r[:, 0] >= r[:, 1]):
                raise ValueError(f"q_range must be a finite ({n}, 2) array of (low, high) with low < high, "
                                 f"got {np.shape(self._q_range_arg)}")
            self.q_range = np.stack([np.maximum(r[:, 0], self.lower), np.minimum(r[:, 1], self.upper)], axis=1)
            if np.any(self.q_range[:, 0] >= self.q_range[:, 1]):
                raise ValueError("q_range must overlap the joint limits in every joint")
        if self._weight_arg is None:
            home = self.robot.qhome if self.robot is not None else np.clip(np.zeros(n), self.lower, self.upper)
            _, _, J = self._kinematics(np.atleast_2d(home), jac=True)
            arm = np.linalg.norm(J[0, :3, self.revolute]) / math.sqrt(max(self.revolute.sum(), 1))
            self.orientation_weight = max(float(arm), 0.1)
        else:
            self.orientation_weight = self._weight_arg

    # -- kinematics -------------------------------------------------------------------------------
    def _kinematics(self, Q: np.ndarray, *, jac: bool):
        """Site positions (k, 3), rotations (k, 3, 3) and, with ``jac``, Jacobians (k, 6, n)."""
        P, R, J, _ = site_kinematics(self.model, self.data, self.site_id, Q, jacobian=jac)
        return P, R, J

    def fk(self, q) -> np.ndarray:
        """Site pose(s) from MuJoCo: (4, 4) or (k, 4, 4)."""
        Q, single = self._as_q("q", q)
        P, R, _ = self._kinematics(Q, jac=False)
        T = np.zeros((len(Q), 4, 4))
        T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = R, P, 1.0
        return T[0] if single else T

    def _errors(self, tgt: IKTarget, P: np.ndarray, R: np.ndarray):
        """Weighted error vectors (k, m), position errors (k,), orientation angles (k,) or None."""
        return pose_error(tgt.position, tgt.rotation, P, R, self.orientation_weight)

    def _as_q(self, name: str, q, *, batch_ok: bool = True) -> tuple[np.ndarray, bool]:
        try:
            Q = np.array(q, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a numeric array of shape ({self.n},), got {q!r}") from None
        single = Q.ndim == 1
        if Q.shape[-1:] != (self.n,) or Q.ndim not in ((1, 2) if batch_ok else (1,)):
            allowed = f"({self.n},) or (k, {self.n})" if batch_ok else f"({self.n},)"
            raise ValueError(f"{name} must have shape {allowed}, got shape {Q.shape}")
        if not np.all(np.isfinite(Q)):
            raise ValueError(f"{name} must be finite (no NaN or inf)")
        return np.atleast_2d(Q), single

    def _wrap(self, Q: np.ndarray) -> np.ndarray:
        Q = Q.copy()
        Q[:, self.wrap] = (Q[:, self.wrap] + np.pi) % (2 * np.pi) - np.pi
        return Q

    def _starts(self, q0, n_starts: int, seed) -> np.ndarray:
        rng = np.random.default_rng(seed)
        lo, hi = self.q_range[:, 0], self.q_range[:, 1]
        if q0 is None:
            return rng.uniform(lo, hi, size=(n_starts, self.n))
        Q0, _ = self._as_q("q0", q0)
        Q0 = np.clip(Q0, self.lower, self.upper)
        extra = max(n_starts - len(Q0), 0)
        return np.vstack([Q0, rng.uniform(lo, hi, size=(extra, self.n))])

    # -- DLS / LM -------------------------------------------------------------------------------------
    def solve(
        self,
        target,
        *,
        q0=None,
        n_starts: int = 8,
        seed: int | np.random.Generator | None = 0,
        all_branches: bool = False,
        tol_position: float = 1e-7,
        tol_orientation: float = 1e-7,
        max_iter: int = 100,
        dedupe_tol: float = 1e-4,
    ) -> IKResult:
        """Damped-least-squares (Levenberg–Marquardt) IK from several starts.

        Parameters
        ----------
        target : (3,) position, (6,) position + RPY (μ, β, γ), (4, 4) pose or :class:`IKTarget`.
        q0 : (n,) or (k, n) initial guesses, used first (e.g. the previous waypoint's solution);
            the remaining ``n_starts - k`` starts are drawn uniformly in ``q_range`` from ``seed``.
        n_starts : total number of starts (>= 1).
        all_branches : run every start to the end and return all distinct solutions; otherwise
            stop as soon as one start converges (``solutions`` then holds what converged so far).
        tol_position : m; tol_orientation : rad.
        max_iter : LM iterations per start.
        dedupe_tol : two solutions are the same branch when every joint differs by less than
            this (rad or m; unlimited revolute joints modulo 2π). Joints that do not move the
            end-effector at the solution (zero Jacobian column in the task rows, e.g. the SCARA's
            q3 for a position target) are ignored in the comparison.

        Notes
        -----
        The iteration is :func:`dls_solve` (step, damping and stopping rules there), all starts
        iterated together.
        """
        tgt = ik_target(target)
        opts = self._dls_options(n_starts, tol_position, tol_orientation, max_iter, dedupe_tol)
        return self._solve_dls([tgt], [self._starts(q0, opts.pop("n_starts"), seed)], all_branches, **opts)[0]

    def solve_batch(
        self,
        targets: Iterable,
        *,
        q0=None,
        n_starts: int = 8,
        seed: int | np.random.Generator | None = 0,
        all_branches: bool = False,
        tol_position: float = 1e-7,
        tol_orientation: float = 1e-7,
        max_iter: int = 100,
        dedupe_tol: float = 1e-4,
    ) -> list[IKResult]:
        """:meth:`solve` for many targets at once: every start of every target is iterated in one
        batch (one MuJoCo pass per start and iteration, the linear algebra batched over all).

        Parameters
        ----------
        targets : targets in any form :meth:`solve` takes (position and pose targets may be mixed).
        q0 : None, (n,) one initial guess for every target, or (T, n) one per target.
        seed : an int gives target i the seed ``seed + i`` (as :meth:`solve_many`), so result i is
            :meth:`solve` ``(targets[i], q0=q0[i], seed=seed + i)``; a Generator is drawn from in
            target order.
        n_starts, all_branches, tol_position, tol_orientation, max_iter, dedupe_tol : as :meth:`solve`.

        Returns
        -------
        One :class:`IKResult` per target.
        """
        tgts = [ik_target(t, name=f"targets[{i}]") for i, t in enumerate(targets)]
        opts = self._dls_options(n_starts, tol_position, tol_orientation, max_iter, dedupe_tol)
        n_starts = opts.pop("n_starts")
        guesses: list = [None] * len(tgts)
        if q0 is not None:
            try:
                Q0 = np.asarray(q0, dtype=float)
            except (TypeError, ValueError):
                Q0 = np.zeros((0, 0, 0))
            if Q0.ndim not in (1, 2) or (Q0.ndim == 2 and len(Q0) != len(tgts)):
                raise ValueError(f"q0 must have shape ({self.n},) or ({len(tgts)}, {self.n}) (one guess per "
                                 f"target), got {q0!r:.80}")
            guesses = list(Q0) if Q0.ndim == 2 else [Q0] * len(tgts)
        integer_seed = isinstance(seed, numbers.Integral) and not isinstance(seed, bool)
        starts = [self._starts(g, n_starts, seed + i if integer_seed else seed) for i, g in enumerate(guesses)]
        return self._solve_dls(tgts, starts, all_branches, **opts)

    @staticmethod
    def _dls_options(n_starts, tol_position, tol_orientation, max_iter, dedupe_tol) -> dict:
        return {"n_starts": number(n_starts, "n_starts", integer=True, positive=True),
                "tol_position": number(tol_position, "tol_position", positive=True),
                "tol_orientation": number(tol_orientation, "tol_orientation", positive=True),
                "max_iter": number(max_iter, "max_iter", integer=True, positive=True),
                "dedupe_tol": number(dedupe_tol, "dedupe_tol", positive=True)}

    def _solve_dls(self, tgts: Sequence[IKTarget], starts: Sequence[np.ndarray], all_branches: bool, *,
                   tol_position: float, tol_orientation: float, max_iter: int, dedupe_tol: float) -> list[IKResult]:
        """One :func:`dls_solve` per target kind (position / pose) over all targets' starts."""
        out: list[IKResult | None] = [None] * len(tgts)
        for pose in (False, True):
            idx = [i for i, t in enumerate(tgts) if (t.rotation is not None) == pose]
            if not idx:
                continue
            counts = np.array([len(starts[i]) for i in idx])
            owner = np.repeat(np.arange(len(idx)), counts)
            rot = np.array([tgts[i].rotation for i in idx])[owner] if pose else None
            res = dls_solve(lambda Q, rows: self._kinematics(Q, jac=True), np.vstack([starts[i] for i in idx]),
                            np.array([tgts[i].position for i in idx])[owner], rot, lower=self.lower,
                            upper=self.upper, wrap=self.wrap, orientation_weight=self.orientation_weight,
                            tol_position=tol_position, tol_orientation=tol_orientation, max_iter=max_iter,
                            group=None if all_branches else owner)
            ends = np.cumsum(counts)
            for j, i in enumerate(idx):
                s = slice(ends[j] - counts[j], ends[j])
                out[i] = self._result(tgts[i], res.q[s], res.position_error[s],
                                      res.orientation_error[s] if pose else None, res.converged[s],
                                      res.iterations[s], int(counts[j] + res.iterations[s].sum()), int(counts[j]),
                                      "dls", res.jacobian[s], dedupe_tol)
        return out  # type: ignore[return-value]

    def _result(self, tgt, Q, pe, oe, ok, iters, nfev, n_starts, method, J, dedupe_tol) -> IKResult:
        pose = oe is not None
        w = self.orientation_weight
        score = pe ** 2 + ((w * oe) ** 2 if pose else 0.0)
        order = np.argsort(score, kind="stable")
        sols: list[IKSolution] = []
        kept: list[tuple[np.ndarray, np.ndarray]] = []
        for k in order:
            if not ok[k]:
                continue
            free = np.linalg.norm(J[k], axis=0) <= 1e-9 * max(float(np.abs(J[k]).max()), 1e-300)
            if any(self._same(Q[k], qk, dedupe_tol, free | fk) for qk, fk in kept):
                continue
            kept.append((Q[k], free))
            sols.append(IKSolution(Q[k].copy(), float(pe[k]), float(oe[k]) if pose else None, int(iters[k])))
        best = order[0]
        success = bool(ok[best])
        pe_b = float(pe[best])
        oe_b = float(oe[best]) if pose else None
        res = f"position error {pe_b:.3g} m" + (f", orientation error {oe_b:.3g} rad" if pose else "")
        if success:
            msg = f"converged ({len(sols)} distinct solution{'s' if len(sols) != 1 else ''}); {res}"
        else:
            runs = "starts" if method == "dls" else "runs"
            msg = f"unreachable: none of {n_starts} {runs} converged; best {res}"
        return IKResult(q=Q[best].copy(), success=success, status="converged" if success else "unreachable",
                        position_error=pe_b, orientation_error=oe_b, iterations=int(iters[best]), nfev=int(nfev),
                        solutions=tuple(sols), n_starts=n_starts, method=method, target=tgt, message=msg)

    def _same(self, a: np.ndarray, b: np.ndarray, tol: float, ignore: np.ndarray) -> bool:
        d = np.abs(a - b)
        d[self.wrap] = np.minimum(d[self.wrap], 2 * np.pi - d[self.wrap])
        return bool(np.all(d[~ignore] < tol))

    def solve_many(self, targets: Iterable, *, warm_start: bool = True, q0=None, **kwargs) -> list[IKResult]:
        """Solve a sequence of targets (e.g. a weld line), each warm-started from the previous
        converged solution (``warm_start``) plus the random starts; keywords as :meth:`solve`
        (an integer ``seed`` becomes ``seed + i`` for the i-th target)."""
        out: list[IKResult] = []
        prev = q0
        seed = kwargs.pop("seed", 0)
        for i, t in enumerate(targets):
            tgt = ik_target(t, name=f"targets[{i}]")
            s = seed + i if isinstance(seed, numbers.Integral) and not isinstance(seed, bool) else seed
            r = self.solve(tgt, q0=prev, seed=s, **kwargs)
            out.append(r)
            if warm_start and r.success:
                prev = r.q
        return out

    # -- EvoNorm ------------------------------------------------------------------------------------
    def solve_evonorm(
        self,
        target,
        *,
        pop_size: int = 60,
        generations: int = 400,
        max_evals: int | None = None,
        seed: int | np.random.Generator | None = 0,
        n_runs: int = 1,
        q0=None,
        tol_position: float = 1e-7,
        tol_orientation: float = 1e-7,
        sigma_mode: str = "std",
        dedupe_tol: float = 1e-4,
    ) -> IKResult:
        """IK the thesis' way [D §2.2.2]: EvoNorm minimising f(q) = ‖p* − p‖² + w²‖log(R* Rᵀ)‖²
        over the joint box ``q_range`` (position targets: the first term only).

        Each of ``n_runs`` runs (seeds ``seed``, ``seed + 1``… when an int) stops at
        ``generations`` / ``max_evals`` or when both tolerances hold. ``q0`` (inside
        ``q_range``) seeds the initial population [D §3.3.1]. Returns an :class:`IKResult` with
        ``method="evonorm"`` and ``iterations`` = generations of the best run.
        """
        tgt = ik_target(target)
        pop_size = number(pop_size, "pop_size", integer=True, positive=True)
        generations = number(generations, "generations", integer=True, positive=True)
        n_runs = number(n_runs, "n_runs", integer=True, positive=True)
        tol_p = number(tol_position, "tol_position", positive=True)
        tol_r = number(tol_orientation, "tol_orientation", positive=True)
        dedupe_tol = number(dedupe_tol, "dedupe_tol", positive=True)
        if max_evals is not None:
            max_evals = number(max_evals, "max_evals", integer=True, positive=True)
        x0 = None
        if q0 is not None:
            x0, _ = self._as_q("q0", q0)
            if len(x0) > pop_size:
                raise ValueError(f"q0 has {len(x0)} configurations, more than pop_size={pop_size}")
            if np.any(x0 < self.q_range[:, 0]) or np.any(x0 > self.q_range[:, 1]):
                raise ValueError("q0 must lie inside q_range (the EvoNorm search box)")
        pose = tgt.rotation is not None
        w = self.orientation_weight
        # A conservative fitness target: meeting it implies both tolerances.
        f_target = min(tol_p, w * tol_r) ** 2 if pose else tol_p ** 2

        def fitness(X: np.ndarray) -> np.ndarray:
            P, R, _ = self._kinematics(X, jac=False)
            e, _, _ = self._errors(tgt, P, R)
            return np.einsum("ki,ki->k", e, e)

        Qs, its = [], []
        nfev = 0
        for r in range(n_runs):
            s = seed + r if isinstance(seed, numbers.Integral) and not isinstance(seed, bool) else seed
            res = evonorm_minimize(fitness, self.q_range, pop_size=pop_size, generations=generations,
                                   max_evals=max_evals, target=f_target, seed=s, x0=x0,
                                   sigma_mode=sigma_mode, vectorized=True)
            nfev += res.nfev
            Qs.append(res.x)
            its.append(res.nit)
        Q = np.array(Qs)
        P, R, J = self._kinematics(Q, jac=True)
        _, pe, oe = self._errors(tgt, P, R)
        ok = (pe <= tol_p) & ((oe <= tol_r) if pose else True)
        J = J if pose else J[:, :3]
        return self._result(tgt, self._wrap(Q), pe, oe, ok, np.array(its), nfev, n_runs, "evonorm", J, dedupe_tol)


def solve_ik(robot: DHRobot | mujoco.MjModel, target, **kwargs) -> IKResult:
    """One-shot :meth:`IKSolver.solve` (compiles the model; build an :class:`IKSolver` in loops)."""
    return IKSolver(robot).solve(target, **kwargs)


def solve_ik_evonorm(robot: DHRobot | mujoco.MjModel, target, **kwargs) -> IKResult:
    """One-shot :meth:`IKSolver.solve_evonorm`."""
    return IKSolver(robot).solve_evonorm(target, **kwargs)
