"""Jacobian homogenisation with Angeles' characteristic length [D §2.2.5], and the thesis' own
condition-number formula (for side-by-side tables only)."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.optimize.elementwise import find_root

from ..util.checks import matrices
from .indices import SINGULAR_RTOL, _task_sv, task_rows
from .length_fit import FitSpec, fast_fit, lever_arms

__all__ = ["CharacteristicLength", "characteristic_length", "characteristic_lengths", "task_singular_values", "lever_arm",
           "homogenizing_length", "homogenizing_lengths", "thesis_condition_number"]

#: Points of the coarse log-grid over the 6 decades of the bounds: 4 per decade for the 2-norm CN
#: (its mean over the poses can have kinks and flat stretches), 1 per decade for the Frobenius CN,
#: whose mean is log-convex in log L (docs/indices.md), so the grid only has to bracket the root.
_GRID = {"cn": 25, "cn_fro": 7}
#: The slope's root to round-off in log L (Chandrupatla's bracketing method, vectorised over groups).
_ROOT_TOLERANCES = {"xatol": 1e-15, "xrtol": 4 * np.finfo(float).eps, "fatol": 0.0, "frtol": 0.0}


@dataclass(frozen=True)
class CharacteristicLength:
    """Result of :func:`characteristic_length`.

    Attributes
    ----------
    L : the characteristic length, m (1.0 when homogenisation has no effect, see ``effective``).
    value : the aggregated condition number at L over the non-singular poses.
    index : ``"cn"`` or ``"cn_fro"`` — which condition number L minimises.
    aggregate : ``"mean"`` or ``"max"`` over the poses.
    bounds : the (lower, upper) search interval for L, m.
    effective : False when the selected rows already have homogeneous units (position rows of
        an all-revolute or all-prismatic chain, or rotational rows only): scaling by L cannot
        change the condition number, and L = 1 is reported.
    n_singular : poses singular at every L (they are excluded from the aggregate).
    how : how L was chosen: ``"fitted"`` (minimises ``index`` over the task), ``"no effect"``
        (L = 1 because it cannot change ``index``), ``"lever arm"`` (the RMS lever arm, see
        :func:`homogenizing_length`) or ``"fixed"`` (given by the caller).
    task_sv : (k, m) task singular values of J̄ at L per pose, where the fit computed them at
        exactly this L (so indices of J̄ need no second SVD); None otherwise.
    """

    L: float
    value: float
    index: str
    aggregate: str
    bounds: tuple[float, float]
    effective: bool
    n_singular: int
    how: str = "fitted"
    task_sv: np.ndarray | None = dataclasses.field(default=None, repr=False, compare=False)

    def describe(self) -> str:
        """E.g. ``"L = 0.412 m (fitted)"``."""
        return f"L = {self.L:.4g} m ({self.how})"


def _homogenization_matters(rows: tuple[int, ...], prismatic: np.ndarray) -> bool:
    trans = any(r < 3 for r in rows)
    rot = any(r >= 3 for r in rows)
    mixed_joints = bool(prismatic.any() and (~prismatic).any())
    return trans and (rot or mixed_joints)


def characteristic_length(
    J,
    *,
    rows: str | Sequence[int] = "pose",
    prismatic: Sequence[bool] | None = None,
    index: str = "cn",
    aggregate: str = "mean",
    bounds: tuple[float, float] | None = None,
    rtol: float | None = None,
) -> CharacteristicLength:
    """Angeles' characteristic length [D §2.2.5]: the L minimising a condition number of the
    homogenised Jacobian over a set of poses.

    Parameters
    ----------
    J : (k, 6, n) or (6, n) full ``[v; ω]`` Jacobians at the task poses.
    rows : the task rows (see :func:`task_rows`).
    prismatic : (n,) booleans marking prismatic joints (default: all revolute).
    index : ``"cn"`` (2-norm) or ``"cn_fro"`` (Frobenius).
    aggregate : ``"mean"`` or ``"max"`` of the index over the poses.
    bounds : search interval (lower, upper) for L, m. Default: 10⁻³ … 10³ × the RMS lever arm
        of the revolute columns (‖J_v‖_F / √n_R, averaged over the poses).
    rtol : singular-value threshold (see :func:`singular_values`).

    Notes
    -----
    The objective is evaluated on a logarithmic grid (25 points for ``"cn"``, 7 for the log-convex
    ``"cn_fro"``); around the best grid point L is
    then the root of the objective's slope in log L (``scipy.optimize.elementwise.find_root``,
    vectorised over groups), from the exact
    derivative of each singular value, d ln σ_i / d ln L = ‖P_p v_i‖² − ‖P_t u_i‖² (u_i, v_i the
    singular vectors of J̄, P_t the translational rows, P_p the prismatic columns). That fixes L
    to round-off — a search on the values alone (the fallback, ``minimize_scalar``, where the
    slope has no sign change in the bracket) only finds it to √ε ≈ 1e-8, which KM, SV and Wd of
    J̄ inherit at first order, and which would let them change with the unit of length. Starting
    from the grid keeps a non-unimodal objective from trapping the search at a bound. Poses
    singular for the raw J are singular for every L (the scaling is invertible) and are left out
    of the aggregate. :func:`characteristic_lengths` does the same for many groups of poses at once.
    """
    J = matrices(J, "J")
    if J.ndim == 2:
        J = J[None]
    if J.ndim != 3 or J.shape[1] != 6:
        raise ValueError(f"J must be (k, 6, n) or (6, n) full [v; ω] Jacobians, got shape {J.shape}")
    return characteristic_lengths(J[None], rows=rows, prismatic=prismatic, index=index, aggregate=aggregate,
                                  bounds=bounds, rtol=rtol)[0]


def characteristic_lengths(
    J,
    *,
    rows: str | Sequence[int] = "pose",
    prismatic: Sequence[bool] | None = None,
    index: str = "cn",
    aggregate: str = "mean",
    bounds: tuple[float, float] | None = None,
    rtol: float | None = None,
    fast: bool = True,
    task_sv: np.ndarray | None = None,
) -> list[CharacteristicLength]:
    """:func:`characteristic_length` of every group of poses of J (G, k, 6, n) — e.g. designs ×
    task poses — vectorised over the groups.

    ``fast`` (default): groups with a square, well-conditioned task Jacobian take the fast paths
    of :mod:`mjmanip.kinematics.length_fit` (the same L to round-off, the same grid decisions);
    ``False``: every group takes the reference path (one batched SVD per grid point and root
    bracketing step), e.g. to check the fast paths against it.

    ``task_sv`` : the raw task singular values of J, (G, k, m), as :func:`task_singular_values`
    returns them for these ``rows`` and ``rtol`` — pass them when fitting both condition numbers
    on the same J, so that the SVD of J runs once (they are not checked)."""
    J = matrices(J, "J")
    if J.ndim != 4 or J.shape[2] != 6:
        raise ValueError(f"J must be (G, k, 6, n) groups of full [v; ω] Jacobians, got shape {J.shape}")
    G, k, _, n = J.shape
    idx, _ = task_rows(rows)
    if index not in ("cn", "cn_fro"):
        raise ValueError(f"index must be 'cn' or 'cn_fro' (the condition numbers L can minimise), got {index!r}")
    if aggregate not in ("mean", "max"):
        raise ValueError(f"aggregate must be 'mean' or 'max', got {aggregate!r}")
    p = np.zeros(n, bool) if prismatic is None else np.asarray(prismatic, dtype=bool)
    if p.shape != (n,):
        raise ValueError(f"prismatic must be {n} booleans (one per joint), got shape {p.shape}")
    spec = FitSpec(p, np.array(idx), index, aggregate, rtol)
    s_raw = task_singular_values(J, rows=idx, rtol=rtol) if task_sv is None else task_sv
    raw = spec.cn(s_raw)  # (G, k)
    regular = np.isfinite(raw)
    counts = regular.sum(axis=1)
    if bounds is None:
        arms = lever_arms(J, p)
        lo, hi = arms * 1e-3, arms * 1e3
    else:
        lo_, hi_ = (float(b) for b in bounds)
        if not (math.isfinite(lo_) and math.isfinite(hi_) and 0 < lo_ < hi_):
            raise ValueError(f"bounds must be finite lengths 0 < lower < upper, got {bounds!r}")
        lo, hi = np.full(G, lo_), np.full(G, hi_)
    out: list[CharacteristicLength | None] = [None] * G
    fit = np.flatnonzero(counts > 0) if _homogenization_matters(idx, p) else np.zeros(0, int)
    for g in np.setdiff1d(np.arange(G), fit):
        value = float(spec.aggregate_over(raw[g], regular[g])) if counts[g] else math.inf
        out[g] = CharacteristicLength(1.0, value, index, aggregate, (float(lo[g]), float(hi[g])), False,
                                      int(k - counts[g]), "no effect")
    if fit.size:
        ng = _GRID[index]
        grid = np.log(lo[fit])[:, None] + np.linspace(0.0, 1.0, ng)[None, :] * np.log(hi[fit] / lo[fit])[:, None]
        x, fx, done, sv = fast_fit(spec, J[fit], regular[fit], s_raw[fit], grid, keep_sv=True) if fast else (
            np.zeros(fit.size), np.zeros(fit.size), np.zeros(fit.size, bool), None)
        ref = np.flatnonzero(~done)
        if ref.size:
            x[ref], fx[ref] = _fit_reference(spec, J[fit[ref]], regular[fit[ref]], grid[ref])
        # singular values at the root, kept where L = exp(x) is the float they were computed at
        keep = np.zeros(fit.size, bool) if sv is None else done & ~np.isnan(sv[:, 0, 0])
        for j, g in enumerate(fit):
            L = math.exp(float(x[j]))
            out[g] = CharacteristicLength(L, float(fx[j]), index, aggregate, (float(lo[g]), float(hi[g])), True,
                                          int(k - counts[g]),
                                          task_sv=sv[j] if keep[j] and L == np.exp(x[j]) else None)
    return out  # type: ignore[return-value]


def _fit_reference(spec: FitSpec, Jf: np.ndarray, reg: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reference fit of groups Jf (g, k, 6, n) on their log-L grids (g, ng): the objective at
    every grid point, then the slope's root around the best one (Chandrupatla), or a bounded
    search on the values where the slope has no sign change; returns log L and the value (g,)."""
    objective, slope = spec.objective, spec.slope
    ng = grid.shape[1]
    r = np.arange(len(Jf))
    vals = objective(Jf, reg, grid)
    i = np.argmin(vals, axis=1)
    a, b = grid[r, np.maximum(i - 1, 0)], grid[r, np.minimum(i + 1, ng - 1)]
    ga, gb = slope(Jf, reg, a), slope(Jf, reg, b)
    root = (ga < 0) & (gb > 0)
    x = grid[r, i].copy()
    if root.any():  # the stationary point, to round-off
        Jr, rr = Jf[root], reg[root]
        res = find_root(lambda y, sel: slope(Jr[sel.astype(int)], rr[sel.astype(int)], y), (a[root], b[root]),
                        args=(np.arange(len(Jr)),), tolerances=_ROOT_TOLERANCES)
        x[root] = res.x
    fx = objective(Jf, reg, x[:, None])[:, 0]
    va, vb = vals[r, np.maximum(i - 1, 0)], vals[r, np.minimum(i + 1, ng - 1)]
    # flat on a side (the SCARA's 2-norm CN): the grid point is already a minimiser
    flat = np.minimum(va, vb) - vals[r, i] <= 1e-12 * np.abs(vals[r, i])
    for j in np.flatnonzero(~root & ~flat):  # the minimum is at a bound of the bracket: minimise the values
        Jj, rj = Jf[j:j + 1], reg[j:j + 1]
        res = minimize_scalar(lambda y: float(objective(Jj, rj, np.array([[y]]))[0, 0]), bounds=(a[j], b[j]),
                              method="bounded", options={"xatol": 1e-9})
        x[j], fx[j] = float(res.x), float(res.fun)
    grid_best = vals[r, i]
    take_grid = ~(fx <= grid_best)
    x[take_grid], fx[take_grid] = grid[r, i][take_grid], grid_best[take_grid]
    return x, fx


