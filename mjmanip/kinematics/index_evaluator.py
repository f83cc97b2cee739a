"""Performance indices on a MuJoCo model: :class:`IndexEvaluator` (J and M from MuJoCo at joint
configurations, the index algebra of :mod:`mjmanip.kinematics.indices` vectorised over a batch)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import mujoco
import numpy as np

from ..model.dh import DHRobot
from ..model.transforms import rpy_from_matrix
from ..util.checks import matrices, number, vector
from .homogenization import (CharacteristicLength, characteristic_length, characteristic_lengths, homogenizing_lengths,
                             task_singular_values)
from .indices import (INDICES, _JACOBIANS, _cn2, _cnf, _fm, _j_minv, _km, _sv, _task_sv, _wi,
                      mixes_units, task_rows)
from .site import serial_site_model, site_kinematics

__all__ = ["IndexReport", "IndexEvaluator", "evaluate_indices"]

_L_ALLOWED = "'fit' or a finite length > 0 (metres)"


@dataclass(frozen=True)
class IndexReport:
    """Indices at a batch of poses.

    Attributes
    ----------
    names : index names, the columns of ``values``.
    values : (k, len(names)) — one row per pose.
    q : (k, n) the poses.
    rows, rows_label : the task rows of J used (e.g. ``(0, 1, 2)``, ``"position (x, y, z)"``).
    jacobian : which Jacobian, e.g. ``"geometric, world frame, site 'ee'"``.
    lengths : the L of each homogenised index (``{"cn_h": CharacteristicLength, ...}``; its
        ``how`` says whether it was fitted, had no effect, is the lever arm or was fixed).
    mixed_units : whether the raw indices mix units (:func:`~mjmanip.kinematics.indices.mixes_units`).
    """

    names: tuple[str, ...]
    values: np.ndarray
    q: np.ndarray
    rows: tuple[int, ...]
    rows_label: str
    jacobian: str
    lengths: Mapping[str, CharacteristicLength]
    mixed_units: bool = False

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"index {name!r} was not evaluated; available: {', '.join(self.names)}") from None

    def as_dict(self) -> dict[str, np.ndarray]:
        return {n: self.values[:, i].copy() for i, n in enumerate(self.names)}

    def table(self, fmt: str = ".4g") -> str:
        """A markdown table in the thesis' layout: one row per pose, one column per index,
        each headed by its symbol and (min)/(max) as in [D] Table 4.2.11."""
        head = ["i"] + [f"{INDICES[n].symbol.split(' /')[0]}{'_fro' if 'fro' in n else ''}"
                        f"{'' if not INDICES[n].homogenized else '_h'}"
                        f" ({'max' if INDICES[n].better == 'higher' else 'min'})" for n in self.names]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for k, row in enumerate(self.values):
            lines.append("| " + " | ".join([str(k + 1)] + [format(v, fmt) for v in row]) + " |")
        return "\n".join(lines)


class IndexEvaluator:
    """Holds one compiled MuJoCo model of a robot and evaluates the indices at joint positions.

    Parameters
    ----------
    robot : a :class:`~mjmanip.model.dh.DHRobot` (compiled once with :func:`mjmanip.model.mjcf.to_model`) or
        a compiled ``mujoco.MjModel`` with hinge/slide joints only.
    rows : task rows of J (see :func:`task_rows`): ``"position"`` for position tasks, ``"pose"``
        for pose tasks.
    site : name of the end-effector site.
    indices : names from :data:`INDICES` to evaluate (default: all, in registry order).
    L : characteristic length for the homogenised indices: ``"fit"`` (default) fits it, per
        homogenised index, over the poses of each :meth:`evaluate` call (so pass the whole task
        as one batch); or a fixed length in metres.
    jacobian : ``"geometric"`` (default; ``[v; ω]`` in the world frame, from ``mj_jacSite``) or
        ``"analytic"`` (ω replaced by the RPY rates (μ̇, β̇, γ̇) [D 2.2.3–2.2.4]; within 1e-9 of
        β = ±90° the RPY representation is singular and cos β is clamped to 1e-9).
    W : weights of the dynamic isotropy (vector or matrix over the n(n+1)/2 entries of e).
    rtol : singular-value threshold (see :func:`singular_values`).

    Notes
    -----
    The hot path per pose is ``mj_kinematics`` + ``mj_comPos`` (what ``mj_jacSite`` reads: site
    pose, ``cdof``, subtree COMs) + ``mj_jacSite``, and, only when a dynamic index is requested,
    ``mj_crb`` (composite rigid bodies, armature included) + ``mj_fullM``; the index algebra is
    then done once, vectorised over the batch (:meth:`values_from`, which also takes J and M
    computed elsewhere, e.g. by :mod:`mjmanip.design`). The evaluator owns one ``MjData``: it is
    not thread-safe (make one evaluator per thread).
    """

    def __init__(
        self,
        robot: DHRobot | mujoco.MjModel,
        *,
        rows: str | Sequence[int] = "position",
        site: str = "ee",
        indices: Sequence[str] | None = None,
        L: float | str = "fit",
        jacobian: str = "geometric",
        W=None,
        rtol: float | None = None,
    ) -> None:
        self.robot, self.model, self.site_id = serial_site_model(robot, site)
        m = self.model
        self.site = site
        self.data = mujoco.MjData(m)
        self.n = m.nv
        self.rows, self.rows_label = task_rows(rows)
        self._rows = np.array(self.rows)
        self.names = tuple(INDICES) if indices is None else tuple(indices)
        unknown = [n for n in self.names if n not in INDICES]
        if unknown or not self.names:
            raise ValueError(f"indices must be names from INDICES ({', '.join(INDICES)}), got {list(indices or [])}")
        if jacobian not in _JACOBIANS:
            raise ValueError(f"jacobian must be one of {_JACOBIANS}, got {jacobian!r}")
        self.jacobian_kind = jacobian
        self.L = number(L, "L", positive=True, allow=("fit",), what=_L_ALLOWED)
        n, k = self.n, self.n * (self.n + 1) // 2
        self.W = None if W is None else vector(
            W, "W", [(k,), (k, k)], what=f"finite weights, one per upper-triangular entry of E for n = {n} joints")
        self.rtol = rtol
        self.prismatic = np.array([m.jnt_type[m.dof_jntid[i]] == mujoco.mjtJoint.mjJNT_SLIDE for i in range(self.n)])
        self._needs_mass = any(INDICES[n].needs_mass for n in self.names)
        #: whether the raw indices of this robot on these rows mix units (then compare the _h ones)
        self.mixed_units = mixes_units(self.rows, self.prismatic)

    @property
    def description(self) -> str:
        return f"{self.jacobian_kind}, world frame, site {self.site!r}"

    # -- MuJoCo quantities ------------------------------------------------------------------------
    def _as_Q(self, q) -> tuple[np.ndarray, bool]:
        try:
            Q = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"q must be a numeric array of shape ({self.n},) or (k, {self.n}), got {q!r}") from None
        single = Q.ndim == 1
        if Q.ndim not in (1, 2) or Q.shape[-1] != self.n or Q.size == 0:
            raise ValueError(f"q must have shape ({self.n},) or (k, {self.n}), got shape {Q.shape}")
        if not np.all(np.isfinite(Q)):
            raise ValueError("q must be finite (no NaN or inf)")
        return np.atleast_2d(Q), single

    def _fill(self, Q: np.ndarray, need_mass: bool) -> tuple[np.ndarray, np.ndarray | None]:
        # qpos is the DH q (mjmanip.model.mjcf: flipped joints use axis -z)
        _, R, J, M = site_kinematics(self.model, self.data, self.site_id, Q, mass=need_mass)
        if self.jacobian_kind == "analytic":
            J[:, 3:] = _rpy_rates(R, J[:, 3:])
        return J, M

    def jacobian(self, q) -> np.ndarray:
        """Full 6-row Jacobian(s) ``[v; ω]`` (or analytic, per ``jacobian``): (6, n) or (k, 6, n)."""
        Q, single = self._as_Q(q)
        J, _ = self._fill(Q, False)
        return J[0] if single else J

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia matrix M(q) (armature included): (n, n) or (k, n, n)."""
        Q, single = self._as_Q(q)
        _, M = self._fill(Q, True)
        return M[0] if single else M

    # -- indices ------------------------------------------------------------------------------------
    def fit_length(self, q, *, index: str = "cn", aggregate: str = "mean",
                   bounds: tuple[float, float] | None = None) -> CharacteristicLength:
        """:func:`characteristic_length` over the poses ``q`` (k, n) for this robot's rows."""
        Q, _ = self._as_Q(q)
        J, _ = self._fill(Q, False)
        return characteristic_length(J, rows=self.rows, prismatic=self.prismatic, index=index,
                                     aggregate=aggregate, bounds=bounds, rtol=self.rtol)

    def _compute(self, J6: np.ndarray, M: np.ndarray | None, L) -> tuple[np.ndarray, dict]:
        """Values (..., k, len(names)) of J6 (..., k, 6, n), M (..., k, n, n); L fitted per (...)."""
        batch, (k, n) = J6.shape[:-3], J6.shape[-3:-2] + J6.shape[-1:]
        J6 = J6.reshape((-1, 6, n))  # the index algebra runs once over every pose of every group
        M = None if M is None else M.reshape((-1, n, n))
        out = np.empty((len(J6), len(self.names)))
        lengths: dict = {}
        raw = [c for c, name in enumerate(self.names) if not INDICES[name].homogenized]
        if raw:
            out[:, raw] = self._kernel([self.names[c] for c in raw], J6[:, self._rows, :], M)
        sv: list[np.ndarray] = []  # raw task singular values, shared by the two fits
        for own in (True, False):  # cn_h at its own L; every other homogenised index on one J̄, M̄
            cols = [c for c, name in enumerate(self.names)
                    if INDICES[name].homogenized and (name == "cn_h") == own]
            if cols:
                group = [self.names[c] for c in cols]
                out[:, cols], cls = self._homogenized(group, J6.reshape((-1, k, 6, n)), M, L, own, sv)
                for nm in group:  # one group (evaluate): its CharacteristicLength; several: a list
                    lengths[nm] = cls[0] if len(cls) == 1 else cls
        return out.reshape(batch + (k, len(self.names))), lengths

    def _kernel(self, names: Sequence[str], Jt: np.ndarray, M: np.ndarray | None,
                s: np.ndarray | None = None) -> np.ndarray:
        """(k, len(names)) values of task-row Jacobians Jt (k, m, n) and M (k, n, n); a homogenised
        name is the base index of its (already homogenised) arguments. ``s``: the task singular
        values of Jt, if known."""
        out = np.empty((len(Jt), len(names)))
        for c, name in enumerate(names):
            base = name[:-2] if INDICES[name].homogenized and name[:-2] in _KERNELS else name
            if base in _KERNELS:
                if base in ("cn", "cn_fro", "km", "fm", "sv") and s is None:
                    s = _task_sv(Jt, self.rtol)
                out[:, c] = _KERNELS[base](self, s, Jt, M)
            else:  # a user-registered index
                out[:, c] = INDICES[name].function(Jt, M)
        return out

    def _homogenized(self, names: Sequence[str], Jg: np.ndarray, M: np.ndarray | None, L,
                     own: bool, sv: list[np.ndarray]) -> tuple[np.ndarray, list[CharacteristicLength]]:
        """Homogenised indices of groups of poses Jg (G, k, 6, n) (M flat, (G·k, n, n)), L fixed or
        fitted per group: ``cn_h`` (``own``) at the L minimising its mean
        (:func:`characteristic_lengths`); the others on J̄ and M̄ with one L,
        :func:`homogenizing_lengths` (the Frobenius characteristic length). ``sv``: [] or [the raw
        task singular values of Jg], filled on first use."""
        G, k = Jg.shape[:2]
        if L == "fit" and not sv:
            sv.append(task_singular_values(Jg, rows=self.rows, rtol=self.rtol))
        if L != "fit":
            cls = [CharacteristicLength(float(L), math.nan, "cn" if own else "cn_fro", "mean",
                                        (float(L), float(L)), True, 0, "fixed")] * G
        elif own:
            cls = characteristic_lengths(Jg, rows=self.rows, prismatic=self.prismatic, index="cn", rtol=self.rtol,
                                         task_sv=sv[0])
        else:
            cls = homogenizing_lengths(Jg, rows=self.rows, prismatic=self.prismatic, rtol=self.rtol, task_sv=sv[0])
        J6 = Jg.reshape((-1, 6, self.n))
        if all(cl.how == "no effect" for cl in cls):  # L = 1: J̄ is J
            return self._kernel(names, J6[:, self._rows, :], M), cls
        Ls = np.repeat([cl.L for cl in cls], k)  # per pose
        Jh = J6.copy()
        Jh[:, :3, :] /= Ls[:, None, None]
        Jh[:, :, self.prismatic] *= Ls[:, None, None]
        Mh = None
        if M is not None:
            S = np.where(self.prismatic[None, :], Ls[:, None], 1.0)  # (G·k, n): S = diag(L on slides)
            Mh = M * S[:, :, None] * S[:, None, :]
        Jt, s = Jh[:, self._rows, :], None
        known = [cl.task_sv is not None for cl in cls]
        if any(known) and all(INDICES[nm].homogenized and nm[:-2] in ("cn", "cn_fro", "km", "fm", "sv")
                              for nm in names):  # the fit's singular values at this very L
            s = np.empty((G, k, len(self.rows)))
            for g, cl in enumerate(cls):
                if cl.task_sv is not None:
                    s[g] = cl.task_sv
            rest = np.repeat(~np.array(known), k)
            s = s.reshape(G * k, -1)
            if rest.any():
                s[rest] = _task_sv(Jt[rest], self.rtol)
        return self._kernel(names, Jt, Mh, s), cls

    def values_from(self, J, M=None, *, L: float | str | None = None) -> np.ndarray:
        """Index values from Jacobians and mass matrices supplied by the caller, batched.

        Parameters
        ----------
        J : (..., k, 6, n) full Jacobians ``[v; ω]`` (as :meth:`jacobian` returns them; the task
            rows are taken here). Leading axes are independent groups of k poses — e.g. designs ×
            task poses: a homogenised index fits its L per group, over the group's k poses.
        M : (..., k, n, n) joint-space inertia matrices; needed only for the dynamic indices.
        L : characteristic length for this call (default: the evaluator's ``L``).

        Returns
        -------
        (..., k, len(names)) values in :attr:`names` order. :meth:`values` and :meth:`evaluate`
        are this on the evaluator's own MuJoCo J and M.
        """
        J = matrices(J, "J")
        if J.ndim < 3 or J.shape[-2:] != (6, self.n):
            raise ValueError(f"J must have shape (..., k, 6, {self.n}) (full [v; ω] Jacobians), got {J.shape}")
        if self._needs_mass or M is not None:
            if M is None:
                raise ValueError(f"M is needed for {', '.join(n for n in self.names if INDICES[n].needs_mass)}")
            M = matrices(M, "M", square=True)
            if M.shape != J.shape[:-2] + (self.n, self.n):
                raise ValueError(f"M must have shape {J.shape[:-2] + (self.n, self.n)} to match J, got {M.shape}")
        L = self.L if L is None else number(L, "L", positive=True, allow=("fit",), what=_L_ALLOWED)
        return self._compute(J, M, L)[0]

    def values(self, q) -> np.ndarray:
        """The fast path: index values in :attr:`names` order, (len(names),) or (k, len(names))."""
        Q, single = self._as_Q(q)
        out = self.values_from(*self._fill(Q, self._needs_mass))
        return out[0] if single else out

    def evaluate(self, q, *, L: float | str | None = None) -> IndexReport:
        """Indices at one pose (n,) or a batch (k, n), with what was used; see :class:`IndexReport`.

        ``L`` overrides the evaluator's characteristic length for this call.
        """
        Q, _ = self._as_Q(q)
        L = self.L if L is None else number(L, "L", positive=True, allow=("fit",), what=_L_ALLOWED)
        J6, M = self._fill(Q, self._needs_mass)
        out, lengths = self._compute(J6, M, L)
        return IndexReport(self.names, out, Q.copy(), self.rows, self.rows_label, self.description, lengths,
                           self.mixed_units)


