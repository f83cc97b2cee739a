"""The body layout of mjmanip's MuJoCo models of a DH chain — one rule, used by the MJCF emitter
(:mod:`mjmanip.model.mjcf`) and by the design editor (:mod:`mjmanip.design.editor`).

Body i (``link{i}``) sits at the origin of DH frame i-1 and carries joint i on its local z axis, so
DH frame i is ``body · X_i`` (:meth:`mjmanip.model.dh.Link.fixed_transform`) and body i+1 sits at
``X_i``; link i's inertial is stored as position + principal-axes quaternion + principal moments,
and the site ``ee`` is ``X_n · tool`` in body n. :func:`chain_layout` lays out k designs at once,
:func:`robot_layout` one robot.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .transforms import dh_matrix

__all__ = ["ChainLayout", "chain_layout", "robot_layout", "quat_from_rotations", "link_transforms"]


def quat_from_rotations(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z), w >= 0, of rotations (..., 3, 3) — ``mju_mat2Quat``, batched."""
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    r = R.reshape(-1, 9)
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = r.T
    q = np.empty((len(r), 4))
    b0 = m0 + m4 + m8 > 0
    b1 = ~b0 & (m0 > m4) & (m0 > m8)
    b2 = ~b0 & ~b1 & (m4 > m8)
    b3 = ~(b0 | b1 | b2)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = 0.5 * np.sqrt(np.maximum(1 + m0 + m4 + m8, 0))
        q[b0] = np.stack([s, 0.25 * (m7 - m5) / s, 0.25 * (m2 - m6) / s, 0.25 * (m3 - m1) / s], 1)[b0]
        s = 0.5 * np.sqrt(np.maximum(1 + m0 - m4 - m8, 0))
        q[b1] = np.stack([0.25 * (m7 - m5) / s, s, 0.25 * (m1 + m3) / s, 0.25 * (m2 + m6) / s], 1)[b1]
        s = 0.5 * np.sqrt(np.maximum(1 - m0 + m4 - m8, 0))
        q[b2] = np.stack([0.25 * (m2 - m6) / s, 0.25 * (m1 + m3) / s, s, 0.25 * (m5 + m7) / s], 1)[b2]
        s = 0.5 * np.sqrt(np.maximum(1 - m0 - m4 + m8, 0))
        q[b3] = np.stack([0.25 * (m3 - m1) / s, 0.25 * (m2 + m6) / s, 0.25 * (m5 + m7) / s, s], 1)[b3]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    return q.reshape(shape + (4,))


def link_transforms(theta, d, a, alpha) -> np.ndarray:
    """The fixed transforms X_i = Rz(θ) Tz(d) Tx(a) Rx(α) of the links, (..., 4, 4) [D 2.2.1]; for a
    revolute joint θ is its offset, for a prismatic joint d is."""
    return dh_matrix(theta, d, a, alpha)


@dataclass(frozen=True)
class ChainLayout:
    """Model arrays of k designs of an n-link chain (see the module docstring).

    ``body_pos`` (k, n, 3), ``body_quat`` (k, n, 4): link bodies in their parent (body 1 in the
    base); ``ipos`` (k, n, 3), ``iquat`` (k, n, 4), ``inertia`` (k, n, 3) principal moments,
    ``mass`` (k, n): the inertials in the link bodies; ``site_pos`` (k, 3), ``site_quat`` (k, 4):
    the ``ee`` site in body n.
    """

    body_pos: np.ndarray
    body_quat: np.ndarray
    ipos: np.ndarray
    iquat: np.ndarray
    inertia: np.ndarray
    mass: np.ndarray
    site_pos: np.ndarray
    site_quat: np.ndarray


def chain_layout(X: np.ndarray, com: np.ndarray, inertia: np.ndarray, mass: np.ndarray,
                 tool: np.ndarray) -> ChainLayout:
    """The layout of k chains from their fixed transforms ``X`` (k, n, 4, 4), link COMs ``com``
    (k, n, 3) and inertias about the COM ``inertia`` (k, n, 3, 3), both in frame i, masses ``mass``
    (k, n) and the tool transform ``tool`` (4, 4)."""
    X = np.asarray(X, dtype=float)
    K, n = X.shape[:2]
    R, t = X[..., :3, :3], X[..., :3, 3]
    ipos = np.einsum("knij,knj->kni", R, com) + t
    Ib = R @ inertia @ np.swapaxes(R, -1, -2)
    w, v = np.linalg.eigh(0.5 * (Ib + np.swapaxes(Ib, -1, -2)))
    flip = np.linalg.det(v) < 0  # keep a proper rotation so it can become a quaternion
    v[..., :, 0] = np.where(flip[..., None], -v[..., :, 0], v[..., :, 0])
    body_pos = np.zeros((K, n, 3))
    body_quat = np.zeros((K, n, 4))
    body_quat[:, 0, 0] = 1.0
    body_pos[:, 1:] = t[:, :-1]
    body_quat[:, 1:] = quat_from_rotations(R[:, :-1])
    T = X[:, -1] @ np.asarray(tool, dtype=float)
    return ChainLayout(body_pos=body_pos, body_quat=body_quat, ipos=ipos, iquat=quat_from_rotations(v),
                       inertia=np.maximum(w, 0.0), mass=np.array(mass, dtype=float).reshape(K, n),
                       site_pos=T[:, :3, 3].copy(), site_quat=quat_from_rotations(T[:, :3, :3]))


def robot_layout(robot) -> ChainLayout:
    """The layout (k = 1) of a :class:`~mjmanip.model.dh.DHRobot`."""
    links = robot.links
    X = np.array([l.fixed_transform() for l in links])[None]
    com = np.array([l.com for l in links])[None]
    inertia = np.array([l.inertia for l in links])[None]
    mass = np.array([l.mass for l in links])[None]
    return chain_layout(X, com, inertia, mass, robot.tool)
