"""Fixed pinhole cameras (:class:`Camera`, :class:`CameraRig`): physical parameters, closed-form
projection, MuJoCo cameras and the thesis' two-camera rig [V ch. 2, Tables 4.1–4.4]; the thesis'
analytic camera model and its placement rule are :mod:`mjmanip.vision.thesis_model`.

Continuous image coordinates, everywhere in mjmanip: ``(u, v)`` = (column, row) in pixels from the
top-left corner of the top-left pixel, so pixel ``[i, j]`` has its centre at ``(j + 0.5, i + 0.5)``.
The camera frame is MuJoCo's (``x`` right, ``y`` up, looking along ``−z``); a thesis camera at
``o_c`` has its pinhole at ``o_c + λ n``. Conventions and the thesis mapping: docs/vision.md §1.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable, Iterator, Sequence

import numpy as np

from ..util.checks import number, resolution, vector
from .features import frame_margin

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

    from ..model.dh import DHRobot
    from .calibration import CameraCalibration

__all__ = [
    "THESIS_FOCAL_LENGTH",
    "THESIS_PIXEL_DENSITY",
    "THESIS_RESOLUTION",
    "THESIS_RESOLUTIONS",
    "THESIS_OC1",
    "THESIS_OC2",
    "THESIS_THETA2_TABLE",
    "Camera",
    "CameraRig",
    "write_intrinsics",
    "write_pose",
    "window_intrinsics",
]

#: λ, focal length of the AVT PIKE 505-B, m [V Table 4.1].
THESIS_FOCAL_LENGTH = 0.012
#: α, pixel density (square pixels), px/m [V Table 4.1].
THESIS_PIXEL_DENSITY = 289855.0
#: The resolution of the thesis' experiments, (W, H) px at 22 frames/s [V Table 4.2].
THESIS_RESOLUTION = (2452, 1026)
#: All resolutions of [V Table 4.2].
THESIS_RESOLUTIONS = ((640, 480), (2452, 1026), (1224, 1026))
#: o_c of camera one and camera two, m [V Table 4.3].
THESIS_OC1 = (0.406, 1.8, 0.305)
THESIS_OC2 = (0.5, 0.0, 1.8)
#: θ2 as printed in [V Table 4.3] (deg); not used by default — docs/vision.md §4, :meth:`CameraRig.thesis`.
THESIS_THETA2_TABLE = 75.0


def _fmt(values: Iterable[float]) -> str:
    return " ".join(f"{float(v) + 0.0:.15g}" for v in values)


# --------------------------------------------------------------------------------------------
# Camera
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Camera:
    """A fixed pinhole camera described by its physical parameters.

    Parameters
    ----------
    name : MuJoCo camera name (letters, digits, ``_``, ``-``).
    position : the pinhole (optical centre) in world coordinates, m.
    direction : viewing direction (optical axis, pointing into the scene); normalised here.
    up : world direction that appears "up" in the image before ``roll`` (default world +z). Must
        not be parallel to ``direction`` (a camera looking straight down needs e.g. ``up=(0,1,0)``).
    roll : rotation of the image axes about the optical axis, rad. With the unrolled image axes
        ``x0`` (right) and ``y0`` (up), the rolled ones are ``x = cos r x0 + sin r y0``,
        ``y = −sin r x0 + cos r y0``; for camera one this is the thesis' ``R_θ1`` [V 2.7].
    focal_length : λ, m (> 0).
    pixel_density : α, pixels per metre on the sensor (> 0; square pixels).
    resolution : ``(W, H)`` in pixels.
    principal_point : ``(cx, cy)`` in continuous image coordinates (module docstring); default
        the image centre ``(W/2, H/2)``.

    Raises
    ------
    ValueError : any parameter missing, non-finite or out of range (the message names it).
    """

    name: str
    position: Sequence[float]
    direction: Sequence[float]
    up: Sequence[float] = (0.0, 0.0, 1.0)
    roll: float = 0.0
    focal_length: float = THESIS_FOCAL_LENGTH
    pixel_density: float = THESIS_PIXEL_DENSITY
    resolution: tuple[int, int] = THESIS_RESOLUTION
    principal_point: Sequence[float] | None = None
    _R: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen dataclass)
        if not isinstance(self.name, str) or not self.name or not all(c.isalnum() or c in "_-" for c in self.name):
            raise ValueError(
                f"Camera: name must be a non-empty string of letters, digits, '_' or '-', got {self.name!r}"
            )
        where = f"Camera({self.name})"
        set_("position", vector(self.position, "position", 3, where=where, what="3 finite coordinates in metres",
                                 readonly=True))
        d = vector(self.direction, "direction", 3, where=where, what="a finite non-zero 3-vector")
        up = vector(self.up, "up", 3, where=where, what="a finite non-zero 3-vector", readonly=True)
        if np.linalg.norm(d) < 1e-12:
            raise ValueError(f"{where}: direction must be a finite non-zero 3-vector, got {d.tolist()}")
        if np.linalg.norm(up) < 1e-12:
            raise ValueError(f"{where}: up must be a finite non-zero 3-vector, got {up.tolist()}")
        d = d / np.linalg.norm(d)
        x0 = np.cross(d, up)
        if np.linalg.norm(x0) < 1e-9 * np.linalg.norm(up):
            raise ValueError(
                f"{where}: up must not be parallel to direction (the optical axis), got up {up.tolist()} and "
                f"direction {d.tolist()}; e.g. up=(0, 1, 0) for a camera looking down"
            )
        d.setflags(write=False)
        set_("direction", d)
        set_("up", up)
        set_("roll", number(self.roll, "roll", where=where, what="a finite angle in radians"))
        set_("focal_length", number(self.focal_length, "focal_length", where=where, positive=True,
                                    what="a positive finite length in metres"))
        set_("pixel_density", number(self.pixel_density, "pixel_density", where=where, positive=True,
                                     what="a positive finite number of pixels per metre"))
        set_("resolution", resolution(self.resolution, where=where))
        W, H = self.resolution
        pp = (W / 2.0, H / 2.0) if self.principal_point is None else self.principal_point
        set_("principal_point", vector(pp, "principal_point", 2, where=where, readonly=True,
                                       what="2 finite continuous image coordinates (cx, cy) in pixels"))
        x0 = x0 / np.linalg.norm(x0)
        y0 = np.cross(x0, d)
        c, s = math.cos(self.roll), math.sin(self.roll)
        x = c * x0 + s * y0
        y = -s * x0 + c * y0
        R = np.column_stack([x, y, -d])  # world ← camera (MuJoCo: x right, y up, looks along −z)
        R.setflags(write=False)
        set_("_R", R)

    # -- derived parameters ------------------------------------------------------------------
    @property
    def focal_pixels(self) -> float:
        """f = α λ, the focal length in pixels (3478.26 for the thesis cameras)."""
        return self.pixel_density * self.focal_length

    @property
    def pixel_pitch(self) -> float:
        """Size of one pixel on the sensor, m (1/α)."""
        return 1.0 / self.pixel_density

    @property
    def sensor_size(self) -> tuple[float, float]:
        """Sensor width and height, m."""
        return self.resolution[0] / self.pixel_density, self.resolution[1] / self.pixel_density

    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation world ← camera; columns are the camera's x (right), y (up), z (backward)."""
        return self._R

    @property
    def image_plane_point(self) -> np.ndarray:
        """The thesis' ``o_c``: the point λ behind the pinhole on the optical axis (docs/vision.md §1)."""
        return self.position - self.focal_length * self.direction

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix for camera coordinates (X right, Y *down*, Z forward), continuous px."""
        f = self.focal_pixels
        cx, cy = self.principal_point
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])

    def calibration(self) -> "CameraCalibration":
        """K, world → camera R and t and the resolution in OpenCV's convention
        (:mod:`mjmanip.vision.calibration`: ``cv2.projectPoints`` = :meth:`project` − 0.5 px)."""
        from .calibration import calibration

        return calibration(self)

    # -- projection -----------------------------------------------------------------------------
    def to_camera(self, points) -> np.ndarray:
        """World points ``(..., 3)`` in camera coordinates (MuJoCo axes: x right, y up, z back)."""
        p = np.asarray(points, dtype=float)
        if p.shape[-1:] != (3,):
            raise ValueError(f"Camera({self.name}): points must have shape (..., 3), got {p.shape}")
        return (p - self.position) @ self._R

    def depth(self, points) -> np.ndarray:
        """Distance of the points along the optical axis (positive in front of the camera), m."""
        return -self.to_camera(points)[..., 2]

    def project(self, points) -> np.ndarray:
        """Closed-form pinhole projection of world points ``(..., 3)`` → ``(..., 2)`` = (u, v).

        Continuous image coordinates (module docstring). Points at or behind the pinhole plane
        give NaN. Points outside the image are projected all the same (see :meth:`in_image`).
        """
        pc = self.to_camera(points)
        d = -pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(d > 0, self.focal_pixels / np.where(d > 0, d, 1.0), np.nan)
        cx, cy = self.principal_point
        return np.stack([cx + scale * pc[..., 0], cy - scale * pc[..., 1]], axis=-1)

    def image_jacobian(self, point) -> np.ndarray:
        """d(u, v)/d(world point), shape ``(2, 3)`` (or ``(..., 2, 3)`` batched), px/m.

        With depth ``d`` and camera coordinates ``X, Y``:
        ``du/dp = f (d x − X n)/d²``, ``dv/dp = −f (d y − Y n)/d²`` (x, y the image axes and n
        the viewing direction, in world coordinates).
        """
        pc = self.to_camera(point)
        d = -pc[..., 2]
        if np.any(d <= 0):
            raise ValueError(f"Camera({self.name}): image_jacobian needs points in front of the camera, got depth {d}")
        f = self.focal_pixels
        x, y, n = self._R[:, 0], self._R[:, 1], self.direction
        X, Y = pc[..., 0:1], pc[..., 1:2]
        dd = d[..., None]
        du = f * (dd * x - X * n) / dd**2
        dv = -f * (dd * y - Y * n) / dd**2
        return np.stack([du, dv], axis=-2)

    def in_image(self, uv, margin: float = 0.0) -> np.ndarray:
        """True where the point (u, v) lies inside the image, at least ``margin`` px from its border
        (:func:`mjmanip.vision.features.frame_margin` of a point)."""
        uv = np.asarray(uv, dtype=float)
        W, H = self.resolution
        with np.errstate(invalid="ignore"):
            return np.asarray(frame_margin(uv[..., 0], uv[..., 1], 0.0, W, H) >= margin)

    def project_sphere(self, centre, radius: float) -> tuple[np.ndarray, float]:
        """Exact image of a sphere: (centroid (u, v) of its elliptical outline, area in px²).

        The outline of a sphere seen off-axis is an ellipse whose centre lies slightly outward of
        the projected sphere centre. With β the sphere's angular radius (sin β = r/|c|) and γ the
        angle between the optical axis and the line of sight to its centre, the ellipse centre is
        at ``f sinγ cosγ / (cos²γ − sin²β)`` from the principal point (the mean of the images of
        the two extreme rays at γ ± β) and its area is ``π f² sin²β cosβ / (cos²γ − sin²β)^{3/2}``.
        The difference to :meth:`project` of the centre is ≈ 0.05 px at the corners of the thesis
        images for its 20 mm marker (depth 1.5–1.8 m), zero on the optical axis.
        """
        radius = number(radius, "radius", where=f"Camera({self.name})", positive=True,
                        what="a positive finite length in metres")
        pc = self.to_camera(centre)
        dist = float(np.linalg.norm(pc))
        if dist <= radius or -pc[2] <= 0:
            raise ValueError(f"Camera({self.name}): the sphere must lie in front of the camera, outside the pinhole")
        sb2 = (radius / dist) ** 2
        cg = -pc[2] / dist
        den = cg * cg - sb2
        if den <= 0:
            raise ValueError(f"Camera({self.name}): the sphere's outline is not an ellipse (it grazes the image plane)")
        f = self.focal_pixels
        lateral = np.array([pc[0], -pc[1]])  # image-plane direction (u right, v down)
        rho = float(np.hypot(*lateral))
        sg = rho / dist
        centre_off = f * sg * cg / den
        uv = self.principal_point + (lateral / rho * centre_off if rho > 0 else 0.0)
        area = math.pi * f * f * sb2 * math.sqrt(1.0 - sb2) / den**1.5
        return np.asarray(uv, dtype=float), area

    # -- derived cameras ------------------------------------------------------------------------
    def window(self, x0: int, y0: int, width: int, height: int) -> "Camera":
        """The same camera cropped to the pixel window ``[x0, x0+width) × [y0, y0+height)``.

        Its image is exactly that window of this camera's image (used for region-of-interest
        rendering): same pose and focal length, resolution ``(width, height)``, principal point
        ``(cx − x0, cy − y0)``.
        """
        x0, y0, width, height = (number(v, k, where=f"Camera({self.name}).window", whole=True,
                                        what="an integer pixel index")
                                 for k, v in (("x0", x0), ("y0", y0), ("width", width), ("height", height)))
        cx, cy = self.principal_point
        return Camera(self.name, self.position, self.direction, up=self.up, roll=self.roll,
                      focal_length=self.focal_length, pixel_density=self.pixel_density,
                      resolution=(width, height), principal_point=(cx - x0, cy - y0))

    def replace(self, **changes) -> "Camera":
        """A copy with some parameters changed (re-validated). A new resolution without a new
        principal point puts the principal point at the new image centre."""
        args = dict(name=self.name, position=self.position, direction=self.direction, up=self.up,
                    roll=self.roll, focal_length=self.focal_length, pixel_density=self.pixel_density,
                    resolution=self.resolution, principal_point=self.principal_point)
        if "resolution" in changes and "principal_point" not in changes:
            args["principal_point"] = None
        args.update(changes)
        return Camera(**args)

    # -- MuJoCo -----------------------------------------------------------------------------------
    def principal_offset(self) -> tuple[float, float]:
        """MuJoCo's ``principal`` attribute (m): the sensor centre minus the principal point, in
        (u, v) order, times the pixel pitch. (Measured on MuJoCo 4.0.1: a positive value moves the
        principal point towards the top-left of the image; tests/test_vision.py checks it.)"""
        W, H = self.resolution
        cx, cy = self.principal_point
        return (W / 2.0 - cx) * self.pixel_pitch, (H / 2.0 - cy) * self.pixel_pitch

    def mjcf_element(self) -> ET.Element:
        """A ``<camera>`` element using MuJoCo's intrinsics (``focalpixel``, ``sensorsize``,
        ``resolution``, ``principal``) — no ``fovy``."""
        f = self.focal_pixels
        x, y = self._R[:, 0], self._R[:, 1]
        return ET.Element("camera", {
            "name": self.name,
            "pos": _fmt(self.position),
            "xyaxes": _fmt([*x, *y]),
            "focalpixel": _fmt([f, f]),
            "sensorsize": _fmt(self.sensor_size),
            "resolution": _fmt(self.resolution),
            "principal": _fmt(self.principal_offset()),
        })


def window_intrinsics(camera: Camera, x0: int, y0: int, width: int, height: int):
    """MuJoCo intrinsics ``(cam_resolution, cam_sensorsize, cam_intrinsic)`` of
    ``camera.window(x0, y0, width, height)``, without building the Camera (the ROI hot path)."""
    p = camera.pixel_pitch
    cx, cy = camera.principal_point
    lam = camera.focal_length
    return ((width, height), (width * p, height * p),
            (lam, lam, (width / 2.0 - (cx - x0)) * p, (height / 2.0 - (cy - y0)) * p))


def write_intrinsics(model: "mujoco.MjModel", camera: Camera, window: tuple[int, int, int, int] | None = None,
                     cam_id: int | None = None) -> None:
    """Overwrite the intrinsics of MuJoCo camera ``camera.name`` in ``model`` with ``camera``'s
    (resolution, sensor size, focal length, principal point) — or with those of its pixel
    ``window`` (x0, y0, w, h), as region-of-interest rendering does; the pose is left as it is.
    """
    import mujoco

    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera.name) if cam_id is None else cam_id
    if cid < 0:
        raise ValueError(f"write_intrinsics: the model has no camera named {camera.name!r}")
    if window is None:
        window = (0, 0, *camera.resolution)
    res, size, intr = window_intrinsics(camera, *window)
    model.cam_resolution[cid] = res
    model.cam_sensorsize[cid] = size
    model.cam_intrinsic[cid] = intr


def write_pose(model: "mujoco.MjModel", camera: Camera, cam_id: int | None = None) -> None:
    """Move MuJoCo camera ``camera.name`` of ``model`` to ``camera``'s position and orientation
    (e.g. to roll camera one between episodes without recompiling); intrinsics are left as they are."""
    import mujoco

    from ..model.transforms import quat_from_matrix

    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera.name) if cam_id is None else cam_id
    if cid < 0:
        raise ValueError(f"write_pose: the model has no camera named {camera.name!r}")
    model.cam_pos[cid] = camera.position
    model.cam_quat[cid] = quat_from_matrix(camera.rotation)


# --------------------------------------------------------------------------------------------
# CameraRig
# --------------------------------------------------------------------------------------------
class CameraRig(Sequence[Camera]):
    """An ordered set of fixed cameras (unique names), indexable by position or name.

    Parameters
    ----------
    cameras : the cameras (at least one).
    """

    def __init__(self, cameras: Iterable[Camera]) -> None:
        cams = list(cameras)
        if not cams:
            raise ValueError("CameraRig: cameras must contain at least one Camera, got none")
        for i, c in enumerate(cams):
            if not isinstance(c, Camera):
                raise ValueError(f"CameraRig: cameras[{i}] must be a mjmanip.vision.Camera, got {type(c).__name__}")
        names = [c.name for c in cams]
        if len(set(names)) != len(names):
            raise ValueError(f"CameraRig: camera names must be unique, got {names}")
        self._cams = tuple(cams)

    def __len__(self) -> int:
        return len(self._cams)

    def __iter__(self) -> Iterator[Camera]:
        return iter(self._cams)

    def __getitem__(self, key):  # type: ignore[override]
        if isinstance(key, str):
            for c in self._cams:
                if c.name == key:
                    return c
            raise KeyError(f"CameraRig: no camera named {key!r}; have {self.names}")
        return self._cams[key]

    def __repr__(self) -> str:
        return f"CameraRig({list(self.names)})"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self._cams)

    def calibration(self) -> dict[str, "CameraCalibration"]:
        """Each camera's OpenCV calibration (:meth:`Camera.calibration`), by name, in rig order."""
        return {c.name: c.calibration() for c in self._cams}

    @property
    def max_resolution(self) -> tuple[int, int]:
        """(max W, max H) over the cameras: the offscreen buffer they need."""
        return max(c.resolution[0] for c in self._cams), max(c.resolution[1] for c in self._cams)

    def elements(self) -> list[ET.Element]:
        """The ``<camera>`` elements of all cameras (for ``worldbody``)."""
        return [c.mjcf_element() for c in self._cams]

    def project(self, points) -> np.ndarray:
        """(u, v) of the points in every camera: shape ``(len(rig), ..., 2)``."""
        return np.stack([c.project(points) for c in self._cams])

    # -- MuJoCo -----------------------------------------------------------------------------------
    def to_mjcf(self, robot: "DHRobot", **kwargs) -> str:
        """``robot``'s MJCF (:func:`mjmanip.model.mjcf.to_mjcf`, keywords passed on) with these cameras in
        its world body and an offscreen buffer at least as large as the largest camera."""
        extra = list(kwargs.pop("worldbody_extra", ()))
        W, H = self.max_resolution
        ow, oh = kwargs.pop("offscreen", (W, H))
        return robot.to_mjcf(worldbody_extra=[*self.elements(), *extra],
                             offscreen=(max(int(ow), W), max(int(oh), H)), **kwargs)

    def to_model(self, robot: "DHRobot", **kwargs) -> "mujoco.MjModel":
        """Compiled :meth:`to_mjcf`."""
        import mujoco

        return mujoco.MjModel.from_xml_string(self.to_mjcf(robot, **kwargs))

    def add_to_xml(self, xml: str) -> str:
        """Add the cameras to an existing MJCF document (e.g. ``assets/crs_a465.xml``), enlarging
        its offscreen buffer if needed."""
        root = ET.fromstring(xml)
        world = root.find("worldbody")
        if world is None:
            raise ValueError("CameraRig.add_to_xml: the document has no <worldbody>")
        for el in self.elements():
            world.append(el)
        visual = root.find("visual")
        if visual is None:
            visual = ET.SubElement(root, "visual")
        glob = visual.find("global")
        if glob is None:
            glob = ET.SubElement(visual, "global")
        W, H = self.max_resolution
        glob.set("offwidth", str(max(W, int(glob.get("offwidth", 640)))))
        glob.set("offheight", str(max(H, int(glob.get("offheight", 480)))))
        return ET.tostring(root, encoding="unicode")

    # -- the thesis rig -----------------------------------------------------------------------------
    @classmethod
    def thesis(
        cls,
        theta1: float = 0.0,
        theta2: float = 0.0,
        resolution: tuple[int, int] = THESIS_RESOLUTION,
        *,
        oc1: Sequence[float] = THESIS_OC1,
        oc2: Sequence[float] = THESIS_OC2,
        focal_length: float = THESIS_FOCAL_LENGTH,
        pixel_density: float = THESIS_PIXEL_DENSITY,
        names: tuple[str, str] = ("cam1", "cam2"),
    ) -> "CameraRig":
        """The two cameras of [V Tables 4.1–4.4], placed as docs/vision.md §1 explains.

        Camera one looks along −y with its image plane parallel to xz, image up = +z, rolled by
        ``theta1`` (rad; 0 in the thesis' first test, 22.5° in its second); camera two looks down
        (−z) with its image rows along world −y (so y3 is its row) and its columns along +x, rolled
        by ``theta2`` (rad). Each pinhole sits λ in front of its tabulated ``o_c``. Principal point
        at the image centre (eccentricities 0, Table 4.4).

        ``theta2`` defaults to 0, not the 75° of Table 4.3: model (2.38) makes y3 independent of θ2
        and the text says θ2 "plays no role", whereas a physical roll of camera two mixes x into y3
        (docs/vision.md §4; :data:`THESIS_THETA2_TABLE` keeps the printed value).
        """
        where = "CameraRig.thesis"
        theta1, theta2 = (number(v, k, where=where, what="a finite angle in radians")
                          for k, v in (("theta1", theta1), ("theta2", theta2)))
        oc1, oc2 = (vector(v, k, 3, where=where, what="3 finite coordinates in metres")
                    for k, v in (("oc1", oc1), ("oc2", oc2)))
        lam = number(focal_length, "focal_length", where=where, positive=True,
                     what="a positive finite length in metres")
        common = dict(focal_length=lam, pixel_density=pixel_density, resolution=resolution)
        n1, n2 = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, -1.0])
        cam1 = Camera(names[0], oc1 + lam * n1, n1, up=(0, 0, 1), roll=theta1, **common)
        cam2 = Camera(names[1], oc2 + lam * n2, n2, up=(0, 1, 0), roll=theta2, **common)
        return cls([cam1, cam2])
