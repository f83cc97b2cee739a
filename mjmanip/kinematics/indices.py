"""Kinetostatic and dynamic performance indices from MuJoCo's Jacobian and mass matrix [D §2.4].

The array functions (:func:`condition_number`, :func:`kinematic_manipulability`, …,
:func:`dynamic_isotropy`) take J (..., m, n) and M (..., n, n), batched over leading axes;
:data:`INDICES` names every index (``cn``, ``km``, ``fm``, ``sv``, ``dm``, ``wi``, their homogenised
``*_h`` variants [D §2.2.5]) and which direction is better, and :func:`verdict_indices` picks the
set a task can compare robots on. On a MuJoCo model:
:class:`mjmanip.kinematics.index_evaluator.IndexEvaluator`; definitions and units: docs/indices.md.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ..util.checks import matrices, number, vector


__all__ = [
    "SINGULAR_RTOL",
    "ROW_NAMES",
    "IndexSpec",
    "INDICES",
    "THESIS_INDICES",
    "HOMOGENIZED_INDICES",
    "task_rows",
    "mixes_units",
    "verdict_indices",
    "singular_values",
    "condition_number",
    "kinematic_manipulability",
    "force_manipulability",
    "min_singular_value",
    "dynamic_manipulability",
    "dynamic_isotropy",
    "homogenize",
    "homogenize_mass",
]

#: Relative threshold (× max(m, n) × machine epsilon × σ_max) below which a singular value is an
#: exact zero blurred by round-off. 10× numpy's ``matrix_rank`` default.
SINGULAR_RTOL = 10.0 * np.finfo(float).eps

#: Names of the six rows of the Jacobian ``[v; ω]``.
ROW_NAMES = ("vx", "vy", "vz", "wx", "wy", "wz")
_ROW_PRESETS = {
    "position": ((0, 1, 2), "position (x, y, z)"),
    "pose": ((0, 1, 2, 3, 4, 5), "pose (x, y, z, ωx, ωy, ωz)"),
    "orientation": ((3, 4, 5), "orientation (ωx, ωy, ωz)"),
}
_JACOBIANS = ("geometric", "analytic")


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------
def task_rows(rows: str | Sequence[int]) -> tuple[tuple[int, ...], str]:
    """Resolve a row selection into (row indices into ``[v; ω]``, human-readable label).

    ``"position"`` (rows 0–2), ``"pose"`` (0–5), ``"orientation"`` (3–5), or a sequence of
    distinct integers in 0..5 (e.g. ``(0, 1)`` for a planar arm).
    """
    if isinstance(rows, str):
        if rows not in _ROW_PRESETS:
            raise ValueError(f"rows must be one of {tuple(_ROW_PRESETS)} or a sequence of row indices in 0..5, "
                             f"got {rows!r}")
        return _ROW_PRESETS[rows]
    try:
        idx = tuple(int(r) for r in rows)
        ok = all(float(r) == int(r) for r in rows)
    except (TypeError, ValueError):
        raise ValueError(f"rows must be 'position', 'pose', 'orientation' or a sequence of row indices in 0..5, "
                         f"got {rows!r}") from None
    if not ok or not idx or len(set(idx)) != len(idx) or any(r < 0 or r > 5 for r in idx):
        raise ValueError(f"rows must be distinct integers in 0..5 (0-2 = vx, vy, vz; 3-5 = ωx, ωy, ωz), got {rows!r}")
    idx = tuple(sorted(idx))
    return idx, "rows (" + ", ".join(ROW_NAMES[r] for r in idx) + ")"


def mixes_units(rows: str | Sequence[int], prismatic: Sequence[bool] | None = None) -> bool:
    """Whether the indices mix units: translational and rotational task rows together (m/rad
    against rad/rad), or revolute and prismatic joints together (J's columns in m/rad and m/m,
    M's entries in kg·m² and kg). Then the raw CN, KM, FM, SV, Wd and WI depend on the unit of
    length.

    ``prismatic`` : (n,) booleans, one per joint (default: all revolute).
    """
    idx, _ = task_rows(rows)
    p = np.zeros(0, bool) if prismatic is None else np.asarray(prismatic, dtype=bool).ravel()
    trans, rot = any(r < 3 for r in idx), any(r >= 3 for r in idx)
    return (trans and rot) or bool(p.any() and (~p).any())


def verdict_indices(rows: str | Sequence[int], prismatic: Sequence[bool] | None = None, *,
                    mixed: bool | None = None) -> tuple[str, ...]:
    """The six thesis indices a comparison should rest on: :data:`THESIS_INDICES` (raw) when the
    units are homogeneous, :data:`HOMOGENIZED_INDICES` when they mix (:func:`mixes_units`).

    For a comparison of several robots on one task pass ``mixed=any(mixes_units(rows, p) for p in
    robots' prismatic flags)``, so that every robot is scored by the same indices.
    """
    if mixed is None:
        mixed = mixes_units(rows, prismatic)
    else:
        task_rows(rows)
    return HOMOGENIZED_INDICES if mixed else THESIS_INDICES


# --------------------------------------------------------------------------------------------
# indices from singular values (shared by the functions and the evaluator's hot path)
# --------------------------------------------------------------------------------------------
def _task_sv(J: np.ndarray, rtol: float | None) -> np.ndarray:
    """Task-space singular values (..., m), descending, zero-padded when n < m, round-off zeroed."""
    m, n = J.shape[-2:]
    s = np.linalg.svd(J, compute_uv=False)
    if n < m:
        s = np.concatenate([s, np.zeros(s.shape[:-1] + (m - n,))], axis=-1)
    tol = (SINGULAR_RTOL if rtol is None else rtol) * max(m, n) * s[..., :1]
    return np.where(s > tol, s, 0.0)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den with +inf where den == 0 (no warnings)."""
    out = np.full(np.broadcast(num, den).shape, np.inf)
    np.divide(num, den, out=out, where=den > 0)
    return out


def _cn2(s: np.ndarray) -> np.ndarray:
    return _ratio(s[..., 0], s[..., -1])


def _cnf(s: np.ndarray) -> np.ndarray:
    m = s.shape[-1]
    smin = s[..., -1]
    inv = np.zeros_like(s)
    np.divide(1.0, s, out=inv, where=s > 0)
    with np.errstate(over="ignore"):  # a finite but huge value is right: it saturates at inf
        val = np.sqrt(np.sum(s * s, axis=-1) * np.sum(inv * inv, axis=-1)) / m
    return np.where(smin > 0, val, np.inf)


def _km(s: np.ndarray) -> np.ndarray:
    return np.prod(s, axis=-1)


def _fm(s: np.ndarray) -> np.ndarray:
    km = _km(s)
    with np.errstate(over="ignore"):
        return _ratio(np.ones_like(km), km)


def _sv(s: np.ndarray) -> np.ndarray:
    return s[..., -1].copy()


def _wi(M: np.ndarray, W: np.ndarray | None) -> np.ndarray:
    n = M.shape[-1]
    tr = np.trace(M, axis1=-2, axis2=-1)
    tr2 = np.einsum("...ij,...ji->...", M, M)  # tr(M²)
    sigma = tr2 / tr  # [D 2.4, isotropía dinámica]: σ = tr(I²)/tr(I)
    E = (M - sigma[..., None, None] * np.eye(n)) / sigma[..., None, None]
    e = E.reshape(E.shape[:-2] + (n * n,))[..., _triu_flat(n)]
    if W is None:
        return 0.5 * np.sum(e * e, axis=-1)
    if W.ndim == 1:
        return 0.5 * np.sum(W * e * e, axis=-1)
    return 0.5 * np.einsum("...i,ij,...j->...", e, W, e)


@functools.lru_cache(maxsize=None)
def _triu_flat(n: int) -> np.ndarray:
    """Flat indices of the upper triangle (diagonal included, row-major) of an n×n matrix."""
    i, j = np.triu_indices(n)
    return i * n + j


def _j_minv(J: np.ndarray, M: np.ndarray) -> np.ndarray:
    """J M⁻¹ (batched) through a solve with the symmetric M."""
    try:
        return np.swapaxes(np.linalg.solve(M, np.swapaxes(J, -1, -2)), -1, -2)
    except np.linalg.LinAlgError:
        raise ValueError("M must be non-singular (a joint-space inertia matrix is positive definite)") from None


# --------------------------------------------------------------------------------------------
# public functions on arrays
# --------------------------------------------------------------------------------------------
def singular_values(J, *, rtol: float | None = None) -> np.ndarray:
    """Task-space singular values of J (..., m, n): shape (..., m), descending.

    Zero-padded when n < m; values below ``rtol · max(m, n) · σ_max`` are set to exactly 0
    (``rtol`` defaults to :data:`SINGULAR_RTOL`).
    """
    return _task_sv(matrices(J, "J"), rtol)


def condition_number(J, *, norm: str = "2", rtol: float | None = None) -> np.ndarray:
    """Condition number of J (..., m, n) [D 2.4.1]: ``norm="2"`` → σ_max/σ_min;
    ``norm="fro"`` → ‖J‖_F ‖J⁺‖_F / m. Both are >= 1, and +inf at a singularity."""
    if norm not in ("2", "fro"):
        raise ValueError(f"norm must be '2' or 'fro', got {norm!r}")
    s = _task_sv(matrices(J, "J"), rtol)
    return _cn2(s) if norm == "2" else _cnf(s)


def kinematic_manipulability(J, *, rtol: float | None = None) -> np.ndarray:
    """Yoshikawa's manipulability sqrt(det(J Jᵀ)) = Π σ_i (0 at a singularity)."""
    return _km(_task_sv(matrices(J, "J"), rtol))


def force_manipulability(J, *, rtol: float | None = None) -> np.ndarray:
    """Force manipulability 1 / sqrt(det(J Jᵀ)) (+inf at a singularity)."""
    return _fm(_task_sv(matrices(J, "J"), rtol))


def min_singular_value(J, *, rtol: float | None = None) -> np.ndarray:
    """Smallest task-space singular value σ_min(J) (Klein; 0 at a singularity)."""
    return _sv(_task_sv(matrices(J, "J"), rtol))


def dynamic_manipulability(J, M, *, rtol: float | None = None) -> np.ndarray:
    """Yoshikawa's dynamic manipulability sqrt(det(J (MᵀM)⁻¹ Jᵀ)) = Π σ_i(J M⁻¹) [D 2.4.2]."""
    J = matrices(J, "J")
    M = matrices(M, "M", square=True)
    if M.shape[-1] != J.shape[-1]:
        raise ValueError(f"M must be ({J.shape[-1]}, {J.shape[-1]}) to match J's {J.shape[-1]} columns, "
                         f"got {M.shape}")
    return _km(_task_sv(_j_minv(J, M), rtol))


def dynamic_isotropy(M, W=None) -> np.ndarray:
    """Angeles' dynamic isotropy index WI = ½ eᵀ W e [D 2.4.2].

    σ = tr(M²)/tr(M), E = (M − σ1)/σ, e = the n(n+1)/2 upper-triangular entries of E (row-major,
    diagonal included); ``W`` is the identity by default, or a weight vector / matrix.
    """
    M = matrices(M, "M", square=True)
    if np.any(np.trace(M, axis1=-2, axis2=-1) <= 0):
        raise ValueError("M must have a positive trace (a joint-space inertia matrix is positive definite)")
    n = M.shape[-1]
    k = n * (n + 1) // 2
    if W is not None:
        W = vector(W, "W", [(k,), (k, k)],
                   what=f"finite weights, one per upper-triangular entry of E for n = {n} joints")
    return _wi(M, W)


def homogenize(J, L: float, prismatic: Sequence[bool] | None = None) -> np.ndarray:
    """Homogenised Jacobian [D §2.2.5]: translational rows (0–2) of the full ``[v; ω]`` Jacobian
    (..., 6, n) divided by L; columns of prismatic joints (``prismatic[i]`` true) multiplied by L,
    which makes every entry dimensionless (rotational entries of a prismatic column are 0)."""
    J = matrices(J, "J")
    if J.shape[-2] != 6:
        raise ValueError(f"J must be the full 6-row [v; ω] Jacobian (..., 6, n), got shape {J.shape}")
    L = number(L, "L", positive=True, what="a finite length > 0 (metres)")
    Jh = J.copy()
    Jh[..., :3, :] /= L
    if prismatic is not None:
        p = np.asarray(prismatic, dtype=bool)
        if p.shape != (J.shape[-1],):
            raise ValueError(f"prismatic must be {J.shape[-1]} booleans (one per joint), got shape {p.shape}")
        Jh[..., :, p] *= L
    return Jh


def homogenize_mass(M, L: float, prismatic: Sequence[bool] | None = None) -> np.ndarray:
    """Homogenised joint-space inertia M̄ = S M S, S = diag(L if ``prismatic[i]`` else 1): the
    inertia in the coordinates that :func:`homogenize` makes dimensionless (a prismatic q / L), so
    every entry is in kg·m². With no prismatic joint M̄ = M."""
    M = matrices(M, "M", square=True)
    L = number(L, "L", positive=True, what="a finite length > 0 (metres)")
    Mh = M.copy()
    if prismatic is not None:
        p = np.asarray(prismatic, dtype=bool)
        if p.shape != (M.shape[-1],):
            raise ValueError(f"prismatic must be {M.shape[-1]} booleans (one per joint), got shape {p.shape}")
        Mh[..., p, :] *= L
        Mh[..., :, p] *= L
    return Mh


# --------------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class IndexSpec:
    """One performance index.

    Attributes
    ----------
    name : key in :data:`INDICES`.
    symbol : thesis symbol(s), e.g. ``"KM / MC"`` ([D] uses both in different tables).
    description : the definition as implemented.
    better : ``"higher"`` or ``"lower"``.
    function : ``function(J, M) -> value`` on the task-row Jacobian (..., m, n) and mass matrix
        (..., n, n) (``M`` may be ``None`` when ``needs_mass`` is False). For homogenised indices
        ``J`` and ``M`` are expected already homogenised (:func:`homogenize`,
        :func:`homogenize_mass`).
    needs_mass : whether the index uses M.
    homogenized : whether the index is evaluated on the homogenised Jacobian.
    """

    name: str
    symbol: str
    description: str
    better: str
    function: Callable[[np.ndarray, np.ndarray | None], np.ndarray] = field(repr=False)
    needs_mass: bool = False
    homogenized: bool = False

    def is_better(self, a: float, b: float) -> bool:
        """True when value ``a`` is strictly better than ``b`` for this index."""
        return a > b if self.better == "higher" else a < b


INDICES: dict[str, IndexSpec] = {
    spec.name: spec
    for spec in (
        IndexSpec("cn", "CN / NC", "condition number σ_max/σ_min of J (2-norm)", "lower",
                  lambda J, M=None: condition_number(J)),
        IndexSpec("cn_fro", "CN / NC (Frobenius)", "‖J‖_F ‖J⁺‖_F / m", "lower",
                  lambda J, M=None: condition_number(J, norm="fro")),
        IndexSpec("cn_h", "CN / NC (homogenised)", "σ_max/σ_min of the homogenised J (L minimises it over the task)",
                  "lower", lambda J, M=None: condition_number(J), homogenized=True),
        IndexSpec("cn_fro_h", "CN / NC (homogenised, Frobenius)",
                  "‖J̄‖_F ‖J̄⁺‖_F / m of the homogenised J (L minimises it over the task)", "lower",
                  lambda J, M=None: condition_number(J, norm="fro"), homogenized=True),
        IndexSpec("km", "KM / MC", "kinematic manipulability sqrt(det(J Jᵀ))", "higher",
                  lambda J, M=None: kinematic_manipulability(J)),
        IndexSpec("fm", "FM / MF", "force manipulability 1/sqrt(det(J Jᵀ))", "higher",
                  lambda J, M=None: force_manipulability(J)),
        IndexSpec("sv", "SV / MVS", "minimum singular value σ_min(J)", "higher",
                  lambda J, M=None: min_singular_value(J)),
        IndexSpec("dm", "Wd / DM", "dynamic manipulability sqrt(det(J (MᵀM)⁻¹ Jᵀ))", "higher",
                  lambda J, M: dynamic_manipulability(J, M), needs_mass=True),
        IndexSpec("wi", "WI / DI", "dynamic isotropy ½ eᵀ W e, W = 1", "lower",
                  lambda J, M: dynamic_isotropy(M), needs_mass=True),
        IndexSpec("km_h", "KM / MC (homogenised)", "sqrt(det(J̄ J̄ᵀ)) of the homogenised J", "higher",
                  lambda J, M=None: kinematic_manipulability(J), homogenized=True),
        IndexSpec("fm_h", "FM / MF (homogenised)", "1/sqrt(det(J̄ J̄ᵀ)) of the homogenised J", "higher",
                  lambda J, M=None: force_manipulability(J), homogenized=True),
        IndexSpec("sv_h", "SV / MVS (homogenised)", "σ_min(J̄) of the homogenised J", "higher",
                  lambda J, M=None: min_singular_value(J), homogenized=True),
        IndexSpec("dm_h", "Wd / DM (homogenised)", "sqrt(det(J̄ (M̄ᵀM̄)⁻¹ J̄ᵀ)), M̄ = S M S", "higher",
                  lambda J, M: dynamic_manipulability(J, M), needs_mass=True, homogenized=True),
        IndexSpec("wi_h", "WI / DI (homogenised)", "dynamic isotropy of M̄ = S M S, W = 1", "lower",
                  lambda J, M: dynamic_isotropy(M), needs_mass=True, homogenized=True),
    )
}

#: The six indices of the thesis' tables, in their column order (CN, FM, KM, SV, Wd, WI).
THESIS_INDICES = ("cn", "fm", "km", "sv", "dm", "wi")
#: The same six on the homogenised J̄ and M̄: what a comparison uses where units mix.
HOMOGENIZED_INDICES = ("cn_h", "fm_h", "km_h", "sv_h", "dm_h", "wi_h")
