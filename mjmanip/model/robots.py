"""The predefined robots of the two theses, as :class:`~mjmanip.model.dh.DHRobot` constructors
(:data:`ROBOTS`, :func:`get`, :func:`resolve`); lengths in metres, angles in radians.

The design-thesis robots ([D] Tables 4.2.2–4.2.4, 4.4.23) take ``com="thesis"`` (default: the COM
columns read as coordinates in DH frame i, point masses, as the thesis computed) or
``com="midpoint"`` (each COM mid-link, a solid-cylinder inertia); a link the thesis gives mass 0
gets :data:`MASSLESS_LINK_MASS`, and revolute joints are unlimited. Why: docs/design.md (*Decisions*).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np

from .crs_a465 import crs_a465 as _crs_a465
from .dh import DHRobot, Link
from .robot_file import load_robot

__all__ = [
    "MASSLESS_LINK_MASS",
    "angular3",
    "scara",
    "angular6",
    "fanuc_arc_mate_100",
    "crs_a465",
    "puma560",
    "ROBOTS",
    "ALIASES",
    "get",
    "resolve",
]

#: Mass given to links the thesis lists as massless, kg.
MASSLESS_LINK_MASS = 1e-3

_PI2 = np.pi / 2


def _thesis_link(kind: str, *, com: tuple[float, float, float], mass: float, convention: str, **dh) -> Link:
    """A link from a design-thesis table row (see the module docstring for the conventions)."""
    if convention not in ("thesis", "midpoint"):
        raise ValueError(f"com must be 'thesis' or 'midpoint', got {convention!r}")
    mass = mass if mass > 0 else MASSLESS_LINK_MASS
    probe = Link(kind, mass=mass, **dh)  # geometry of the segment frame i-1 → frame i
    p0 = probe.parent_origin()
    length = float(np.linalg.norm(p0))
    if convention == "thesis":
        r = max(0.01 * length, 0.005)
        return Link(kind, mass=mass, com=com, inertia=np.eye(3) * 0.4 * mass * r * r, **dh)
    return Link(kind, mass=mass, com=0.5 * p0, **dh)


def _raised(height: float) -> np.ndarray:
    base = np.eye(4)
    base[2, 3] = float(height)
    return base


def angular3(*, com: str = "thesis", base_height: float = 3.0) -> DHRobot:
    """3-DOF angular (articulated) arm of [D] Table 4.2.2: a2 = a3 = 3 m, α1 = −π/2.

    Its forward kinematics equal the printed ones of [D] p. 47 (relative to the base). The thesis
    does not say where the base stands, but its IK solutions (Table 4.2.5) put the tool at
    z = −1 m relative to the base for the weld line at z = 2 m: the arm stood 3 m high, like the
    SCARA; ``base_height`` (default 3.0) places it so.
    """
    rows = [
        dict(alpha=-_PI2, com=(0, 0, 0), mass=0.0),
        dict(a=3.0, com=(1.5, 0, 0), mass=1.0),
        dict(a=3.0, com=(1.5, 0, 0), mass=1.0),
    ]
    return DHRobot([_thesis_link("revolute", convention=com, **r) for r in rows], name="angular3",
                   base=_raised(base_height))


def scara(*, com: str = "thesis", base_height: float = 3.0) -> DHRobot:
    """SCARA of [D] Table 4.2.3: a1 = a2 = 3 m, α2 = π, θ3 = −q3 (flipped), d4 = q4.

    The printed FK has Pz = −q4 with the base at the origin, so the weld line at z = 2 m is out of
    reach as printed; the thesis is silent on the base. Its IK (Table 4.2.7) gives q4 = 1 m at every
    task point, which places the base at z = 3 m: ``base_height`` (default 3.0) raises it. The
    thesis' COM of link 4, (0, 0, q4/2), moves with q4 — a rigid body's COM cannot — so it is taken
    as a 1 m rod ending at the tool, COM (0, 0, −0.5) in frame 4 (on the joint axis, as the
    printed M requires: M44 = m4 and m4 enters M11 at radius |a1 + a2|). q4 ∈ [0, base_height].
    """
    base = _raised(base_height)
    links = [
        _thesis_link("revolute", a=3.0, com=(1.5, 0, 0), mass=1.0, convention=com),
        _thesis_link("revolute", a=3.0, alpha=np.pi, com=(1.5, 0, 0), mass=1.0, convention=com),
        _thesis_link("revolute", flip=True, com=(0, 0, 0), mass=0.0, convention=com),
        Link("prismatic", qlim=(0.0, float(base_height)), mass=1.0, com=(0, 0, -0.5),
             inertia=np.diag([1.0 / 12, 1.0 / 12, 1e-4])),
    ]
    return DHRobot(links, base=base, name="scara", qhome=[0, 0, 0, 1.0])


def angular6(*, com: str = "thesis", base_height: float = 3.0) -> DHRobot:
    """6-DOF angular arm of [D] Table 4.2.4, reconstructed from its printed FK ([D] p. 50).

    The printed table is garbled: row 3 reads (θ = q3 − π/2, d = −100 mm, a = π/2, α = 0, …),
    with a column dropped. Solving the printed Px, Py, Pz for the DH constants gives, uniquely
    among the sign/axis alternatives: α1 = −π/2; d2 = 3 m, α2 = π/2; θ3 = q3 − π/2, a3 = −0.1 m,
    α3 = π/2 (the "−100" is a3 and the "π/2" is α3); d4 = 3 m, α4 = −π/2; α5 = π/2; d6 = 0.2 m.
    This reproduces the printed position to 2e-15 m at random q (``tests/test_robots.py``) and the
    cos(q3 − π/2) terms of its printed orientation. COMs and masses as printed. As for
    :func:`angular3`, the thesis' IK (Table 4.2.9) implies a base 3 m high (``base_height``).
    """
    rows = [
        dict(alpha=-_PI2, com=(0, 0, 0), mass=1.0),
        dict(d=3.0, alpha=_PI2, com=(0, 0, 0.35), mass=1.0),
        dict(offset=-_PI2, a=-0.1, alpha=_PI2, com=(0, 0, -0.05), mass=1.0),
        dict(d=3.0, alpha=-_PI2, com=(0, 0, 0.32), mass=1.0),
        dict(alpha=_PI2, com=(0, 0, 0), mass=1.0),
        dict(d=0.2, com=(0, 0, 0.05), mass=1.0),
    ]
    return DHRobot([_thesis_link("revolute", convention=com, **r) for r in rows], name="angular6",
                   base=_raised(base_height))


def fanuc_arc_mate_100(*, com: str = "thesis") -> DHRobot:
    """FANUC Arc Mate 100 of [D] Table 4.4.23, with its garbled rows repaired.

    Printed rows 1–3 are used as they are. Rows 4–6 are shifted by one column in the source
    (row 4 prints a = 640 mm, row 5 a = 100 mm with α = 0, row 6 α = q6 − π/2), which would make
    joints 5 and 6 parallel. Read as the spherical wrist the arm has: d4 = 0.640 m with α4 = π/2,
    α5 = −π/2, d6 = 0.100 m. COMs and masses as printed.
    """
    rows = [
        dict(d=0.450, a=0.150, alpha=_PI2, com=(0.05, 0, 0.15), mass=7.23),
        dict(offset=_PI2, a=0.600, com=(0.2, 0, 0), mass=7.23),
        dict(offset=-_PI2, a=0.050, alpha=-_PI2, com=(0.017, 0, 0), mass=2.4),
        dict(d=0.640, alpha=_PI2, com=(0.215, 0, 0), mass=7.1),
        dict(alpha=-_PI2, com=(0.035, 0, 0), mass=1.2),
        dict(d=0.100, com=(0, 0, 0.05), mass=1.2),
    ]
    return DHRobot([_thesis_link("revolute", convention=com, **r) for r in rows], name="fanuc_arc_mate_100")


def crs_a465(variant: str = "thesis") -> DHRobot:
    """The CRS A465's first three joints, rebuilt from [V] App. A, C, D; see :mod:`mjmanip.model.crs_a465`."""
    return _crs_a465(variant)


