"""Small rigid-transform helpers (numpy, batched over leading axes)."""
from __future__ import annotations

import numpy as np

__all__ = [
    "rotx",
    "rotz",
    "dh_matrix",
    "is_homogeneous",
    "rpy_from_matrix",
    "rpy_to_matrix",
    "rpy_rate_matrix",
    "quat_from_matrix",
]


def rotz(theta: np.ndarray | float) -> np.ndarray:
    """Rotation about z, shape ``(..., 3, 3)``."""
    t = np.asarray(theta, dtype=float)
    c, s = np.cos(t), np.sin(t)
    out = np.zeros(t.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    out[..., 2, 2] = 1.0
    return out


def rotx(alpha: np.ndarray | float) -> np.ndarray:
    """Rotation about x, shape ``(..., 3, 3)``."""
    t = np.asarray(alpha, dtype=float)
    c, s = np.cos(t), np.sin(t)
    out = np.zeros(t.shape + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 1, 1], out[..., 1, 2] = c, -s
    out[..., 2, 1], out[..., 2, 2] = s, c
    return out


def dh_matrix(theta, d, a, alpha) -> np.ndarray:
    """Standard DH transform ``Rz(θ) Tz(d) Tx(a) Rx(α)`` [D 2.2.1], broadcast over inputs."""
    theta, d, a, alpha = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (theta, d, a, alpha)))
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    out = np.zeros(theta.shape + (4, 4))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2], out[..., 0, 3] = ct, -ca * st, sa * st, a * ct
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2], out[..., 1, 3] = st, ca * ct, -sa * ct, a * st
    out[..., 2, 1], out[..., 2, 2], out[..., 2, 3] = sa, ca, d
    out[..., 3, 3] = 1.0
    return out


def is_homogeneous(T: np.ndarray, tol: float = 1e-9) -> bool:
    """True for a 4x4 rigid transform (orthonormal, right-handed rotation; last row 0 0 0 1)."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return (
        np.allclose(R.T @ R, np.eye(3), atol=tol)
        and abs(np.linalg.det(R) - 1.0) < tol
        and np.allclose(T[3], [0, 0, 0, 1], atol=tol)
    )


def rpy_from_matrix(T: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw (μ about x, β about y, γ about z; R = Rz(γ) Ry(β) Rx(μ)) [D p. 11].

    Uses atan2 throughout. At the gimbal singularity (|β| = 90°) only μ ∓ γ is defined; γ is then
    set to 0 and the whole rotation about the vertical is given to μ. Batched over leading axes.
    """
    R = np.asarray(T, dtype=float)[..., :3, :3]
    r11, r21, r31 = R[..., 0, 0], R[..., 1, 0], R[..., 2, 0]
    r32, r33 = R[..., 2, 1], R[..., 2, 2]
    cb = np.hypot(r11, r21)
    beta = np.arctan2(-r31, cb)
    mu = np.arctan2(r32, r33)
    gamma = np.arctan2(r21, r11)
    gimbal = cb < 1e-10
    if np.any(gimbal):
        # With γ = 0 and β = ±90°, R12 = ±sin μ and R22 = cos μ.
        r12, r22 = R[..., 0, 1], R[..., 1, 1]
        sign = np.sign(-r31)
        mu_g = np.arctan2(sign * r12, r22)
        mu = np.where(gimbal, mu_g, mu)
        gamma = np.where(gimbal, 0.0, gamma)
    return np.stack([mu, beta, gamma], axis=-1)


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rpy_from_matrix`: ``Rz(γ) Ry(β) Rx(μ)``, shape ``(..., 3, 3)``."""
    rpy = np.asarray(rpy, dtype=float)
    mu, beta, gamma = rpy[..., 0], rpy[..., 1], rpy[..., 2]
    cb, sb = np.cos(beta), np.sin(beta)
    ry = np.zeros(beta.shape + (3, 3))
    ry[..., 0, 0], ry[..., 0, 2], ry[..., 1, 1], ry[..., 2, 0], ry[..., 2, 2] = cb, sb, 1.0, -sb, cb
    return rotz(gamma) @ ry @ rotx(mu)


def rpy_rate_matrix(rpy: np.ndarray) -> np.ndarray:
    """E(μ, β, γ) with ω = E · d(μ, β, γ)/dt for R = Rz(γ) Ry(β) Rx(μ), shape ``(..., 3, 3)``."""
    rpy = np.asarray(rpy, dtype=float)
    beta, gamma = rpy[..., 1], rpy[..., 2]
    cb, sb, cg, sg = np.cos(beta), np.sin(beta), np.cos(gamma), np.sin(gamma)
    E = np.zeros(beta.shape + (3, 3))
    E[..., 0, 0], E[..., 1, 0], E[..., 2, 0] = cb * cg, cb * sg, -sb
    E[..., 0, 1], E[..., 1, 1] = -sg, cg
    E[..., 2, 2] = 1.0
    return E


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a 3x3 rotation, w >= 0 (MuJoCo's convention)."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    if q[0] < 0:
        q = -q
    return q
