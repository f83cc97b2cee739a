"""The thesis' analytic two-camera model [V 2.39–2.73] and its camera placement rule [V §3.2].

y = R_θ A(x) (x − o_c) + u0 [V 2.51] for the rig of :meth:`mjmanip.vision.cameras.CameraRig.thesis`
(camera one looking along −y, camera two looking down), its Jacobian R_θ B(x) J(q) [V 2.67], and
:func:`thesis_placement`, which places the two cameras for any robot.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..util.checks import number
from .cameras import THESIS_FOCAL_LENGTH, THESIS_PIXEL_DENSITY, THESIS_RESOLUTION, CameraRig

if TYPE_CHECKING:  # pragma: no cover
    from ..model.dh import DHRobot

__all__ = ["ThesisCameraParams", "thesis_image_coords", "thesis_y1_prime", "thesis_R", "thesis_A", "thesis_B",
           "thesis_image_jacobian", "reach", "thesis_placement"]


@dataclass(frozen=True, eq=False)
class ThesisCameraParams:
    """The parameters of model (2.43): λ and α per camera, o_c1, o_c2, θ1, θ2 and the offsets.

    ``u0 = (u01, v01, u02)`` [V 2.48] (image centre of each camera: camera one's column and row,
    camera two's row) and ``v02`` (camera two's column, for y'1).
    """

    oc1: np.ndarray
    oc2: np.ndarray
    theta1: float = 0.0
    theta2: float = 0.0
    lambda1: float = THESIS_FOCAL_LENGTH
    lambda2: float = THESIS_FOCAL_LENGTH
    alpha1: float = THESIS_PIXEL_DENSITY
    alpha2: float = THESIS_PIXEL_DENSITY
    u0: np.ndarray = field(default_factory=lambda: np.array([1226.0, 513.0, 513.0]))
    v02: float = 1226.0

    @classmethod
    def from_rig(cls, rig: CameraRig) -> "ThesisCameraParams":
        """Read the parameters off a rig laid out as the thesis requires (camera one looking along
        −y with image up +z; camera two looking along −z with image rows along −y, before roll).

        Raises
        ------
        ValueError : the rig does not have that layout (the thesis model would not apply).
        """
        if len(rig) != 2:
            raise ValueError(f"ThesisCameraParams.from_rig: the thesis model needs exactly 2 cameras, got {len(rig)}")
        c1, c2 = rig[0], rig[1]
        r1 = c1.replace(roll=0.0).rotation
        r2 = c2.replace(roll=0.0).rotation
        if not (np.allclose(r1, [[-1, 0, 0], [0, 0, 1], [0, 1, 0]], atol=1e-9)):
            raise ValueError(
                f"ThesisCameraParams.from_rig: camera one ({c1.name}) must look along −y with image up +z "
                f"(image plane parallel to xz [V §2, restriction 1]), got axes {r1.round(6).tolist()}"
            )
        if not (np.allclose(r2, np.eye(3), atol=1e-9)):
            raise ValueError(
                f"ThesisCameraParams.from_rig: camera two ({c2.name}) must look along −z with image rows along "
                f"−y and columns along +x [V §2, restriction 2], got axes {r2.round(6).tolist()}"
            )
        return cls(
            oc1=np.array(c1.image_plane_point), oc2=np.array(c2.image_plane_point),
            theta1=c1.roll, theta2=c2.roll, lambda1=c1.focal_length, lambda2=c2.focal_length,
            alpha1=c1.pixel_density, alpha2=c2.pixel_density,
            u0=np.array([c1.principal_point[0], c1.principal_point[1], c2.principal_point[1]]),
            v02=float(c2.principal_point[0]),
        )

    @property
    def oc(self) -> np.ndarray:
        """o_c = (o_c11, o_c22, o_c13) [V 2.47]."""
        return np.array([self.oc1[0], self.oc2[1], self.oc1[2]])


def _params(p: "CameraRig | ThesisCameraParams") -> ThesisCameraParams:
    if isinstance(p, ThesisCameraParams):
        return p
    if isinstance(p, CameraRig):
        return ThesisCameraParams.from_rig(p)
    raise ValueError(f"expected a CameraRig or ThesisCameraParams, got {type(p).__name__}")


def _points(x, where: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape[-1:] != (3,):
        raise ValueError(f"{where}: x must have shape (..., 3) (end-effector positions, m), got {x.shape}")
    return x


def _alphas(x: np.ndarray, p: ThesisCameraParams) -> tuple[np.ndarray, np.ndarray]:
    # [V 2.19, 2.36]
    al1 = p.alpha1 * p.lambda1 / (p.oc1[1] - x[..., 1] - p.lambda1)
    al2 = p.alpha2 * p.lambda2 / (p.oc2[2] - x[..., 2] - p.lambda2)
    return al1, al2


def thesis_R(theta1: float) -> np.ndarray:
    """R_θ [V 2.45]: the constant 3x3 rotation of model (2.51)."""
    c, s = math.cos(theta1), math.sin(theta1)
    return np.array([[-c, 0.0, s], [-s, 0.0, -c], [0.0, -1.0, 0.0]])


def thesis_A(x, params: "CameraRig | ThesisCameraParams") -> np.ndarray:
    """A(x) = diag(α_λ1, α_λ2, α_λ1) [V 2.46], shape ``(..., 3, 3)``."""
    p = _params(params)
    x = _points(x, "thesis_A")
    al1, al2 = _alphas(x, p)
    out = np.zeros(x.shape[:-1] + (3, 3))
    out[..., 0, 0], out[..., 1, 1], out[..., 2, 2] = al1, al2, al1
    return out


def thesis_image_coords(x, params: "CameraRig | ThesisCameraParams") -> np.ndarray:
    """y = (y1, y2, y3) of end-effector positions ``x`` (..., 3): ``y = R_θ A (x − o_c) + u0``
    [V 2.39–2.43, 2.51], in continuous image coordinates (y1, y2: camera one's column and row;
    y3: camera two's row).

    Uses the matrix form (2.43), whose y2 row has ``−α_λ1 cθ1 (z − o_c13)``; the scalar (2.40)
    prints ``+`` there, which is inconsistent with (2.43) and with the geometry (docs/vision.md §4).
    """
    p = _params(params)
    x = _points(x, "thesis_image_coords")
    A = thesis_A(x, p)
    return np.einsum("ij,...jk,...k->...i", thesis_R(p.theta1), A, x - p.oc) + p.u0


def thesis_y1_prime(x, params: "CameraRig | ThesisCameraParams", *, printed: bool = False) -> np.ndarray:
    """y'1, camera two's column — the coordinate the thesis discards [V 2.38, §2].

    Default: the column of the rig's camera two at θ2 = 0, ``v02 + α_λ2 (x − o_c21)`` (a camera
    looking down with rows along −y has columns along +x). ``printed=True`` gives (2.38) as printed,
    ``v02 − α_λ2 cos θ2 (x − o_c21)``: its sign corresponds to a mirrored image (R_θ2 of (2.38) is not
    a rotation for θ2 ≠ 0, and at θ2 = 0 it describes a camera looking *up*).
    """
    p = _params(params)
    x = _points(x, "thesis_y1_prime")
    _, al2 = _alphas(x, p)
    dx = x[..., 0] - p.oc2[0]
    if printed:
        return p.v02 - al2 * math.cos(p.theta2) * dx
    return p.v02 + al2 * dx


def thesis_B(x, params: "CameraRig | ThesisCameraParams") -> np.ndarray:
    """B(x) = A + Ψ [V 2.64] so that ``ẏ = R_θ B ẋ_R`` [V 2.65], shape ``(..., 3, 3)``.

    Row 3 of Ψ is printed as ``(0, ᾱ1 (x − o_c11), 0)`` in (2.61)–(2.62) but as
    ``(0, ᾱ1 (z − o_c13), 0)`` in (2.64); the latter is the derivative of ``α_λ1 (z − o_c13)``
    and is used here.
    """
    p = _params(params)
    x = _points(x, "thesis_B")
    al1, al2 = _alphas(x, p)
    ab1 = al1**2 / (p.alpha1 * p.lambda1)  # [V 2.55]
    ab2 = al2**2 / (p.alpha2 * p.lambda2)  # [V 2.56]
    d = x - p.oc
    B = np.zeros(x.shape[:-1] + (3, 3))
    B[..., 0, 0], B[..., 0, 1] = al1, ab1 * d[..., 0]
    B[..., 1, 1], B[..., 1, 2] = al2, ab2 * d[..., 1]
    B[..., 2, 1], B[..., 2, 2] = ab1 * d[..., 2], al1
    return B


def thesis_image_jacobian(robot: "DHRobot", q, params: "CameraRig | ThesisCameraParams") -> np.ndarray:
    """R_θ B(x) J(q) [V 2.67]: ẏ = (this) q̇, with J the position rows of the geometric Jacobian;
    shape ``(3, n)`` or ``(batch, 3, n)``."""
    p = _params(params)
    x = robot.fk(q)[..., :3, 3]
    J = robot.jacobian(q)[..., :3, :]
    return thesis_R(p.theta1) @ thesis_B(x, p) @ J


# --------------------------------------------------------------------------------------------
# placement rule [V §3.2, Fig. 3.3]
# --------------------------------------------------------------------------------------------
def reach(robot: "DHRobot") -> float:
    """Upper bound of the distance from the base origin to the tool point (the robot's "length")."""
    total = 0.0
    for link in robot.links:
        d = link.d if link.is_revolute else max(abs(v) for v in (link.qlim or (link.offset, link.offset)))
        total += math.hypot(link.a, d)
    total += float(np.linalg.norm(robot.tool[:3, 3]))
    return total


def thesis_placement(
    robot: "DHRobot",
    q0,
    *,
    clearance: float = 1.089,
    camera_two_x: float | None = None,
    theta1: float = 0.0,
    theta2: float = 0.0,
    resolution: tuple[int, int] = THESIS_RESOLUTION,
    focal_length: float = THESIS_FOCAL_LENGTH,
    pixel_density: float = THESIS_PIXEL_DENSITY,
) -> CameraRig:
    """Place the two thesis cameras for ``robot`` starting at ``q0`` by the rule of [V §3.2]
    (Fig. 3.3), which keeps the gain condition (3.46) satisfiable:

    * camera one: o_c11, o_c13 = the start x, z of the end effector; o_c12 = base y + reach +
      ``clearance`` (beyond the robot's maximum reach along y);
    * camera two: o_c22 = 0; o_c23 = base z + reach + ``clearance``; o_c21 = ``camera_two_x``
      (default: the start x — the rule leaves it free; Table 4.3 uses 0.5 m).

    The reach is the sum of the link lengths (an upper bound of the robot's "length"). The default
    ``clearance`` 1.089 m ("a bit more than one metre") reproduces Table 4.3 for the CRS A465
    (reach 0.711 m → 1.8 m).
    """
    where = "thesis_placement"
    clearance = number(clearance, "clearance", where=where, positive=True, what="a positive finite distance in metres")
    x0 = robot.fk(np.asarray(q0, dtype=float))[:3, 3]
    reach_ = reach(robot)
    base = robot.base[:3, 3]
    ox2 = x0[0] if camera_two_x is None else number(camera_two_x, "camera_two_x", where=where,
                                                    what="a finite x in metres")
    oc1 = (x0[0], base[1] + reach_ + clearance, x0[2])
    oc2 = (ox2, 0.0, base[2] + reach_ + clearance)
    return CameraRig.thesis(theta1, theta2, resolution, oc1=oc1, oc2=oc2,
                            focal_length=focal_length, pixel_density=pixel_density)