_KERNELS = {  # (evaluator, task singular values, task-row J, M) -> values
    "cn": lambda ev, s, J, M: _cn2(s),
    "cn_fro": lambda ev, s, J, M: _cnf(s),
    "km": lambda ev, s, J, M: _km(s),
    "fm": lambda ev, s, J, M: _fm(s),
    "sv": lambda ev, s, J, M: _sv(s),
    "dm": lambda ev, s, J, M: _km(_task_sv(_j_minv(J, M), ev.rtol)),
    "wi": lambda ev, s, J, M: _wi(M, ev.W),
}


def _rpy_rates(R: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Map world angular-velocity rows (k, 3, n) to RPY rates: solve E(μ, β, γ) x = ω [D 2.2.3]."""
    rpy = rpy_from_matrix(R)
    beta, gamma = rpy[:, 1], rpy[:, 2]
    cb = np.maximum(np.cos(beta), 1e-9)[:, None]  # β ∈ [-π/2, π/2]: cos β >= 0
    sb, cg, sg = np.sin(beta)[:, None], np.cos(gamma)[:, None], np.sin(gamma)[:, None]
    w0, w1, w2 = W[:, 0], W[:, 1], W[:, 2]
    mu_dot = (cg * w0 + sg * w1) / cb
    return np.stack([mu_dot, -sg * w0 + cg * w1, w2 + sb * mu_dot], axis=1)


def evaluate_indices(robot: DHRobot | mujoco.MjModel, q, **kwargs) -> IndexReport:
    """One-shot :meth:`IndexEvaluator.evaluate` (compiles the model; use the class in loops)."""
    return IndexEvaluator(robot, **kwargs).evaluate(q)
