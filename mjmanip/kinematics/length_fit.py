"""Reference and fast paths of the characteristic-length fit (docs/indices.md, *Fast paths*).

Used by :func:`mjmanip.kinematics.homogenization.characteristic_lengths`. :class:`FitSpec` is the
reference objective and slope (an SVD at every point); :func:`fast_fit` reaches the same L for
groups of poses with a square task Jacobian whose regular poses have κ₂ ≤ :data:`KAPPA_MAX` — the
Frobenius CN in closed form, the 2-norm CN with closed-form bounds that skip most SVDs, roots by
safeguarded Newton (:func:`two_norm_slope_curvature`). Other groups, and decisions within
:data:`MARGIN` of a threshold, take the reference path.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .indices import _cn2, _cnf, _task_sv

__all__ = ["KAPPA_MAX", "MARGIN", "FitSpec", "lever_arms", "two_norm_slope_curvature", "fast_fit"]

#: Largest raw κ₂ of a regular pose for the fast paths (they use J⁻¹, accurate to κ₂·ε).
KAPPA_MAX = 1e10
#: Relative distance to a threshold under which a fast-path decision is left to the reference
#: path, plus 1e4 κ₂ ε for a group whose worst regular pose has condition number κ₂.
MARGIN = 1e-8
_MAX_NEWTON = 60
#: A Newton step this small (relative to 1 + |log L|) ends the root search: the error left is of
#: the order of its square times the slope's curvature ratio, below round-off.
NEWTON_STEP = 1e-7
_EPS = np.finfo(float).eps


@dataclass(frozen=True, eq=False)
class FitSpec:
    """What the fit of one call works on: prismatic columns (n,), task rows, index, aggregate, rtol."""

    prismatic: np.ndarray
    rows: np.ndarray
    index: str
    aggregate: str
    rtol: float | None

    @property
    def trans(self) -> np.ndarray:
        """(m,) whether each task row is translational."""
        return self.rows < 3

    def cn(self, s: np.ndarray) -> np.ndarray:
        """The index from task singular values (..., m)."""
        return _cn2(s) if self.index == "cn" else _cnf(s)

    def scaled(self, Js: np.ndarray, logL: np.ndarray) -> np.ndarray:
        """Task rows of J̄ of Js (g, k, 6, n) at log L (g, …): (g, …, k, m, n)."""
        L = np.exp(logL)[..., None, None, None]
        Jh = np.broadcast_to(Js, L.shape[:-3] + Js.shape[-3:]).copy()
        Jh[..., :3, :] /= L
        Jh[..., :, self.prismatic] *= L
        return Jh[..., self.rows, :]

    def aggregate_over(self, vals: np.ndarray, reg: np.ndarray) -> np.ndarray:
        """(..., k) → (...): mean or max over the regular poses."""
        if self.aggregate == "mean":
            return np.where(reg, vals, 0.0).sum(axis=-1) / np.maximum(reg.sum(axis=-1), 1)
        return np.where(reg, vals, -np.inf).max(axis=-1)

    def objective(self, Js: np.ndarray, rg: np.ndarray, logL: np.ndarray) -> np.ndarray:
        """Aggregated index of groups Js (g, k, 6, n), regular poses rg (g, k), at log L (g, j): (g, j)."""
        return self.objective_sv(Js, rg, logL)[0]

    def objective_sv(self, Js: np.ndarray, rg: np.ndarray, logL: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`objective` and the task singular values of J̄ it came from, (g, j, k, m)."""
        sv = _task_sv(self.scaled(Js[:, None], logL), self.rtol)
        return self.aggregate_over(self.cn(sv), rg[:, None, :]), sv

    def slope(self, Js: np.ndarray, rg: np.ndarray, x: np.ndarray, *, curvature: bool = False):
        """d aggregate / d log L (g,) at x (g,), from each singular value's exact derivative
        d ln σ_i / d ln L = ‖P_p v_i‖² − ‖P_t u_i‖²; with ``curvature`` (2-norm CN, mean, square J)
        also its derivative (:func:`two_norm_slope_curvature`)."""
        U, s, Vt = np.linalg.svd(self.scaled(Js, x), full_matrices=False)  # (g, k, m, …)
        p, trans = self.prismatic, self.trans
        gi = np.sum(Vt[..., p] ** 2, axis=-1) - np.sum(U[..., trans, :] ** 2, axis=-2)  # d ln σ_i / d ln L
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if self.index == "cn":
                val = s[..., 0] / s[..., -1]
                d = val * (gi[..., 0] - gi[..., -1])
            else:
                A, B = np.sum(s * s, axis=-1), np.sum(s ** -2.0, axis=-1)
                val = np.sqrt(A * B) / len(self.rows)
                d = val * (np.sum(s * s * gi, axis=-1) / A - np.sum(s ** -2.0 * gi, axis=-1) / B)
        if self.aggregate == "mean":
            out = np.where(rg, d, 0.0).sum(axis=-1) / rg.sum(axis=-1)
            if not curvature:
                return out
            d2 = two_norm_slope_curvature(U, s, Vt, p, trans, gi)
            return out, np.where(rg, d2, 0.0).sum(axis=-1) / rg.sum(axis=-1)
        worst = np.argmax(np.where(rg, val, -np.inf), axis=-1)
        return np.take_along_axis(d, worst[:, None], axis=-1)[:, 0]


