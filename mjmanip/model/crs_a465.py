"""CRS A465, first three joints, rebuilt from [V] App. A, C, D (reconstruction: docs/crs_a465.md).

Names are in the *kinematic* joint convention of [V C.4–C.6] (home :data:`Q_HOME`) unless they say
``printed_``/``dyn``. The dynamic model [V A.1] is the printed one with its defects resolved
(:func:`inertia`, :func:`coriolis`, :func:`gravity`, :func:`friction`; the printed forms as
``printed_*``; docs/crs_a465.md §2). :func:`crs_a465` builds the MuJoCo model in two variants:
``"thesis"`` (printed H and g exactly, gravity :data:`G_THESIS`) and ``"physical"`` (9.81 m/s²).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType
from typing import Mapping

import numpy as np

from .dh import DHRobot, Link

__all__ = [
    "A2", "A3", "GEAR_RATIO", "R_ARMATURE", "K_TORQUE", "VOLT_TO_TORQUE", "V_MAX", "P",
    "G_EARTH", "G_THESIS", "Q3_OFFSET", "Q_HOME", "Q_LIMITS", "VARIANTS", "MASSES_PHYSICAL",
    "MJCF_OPTIONS",
    "to_dynamic_q", "to_kinematic_q", "fk_position", "position_jacobian",
    "printed_inertia", "printed_coriolis", "printed_gravity",
    "inertia", "inertia_derivative", "coriolis", "gravity", "friction", "forward_dynamics",
    "inertia_regressor", "InertialFit", "fit_inertial_parameters", "inertia_residual",
    "crs_a465", "asset_xml", "asset_name",
]

# --------------------------------------------------------------------------------------------
# constants
# --------------------------------------------------------------------------------------------
#: Upper-arm and forearm(+wrist) lengths, m (docs/crs_a465.md §1: from the camera placement, Table 4.3).
A2, A3 = 0.305, 0.406
#: Transmission ratio r, armature resistance Ra (ohm), torque constant Ka (N·m/A) [V App. A].
GEAR_RATIO, R_ARMATURE, K_TORQUE = 100.0, 0.84, 0.1424
#: D_n^-1 D_k = r Ka / Ra: joint torque per volt, N·m/V (16.952...) [V A.1].
VOLT_TO_TORQUE = GEAR_RATIO * K_TORQUE / R_ARMATURE
#: Voltage saturation, V ([V] p. 73).
V_MAX = 70.0
#: The robot parameters p1..p18 of [V Table A.1] (kg·m², N·m·s, N·m), keyed 1..18.
P = MappingProxyType(dict(enumerate(
    (0.0055, 0.0080, 0.0024, 0.0118, 0.0041, 0.0009, 0.0007, 2.0007, 11.800, 2.8000,
     25.000, 35.000, 36.000, 0.2000, 2.5000, 2.5000, 22.000, 11.000), start=1)))
#: Standard gravity used by the physical variant, m/s².
G_EARTH = 9.81
#: Gravity that makes H's link-3 first moment m3·c3 = p3/a2 produce p18: G = p18·a2/p3 (≈142.5 g).
G_THESIS = P[18] * A2 / P[3]
#: q3_dyn = q3_kin + Q3_OFFSET (the dynamic model's joint-3 zero is the forearm ⟂ the upper arm).
Q3_OFFSET = np.pi / 2
#: Home: upper arm vertical, forearm horizontal (Table 4.7 initial condition).
Q_HOME = np.array([0.0, np.pi / 2, -np.pi / 2])
Q_HOME.setflags(write=False)
#: Joint limits in the kinematic q, rad. CRS' own ranges ±175°, ±90°, ±110° about its zero pose
#: (= our home), not given in [V]; taken from a public third-party A465 model and mapped to our q:
#: q1 ∈ ±175°, q2 = 90° ± 90°, q3 = −90° ± 110°. Treat them as plausible, not authoritative.
Q_LIMITS = np.deg2rad([[-175.0, 175.0], [0.0, 180.0], [-200.0, 20.0]])
Q_LIMITS.setflags(write=False)
VARIANTS = ("thesis", "physical")
#: Assumed link masses of the physical variant, kg (links 1, 2, 3); no masses are given in [V].
MASSES_PHYSICAL = (6.0, 8.0, 4.0)
#: Options of :func:`mjmanip.model.mjcf.to_mjcf` for the assets (its defaults, stated): the 2 s
#: zero-voltage drop agrees with an RK4 solution of [V A.1] to 5e-5 rad with these (docs/crs_a465.md).
MJCF_OPTIONS = MappingProxyType({"timestep": 0.001, "integrator": "implicitfast"})

_W_LINK = 0.08  # assumed link cross-section (m) of the second-moment priors
_BOX_1 = 0.2  # assumed size (m) of link 1, the shoulder housing, as a cube
_COM_1 = (0.0, -0.1, 0.0)  # link-1 COM in frame 1: on the waist axis, 0.1 m below the shoulder


def _as_q(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (3,):
        raise ValueError(f"CRS A465: q must have shape (..., 3), got {q.shape}")
    return q


def to_dynamic_q(q: np.ndarray) -> np.ndarray:
    """Kinematic q [V C.4–C.6] → the q of the printed dynamic model [V A.1]: q3 + pi/2."""
    q = np.array(_as_q(q))
    q[..., 2] += Q3_OFFSET
    return q


def to_kinematic_q(q_dyn: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_dynamic_q`."""
    q = np.array(_as_q(q_dyn))
    q[..., 2] -= Q3_OFFSET
    return q