def task_singular_values(J: np.ndarray, *, rows: str | Sequence[int] = "pose", rtol: float | None = None) -> np.ndarray:
    """Raw task singular values (..., k, m) of full Jacobians J (..., k, 6, n) on ``rows``, descending,
    round-off zeroed — what :func:`characteristic_lengths` starts from (its ``task_sv``)."""
    idx, _ = task_rows(rows)
    J = np.asarray(J, dtype=float)
    return _task_sv(J[..., list(idx), :], rtol)


def lever_arm(J, prismatic: Sequence[bool] | None = None) -> float:
    """RMS lever arm of the revolute joints over the poses, m: mean over the poses of
    ‖J_v,R‖_F / √n_R (J_v,R the translational rows of the revolute columns). A length of the
    robot that scales with it; 1.0 when there is no revolute joint (or every lever arm is 0)."""
    J = matrices(J, "J")
    if J.ndim == 2:
        J = J[None]
    p = np.zeros(J.shape[-1], bool) if prismatic is None else np.asarray(prismatic, dtype=bool)
    return float(lever_arms(J[None], p)[0])


def homogenizing_length(J, *, rows: str | Sequence[int] = "pose", prismatic: Sequence[bool] | None = None,
                        rtol: float | None = None) -> CharacteristicLength:
    """The L of J̄ and M̄ for the homogenised indices other than ``cn_h``: Angeles' characteristic
    length with the Frobenius condition number (the mean of ‖J̄‖_F ‖J̄⁺‖_F over the poses is a
    log-convex function of log L — for a square J both factors are sums of exponentials in log L —
    so its minimiser is unique), where L can change it (:func:`characteristic_length`);
    elsewhere — every CN is then independent of L — the RMS lever arm (:func:`lever_arm`), so
    that KM, SV and Wd of J̄ are still dimensionless. Either L scales with the robot.

    The 2-norm CN is not used to fix L because its mean can be flat in L over a whole interval
    (e.g. a SCARA on a position task, whose prismatic singular value stays between the two planar
    ones): its minimum value is well defined, its minimiser is not, and KM of J̄ ∝ L⁻ᵐ would then
    depend on where in that interval a search happens to stop."""
    J = matrices(J, "J")
    if J.ndim == 2:
        J = J[None]
    return homogenizing_lengths(J[None], rows=rows, prismatic=prismatic, rtol=rtol)[0]