def lever_arms(J: np.ndarray, prismatic: np.ndarray) -> np.ndarray:
    """:func:`mjmanip.kinematics.homogenization.lever_arm` of every group of J (G, k, 6, n), (G,)."""
    rev = ~np.asarray(prismatic, dtype=bool)
    if not rev.any():
        return np.ones(len(J))
    Jv = J[:, :, :3][..., rev]
    arm = np.mean(np.sqrt(np.sum(Jv * Jv, axis=(-2, -1))), axis=-1) / math.sqrt(rev.sum())
    return np.where((arm > 0) & np.isfinite(arm), arm, 1.0)


def two_norm_slope_curvature(U, s, Vt, prismatic, trans, gi) -> np.ndarray:
    """d² κ₂ / d (log L)² of square J̄ (..., n, n) = U diag(s) Vt, per matrix.

    With E = dJ̄/dlog L = J̄P − TJ̄ and E₂ = d²J̄/dlog L² = J̄P + TJ̄ − 2TJ̄P (T, P the projectors
    on the translational rows and prismatic columns), A = Uᵀ E V = S·(VᵀPV) − (UᵀTU)·S and the
    second derivative of a simple singular value σ_i'' = (Uᵀ E₂ V)_ii + Σ_{j≠i} [(A_ij² + A_ji²) σ_i
    + 2 A_ij A_ji σ_j] / (σ_i² − σ_j²). ``gi`` (..., n): d ln σ_i / d log L.
    """
    V = np.swapaxes(Vt, -1, -2)
    Pv = V[..., prismatic, :]
    Pv = np.swapaxes(Pv, -1, -2) @ Pv  # VᵀPV
    Tu = U[..., trans, :]
    Tu = np.swapaxes(Tu, -1, -2) @ Tu  # UᵀTU
    A = s[..., :, None] * Pv - Tu * s[..., None, :]
    B_diag = s * (np.diagonal(Pv, axis1=-2, axis2=-1) + np.diagonal(Tu, axis1=-2, axis2=-1)) \
        - 2.0 * np.einsum("...il,...l,...li->...i", Tu, s, Pv)

    def second(i: int) -> np.ndarray:
        others = [j for j in range(s.shape[-1]) if j != i]
        si, sj = s[..., i:i + 1], s[..., others]
        aij, aji = A[..., i, others], A[..., others, i]
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = ((aij * aij + aji * aji) * si + 2.0 * aij * aji * sj) / (si * si - sj * sj)
        return B_diag[..., i] + terms.sum(axis=-1)

    hi, lo = s[..., 0], s[..., -1]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        g0p = second(0) / hi - gi[..., 0] ** 2  # (ln σ_max)''
        g1p = second(s.shape[-1] - 1) / lo - gi[..., -1] ** 2
        val = hi / lo
        dg = gi[..., 0] - gi[..., -1]
        return val * (dg * dg + g0p - g1p)


