"""Serial manipulators described by standard Denavit–Hartenberg tables [D §2.2].

Per joint i = 1..n the link transform is ``A_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)`` [D 2.2.1].
A revolute joint has ``θ_i = ±q_i + offset_i`` with ``d_i`` constant; a prismatic joint has
``d_i = ±q_i + offset_i`` with ``θ_i`` constant (the sign is ``-`` when ``flip`` is set).
``T(q) = base · A_1 ⋯ A_n · tool``.

The closed forms here (:meth:`DHRobot.fk`, :meth:`DHRobot.jacobian`) are plain numpy, batched over
configurations; MuJoCo is the engine for everything dynamic (see :mod:`mjmanip.model.mjcf`), and the
test-suite checks both against Pinocchio and Robotics Toolbox.
"""
from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass, field, replace
from typing import Iterable, Sequence

import numpy as np

from ..util.checks import choice, fail, number, vector
from .transforms import dh_matrix, is_homogeneous, rpy_from_matrix, rpy_rate_matrix

__all__ = ["Link", "DHRobot", "repair_inertia", "rod_inertia", "check_inertia"]

_KINDS = ("revolute", "prismatic")
#: Relative tolerance of the inertia checks (positive definiteness, triangle inequality).
INERTIA_RTOL = 1e-9