# --------------------------------------------------------------------------------------------
# kinematics [V App. C, D]
# --------------------------------------------------------------------------------------------
def fk_position(q: np.ndarray) -> np.ndarray:
    """Tool point x_R(q) [V C.4–C.6], shape (..., 3)."""
    q = _as_q(q)
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    b = A2 * np.cos(q2) + A3 * np.cos(q2 + q3)
    return np.stack([np.cos(q1) * b, np.sin(q1) * b, A2 * np.sin(q2) + A3 * np.sin(q2 + q3)], axis=-1)


def position_jacobian(q: np.ndarray) -> np.ndarray:
    """Translational geometric Jacobian [V D.2], shape (..., 3, 3)."""
    q = _as_q(q)
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    s1, c1, s23, c23 = np.sin(q1), np.cos(q1), np.sin(q2 + q3), np.cos(q2 + q3)
    a = A2 * np.sin(q2) + A3 * s23
    b = A2 * np.cos(q2) + A3 * c23
    return np.stack([
        np.stack([-s1 * b, -c1 * a, -A3 * c1 * s23], axis=-1),
        np.stack([c1 * b, -s1 * a, -A3 * s1 * s23], axis=-1),
        np.stack([np.zeros_like(b), b, A3 * c23], axis=-1),
    ], axis=-2)


# --------------------------------------------------------------------------------------------
# the printed model [V App. A], in its own (dynamic) q
# --------------------------------------------------------------------------------------------
def _aux(q_dyn: np.ndarray, aux7: str) -> dict[int, np.ndarray]:
    """aux1..aux7 of [V Table A.2]; ``aux7="printed"`` (= aux6) or ``"resolved"``."""
    if aux7 not in ("printed", "resolved"):
        raise ValueError(f"aux7 must be 'printed' or 'resolved', got {aux7!r}")
    q2, q3 = q_dyn[..., 1], q_dyn[..., 2]
    c22, c2233 = np.cos(2 * q2), np.cos(2 * q2 + 2 * q3)
    return {
        1: 0.75 + 0.25 * c2233, 2: 0.25 - 0.5 * c2233, 3: np.sin(q3) + np.sin(2 * q2 + q3),
        4: 0.5 + 0.5 * c2233, 5: 0.5 - 0.5 * c2233, 6: 0.5 + 0.5 * c22,
        7: 0.5 + 0.5 * c22 if aux7 == "printed" else 0.5 - 0.5 * c22,
    }