# --------------------------------------------------------------------------------------------
# fast paths
# --------------------------------------------------------------------------------------------
def _classes(spec: FitSpec) -> np.ndarray:
    """(m, n) exponent class c = p_j − t_i of each task-row entry: J̄_ij = J_ij L^c."""
    return spec.prismatic.astype(int)[None, :] - spec.trans.astype(int)[:, None]


def _inverse(Jt: np.ndarray, reg: np.ndarray) -> np.ndarray:
    """J⁻¹ of the regular poses (identity for the singular ones, which are masked out)."""
    Js = np.where(reg[..., None, None], Jt, np.eye(Jt.shape[-1]))
    return np.linalg.inv(Js)


def _sums(X2: np.ndarray, classes: np.ndarray) -> np.ndarray:
    """(..., m, n) squared entries → (..., 3) sums per class c = −1, 0, 1."""
    zero = np.zeros(X2.shape[:-2])  # a class without entries sums to +0 exactly
    return np.stack([np.where(classes == c, X2, 0.0).sum(axis=(-2, -1)) if (classes == c).any() else zero
                     for c in (-1, 0, 1)], axis=-1)


def _hermite_start(a, b, va, vb, ga, gb) -> np.ndarray:
    """Where the slope of the cubic through (a, va, ga) and (b, vb, gb) vanishes: with ga < 0 < gb
    the one root in (a, b); the midpoint where the values are unknown (inf)."""
    h = b - a
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        A = 6.0 * (va - vb) + 3.0 * h * (ga + gb)
        B = -6.0 * (va - vb) - h * (4.0 * ga + 2.0 * gb)
        C = h * ga
        disc = np.sqrt(np.maximum(B * B - 4.0 * A * C, 0.0))
        q = -0.5 * (B + np.where(B >= 0, disc, -disc))
        roots = np.stack([q / A, C / q], axis=-1)
    inside = np.isfinite(roots) & (roots > 0) & (roots < 1)
    t = np.where(inside.any(axis=-1), np.where(inside, roots, np.inf).min(axis=-1), 0.5)
    return np.where(np.isfinite(va) & np.isfinite(vb), a + t * h, 0.5 * (a + b))


def _newton(fun: Callable, a: np.ndarray, b: np.ndarray, x0: np.ndarray):
    """Roots of slopes with S(a) < 0 < S(b), vectorised over groups: Newton from x0, each step kept
    inside the shrinking bracket (bisection otherwise). A group stops after a Newton step of at
    most :data:`NEWTON_STEP` (1 + |x|) — its error is then of the order of the step squared, below
    round-off — or once the bracket is within 4ε|x| + 1e-15 (the reference's tolerance).
    ``fun(sel, x) -> (S, S')``. Returns x and whether each converged."""
    lo, hi = a.copy(), b.copy()
    x = np.where((x0 > a) & (x0 < b), x0, 0.5 * (a + b))
    ok = np.zeros(len(a), bool)
    active = np.arange(len(a))
    for _ in range(_MAX_NEWTON):
        if active.size == 0:
            break
        xa = x[active]
        S, dS = fun(active, xa)
        good = np.isfinite(S) & np.isfinite(dS)
        lo[active] = np.where(good & (S < 0), xa, lo[active])
        hi[active] = np.where(good & (S > 0), xa, hi[active])
        L, H = lo[active], hi[active]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            xn = xa - S / dS
        newton = good & (dS > 0) & np.isfinite(xn) & (xn > L) & (xn < H)
        xn = np.where(newton, xn, 0.5 * (L + H))
        fin = good & ((S == 0) | (newton & (np.abs(xn - xa) <= NEWTON_STEP * (1.0 + np.abs(xa))))
                      | (H - L <= 4 * _EPS * np.abs(xa) + 1e-15))
        x[active] = np.where(S == 0, xa, xn)
        ok[active[fin]] = True
        active = active[~fin & good]
    return x, ok