def puma560() -> DHRobot:
    """The Unimation Puma 560 with the parameters of Robotics Toolbox's ``models.DH.Puma560``.

    Two links of the stock parameter set are not rigid bodies, and are repaired here (the oracle
    tests repair the Robotics Toolbox and Pinocchio models identically):

    * link 1 is massless with inertia diag(0, 0.35, 0): it gets mass 1e-3 kg and inertia
      diag(0.175, 0.35, 0.175) (the moment about the joint axis, y1, is kept);
    * link 3's principal moments (0.066, 0.086, 0.0125) break the triangle inequality
      (0.066 + 0.0125 < 0.086), which MuJoCo rejects: :func:`mjmanip.model.dh.repair_inertia` raises the
      two smaller moments by 0.00375 each.

    Rotor inertias enter as ``armature`` = Jm·G² (the toolbox's motor inertia and gear ratio).
    Joint friction and motor gearing of the actuators are left out (``gear`` = 1: joint torques).
    """
    a = [0, 0.4318, 0.0203, 0, 0, 0]
    d = [0.6718299999999999, 0, 0.15005, 0.4318, 0, 0]
    alpha = [_PI2, 0, -_PI2, _PI2, -_PI2, 0]
    m = [1e-3, 17.4, 4.8, 0.82, 0.34, 0.09]
    r = [(0, 0, 0), (-0.3638, 0.006, 0.2275), (-0.0203, -0.0141, 0.070),
         (0, 0.019, 0), (0, 0, 0), (0, 0, 0.032)]
    I = [(0.175, 0.35, 0.175), (0.13, 0.524, 0.539), (0.066, 0.086, 0.0125),
         (1.8e-3, 1.3e-3, 1.8e-3), (0.3e-3, 0.4e-3, 0.3e-3), (0.15e-3, 0.15e-3, 0.04e-3)]
    jm = [2e-4, 2e-4, 2e-4, 3.3e-5, 3.3e-5, 3.3e-5]
    gear = [-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686]
    qlim = np.deg2rad([[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]])
    links = [Link(d=d[i], a=a[i], alpha=alpha[i], mass=m[i], com=r[i], inertia=np.diag(I[i]),
                  repair_inertia=(i == 2), armature=jm[i] * gear[i] ** 2, qlim=tuple(qlim[i]))
             for i in range(6)]
    return DHRobot(links, name="puma560")


