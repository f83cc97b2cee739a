"""Damped least squares (Levenberg–Marquardt) on batches of configurations, and the pose targets
and errors it works on [D §2.2.2].

Targets are a position (3,), a position + RPY angles (6,) ``(x, y, z, μ, β, γ)`` with
``R = Rz(γ) Ry(β) Rx(μ)`` [D p. 11] (:func:`mjmanip.model.transforms.rpy_to_matrix`), or a 4x4
homogeneous transform. The pose error is ``e = [p* − p; w · log(R* Rᵀ)]`` (world frame; ``log`` the
rotation vector), ``w`` (m/rad) weighting orientation against position.

:func:`dls_solve` takes the kinematics as a callable, so one implementation serves one model
(:class:`mjmanip.kinematics.ik.IKSolver`) and batches that mix models
(:class:`mjmanip.design.evaluator.DesignEvaluator`: designs × poses × starts).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..model.transforms import is_homogeneous, rpy_to_matrix

__all__ = ["IKTarget", "ik_target", "rotation_vectors", "pose_error", "dls_step", "DLSBatch", "Kinematics",
           "dls_solve"]


# --------------------------------------------------------------------------------------------
# targets and results
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class IKTarget:
    """A position target (``rotation is None``) or a full pose target."""

    position: np.ndarray
    rotation: np.ndarray | None = None

    @property
    def kind(self) -> str:
        return "position" if self.rotation is None else "pose"

    @property
    def matrix(self) -> np.ndarray:
        """4x4 transform (identity rotation for a position target)."""
        T = np.eye(4)
        T[:3, 3] = self.position
        if self.rotation is not None:
            T[:3, :3] = self.rotation
        return T


def ik_target(target, name: str = "target") -> IKTarget:
    """Parse a target: (3,) position, (6,) position + RPY (μ, β, γ) rad, (4, 4) pose, or
    :class:`IKTarget`. Raises ``ValueError`` naming ``name`` otherwise."""
    if isinstance(target, IKTarget):
        return target
    try:
        t = np.array(target, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric (3,) position, (6,) position + RPY or (4, 4) pose, "
                         f"got {target!r}") from None
    if t.shape not in ((3,), (6,), (4, 4)):
        raise ValueError(f"{name} must have shape (3,) (position), (6,) (x, y, z, μ, β, γ) or (4, 4) "
                         f"(homogeneous pose), got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} must be finite (no NaN or inf), got {t.tolist()}")
    if t.shape == (3,):
        return IKTarget(t)
    if t.shape == (6,):
        return IKTarget(t[:3].copy(), rpy_to_matrix(t[3:]))
    if not is_homogeneous(t, tol=1e-6):
        raise ValueError(f"{name}: a (4, 4) pose must be a rigid transform (orthonormal rotation, det +1, "
                         f"last row 0 0 0 1)")
    U, _, Vt = np.linalg.svd(t[:3, :3])  # re-orthonormalise what passed the 1e-6 check
    return IKTarget(t[:3, 3].copy(), U @ Vt)


# --------------------------------------------------------------------------------------------
# rotation and pose errors (batched)
# --------------------------------------------------------------------------------------------
def rotation_vectors(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vectors (k, 3) and angles (k,) of rotation matrices (k, 3, 3)."""
    Rf = R.reshape(len(R), 9)
    v = 0.5 * (Rf[:, [7, 2, 3]] - Rf[:, [5, 6, 1]])  # vee of the skew part (R − Rᵀ)/2: sin θ · axis
    s = np.sqrt(np.add.reduce(v * v, axis=1))
    c = np.clip(0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    theta = np.arctan2(s, c)
    scale = np.divide(theta, s, out=np.ones_like(s), where=s > 1e-12)  # θ / sin θ → 1 as θ → 0
    out = v * scale[:, None]
    near_pi = (s <= 1e-6) & (c < 0)
    if near_pi.any():  # axis from the symmetric part: (R + 1)/2 = a aᵀ at θ = π
        for k in np.flatnonzero(near_pi):
            B = 0.5 * (R[k] + np.eye(3))
            col = B[:, int(np.argmax(np.diag(B)))]
            a = col / np.linalg.norm(col)
            if a @ v[k] < 0:
                a = -a
            out[k] = theta[k] * a
    return out, theta


def pose_error(position: np.ndarray, rotation: np.ndarray | None, P: np.ndarray, R: np.ndarray, w: float):
    """Weighted errors ``[p* − p; w log(R* Rᵀ)]`` (k, 3 or 6), position errors (k,) and rotation
    angles (k,) (None for position targets) of site poses P (k, 3), R (k, 3, 3)."""
    if rotation is None:
        ep = position - P
        return ep, np.sqrt(np.add.reduce(ep * ep, axis=1)), None
    e = np.empty((len(P), 6))
    ep = np.subtract(position, P, out=e[:, :3])
    pe = np.sqrt(np.add.reduce(ep * ep, axis=1))
    rv, ang = rotation_vectors(rotation @ np.swapaxes(R, 1, 2))
    np.multiply(w, rv, out=e[:, 3:])
    return e, pe, ang


def dls_step(J: np.ndarray, e: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Levenberg–Marquardt steps: solve ``(JᵀJ + λ μ 1) Δq = Jᵀ e``, μ = mean diag(JᵀJ), batched.

    Parameters
    ----------
    J : (k, m, n) Jacobians of the pose (the error is e = target − pose, so Δq lowers ‖e‖²).
    e : (k, m) errors.
    lam : (k,) damping factors λ (scale-free: relative to μ).

    Returns
    -------
    (k, n) steps Δq.
    """
    n = J.shape[-1]
    Jt = np.swapaxes(J, -1, -2)
    # Jᵀ J from a contiguous Jᵀ: a general product instead of the symmetric rank-k update numpy
    # picks for a transposed view of the same buffer: three times faster, and bit-identical with
    # numpy 2.4 / OpenBLAS on x86-64 (checked on random batches; elsewhere equal to round-off)
    JtJ = np.ascontiguousarray(Jt) @ J
    mu = np.trace(JtJ, axis1=-2, axis2=-1)[..., None, None] / n + 1e-300
    g = (Jt @ e[..., None])[..., 0]
    return np.linalg.solve(JtJ + (lam[..., None, None] * mu) * np.eye(n), g[..., None])[..., 0]


@dataclass(frozen=True)
class DLSBatch:
    """Outcome of :func:`dls_solve`, one row per configuration of the batch.

    Attributes
    ----------
    q : (k, n) final configurations (inside the limits; ``wrap`` joints in [−π, π)).
    position_error : (k,) ‖p* − p‖, m.
    orientation_error : (k,) rotation angle of R* Rᵀ, rad; None for position targets.
    converged : (k,) whether both tolerances hold.
    iterations : (k,) LM iterations run.
    jacobian : (k, m, n) the pose Jacobians at ``q`` (task rows; rotational rows × w).
    """

    q: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray | None
    converged: np.ndarray
    iterations: np.ndarray
    jacobian: np.ndarray

    @property
    def nfev(self) -> int:
        """Kinematics evaluations: one per configuration, plus one per configuration and iteration."""
        return int(len(self.q) + self.iterations.sum())


Kinematics = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def dls_solve(
    kinematics: Kinematics,
    q0: np.ndarray,
    position: np.ndarray,
    rotation: np.ndarray | None = None,
    *,
    lower: np.ndarray,
    upper: np.ndarray,
    wrap: np.ndarray | None = None,
    orientation_weight: float = 1.0,
    tol_position: float = 1e-7,
    tol_orientation: float = 1e-7,
    max_iter: int = 100,
    group: np.ndarray | None = None,
) -> DLSBatch:
    """Damped-least-squares (Levenberg–Marquardt) IK of a batch of configurations, each with its
    own target and, through ``kinematics``, possibly its own model — the loop behind
    :meth:`IKSolver.solve` and :class:`mjmanip.design.DesignEvaluator`.

    Parameters
    ----------
    kinematics : ``kinematics(Q, rows) -> (P, R, J)`` — site positions (c, 3), rotations
        (c, 3, 3) and full geometric Jacobians ``[v; ω]`` (c, 6, n) at configurations Q (c, n),
        which are the rows ``rows`` (c,) of the batch (so a caller whose batch mixes models knows
        each configuration's). Called on the whole batch, then on the active rows per iteration.
    q0 : (k, n) starts; projected onto the limits first.
    position : (k, 3) target positions.
    rotation : (k, 3, 3) target rotations, or None for position targets (rows v of J only).
    lower, upper : (n,) joint limits (±inf where unlimited).
    wrap : (n,) booleans: joints reported modulo 2π in [−π, π) at the end (unlimited hinges).
    orientation_weight : w, m/rad: the error is ``[p* − p; w log(R* Rᵀ)]``.
    tol_position, tol_orientation : convergence, m and rad (judged unweighted).
    max_iter : iterations per configuration.
    group : (k,) integer labels >= 0: a group stops as soon as one of its configurations converges
        (the starts of one target); None: each configuration runs to its own end.

    Notes
    -----
    Step :func:`dls_step`; a step is kept if it lowers ‖e‖², and λ (1e-3 at the start) shrinks
    ×1/3 on success, grows ×4 on failure. Steps are projected onto the joint limits. A
    configuration stops when it converges, when λ exceeds 1e10 or the accepted steps become
    negligible (|Δq| < 1e-13 relative, or three in a row lowering ‖e‖² by less than 1e-8
    relative) — a stationary point of ‖e‖² that is not a solution, e.g. the stretched arm for a
    target beyond reach — or after ``max_iter`` iterations. The trajectory of a configuration
    does not depend on the rest of the batch (except through ``group``).
    """
    Q = np.clip(np.array(q0, dtype=float), lower, upper)
    k = len(Q)
    if Q.ndim != 2 or np.shape(position) != (k, 3) or (rotation is not None and np.shape(rotation) != (k, 3, 3)):
        raise ValueError(f"q0 must be (k, n), position (k, 3) and rotation (k, 3, 3) or None; got shapes "
                         f"{Q.shape}, {np.shape(position)}, {None if rotation is None else np.shape(rotation)}")
    pose = rotation is not None
    w = float(orientation_weight)
    row_weight = np.array([1.0, 1.0, 1.0, w, w, w])[:, None]
    position = np.asarray(position, dtype=float)
    rotation = None if rotation is None else np.asarray(rotation, dtype=float)

    def residual(Qc: np.ndarray, rows: np.ndarray, pos: np.ndarray, rot: np.ndarray | None):
        P, R, J = kinematics(Qc, rows)
        e, pe, oe = pose_error(pos, rot, P, R, w)
        return (J * row_weight if pose else np.ascontiguousarray(J[:, :3])), e, pe, oe

    def converged(pe, oe):
        return (pe <= tol_position) & (oe <= tol_orientation) if pose else pe <= tol_position

    J, e, pe, oe = residual(Q, np.arange(k), position, rotation)
    cost = np.einsum("ki,ki->k", e, e)
    lam = np.full(k, 1e-3)
    iters = np.zeros(k, int)
    ok = converged(pe, oe)
    done = None
    if group is not None:
        group = np.asarray(group)
        done = np.zeros(int(group.max(initial=-1)) + 1, bool)
        done[group[ok]] = True
    # The loop works on compact copies of the active rows (suffix a), written back to the full
    # arrays only when rows leave: a row's arithmetic is the same, without a gather and a scatter
    # of every array per iteration.
    a = np.flatnonzero(~ok if done is None else ~ok & ~done[group])
    Qa, Ja, ea, pea, oea, ca = Q[a], J[a], e[a], pe[a], oe[a] if pose else None, cost[a]
    lama, ita = lam[a], iters[a]
    sta, slowa = np.zeros(a.size, bool), np.zeros(a.size, int)  # stalled; consecutive negligible decreases
    posa, rota, grpa = position[a], rotation[a] if pose else None, None if done is None else group[a]
    for _ in range(max_iter):
        if a.size == 0:
            break
        dq = dls_step(Ja, ea, lama)
        Qc = np.clip(Qa + dq, lower, upper)
        Jc, ec, pec, oec = residual(Qc, a, posa, rota)
        cc = np.einsum("ki,ki->k", ec, ec)
        better = cc < ca
        ita += 1
        if not better.any():
            lama = lama * 4.0
        else:
            tiny = ca - cc <= 1e-8 * ca
            if better.all():  # every step accepted (common once few rows are left): no masks
                slowa = np.where(tiny, slowa + 1, 0)
                Qa, Ja, ea, pea, ca, oea = Qc, Jc, ec, pec, cc, oec
                lama = np.maximum(lama / 3.0, 1e-12)
            else:
                slowa = np.where(better, np.where(tiny, slowa + 1, 0), slowa)
                np.copyto(Qa, Qc, where=better[:, None])
                np.copyto(Ja, Jc, where=better[:, None, None])
                np.copyto(ea, ec, where=better[:, None])
                np.copyto(pea, pec, where=better)
                np.copyto(ca, cc, where=better)
                if pose:
                    np.copyto(oea, oec, where=better)
                lama = np.where(better, np.maximum(lama / 3.0, 1e-12), lama * 4.0)
            # an accepted step too small to matter: a stationary point of ‖e‖² (not a solution)
            st_new = (np.max(np.abs(dq), axis=1) <= 1e-13 * (1.0 + np.max(np.abs(Qa), axis=1))) | (slowa >= 3)
            sta = np.where(better, st_new, sta)
        oka = converged(pea, oea)
        keep = ~oka & ~sta & (lama < 1e10) & (ita < max_iter)
        if done is not None:
            done[grpa[oka]] = True
            keep &= ~done[grpa]
        if not keep.all():
            Q[a], J[a], e[a], pe[a], cost[a], lam[a], iters[a] = Qa, Ja, ea, pea, ca, lama, ita
            if pose:
                oe[a] = oea
            a = a[keep]
            Qa, Ja, ea, pea, ca, lama, ita = Qa[keep], Ja[keep], ea[keep], pea[keep], ca[keep], lama[keep], ita[keep]
            sta, slowa, posa = sta[keep], slowa[keep], posa[keep]
            if pose:
                oea, rota = oea[keep], rota[keep]
            if grpa is not None:
                grpa = grpa[keep]
    if a.size:  # max_iter reached with rows still active
        Q[a], J[a], e[a], pe[a], cost[a], lam[a], iters[a] = Qa, Ja, ea, pea, ca, lama, ita
        if pose:
            oe[a] = oea
    ok = converged(pe, oe)
    if wrap is not None and np.any(wrap):
        Q[:, wrap] = (Q[:, wrap] + np.pi) % (2 * np.pi) - np.pi
    return DLSBatch(Q, pe, oe, ok, iters, J)