def _fit_frobenius(spec: FitSpec, Jt: np.ndarray, reg: np.ndarray, grid: np.ndarray, margin: np.ndarray):
    """cn_fro fit in closed form; returns x, fx, grid values (G, ng) and which groups it decided."""
    G, ng = grid.shape
    m = Jt.shape[-1]
    cls = _classes(spec)
    alpha = _sums(Jt * Jt, cls)  # ‖J̄‖²_F = Σ_c α_c e^{2cx}
    Ji = np.swapaxes(_inverse(Jt, reg), -1, -2)  # (…, m, n): entry (i, j) = (J⁻¹)_ji, scaled by e^{-cx}
    beta = _sums(Ji * Ji, cls)  # ‖J̄⁻¹‖²_F = Σ_c β_c e^{-2cx}
    cnt = reg.sum(axis=-1)

    def terms(sel, x, order: int):  # x (g, j) → mean over the regular poses of h, h', h''
        e = np.exp(2.0 * x)[..., None]
        ei = 1.0 / e
        al, be, rg = alpha[sel][:, None], beta[sel][:, None], reg[sel][:, None]
        F = al[..., 0] * ei + al[..., 1] + al[..., 2] * e
        Fi = be[..., 0] * e + be[..., 1] + be[..., 2] * ei
        f = F * Fi
        r = np.sqrt(f)
        out = [r / m]
        if order:
            F1, Fi1 = 2.0 * (al[..., 2] * e - al[..., 0] * ei), 2.0 * (be[..., 0] * e - be[..., 2] * ei)
            F2, Fi2 = 4.0 * (al[..., 2] * e + al[..., 0] * ei), 4.0 * (be[..., 0] * e + be[..., 2] * ei)
            f1 = F1 * Fi + F * Fi1
            f2 = F2 * Fi + 2.0 * F1 * Fi1 + F * Fi2
            out += [f1 / (2.0 * r * m), (f2 / (2.0 * r) - f1 * f1 / (4.0 * r * f)) / m]
        return [np.where(rg, v, 0.0).sum(axis=-1) / cnt[sel][:, None] for v in out]

    allg = np.arange(G)
    vals = terms(allg, grid, 0)[0]
    r = np.arange(G)
    i = np.argmin(vals, axis=1)
    srt = np.sort(vals, axis=1)
    a, b = grid[r, np.maximum(i - 1, 0)], grid[r, np.minimum(i + 1, ng - 1)]
    _, ga, _ = terms(allg, a[:, None], 1)
    _, gb, _ = terms(allg, b[:, None], 1)
    ga, gb = ga[:, 0], gb[:, 0]
    scale = vals[r, i]
    tol = margin * scale
    decided = (srt[:, 1] - srt[:, 0] > tol) & (ga < -tol) & (gb > tol)
    x = grid[r, i].copy()
    fx = vals[r, i].copy()
    if decided.any():
        d = np.flatnonzero(decided)

        def fun(sel, y):
            _, s1, s2 = terms(d[sel], y[:, None], 1)
            return s1[:, 0], s2[:, 0]

        va, vb = vals[d, np.maximum(i[d] - 1, 0)], vals[d, np.minimum(i[d] + 1, ng - 1)]
        xr, conv = _newton(fun, a[d], b[d], _hermite_start(a[d], b[d], va, vb, ga[d], gb[d]))
        fr = terms(d, xr[:, None], 0)[0][:, 0]
        close = np.abs(fr - scale[d]) <= tol[d]  # root vs grid point: too close to call
        x[d], fx[d] = xr, fr
        decided[d] = conv & ~close & (fr <= scale[d])
    return x, fx, decided