def _principal(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-decomposition of a symmetric inertia: (principal moments ascending, axes as columns)."""
    w, v = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(v) < 0:  # keep a proper rotation so it can become a quaternion
        v[:, 0] = -v[:, 0]
    return w, v


def check_inertia(inertia: np.ndarray, mass: float) -> str | None:
    """Return why a 3x3 inertia about the COM is not physical, or ``None`` when it is.

    Physical means: symmetric, positive definite when ``mass > 0`` (zero when ``mass == 0``), and
    principal moments satisfying the triangle inequality ``I_a + I_b >= I_c``, each to a relative
    tolerance of :data:`INERTIA_RTOL`.
    """
    scale = max(float(np.max(np.abs(inertia))), 1e-300)
    if not np.allclose(inertia, inertia.T, rtol=0, atol=INERTIA_RTOL * scale):
        return "is not symmetric"
    if mass == 0.0:
        return None if np.all(inertia == 0) else "is non-zero on a massless link"
    w, _ = _principal(inertia)
    if w[0] <= INERTIA_RTOL * scale:
        return f"is not positive definite (principal moments {w.tolist()})"
    if w[0] + w[1] < w[2] * (1 - INERTIA_RTOL):
        return (
            f"breaks the triangle inequality: principal moments {w.tolist()} have "
            f"{w[0]:.6g} + {w[1]:.6g} < {w[2]:.6g}"
        )
    return None


def repair_inertia(inertia: np.ndarray, *, min_moment: float = 1e-9) -> np.ndarray:
    """Smallest change that makes a symmetric inertia physical, keeping its principal axes.

    The principal moments are first floored at ``min_moment``; then, if the largest exceeds the sum
    of the other two, the deficit is split equally between the two smaller ones so that
    ``I_1 + I_2 = I_3`` (the thin-plate limit). The largest moment — usually the best-known one —
    is never changed. Used only when a :class:`Link` is built with ``repair_inertia=True``.
    """
    I = np.array(inertia, dtype=float)
    w, v = _principal(I)
    w = np.maximum(w, min_moment)
    order = np.argsort(w)
    a, b, c = w[order]
    if a + b < c:
        extra = 0.5 * (c - a - b) * (1 + 1e-9)
        w[order[0]] += extra
        w[order[1]] += extra
    return (v * w) @ v.T


def rod_inertia(mass: float, p0: np.ndarray, p1: np.ndarray, *, radius: float | None = None) -> np.ndarray:
    """Inertia about its centroid of a solid cylinder from ``p0`` to ``p1`` (frame coordinates).

    The default inertia of a link whose source gives only mass and COM (docs/design.md): the link is a
    solid cylinder between the origins of frames i-1 and i, radius ``L/20`` (at least 5 mm). A link
    of zero length is a solid sphere of radius 5 cm.
    """
    axis = np.asarray(p1, float) - np.asarray(p0, float)
    length = float(np.linalg.norm(axis))
    if length < 1e-9:
        r = 0.05 if radius is None else radius
        return np.eye(3) * (0.4 * mass * r * r)
    r = max(length / 20.0, 0.005) if radius is None else radius
    u = axis / length
    i_axial = 0.5 * mass * r * r
    i_trans = mass * (3 * r * r + length * length) / 12.0
    return i_trans * np.eye(3) + (i_axial - i_trans) * np.outer(u, u)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (np.cross costs ~10 µs of dispatch per call on small arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


# --------------------------------------------------------------------------------------------
# Link
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Link:
    """One joint and the link it moves, in standard DH form.

    Parameters
    ----------
    kind : ``"revolute"`` or ``"prismatic"``.
    theta, d, a, alpha : the DH constants. The joint variable replaces θ (revolute) or d
        (prismatic); a non-zero ``theta`` on a revolute link (or ``d`` on a prismatic one) is
        refused as ambiguous — use ``offset``.
    offset : constant added to the joint variable (θ offset, rad; or d offset, m).
    flip : reverse the joint direction (θ = −q + offset), as in the thesis SCARA's −q3.
    qlim : ``(lower, upper)`` joint limits in the user's q, or ``None`` for unlimited.
    mass : link mass, kg (must be > 0 for a dynamic model; 0 is allowed for kinematics only).
    com : centre of mass in frame i, m (the thesis columns mx, my, mz).
    inertia : inertia about the COM in frame i: a 3x3 array or the 6 values
        ``Ixx Iyy Izz Ixy Ixz Iyz``. ``None`` (the thesis gives only masses and COMs) means a solid
        cylinder of the link's mass between the origins of frames i-1 and i (:func:`rod_inertia`).
    armature : reflected rotor inertia r²·J_m, kg·m² (MuJoCo ``armature``).
    damping : viscous friction, N·m·s/rad or N·s/m (MuJoCo ``damping``).
    frictionloss : Coulomb friction, N·m or N (MuJoCo ``frictionloss``).
    gear : actuator gear: joint torque per unit of control (e.g. N·m per volt).
    ctrlrange : ``(lower, upper)`` control range of the actuator, or ``None`` for unlimited.
    name : joint name in the MJCF (default ``joint{i}``).
    repair_inertia : if True, an inertia that is not physical is replaced by
        :func:`repair_inertia` (recorded in :attr:`inertia_repaired`) instead of being refused.
    """

    kind: str = "revolute"
    _: KW_ONLY
    theta: float = 0.0
    d: float = 0.0
    a: float = 0.0
    alpha: float = 0.0
    offset: float = 0.0
    flip: bool = False
    qlim: tuple[float, float] | None = None
    mass: float = 0.0
    com: Sequence[float] = (0.0, 0.0, 0.0)
    inertia: np.ndarray | Sequence[float] | None = None
    armature: float = 0.0
    damping: float = 0.0
    frictionloss: float = 0.0
    gear: float = 1.0
    ctrlrange: tuple[float, float] | None = None
    name: str | None = None
    repair_inertia: bool = False
    inertia_repaired: bool = field(default=False, init=False)
    inertia_default: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen dataclass)
        where = f"Link({self.name or self.kind})"
        choice(self.kind, "kind", _KINDS, where=where)
        for key in ("theta", "d", "a", "alpha", "offset", "mass", "armature", "damping", "frictionloss", "gear"):
            v = number(getattr(self, key), key, where=where, finite=False, what="a real number", type_error=TypeError)
            if not math.isfinite(v):
                raise fail(where, key, "finite", v)
            set_(key, v)
        if self.kind == "revolute" and self.theta != 0.0:
            raise ValueError(
                f"{where}: a revolute joint's θ is the joint variable; theta={self.theta} is ambiguous "
                "(use offset= for a constant added to q)"
            )
        if self.kind == "prismatic" and self.d != 0.0:
            raise ValueError(
                f"{where}: a prismatic joint's d is the joint variable; d={self.d} is ambiguous "
                "(use offset= for a constant added to q)"
            )
        for key in ("mass", "armature", "damping", "frictionloss"):
            if getattr(self, key) < 0:
                raise fail(where, key, ">= 0", getattr(self, key))
        if self.gear == 0.0:
            raise ValueError(f"{where}: gear must be non-zero, got 0")
        set_("flip", bool(self.flip))
        for key in ("qlim", "ctrlrange"):
            val = getattr(self, key)
            if val is not None:
                lo, hi = vector(val, key, 2, where=where, type_error=TypeError)
                if lo > hi:
                    raise ValueError(f"{where}: {key} must have lower <= upper, got ({lo}, {hi})")
                if key == "ctrlrange" and lo == hi:
                    raise ValueError(f"{where}: ctrlrange must have lower < upper, got ({lo}, {hi})")
                set_(key, (float(lo), float(hi)))
        set_("com", vector(self.com, "com", 3, where=where, readonly=True, type_error=TypeError))
        X = (dh_matrix(self.offset, self.d, self.a, self.alpha) if self.kind == "revolute"
             else dh_matrix(self.theta, self.offset, self.a, self.alpha))
        X.setflags(write=False)
        set_("_X", X)
        set_("inertia", self._resolve_inertia(where))

    def _resolve_inertia(self, where: str) -> np.ndarray:
        if self.inertia is None:
            object.__setattr__(self, "inertia_default", True)
            with np.errstate(over="ignore", invalid="ignore"):
                I = rod_inertia(self.mass, self.parent_origin(), np.zeros(3))
            if not np.all(np.isfinite(I)):
                length = float(np.hypot.reduce(self.parent_origin()))
                raise ValueError(
                    f"{where}: inertia: the default solid rod's (mass {self.mass:g} kg, length {length:g} m) "
                    "overflows to a non-finite value; give the link realistic dimensions and mass or an "
                    "explicit inertia")
        else:
            raw = np.asarray(self.inertia, dtype=float) if not isinstance(self.inertia, str) else None
            if raw is None or raw.shape not in ((3, 3), (6,)):
                shape = None if raw is None else raw.shape
                raise ValueError(
                    f"{where}: inertia must be a 3x3 array or 6 values (Ixx Iyy Izz Ixy Ixz Iyz), "
                    f"got shape {shape}"
                )
            if not np.all(np.isfinite(raw)):
                raise ValueError(f"{where}: inertia must be finite everywhere, got {raw.tolist()}")
            if raw.shape == (6,):
                xx, yy, zz, xy, xz, yz = raw
                I = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
            else:
                I = raw.copy()
        problem = check_inertia(I, self.mass)
        if problem is not None:
            if self.repair_inertia and self.mass > 0 and "symmetric" not in problem:
                I = repair_inertia(I)
                object.__setattr__(self, "inertia_repaired", True)
            else:
                hint = "" if self.mass == 0 else " (pass repair_inertia=True to repair it explicitly)"
                raise ValueError(f"{where}: inertia {problem}{hint}")
        I.setflags(write=False)
        return I

    # -- geometry ------------------------------------------------------------------------------
    @property
    def is_revolute(self) -> bool:
        return self.kind == "revolute"

    @property
    def sign(self) -> float:
        return -1.0 if self.flip else 1.0

    def fixed_transform(self) -> np.ndarray:
        """X_i with ``A_i(q) = M(q) X_i``, M the joint motion about (revolute) or along (prismatic)
        the local z axis of frame i-1: X = Rz(offset) Tz(d) Tx(a) Rx(α) or Rz(θ) Tz(offset) Tx(a) Rx(α).
        Read-only."""
        return self._X  # type: ignore[attr-defined]

    def apply(self, T: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``T · A_i(q)`` for a batch of transforms T (B, 4, 4) and joint values q (B,)."""
        q = q * self.sign
        out = T.copy()
        if self.is_revolute:  # T · Rz(q): mixes the first two columns
            c, s = np.cos(q)[:, None], np.sin(q)[:, None]
            out[:, :, 0] = c * T[:, :, 0] + s * T[:, :, 1]
            out[:, :, 1] = c * T[:, :, 1] - s * T[:, :, 0]
        else:  # T · Tz(q): moves the origin along the z column
            out[:, :, 3] += q[:, None] * T[:, :, 2]
        return out @ self._X  # type: ignore[attr-defined]

    def A(self, q: np.ndarray | float) -> np.ndarray:
        """The DH transform A_i(q), batched over q."""
        q = np.asarray(q, dtype=float) * self.sign
        if self.is_revolute:
            return dh_matrix(q + self.offset, self.d, self.a, self.alpha)
        return dh_matrix(self.theta, q + self.offset, self.a, self.alpha)

    def parent_origin(self) -> np.ndarray:
        """Origin of frame i-1 in frame i coordinates at q = 0 (fixed for a revolute joint)."""
        X = self.fixed_transform()
        return -X[:3, :3].T @ X[:3, 3]

    def with_(self, **changes) -> "Link":
        """A copy with some fields changed (re-validated)."""
        if "inertia" not in changes and self.inertia_default:
            changes["inertia"] = None
        return replace(self, **changes)

    def with_point_mass(self, mass: float, at=(0.0, 0.0, 0.0)) -> "Link":
        """A copy carrying a point ``mass`` ≥ 0 (kg) at ``at`` (frame i, m), e.g. the motor of the next
        joint at the frame's origin: mass, COM and inertia about the new COM combined by the parallel-axis
        theorem (the inertia becomes explicit)."""
        m = number(mass, "mass", where="Link.with_point_mass", minimum=0.0)
        p = vector(at, "at", 3, where="Link.with_point_mass")
        total = self.mass + m
        if m == 0.0 or total == 0.0:
            return self
        c0 = np.asarray(self.com, float)
        c = (self.mass * c0 + m * p) / total

        def shift(mass_: float, d: np.ndarray) -> np.ndarray:
            return mass_ * (float(d @ d) * np.eye(3) - np.outer(d, d))

        inertia = np.asarray(self.inertia, float) + shift(self.mass, c0 - c) + shift(m, p - c)
        return replace(self, mass=total, com=tuple(c.tolist()), inertia=inertia)


# --------------------------------------------------------------------------------------------
# DHRobot
# --------------------------------------------------------------------------------------------
class DHRobot:
    """A serial chain of :class:`Link` s with base and tool transforms.

    Parameters
    ----------
    links : the links, base to tip (at least one).
    base : 4x4 transform world ← frame 0 (default identity).
    tool : 4x4 transform frame n ← tool / end-effector frame (default identity).
    name : model name (letters, digits, ``_`` and ``-``).
    gravity : gravity vector of the emitted MuJoCo model, m/s².
    qhome : the home configuration (``home`` keyframe); default zeros, clipped into the limits.
    source : where the robot was described (a robot file's path), or None; errors about its links
        name it (``"arm.toml: link[2].mass: ..."``).
    """

    def __init__(
        self,
        links: Iterable[Link],
        *,
        base: np.ndarray | None = None,
        tool: np.ndarray | None = None,
        name: str = "robot",
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        qhome: Sequence[float] | None = None,
        source: str | None = None,
    ) -> None:
        links = list(links)
        if not links:
            raise ValueError("DHRobot: links must contain at least one Link, got an empty chain")
        for i, link in enumerate(links):
            if not isinstance(link, Link):
                raise TypeError(f"DHRobot: links[{i}] must be a mjmanip.Link, got {type(link).__name__}")
        if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-" for c in name):
            raise ValueError(f"DHRobot: name must be a non-empty string of letters, digits, '_' or '-', got {name!r}")
        self.links: tuple[Link, ...] = tuple(links)
        self.name = name
        self.source = None if source is None else str(source)
        self.base = self._transform("base", base)
        self.tool = self._transform("tool", tool)
        self.gravity = vector(gravity, "gravity", 3, where="DHRobot", readonly=True, type_error=TypeError)
        names = [self.joint_name(i) for i in range(self.n)]
        if len(set(names)) != len(names):
            raise ValueError(f"DHRobot: joint names must be unique, got {names}")
        if qhome is None:
            qh = np.zeros(self.n)
            lim = self.qlim
            qh = np.clip(qh, lim[:, 0], lim[:, 1])
        else:
            qh = vector(qhome, "qhome", self.n, where="DHRobot", type_error=TypeError)
            self._check_within_limits("qhome", qh)
        qh.setflags(write=False)
        self.qhome = qh
        self._signs = np.array([l.sign for l in self.links])
        self._revolute = np.array([l.is_revolute for l in self.links])

    @staticmethod
    def _transform(name: str, T) -> np.ndarray:
        if T is None:
            out = np.eye(4)
        else:
            out = vector(T, name, (4, 4), where="DHRobot", type_error=TypeError)
            if not is_homogeneous(out):
                raise ValueError(
                    f"DHRobot: {name} must be a rigid transform (orthonormal rotation with det +1, "
                    f"last row 0 0 0 1), got {out.tolist()}"
                )
        out.setflags(write=False)
        return out

    def _check_within_limits(self, what: str, q: np.ndarray) -> None:
        lim = self.qlim
        bad = np.nonzero((q < lim[:, 0]) | (q > lim[:, 1]))[0]
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"DHRobot: {what}[{i}] = {q[i]} is outside the joint limits {lim[i].tolist()}")

    # -- description -----------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.links)

    @property
    def kinds(self) -> str:
        """Joint-type string, e.g. ``"RRP"``."""
        return "".join("R" if l.is_revolute else "P" for l in self.links)

    @property
    def qlim(self) -> np.ndarray:
        """Joint limits, shape (n, 2); unlimited joints give ±inf."""
        return np.array([l.qlim if l.qlim is not None else (-np.inf, np.inf) for l in self.links])

    def link_field(self, i: int, field: str) -> str:
        """How an error names field ``field`` of link ``i`` (0-based): ``"arm.toml: link[2].mass"``
        for a robot read from a file, ``"arm: link 2 (joint2) mass"`` otherwise."""
        if self.source is not None:
            return f"{self.source}: link[{i + 1}].{field}"
        return f"{self.name}: link {i + 1} ({self.joint_name(i)}) {field}"

    def joint_name(self, i: int) -> str:
        return self.links[i].name or f"joint{i + 1}"

    def replace(self, *, links: Iterable[Link] | None = None, **kw) -> "DHRobot":
        """A copy with some constructor arguments changed (the home pose is kept, clipped into the
        new joint limits, unless ``qhome`` is given or the number of links changes)."""
        links = self.links if links is None else tuple(links)
        qhome = None
        if len(links) == self.n:  # keep the home pose, clipped into the new limits
            lim = np.array([l.qlim if l.qlim is not None else (-np.inf, np.inf) for l in links])
            qhome = np.clip(self.qhome, lim[:, 0], lim[:, 1])
        args = dict(base=self.base, tool=self.tool, name=self.name, gravity=self.gravity, qhome=qhome,
                    source=self.source)
        args.update(kw)
        return DHRobot(links, **args)

    def __repr__(self) -> str:
        rows = []
        for i, l in enumerate(self.links):
            var = "q" if not l.flip else "-q"
            th = f"{var}{i + 1}{l.offset:+.4g}" if l.is_revolute else f"{l.theta:.4g}"
            dd = f"{l.d:.4g}" if l.is_revolute else f"{var}{i + 1}{l.offset:+.4g}"
            rows.append(f"  {i + 1}: θ={th:>12} d={dd:>12} a={l.a:<8.4g} α={l.alpha:<8.4g} m={l.mass:.4g}")
        return f"DHRobot(name={self.name!r}, {self.kinds},\n" + "\n".join(rows) + "\n)"

    # -- kinematics (closed form, numpy) ------------------------------------------------------------
    def _as_q(self, q) -> tuple[np.ndarray, bool]:
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        if q.ndim not in (1, 2) or q.shape[-1] != self.n:
            raise ValueError(f"{self.name}: q must have shape ({self.n},) or (batch, {self.n}), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"{self.name}: q must be finite, got {q.tolist()}")
        return np.atleast_2d(q), single

    def frames(self, q) -> np.ndarray:
        """World transforms of frames 0..n (before the tool), shape ``(n+1, 4, 4)`` or batched
        ``(batch, n+1, 4, 4)``."""
        Q, single = self._as_q(q)
        out = np.empty((Q.shape[0], self.n + 1, 4, 4))
        T = np.broadcast_to(self.base, (Q.shape[0], 4, 4))
        out[:, 0] = T
        for i, link in enumerate(self.links):
            T = link.apply(T, Q[:, i])
            out[:, i + 1] = T
        return out[0] if single else out

    def fk(self, q) -> np.ndarray:
        """End-effector (tool) pose ``base · A_1⋯A_n · tool``: (4, 4), or (batch, 4, 4)."""
        F = self.frames(q)
        return F[..., -1, :, :] @ self.tool

    def jacobian(self, q, *, kind: str = "geometric") -> np.ndarray:
        """Jacobian at the tool point in the world frame, rows ``[v; ω]``: (6, n) or (batch, 6, n).

        ``kind="geometric"``: column i = [z × (p_e − p_{i-1}); z] (revolute) or [z; 0] (prismatic),
        z the joint axis in the world (reversed for a flipped joint). ``kind="analytic"``: the rows
        of ω replaced by the rates of (μ, β, γ) RPY [D 2.2.3–2.2.4] (singular at β = ±90°).
        """
        if kind not in ("geometric", "analytic"):
            raise ValueError(f"jacobian: kind must be 'geometric' or 'analytic', got {kind!r}")
        F = self.frames(q)
        single = F.ndim == 3
        F = F[None] if single else F
        tip = F[:, -1] @ self.tool
        Z = F[:, :-1, :3, 2] * self._signs[:, None]  # joint axes in the world, (B, n, 3)
        r = tip[:, None, :3, 3] - F[:, :-1, :3, 3]  # joint origin → tool point
        lin = np.where(self._revolute[:, None], _cross(Z, r), Z)
        ang = Z * self._revolute[:, None]
        J = np.concatenate([lin, ang], axis=2).transpose(0, 2, 1)
        if kind == "analytic":
            rpy = rpy_from_matrix(tip)
            J[:, 3:] = np.linalg.solve(rpy_rate_matrix(rpy), J[:, 3:])
        return J[0] if single else J

    # -- MuJoCo ------------------------------------------------------------------------------------
    def to_mjcf(self, **kwargs) -> str:
        """The robot as a complete MJCF document; keywords as :func:`mjmanip.model.mjcf.to_mjcf`."""
        from .mjcf import to_mjcf

        return to_mjcf(self, **kwargs)

    def to_model(self, **kwargs):
        """A compiled :class:`mujoco.MjModel` of :meth:`to_mjcf`."""
        from .mjcf import to_model

        return to_model(self, **kwargs)

    def save_mjcf(self, path, **kwargs):
        """Write :meth:`to_mjcf` to ``path`` and return the path."""
        from .mjcf import save_mjcf

        return save_mjcf(self, path, **kwargs)

    # -- URDF -------------------------------------------------------------------------------------
    def to_urdf(self) -> str:
        """The robot as a URDF document (:mod:`mjmanip.model.urdf`: the MJCF's bodies, joints,
        inertials and ``ee`` frame; armature and motors stay MJCF-only)."""
        from .urdf import to_urdf

        return to_urdf(self)

    def save_urdf(self, path):
        """Write :meth:`to_urdf` to ``path`` (``.urdf``) and return the path."""
        from .urdf import save_urdf

        return save_urdf(self, path)