#: Constructors by name (the names the CLI and the design scripts accept).
ROBOTS: dict[str, Callable[..., DHRobot]] = {
    "angular3": angular3,
    "scara": scara,
    "angular6": angular6,
    "fanuc_arc_mate_100": fanuc_arc_mate_100,
    "crs_a465": crs_a465,
    "puma560": puma560,
}


#: Other names :func:`resolve` accepts: name → (constructor name, keywords).
ALIASES: dict[str, tuple[str, dict]] = {"crs_a465_physical": ("crs_a465", {"variant": "physical"})}


def get(name: str, **kwargs) -> DHRobot:
    """Build a predefined robot by name (see :data:`ROBOTS`; keywords go to its constructor)."""
    try:
        ctor = ROBOTS[name]
    except KeyError:
        raise ValueError(f"unknown robot {name!r}; available: {', '.join(sorted(ROBOTS))}") from None
    return ctor(**kwargs)


def resolve(spec: "str | os.PathLike | DHRobot", *, variant: str | None = None) -> DHRobot:
    """The one way to turn what a user names into a robot: a :class:`DHRobot` (returned as it is),
    a predefined robot's name (:data:`ROBOTS`, :data:`ALIASES`), or a robot file (``.toml``;
    ``.yaml``/``.yml`` with PyYAML; :mod:`mjmanip.model.robot_file`).

    ``variant`` selects the CRS A465 variant (``"thesis"`` or ``"physical"``) and applies to it only.

    Raises
    ------
    ValueError : unknown name, a variant for another robot, or a bad robot file (a
        :class:`~mjmanip.model.robot_file.RobotFileError` naming the file and the field).
    """
    if isinstance(spec, DHRobot):
        if variant is not None:
            raise ValueError("variant applies to the CRS A465 by name only, not to a DHRobot")
        return spec
    if isinstance(spec, os.PathLike) or (isinstance(spec, str) and (
            spec.endswith((".toml", ".yaml", ".yml")) or (spec not in ROBOTS and Path(spec).is_file()))):
        if variant is not None:
            raise ValueError(f"variant applies to crs_a465 only, not to the robot file {str(spec)!r}")
        return load_robot(spec)
    if not isinstance(spec, str):
        raise ValueError(f"robot must be a predefined robot name, a robot file or a mjmanip.DHRobot, "
                         f"got {type(spec).__name__}")
    name, kwargs = ALIASES.get(spec, (spec, {}))
    if name not in ROBOTS:
        raise ValueError(f"robot: unknown robot {spec!r}; give one of {', '.join(sorted([*ROBOTS, *ALIASES]))} "
                         "or a robot file (.toml)")
    if variant is not None:
        if name != "crs_a465" or kwargs:
            raise ValueError(f"variant applies to crs_a465 only, not {spec!r}")
        kwargs = {"variant": variant}
    return ROBOTS[name](**kwargs)