def printed_inertia(q_dyn: np.ndarray, *, aux7: str = "resolved") -> np.ndarray:
    """H of [V App. A] as printed, in the dynamic q, shape (..., 3, 3).

    ``aux7="printed"`` uses Table A.2's aux7 (= aux6), ``"resolved"`` uses ½ − ½ cos 2q2.
    """
    q_dyn = _as_q(q_dyn)
    aux = _aux(q_dyn, aux7)
    s3 = np.sin(q_dyn[..., 2])
    base = 0.5 * P[1] + P[2] + P[4]
    H = np.zeros(q_dyn.shape[:-1] + (3, 3))
    H[..., 0, 0] = sum(aux[k] * P[k] for k in range(1, 8)) + P[8]
    H[..., 1, 1] = base + 2 * s3 * P[3] + P[9]
    H[..., 1, 2] = H[..., 2, 1] = base + s3 * P[3] + P[5]
    H[..., 2, 2] = base + P[10]
    return H


def printed_coriolis(q_dyn: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """C of [V App. A] exactly as printed (dynamic q), for documentation only: it is *not* the
    Christoffel matrix of H (see :func:`coriolis`). aux8..aux10's trailing "1/s" is read as a unit."""
    q_dyn, qd = _as_q(q_dyn), _as_q(qd)
    q2, q3 = q_dyn[..., 1], q_dyn[..., 2]
    d1, d2, d3 = qd[..., 0], qd[..., 1], qd[..., 2]
    c3, c223, s2233 = np.cos(q3), np.cos(2 * q2 + q3), np.sin(2 * q2 + 2 * q3)
    aux8 = (d2 + 0.5 * d3) * c223 + 0.5 * d3 * c3
    aux9 = 0.5 * (d2 + d3) * s2233
    aux10 = 0.5 * d1 * (c3 + c223)
    C = np.zeros(q_dyn.shape[:-1] + (3, 3))
    C[..., 0, 0] = aux8 * P[3] + aux9 * P[5] - 0.5 * d2 * np.sin(2 * q2) * P[6] + 0.5 * d2 * np.sin(2 * q2) * P[7]
    C[..., 0, 1] = (d1 * c223 * P[3] + 0.5 * d1 * s2233 * P[5] - 0.5 * d1 * np.sin(q2) * P[6]
                    + 0.5 * d1 * np.sin(2 * q2) * P[7])
    C[..., 0, 2] = aux10 * P[3] + 0.5 * d1 * s2233 * P[5]
    C[..., 1, 0] = (-d1 * c223 * P[3] - 0.5 * d1 * s2233 * P[5] + 0.5 * d1 * np.sin(q2) * P[6]
                    - 0.5 * d1 * np.sin(2 * q2) * P[7])
    C[..., 1, 1] = d3 * c3 * P[3]
    C[..., 1, 2] = (d2 + d3) * c3 * P[3]
    C[..., 2, 0] = -(0.5 * d1 * c3 + d1 * c223) * P[3] - 0.5 * d1 * s2233 * P[5]
    C[..., 2, 1] = -d2 * c3 * P[3]
    return C


def printed_gravity(q_dyn: np.ndarray) -> np.ndarray:
    """g of [V App. A] as printed (dynamic q), N·m."""
    q_dyn = _as_q(q_dyn)
    q2, q3 = q_dyn[..., 1], q_dyn[..., 2]
    g3 = P[18] * np.sin(q2 + q3)
    return np.stack([np.zeros_like(g3), P[17] * np.cos(q2) + g3, g3], axis=-1)


# --------------------------------------------------------------------------------------------
# the resolved model, kinematic q
# --------------------------------------------------------------------------------------------
def inertia(q: np.ndarray) -> np.ndarray:
    """Resolved H(q) [V A.1, Tables A.1–A.2] in the kinematic q, shape (..., 3, 3).

    The printed H with aux7 = ½ − ½ cos 2q2 and q3_dyn = q3 + pi/2 substituted, s = q2 + q3::

        H11 = p1(¾ − ¼ cos 2s) + p2(¼ + ½ cos 2s) + p3(cos q3 + cos(2q2 + q3)) + p4(½ − ½ cos 2s)
              + p5(½ + ½ cos 2s) + p6(½ + ½ cos 2q2) + p7(½ − ½ cos 2q2) + p8
        H22 = ½p1 + p2 + p4 + p9 + 2 p3 cos q3,  H23 = ½p1 + p2 + p4 + p5 + p3 cos q3,
        H33 = ½p1 + p2 + p4 + p10,               H12 = H13 = 0
    """
    q = _as_q(q)
    q2, q3 = q[..., 1], q[..., 2]
    c2s, c22, c3 = np.cos(2 * (q2 + q3)), np.cos(2 * q2), np.cos(q3)
    base = 0.5 * P[1] + P[2] + P[4]
    H = np.zeros(q.shape[:-1] + (3, 3))
    H[..., 0, 0] = (P[1] * (0.75 - 0.25 * c2s) + P[2] * (0.25 + 0.5 * c2s) + P[3] * (c3 + np.cos(2 * q2 + q3))
                    + P[4] * (0.5 - 0.5 * c2s) + P[5] * (0.5 + 0.5 * c2s) + P[6] * (0.5 + 0.5 * c22)
                    + P[7] * (0.5 - 0.5 * c22) + P[8])
    H[..., 1, 1] = base + P[9] + 2 * P[3] * c3
    H[..., 1, 2] = H[..., 2, 1] = base + P[5] + P[3] * c3
    H[..., 2, 2] = base + P[10]
    return H


def inertia_derivative(q: np.ndarray) -> np.ndarray:
    """dH/dq_k of :func:`inertia`, shape (..., 3, 3, 3) indexed ``[..., k, i, j]``."""
    q = _as_q(q)
    q2, q3 = q[..., 1], q[..., 2]
    s2s, s22, s3, s223 = np.sin(2 * (q2 + q3)), np.sin(2 * q2), np.sin(q3), np.sin(2 * q2 + q3)
    # d/ds of the cos 2s part of H11, times 1 (it appears in both d/dq2 and d/dq3)
    k2s = (0.5 * P[1] - P[2] + P[4] - P[5]) * s2s
    dH = np.zeros(q.shape[:-1] + (3, 3, 3))
    dH[..., 1, 0, 0] = k2s - 2 * P[3] * s223 + (P[7] - P[6]) * s22
    dH[..., 2, 0, 0] = k2s - P[3] * (s3 + s223)
    dH[..., 2, 1, 1] = -2 * P[3] * s3
    dH[..., 2, 1, 2] = dH[..., 2, 2, 1] = -P[3] * s3
    return dH


def coriolis(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """C(q, q') from the Christoffel symbols of :func:`inertia` (kinematic q), shape (..., 3, 3):
    ``C_kj = Σ_i ½ (∂H_kj/∂q_i + ∂H_ki/∂q_j − ∂H_ij/∂q_k) q'_i``, so Ḣ − 2C is skew-symmetric."""
    dH = inertia_derivative(q)  # [..., i, k, j] = ∂H_kj/∂q_i
    qd = _as_q(qd)
    gamma = 0.5 * (dH + np.swapaxes(dH, -3, -1) - np.swapaxes(dH, -3, -2))
    # gamma[..., i, k, j] = ½(∂_i H_kj + ∂_j H_ki − ∂_k H_ij)
    return np.einsum("...ikj,...i->...kj", gamma, qd)


def gravity(q: np.ndarray) -> np.ndarray:
    """Resolved g(q) [V A.1] in the kinematic q: g2 = p17 cos q2 + p18 cos(q2+q3), g3 = p18 cos(q2+q3)."""
    q = _as_q(q)
    q2, q3 = q[..., 1], q[..., 2]
    g3 = P[18] * np.cos(q2 + q3)
    return np.stack([np.zeros_like(g3), P[17] * np.cos(q2) + g3, g3], axis=-1)


_VISCOUS = np.array([P[11], P[12], P[13]])
_COULOMB = np.array([P[14], P[15], P[16]])


def friction(qd: np.ndarray) -> np.ndarray:
    """D q' + f_c(q') = diag(p11..p13) q' + (p14..p16)·sgn(q') [V A.1], N·m."""
    qd = _as_q(qd)
    return _VISCOUS * qd + _COULOMB * np.sign(qd)


def forward_dynamics(q: np.ndarray, qd: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q'' of the resolved [V A.1] for voltages v (kinematic q; single configuration).

    Coulomb friction is p·sgn(q') for q' ≠ 0. At q'_i = 0 exactly it is set-valued; the joint
    sticks (friction = the rest of the torque) while that torque is within ±p, and slips with
    friction p·sgn(torque) otherwise (Karnopp's rule, per joint: exact for joint 1, which is
    inertially decoupled since H12 = H13 = 0).
    """
    q, qd = _as_q(q), _as_q(qd)
    tau = VOLT_TO_TORQUE * np.asarray(v, dtype=float) - coriolis(q, qd) @ qd - _VISCOUS * qd - gravity(q)
    stuck = qd == 0.0
    fc = np.where(stuck, np.clip(tau, -_COULOMB, _COULOMB), _COULOMB * np.sign(qd))
    return np.linalg.solve(inertia(q), tau - fc)


# --------------------------------------------------------------------------------------------
# inertial parameters: regressor, fit, variants
# --------------------------------------------------------------------------------------------
_KINEMATIC_LINKS = (Link(alpha=np.pi / 2), Link(a=A2), Link(a=A3))
_KINEMATIC = DHRobot(_KINEMATIC_LINKS, name="crs_a465_kinematics")


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def inertia_regressor(q: np.ndarray) -> np.ndarray:
    """Y(q) with ``H(q) = Y(q) @ pi``, shape (3, 3, 33), for the DH chain of this module.

    ``pi`` stacks per link i = 1..3 ``[m, m·c (3), Ixx Iyy Izz Ixy Ixz Iyz]`` — mass, first moment
    and inertia *about the origin of DH frame i*, all in frame i — then the 3 armatures. Per link
    (v the frame origin's velocity, ω the angular velocity, R the frame's rotation, h = m·c)::

        T_i = ½ m v·v + v·(ω × R h) + ½ ωᵀ R I_o Rᵀ ω
    """
    F = _KINEMATIC.frames(_as_q(q))
    Y = np.zeros((3, 3, 33))
    for i in range(3):
        R, o = F[i + 1, :3, :3], F[i + 1, :3, 3]
        Jv, Jw = np.zeros((3, 3)), np.zeros((3, 3))
        for j in range(i + 1):
            z = F[j, :3, 2]
            Jv[:, j], Jw[:, j] = np.cross(z, o - F[j, :3, 3]), z
        col = 10 * i
        Y[:, :, col] = Jv.T @ Jv
        for k in range(3):
            S = _skew(R[:, k])
            Y[:, :, col + 1 + k] = Jw.T @ S @ Jv - Jv.T @ S @ Jw
        for k, (a, b) in enumerate([(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]):
            E = np.zeros((3, 3))
            E[a, b] = E[b, a] = 1.0
            Wr = Jw.T @ R
            Y[:, :, col + 4 + k] = Wr @ E @ Wr.T
    Y[np.arange(3), np.arange(3), 30 + np.arange(3)] = 1.0
    return Y


def _link_pi(mass: float, com: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Link parameters [m, m·c, I_o] from mass, COM and principal second moments Σ about the COM
    (axes of frame i): I_c = tr(Σ)·1 − Σ (positive and triangle-valid iff Σ ≥ 0), I_o by parallel axes."""
    c = np.asarray(com, dtype=float)
    S = np.diag(sigma)
    I = np.trace(S) * np.eye(3) - S + mass * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([mass, *(mass * c), I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])


#: The fitted unknowns: second moments Σ (link, axis) H identifies, then the three armatures.
_FREE_SIGMA = ((1, 1), (2, 0), (2, 1))
_THETA_NAMES = ("sigma2_y", "sigma3_x", "sigma3_y", "armature1", "armature2", "armature3")


@dataclass(frozen=True)
class InertialFit:
    """Link inertial parameters of one variant (all per link 1..3, in DH frame i).

    ``mass`` (3,) kg; ``com`` (3, 3) m; ``inertia`` (3, 3, 3) kg·m² about the COM; ``armature``
    (3,) kg·m²; ``gravity`` the model's |g|, m/s²; ``theta`` the fitted unknowns by name;
    ``active`` those held at their lower bound; ``rms_residual`` the RMS error of the fitted H
    entries over the fitting grid, kg·m²; ``condition`` the 2-norm condition number κ of the
    least-squares system in the unknowns left free (the solution is determined to about κ ε).
    """

    variant: str
    gravity: float
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    theta: Mapping[str, float]
    active: tuple
    rms_residual: float
    condition: float

    def pi(self) -> np.ndarray:
        """The 33-vector of :func:`inertia_regressor` for these parameters."""
        sig = [np.trace(I) / 2 - np.diag(I) for I in self.inertia]
        return np.concatenate([_link_pi(self.mass[i], self.com[i], sig[i]) for i in range(3)] + [self.armature])


def _fit_grid(n: int = 8) -> np.ndarray:
    """q2, q3 on a uniform n×n grid of the torus (q1 = 0: H does not depend on q1). For n ≥ 5 the
    grid integrates the degree ≤ 4 trigonometric products of the normal equations exactly, so the
    fit is the least-squares fit over all q."""
    t = 2 * np.pi * np.arange(n) / n
    return np.array([(0.0, a, b) for a in t for b in t])


def _check_variant(variant: str) -> None:
    if variant not in VARIANTS:
        raise ValueError(f"crs_a465: variant must be one of {VARIANTS}, got {variant!r}")


def _masses_and_coms(variant: str) -> tuple[float, np.ndarray, np.ndarray]:
    """Gravity, masses and COMs (frame i) that make g exact for the variant.

    g [V A.1] fixes m3·c3 = p18/G and m2·c2 + m3·a2 = p17/G (c_i the COM distance from joint i along
    the link). Thesis: H fixes m3·c3 = p3/a2, hence G = p18·a2/p3; with the COMs at mid-link
    (the rule of docs/design.md for links without data) the masses follow. Physical: assumed masses at 9.81.
    """
    if variant == "thesis":
        G = G_THESIS
        c2, c3 = A2 / 2, A3 / 2
        m3 = P[3] / (A2 * c3)
        m2 = (P[17] / G - m3 * A2) / c2
        m1 = MASSES_PHYSICAL[0]
    else:
        G = G_EARTH
        m1, m2, m3 = MASSES_PHYSICAL
        c3 = P[18] / (G * m3)
        c2 = (P[17] / G - m3 * A2) / m2
    mass = np.array([m1, m2, m3])
    com = np.array([_COM_1, (c2 - A2, 0.0, 0.0), (c3 - A3, 0.0, 0.0)])
    return G, mass, com


def _sigma_prior(mass: np.ndarray) -> np.ndarray:
    """Second moments of uniform boxes: link 1 a cube of _BOX_1; links 2, 3 bars of length a_i and
    square section _W_LINK. The fitted Σ are bounded below by these (a link is at least as spread
    out as a uniform bar of its own length)."""
    w2 = _W_LINK ** 2 / 12
    return np.array([
        [mass[0] * _BOX_1 ** 2 / 12] * 3,
        [mass[1] * A2 ** 2 / 12, mass[1] * w2, mass[1] * w2],
        [mass[2] * A3 ** 2 / 12, mass[2] * w2, mass[2] * w2],
    ])


def _bounded_lstsq(A: np.ndarray, b: np.ndarray, lb: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    """min ||A x − b|| subject to x ≥ lb, by a small active-set loop (numpy only; the test suite
    cross-checks it against scipy.optimize.lsq_linear)."""
    active: set[int] = set()
    for _ in range(4 * len(lb)):
        free = [k for k in range(len(lb)) if k not in active]
        x = lb.copy()
        x[free] = 0.0
        x[free] = np.linalg.lstsq(A[:, free], b - A @ x, rcond=None)[0]
        low = [k for k in free if x[k] < lb[k]]
        if low:
            active.add(min(low, key=lambda k: x[k] - lb[k]))
            continue
        grad = A.T @ (A @ x - b)  # KKT: an active bound needs grad >= 0
        release = [k for k in active if grad[k] < -1e-12 * max(1.0, np.abs(grad).max())]
        if not release:
            return x, tuple(sorted(active))
        active.discard(min(release, key=lambda k: grad[k]))
    raise RuntimeError("bounded least squares did not converge")  # pragma: no cover


@lru_cache(maxsize=None)
def fit_inertial_parameters(variant: str = "thesis") -> InertialFit:
    """Fit the link inertias and armatures of a variant to the resolved H by linear least squares.

    Masses and COMs come from :func:`_masses_and_coms` (g exact). H is linear in the remaining
    inertial parameters; those H does not identify (link 1's moments, every Σz, link 2's Σx) are
    set to the uniform-bar prior, the six it does (link 2's Σy, link 3's Σx, Σy, the armatures) are
    fitted on the grid of :func:`_fit_grid`, each Σ bounded below by its prior and each armature
    by 0, so every link is physical (positive mass, positive-definite inertia obeying the triangle
    inequality). For the thesis variant no bound is active and the fit is exact.
    """
    _check_variant(variant)
    G, mass, com = _masses_and_coms(variant)
    prior = _sigma_prior(mass)

    def pi_of(theta: np.ndarray) -> np.ndarray:
        sig = prior.copy()
        for k, (i, j) in enumerate(_FREE_SIGMA):
            sig[i, j] = theta[k]
        return np.concatenate([_link_pi(mass[i], com[i], sig[i]) for i in range(3)] + [theta[3:]])

    grid = _fit_grid()
    iu = np.triu_indices(3)
    Y = np.concatenate([inertia_regressor(q)[iu] for q in grid])
    h = np.concatenate([inertia(q)[iu] for q in grid])
    pi0 = pi_of(np.zeros(6))
    B = np.stack([pi_of(e) - pi0 for e in np.eye(6)], axis=1)  # pi is affine in theta
    lb = np.array([prior[i, j] for i, j in _FREE_SIGMA] + [0.0, 0.0, 0.0])
    A = Y @ B
    theta, active = _bounded_lstsq(A, h - Y @ pi0, lb)
    sig = prior.copy()
    for k, (i, j) in enumerate(_FREE_SIGMA):
        sig[i, j] = theta[k]
    inertias = np.array([np.trace(np.diag(s)) * np.eye(3) - np.diag(s) for s in sig])
    resid = Y @ (pi0 + B @ theta) - h
    armature = theta[3:].copy()
    for arr in (mass, com, inertias, armature):
        arr.setflags(write=False)  # the result is cached: keep it immutable
    return InertialFit(
        variant=variant, gravity=G, mass=mass, com=com, inertia=inertias, armature=armature,
        theta=MappingProxyType(dict(zip(_THETA_NAMES, theta.tolist()))),
        active=tuple(_THETA_NAMES[k] for k in active), rms_residual=float(np.sqrt(np.mean(resid ** 2))),
        condition=float(np.linalg.cond(np.delete(A, list(active), axis=1))),
    )


def inertia_residual(variant: str, q: np.ndarray | None = None) -> dict[str, np.ndarray | float]:
    """How far the variant's rigid bodies are from the resolved H over configurations ``q``
    (default: a 24×24 grid of q2, q3).

    Returns ``abs`` (3, 3): max |ΔH_ij| (kg·m²); ``rel_entry`` (3, 3): that over max |H_ij|
    (``inf`` where H_ij ≡ 0 but ΔH_ij is not); ``rel_norm``: max ||ΔH||₂ / ||H||₂.
    """
    fit = fit_inertial_parameters(variant)
    qs = _fit_grid(24) if q is None else np.atleast_2d(_as_q(q))
    pi = fit.pi()
    dH = np.array([inertia_regressor(x) @ pi for x in qs]) - inertia(qs)
    Hq = inertia(qs)
    err = np.abs(dH).max(axis=0)
    scale = np.abs(Hq).max(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(scale > 0, err / np.where(scale > 0, scale, 1.0), np.where(err > 1e-12, np.inf, 0.0))
    norm = max(np.linalg.norm(d, 2) / np.linalg.norm(h, 2) for d, h in zip(dH, Hq))
    return {"abs": err, "rel_entry": rel, "rel_norm": float(norm)}


def crs_a465(variant: str = "thesis") -> DHRobot:
    """The CRS A465's first three joints as a :class:`~mjmanip.model.dh.DHRobot` (kinematic q).

    Parameters
    ----------
    variant : ``"thesis"`` — the plant the thesis' gains were tuned on: ``mj_fullM`` equals the
        resolved H and ``qfrc_bias`` at rest the printed g (both exact), with gravity scaled to
        :data:`G_THESIS` ≈ 142.5 × 9.81 m/s² and the light mid-link bodies this implies; use it to
        reproduce the experiments of [V ch. 4]. ``"physical"`` — assumed masses
        :data:`MASSES_PHYSICAL` at 9.81 m/s², g exact, H least-squares (see
        :func:`inertia_residual`); use it where the scene must be physical (other bodies, contacts).

    Both carry ``damping`` p11..p13, ``frictionloss`` p14..p16, a voltage motor per joint
    (gear :data:`VOLT_TO_TORQUE`, ctrlrange ±:data:`V_MAX`), limits :data:`Q_LIMITS`, home :data:`Q_HOME`.

    Raises
    ------
    ValueError : unknown variant.
    """
    _check_variant(variant)
    fit = fit_inertial_parameters(variant)
    links = []
    for i, kin in enumerate(_KINEMATIC_LINKS):
        links.append(Link(
            "revolute", a=kin.a, alpha=kin.alpha, qlim=tuple(Q_LIMITS[i]), mass=float(fit.mass[i]),
            com=fit.com[i], inertia=fit.inertia[i], armature=float(fit.armature[i]),
            damping=float(_VISCOUS[i]), frictionloss=float(_COULOMB[i]), gear=VOLT_TO_TORQUE,
            ctrlrange=(-V_MAX, V_MAX), name=f"joint{i + 1}",
        ))
    name = "crs_a465" if variant == "thesis" else "crs_a465_physical"
    return DHRobot(links, name=name, gravity=(0.0, 0.0, -fit.gravity), qhome=Q_HOME)


def asset_xml(variant: str = "thesis") -> str:
    """The robot file ``assets/crs_a465.xml`` (thesis) or ``assets/crs_a465_physical.xml``, in
    Menagerie's split: bodies, joints, explicit inertials, motors, the ``home`` keyframe — no floor,
    lights or cameras, which the scene file that includes it adds
    (:func:`mjmanip.vision.scenes.scene_file`)."""
    from .mjcf import to_mjcf

    return to_mjcf(crs_a465(variant), scene=False, **MJCF_OPTIONS)


def asset_name(variant: str = "thesis", part: str = "robot") -> str:
    """File name of an asset: ``crs_a465.xml`` / ``crs_a465_physical.xml`` (``part="robot"``), or
    ``scene_crs_a465.xml`` / ``scene_crs_a465_physical.xml`` (``part="scene"``)."""
    if part not in ("robot", "scene"):
        raise ValueError(f"part must be 'robot' or 'scene', got {part!r}")
    stem = crs_a465(variant).name
    return f"{stem}.xml" if part == "robot" else f"scene_{stem}.xml"