def _two_norm_bounds(spec: FitSpec, Jt: np.ndarray, reg: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Lower bounds (G, ng) of the mean 2-norm CN at the grid points (regular poses):
    σ_max(J̄) ≥ max(‖J̄‖_F/√n, its row and column norms), 1/σ_min the same of J̄⁻¹."""
    n = Jt.shape[-1]
    t, p = spec.trans, spec.prismatic
    J2 = Jt * Jt
    Ji2 = np.swapaxes(_inverse(Jt, reg), -1, -2) ** 2  # entry (i, j) = (J⁻¹)_ji², scaled by e^{-2cx}
    cls = _classes(spec)
    alpha, beta = _sums(J2, cls), _sums(Ji2, cls)
    e = np.exp(2.0 * grid)[:, None, :]  # (G, 1, ng); every term below is (…, G, k, ng)
    ei = 1.0 / e

    def lines(c0, c1, scale_up: np.ndarray, up: bool):  # (G, k, q) → (G, k, ng or 1): max over q
        # per row (col): factor e^{±2x} where scale_up, times (c0 + e^{±2x} c1). The factor is
        # applied after the max (rounding is monotone, so the max of the products is the product
        # of the max, bit for bit), and lines without c1 are constant in x: c0 + e·0 is c0 exactly.
        g, h = (ei, e) if up else (e, ei)
        out = None
        for scaled in (False, True):
            sel = scale_up == scaled
            if not sel.any():
                continue
            a0, a1 = c0[..., sel], c1[..., sel]
            if a1.any():
                v = (a0[..., None] + g[:, :, None, :] * a1[..., None]).max(axis=-2)
            else:
                v = a0.max(axis=-1)[..., None]
            if scaled:
                v = h * v
            out = v if out is None else np.maximum(out, v)
        return out

    # row i of J̄: e^{-2 t_i x} (Σ_rev J² + e^{2x} Σ_pri J²); column j: e^{2 p_j x} (Σ_rot + e^{-2x} Σ_trans)
    rows = lines(J2[..., ~p].sum(axis=-1), J2[..., p].sum(axis=-1), t, False)
    cols = lines(J2[..., ~t, :].sum(axis=-2), J2[..., t, :].sum(axis=-2), p, True)
    # J̄⁻¹: row j e^{-2 p_j x} (Σ_rot + e^{2x} Σ_trans), column i e^{2 t_i x} (Σ_rev + e^{-2x} Σ_pri)
    irows = lines(Ji2[..., ~t, :].sum(axis=-2), Ji2[..., t, :].sum(axis=-2), p, False)
    icols = lines(Ji2[..., ~p].sum(axis=-1), Ji2[..., p].sum(axis=-1), t, True)
    F = alpha[..., 0:1] * ei + alpha[..., 1:2] + alpha[..., 2:3] * e
    Fi = beta[..., 0:1] * e + beta[..., 1:2] + beta[..., 2:3] * ei
    smax2 = np.maximum(np.maximum(F / n, rows), cols)
    sinv2 = np.maximum(np.maximum(Fi / n, irows), icols)
    lb = np.where(reg[..., None], np.sqrt(smax2 * sinv2), 0.0)  # (G, k, ng)
    return lb.sum(axis=1) / np.maximum(reg.sum(axis=1), 1)[:, None]


def _fit_two_norm(spec: FitSpec, J: np.ndarray, Jt: np.ndarray, reg: np.ndarray, grid: np.ndarray,
                  margin: np.ndarray):
    """cn fit: the grid's argmin from the SVD at the points the lower bounds do not rule out, then
    Newton from the vertex of the parabola through the argmin and its two neighbours (values only:
    the slopes and curvatures at the bracket ends, two SVDs with singular vectors per group, started
    it no closer — ≈ 2.8 Newton evaluations per group either way); returns x, fx and which groups it
    decided (an interior argmin with finite neighbours: f(a) ≥ f(x_i) ≤ f(b) brackets a local
    minimiser, which the safeguarded Newton keeps to)."""
    G, ng = grid.shape
    r = np.arange(G)
    sv = np.full(Jt.shape[:2] + (len(spec.rows),), np.nan)  # task singular values at x, where x is a root
    lb = _two_norm_bounds(spec, Jt, reg, grid) * (1.0 - margin)[:, None]
    vals = np.full((G, ng), np.inf)
    j0 = np.argmin(lb, axis=1)
    vals[r, j0] = spec.objective(J, reg, grid[r, j0][:, None])[:, 0]
    gsel, jsel = np.nonzero((lb <= vals[r, j0][:, None]) & ~np.isfinite(vals))
    if gsel.size:
        vals[gsel, jsel] = spec.objective(J[gsel], reg[gsel], grid[gsel, jsel][:, None])[:, 0]
    i = np.argmin(vals, axis=1)
    ia, ib = np.maximum(i - 1, 0), np.minimum(i + 1, ng - 1)
    # the bracket's values where the bounds ruled its points out (the parabola below needs them)
    gsel = np.flatnonzero(~np.isfinite(vals[r, ia]) & np.isfinite(vals[r, i]) & (i > 0))
    gsel2 = np.flatnonzero(~np.isfinite(vals[r, ib]) & np.isfinite(vals[r, i]) & (i < ng - 1))
    if gsel.size or gsel2.size:
        gg, jj = np.r_[gsel, gsel2], np.r_[ia[gsel], ib[gsel2]]
        vals[gg, jj] = spec.objective(J[gg], reg[gg], grid[gg, jj][:, None])[:, 0]
    a, b = grid[r, ia], grid[r, ib]
    va, vi, vb = vals[r, ia], vals[r, i], vals[r, ib]
    # an interior grid minimum brackets a local minimiser: f(a) >= f(x_i) <= f(b)
    decided = (i > 0) & (i < ng - 1) & np.isfinite(va) & np.isfinite(vi) & np.isfinite(vb)
    x = grid[r, i].copy()
    fx = vals[r, i].copy()
    d = np.flatnonzero(decided)
    if d.size:
        def fun(sel, y):
            return spec.slope(J[d[sel]], reg[d[sel]], y, curvature=True)

        with np.errstate(divide="ignore", invalid="ignore"):  # the parabola's vertex through the three values
            den = va[d] - 2.0 * vi[d] + vb[d]
            x0 = x[d] + 0.5 * (b[d] - x[d]) * np.where(den > 0, (va[d] - vb[d]) / den, 0.0)
        xr, conv = _newton(fun, a[d], b[d], x0)
        fr, s_r = spec.objective_sv(J[d], reg[d], xr[:, None])
        fr = fr[:, 0]
        take_grid = ~(fr <= vals[d, i[d]])
        x[d] = np.where(take_grid, grid[d, i[d]], xr)
        fx[d] = np.where(take_grid, vals[d, i[d]], fr)
        decided[d] = conv
        root = d[conv & ~take_grid]
        sv[root] = s_r[conv & ~take_grid, 0]
    return x, fx, decided, sv


def fast_fit(spec: FitSpec, J: np.ndarray, reg: np.ndarray, s_raw: np.ndarray, grid: np.ndarray, *,
             keep_sv: bool = False):
    """The fast paths on groups J (G, k, 6, n) with regular poses reg (G, k), raw task singular
    values s_raw (G, k, m) and log-L grids (G, ng). Returns x, fx (G,) and which groups were
    decided (the others take the reference path; x, fx are meaningless there); with ``keep_sv``
    also the task singular values of J̄ at x (G, k, m) of the 2-norm groups whose x is the
    slope's root (NaN elsewhere), which are the singular values of J̄ at L = exp(x)."""
    G = len(J)
    m, n = len(spec.rows), J.shape[-1]
    no = (np.zeros(G), np.zeros(G), np.zeros(G, bool), np.full(J.shape[:2] + (m,), np.nan))
    out = no if keep_sv else no[:3]
    if G == 0 or m != n or spec.aggregate != "mean" or spec.index not in ("cn", "cn_fro"):
        return out
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = s_raw[..., 0] / s_raw[..., -1]
    eligible = np.all(~reg | (kappa <= KAPPA_MAX), axis=1) & reg.any(axis=1)
    e = np.flatnonzero(eligible)
    if e.size == 0:
        return out
    Jt = J[e][:, :, spec.rows, :]
    margin = MARGIN + 1e4 * _EPS * np.where(reg[e], kappa[e], 0.0).max(axis=1)
    if spec.index == "cn_fro":
        res = _fit_frobenius(spec, Jt, reg[e], grid[e], margin)
    else:
        res = _fit_two_norm(spec, J[e], Jt, reg[e], grid[e], margin)
    for dst, src in zip(no, res):
        dst[e] = src
    return out