def homogenizing_lengths(J, *, rows: str | Sequence[int] = "pose", prismatic: Sequence[bool] | None = None,
                         rtol: float | None = None, task_sv: np.ndarray | None = None) -> list[CharacteristicLength]:
    """:func:`homogenizing_length` of every group of poses of J (G, k, 6, n), vectorised
    (``task_sv`` as in :func:`characteristic_lengths`)."""
    cls = characteristic_lengths(J, rows=rows, prismatic=prismatic, index="cn_fro", rtol=rtol, task_sv=task_sv)
    return [cl if cl.effective else dataclasses.replace(cl, L=lever_arm(Jg, prismatic), how="lever arm")
            for cl, Jg in zip(cls, matrices(J, "J"))]


def thesis_condition_number(J, *, bounds: tuple[float, float] = (1e-3, 1e3), rtol: float | None = None) -> np.ndarray:
    """The condition number as the thesis computed it — reconstructed, for side-by-side tables only.

    ``min over L of ‖J̄‖_F ‖J̄⁺‖_F / 6``, on the full six-row Jacobian J̄ (translational rows ÷ L,
    prismatic columns untouched), L minimised per pose within ``bounds``. Dividing by the 6 rows
    whatever the number of joints is what lets it drop below 1 (down to 1/2 for a 3-joint arm).
    At the thesis' own IK solutions this reproduces [D] Table 4.2.6 (3-DOF arm) to the 4 printed
    digits, Table 4.2.8 (SCARA) within 0.6 % and Table 4.2.10 (6-DOF, analytic J) within 4.15 %
    (``docs/indices.md``). Not a valid condition number: use ``cn``/``cn_fro``/``cn_h``.

    J : (k, 6, n) or (6, n) full Jacobians (geometric or analytic); returns (k,) or a scalar.
    """
    J = matrices(J, "J")
    single = J.ndim == 2
    J = J[None] if single else J
    if J.ndim != 3 or J.shape[1] != 6:
        raise ValueError(f"J must be (k, 6, n) or (6, n) full [v; ω] Jacobians, got shape {J.shape}")
    lo, hi = (float(b) for b in bounds)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"bounds must be finite lengths 0 < lower < upper, got {bounds!r}")

    def value(Jk: np.ndarray, logL: np.ndarray) -> np.ndarray:  # (g,) → (g,)
        Jh = np.broadcast_to(Jk, (len(logL),) + Jk.shape).copy()
        Jh[:, :3, :] /= np.exp(logL)[:, None, None]
        s = np.linalg.svd(Jh, compute_uv=False)  # min(6, n) values: J̄⁺ sums over the rank
        tol = (SINGULAR_RTOL if rtol is None else rtol) * max(Jk.shape) * s[:, :1]
        regular = np.all(s > tol, axis=1)
        inv = np.zeros_like(s)
        np.divide(1.0, s, out=inv, where=s > tol)
        v = np.sqrt(np.sum(s * s, axis=1) * np.sum(inv * inv, axis=1)) / 6.0
        return np.where(regular, v, np.inf)

    grid = np.linspace(math.log(lo), math.log(hi), _GRID["cn"])
    out = np.empty(len(J))
    for k, Jk in enumerate(J):
        vals = value(Jk, grid)
        i = int(np.argmin(vals))
        if not np.isfinite(vals[i]):
            out[k] = np.inf
            continue
        a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        res = minimize_scalar(lambda x: float(value(Jk, np.array([x]))[0]), bounds=(a, b), method="bounded",
                              options={"xatol": 1e-9})
        out[k] = min(float(res.fun), float(vals[i]))
    return out[0] if single else out
