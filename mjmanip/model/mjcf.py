"""DH robot → MJCF (MuJoCo's XML model format), in the style of MuJoCo Menagerie.

:func:`to_mjcf` writes the XML, :func:`to_model` compiles it, :func:`save_mjcf` writes it to a file
and :func:`scene_mjcf` writes a scene that includes it. Bodies follow :mod:`mjmanip.model.layout`
(qpos is the user's q; offsets live in the fixed transforms), each inertial as ``pos`` + ``quat`` +
``diaginertia``. Links are drawn as non-colliding capsules along the DH segments (``d`` along
z_{i-1}, then ``a`` along x_i); the end-effector marker is an emissive, unlit sphere of a colour
nothing else in the scene uses (:data:`MARKER_RGBA`); the site ``ee`` is the tool frame.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

import mujoco
import numpy as np

from .layout import robot_layout
from .transforms import quat_from_matrix

if TYPE_CHECKING:  # pragma: no cover
    from .dh import DHRobot
    from .markers import ToolMarkers

__all__ = [
    "MARKER_RGBA",
    "MARKER_RADIUS",
    "to_mjcf",
    "to_model",
    "save_mjcf",
    "scene_mjcf",
    "MIN_MASS_INERTIA",
    "link_inertial_in_body",
]

#: Colour of the end-effector marker (pure magenta: no other material in the scene has it).
MARKER_RGBA = (1.0, 0.0, 1.0, 1.0)
#: Radius of the marker sphere, m (a 20 mm sphere, as in the set-up check of docs/vision.md §4).
MARKER_RADIUS = 0.01


def _fmt(values: Iterable[float]) -> str:
    # 15 significant digits: exact to ~1e-15 relative, without repr's round-off tails; values
    # below 1e-14 are round-off of exact zeros (cos(π/2) = 6e-17) and written as 0.
    return " ".join(f"{(float(v) if abs(float(v)) >= 1e-14 else 0.0) + 0.0:.15g}" for v in values)


def link_inertial_in_body(robot: DHRobot, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """COM position, quaternion of the principal axes and principal moments of link i (0-based)
    in body i+1 (:func:`mjmanip.model.layout.robot_layout`)."""
    lay = robot_layout(robot)
    return lay.ipos[0, i], lay.iquat[0, i], lay.inertia[0, i]


#: MuJoCo's smallest mass and principal moment of inertia of a moving body (``mjMINVAL``).
MIN_MASS_INERTIA = 1e-15


def _check_masses(robot: "DHRobot") -> None:
    """The compiler's rule, with the link and the field named: every moving body needs mass and
    principal moments of inertia of at least ``mjMINVAL`` (1e-15)."""
    for i, link in enumerate(robot.links):
        if link.mass <= 0:
            raise ValueError(
                f"{robot.link_field(i, 'mass')}: {link.mass:g} kg; a moving link of a MuJoCo model needs mass > 0 "
                "(a massless link is not a rigid body: give a pure wrist a small mass, e.g. 0.001 kg; "
                "kinematics alone — fk, jacobian — accept 0)")
        if link.mass < MIN_MASS_INERTIA:
            raise ValueError(
                f"{robot.link_field(i, 'mass')}: {link.mass:g} kg is below MuJoCo's smallest mass of a moving "
                f"body, {MIN_MASS_INERTIA:g} kg (mjMINVAL)")
        w = np.linalg.eigvalsh(0.5 * (link.inertia + link.inertia.T))
        if w.min() < MIN_MASS_INERTIA:
            raise ValueError(
                f"{robot.link_field(i, 'inertia')}: principal moments {w.tolist()} kg·m² include one below "
                f"MuJoCo's smallest, {MIN_MASS_INERTIA:g} kg·m² (mjMINVAL){' (the default rod of a tiny mass)' if link.inertia_default else ''}")


def _place(el: ET.Element, pos: np.ndarray, quat: np.ndarray) -> None:
    if np.any(np.abs(pos) > 0):
        el.set("pos", _fmt(pos))
    if not np.array_equal(quat, [1.0, 0.0, 0.0, 0.0]):
        el.set("quat", _fmt(quat))


def _pose_attrs(el: ET.Element, T: np.ndarray) -> None:
    _place(el, T[:3, 3], quat_from_matrix(T[:3, :3]))


def _default_link_radius(robot: DHRobot) -> float:
    length = sum(float(np.hypot(l.a, l.d if l.is_revolute else l.offset)) for l in robot.links)
    for l in robot.links:
        if not l.is_revolute and l.qlim is not None:
            length += max(abs(l.qlim[0]), abs(l.qlim[1]))
    return float(np.clip(length / 30.0, 0.01, 0.2))


def to_mjcf(
    robot: DHRobot,
    *,
    scene: bool = True,
    timestep: float = 0.001,
    integrator: str = "implicitfast",
    link_radius: float | None = None,
    marker: bool = True,
    marker_radius: float = MARKER_RADIUS,
    marker_rgba: tuple[float, float, float, float] = MARKER_RGBA,
    floor_z: float | None = None,
    offscreen: tuple[int, int] = (640, 480),
    worldbody_extra: Iterable[ET.Element] = (),
    gravcomp: bool = False,
    markers: "ToolMarkers | None" = None,
) -> str:
    """A complete MJCF document of ``robot``.

    Parameters
    ----------
    scene : add a floor, a pedestal under the base, lights and a neutral background.
    timestep, integrator : physics options (``implicitfast`` integrates joint damping implicitly).
    link_radius : radius of the visual capsules (default: 1/30 of the chain length, 1–20 cm).
    marker, marker_radius, marker_rgba : the emissive end-effector marker for the cameras.
    floor_z : floor height (default half the chain length below the base).
    offscreen : offscreen framebuffer size (width, height); renders larger than this fail.
    worldbody_extra : extra elements (cameras, lights…) appended to ``<worldbody>``.
    gravcomp : compensate gravity on every link (MuJoCo ``gravcomp="1"``, a passive force), as the
        gravity feed-forward of a position-controlled arm.
    markers : a multi-marker tool (:class:`mjmanip.model.markers.ToolMarkers`) instead of the one
        marker: geoms ``ee_marker``, ``ee_marker_1``, … at their offsets in the tool frame, each in
        its own colour (its radius and first colour replace ``marker_radius``/``marker_rgba``).

    Raises
    ------
    ValueError : a link has no mass (MuJoCo needs mass on every moving body), or bad options.
    """
    _check_masses(robot)
    if not (np.isfinite(timestep) and timestep > 0):
        raise ValueError(f"to_mjcf: timestep must be a positive finite number of seconds, got {timestep}")
    if integrator not in ("Euler", "RK4", "implicit", "implicitfast"):
        raise ValueError(f"to_mjcf: integrator must be Euler, RK4, implicit or implicitfast, got {integrator!r}")
    if markers is not None:
        if not marker:
            raise ValueError("to_mjcf: markers were given with marker=False")
        marker_radius, marker_rgba = markers.radius, markers.colours[0]
    if not (np.isfinite(marker_radius) and marker_radius > 0):
        raise ValueError(f"to_mjcf: marker_radius must be > 0 m, got {marker_radius}")
    width, height = (int(v) for v in offscreen)
    if width <= 0 or height <= 0:
        raise ValueError(f"to_mjcf: offscreen must be a positive (width, height), got {offscreen}")

    cls = robot.name
    radius = _default_link_radius(robot) if link_radius is None else float(link_radius)
    reach = max(radius * 30.0, 0.3)

    root = ET.Element("mujoco", model=robot.name)
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(
        root, "option", timestep=_fmt([timestep]), integrator=integrator, gravity=_fmt(robot.gravity)
    )
    _visual(root, width, height)
    _assets(root, scene, marker_rgba, markers)
    _defaults(root, cls, marker_radius)

    world = ET.SubElement(root, "worldbody")
    if scene:
        for el in _scene_world(robot, radius, reach, floor_z):
            world.append(el)
    for el in worldbody_extra:
        world.append(el)
    lay = robot_layout(robot)
    tool = _chain(world, robot, lay, cls, radius, marker=marker, marker_radius=marker_radius, gravcomp=gravcomp)
    _tool(tool, lay, marker=marker, marker_radius=marker_radius, markers=markers)
    _actuators(root, robot, cls)

    keyframe = ET.SubElement(root, "keyframe")
    ET.SubElement(keyframe, "key", name="home", qpos=_fmt(robot.qhome))

    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _visual(root: ET.Element, width: int, height: int) -> None:
    """The offscreen buffer (renders larger than it fail), no shadows, a soft headlight, haze."""
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth=str(width), offheight=str(height))
    ET.SubElement(visual, "quality", shadowsize="0")
    ET.SubElement(visual, "headlight", ambient="0.3 0.3 0.3", diffuse="0.5 0.5 0.5", specular="0 0 0")
    ET.SubElement(visual, "rgba", haze="0.9 0.9 0.9 1")


def _assets(root: ET.Element, scene: bool, marker_rgba, markers: "ToolMarkers | None") -> None:
    """The scene's textures (with ``scene``) and the materials: links, joints, base, the marker(s)."""
    asset = ET.SubElement(root, "asset")
    if scene:
        for el in _scene_assets():
            asset.append(el)
    ET.SubElement(asset, "material", name="link", rgba="0.78 0.8 0.82 1", specular="0.2", shininess="0.2")
    ET.SubElement(asset, "material", name="joint", rgba="0.22 0.3 0.45 1", specular="0.2", shininess="0.2")
    ET.SubElement(asset, "material", name="base", rgba="0.3 0.3 0.32 1", specular="0.1")
    ET.SubElement(asset, "material", name="marker", rgba=_fmt(marker_rgba), emission="1", specular="0",
                  shininess="0", reflectance="0")
    for j in range(1, markers.k if markers is not None else 1):
        ET.SubElement(asset, "material", name=f"marker_{j}", rgba=_fmt(markers.colours[j]), emission="1",
                      specular="0", shininess="0", reflectance="0")


def _defaults(root: ET.Element, cls: str, marker_radius: float) -> None:
    """The robot's default class (joints unlimited unless a range is given) with its ``visual``
    (massless, no contacts) and ``marker`` (emissive sphere) subclasses."""
    default = ET.SubElement(root, "default")
    dcls = ET.SubElement(default, "default", {"class": cls})
    ET.SubElement(dcls, "joint", limited="false")
    dvis = ET.SubElement(dcls, "default", {"class": "visual"})
    ET.SubElement(dvis, "geom", contype="0", conaffinity="0", group="2", density="0", material="link")
    dmark = ET.SubElement(dcls, "default", {"class": "marker"})
    ET.SubElement(dmark, "geom", type="sphere", contype="0", conaffinity="0", group="1", density="0",
                  material="marker", size=_fmt([marker_radius]))


def _chain(world: ET.Element, robot: DHRobot, lay, cls: str, radius: float, *, marker: bool, marker_radius: float,
           gravcomp: bool) -> ET.Element:
    """The base and one body per link — its pose and explicit inertial from the layout ``lay``
    (:func:`mjmanip.model.layout.robot_layout`), its joint and visuals; returns the last link's body."""
    base = ET.SubElement(world, "body", name="base", childclass=cls)
    _pose_attrs(base, robot.base)
    ET.SubElement(base, "geom", {"name": "base", "class": "visual", "type": "cylinder", "material": "base",
                                 "pos": _fmt([0, 0, -radius]), "size": _fmt([2.0 * radius, radius])})
    parent = base
    n = robot.n
    for i, link in enumerate(robot.links):
        body = ET.SubElement(parent, "body", name=f"link{i + 1}")
        _place(body, lay.body_pos[0, i], lay.body_quat[0, i])
        if gravcomp:
            body.set("gravcomp", "1")
        inertial = ET.SubElement(body, "inertial", pos=_fmt(lay.ipos[0, i]), mass=_fmt([link.mass]),
                                 diaginertia=_fmt(lay.inertia[0, i]))
        if not np.array_equal(lay.iquat[0, i], [1.0, 0.0, 0.0, 0.0]):
            inertial.set("quat", _fmt(lay.iquat[0, i]))
        ET.SubElement(body, "joint", _joint_attrs(robot, i))
        last = i == n - 1
        marker_at = lay.site_pos[0] if (last and marker) else None
        _link_visuals(body, link, link.fixed_transform(), radius, last=last,
                      marker_clear=2.0 * marker_radius if marker else 0, marker_at=marker_at)
        parent = body
    return parent


def _joint_attrs(robot: DHRobot, i: int) -> dict:
    """Joint ``i``'s MJCF attributes: its type, axis (the local z, reversed for a flipped joint),
    range and the drive's armature, damping and friction where given."""
    link = robot.links[i]
    attr = {"name": robot.joint_name(i), "type": "hinge" if link.is_revolute else "slide",
            "axis": "0 0 -1" if link.flip else "0 0 1"}
    if link.qlim is not None:
        attr["range"] = _fmt(link.qlim)
        attr["limited"] = "true"
    for key in ("armature", "damping", "frictionloss"):
        if getattr(link, key):
            attr[key] = _fmt([getattr(link, key)])
    return attr


def _tool(parent: ET.Element, lay, *, marker: bool, marker_radius: float, markers: "ToolMarkers | None") -> None:
    """The tool frame's ``ee`` site on the last link (from the layout ``lay``) and the marker geom(s) there."""
    site = ET.SubElement(parent, "site", name="ee", size=_fmt([0.5 * marker_radius]), group="3",
                         rgba="0 1 0 0.5")
    _place(site, lay.site_pos[0], lay.site_quat[0])
    if markers is not None:
        _tool_markers(parent, markers, lay.site_pos[0], lay.site_quat[0])
    elif marker:
        ET.SubElement(parent, "geom", {"name": "ee_marker", "class": "marker", "pos": _fmt(lay.site_pos[0])})


def _actuators(root: ET.Element, robot: DHRobot, cls: str) -> None:
    """One motor per joint: its gear and, where given, its control range (volts or N·m)."""
    act = ET.SubElement(root, "actuator")
    for i, link in enumerate(robot.links):
        attr = {"name": f"act{i + 1}", "joint": robot.joint_name(i), "gear": _fmt([link.gear]), "class": cls}
        if link.ctrlrange is not None:
            attr["ctrlrange"] = _fmt(link.ctrlrange)
            attr["ctrllimited"] = "true"
        ET.SubElement(act, "motor", attr)


def _scene_assets() -> list[ET.Element]:
    """The scene's textures and floor material: a neutral grey sky instead of black, a checker floor."""
    return [
        ET.Element("texture", name="sky", type="skybox", builtin="gradient", width="64", height="64",
                   rgb1="0.8 0.82 0.85", rgb2="0.55 0.57 0.6"),
        ET.Element("texture", name="grid", type="2d", builtin="checker", width="256", height="256",
                   rgb1="0.62 0.64 0.66", rgb2="0.56 0.58 0.6", mark="edge", markrgb="0.5 0.52 0.54"),
        ET.Element("material", name="floor", texture="grid", texrepeat="8 8", texuniform="true",
                   reflectance="0", specular="0"),
    ]


def _scene_world(robot: DHRobot, radius: float, reach: float, floor_z: float | None) -> list[ET.Element]:
    """The scene's light, floor (half the chain length below the base by default) and pedestal."""
    base_z = float(robot.base[2, 3])
    fz = base_z - 0.5 * reach if floor_z is None else float(floor_z)
    out = [
        ET.Element("light", name="top", pos=_fmt([0, 0, base_z + 3 * reach]), dir="0 0 -1",
                   directional="true", castshadow="false", diffuse="0.6 0.6 0.6"),
        ET.Element("geom", name="floor", type="plane", size=_fmt([3 * reach, 3 * reach, 0.05]),
                   pos=_fmt([robot.base[0, 3], robot.base[1, 3], fz]), material="floor", contype="0",
                   conaffinity="0"),
    ]
    if base_z - fz > 1e-6:
        out.append(ET.Element("geom", {"name": "pedestal", "type": "cylinder", "class": "visual", "material": "base",
                                       "fromto": _fmt([*robot.base[:2, 3], fz, *robot.base[:2, 3], base_z]),
                                       "size": _fmt([2.0 * radius])}))
    return out


def scene_mjcf(robot: DHRobot, robot_file: str, *, cameras: Iterable[ET.Element] = (),
               offscreen: tuple[int, int] = (640, 480), link_radius: float | None = None,
               floor_z: float | None = None) -> str:
    """A scene file in Menagerie's layout: ``<include file=robot_file/>`` (the robot as
    :func:`to_mjcf` ``(robot, scene=False)`` writes it) plus the floor, pedestal, light, sky,
    ``cameras`` (``<camera>`` elements, e.g. :meth:`mjmanip.vision.cameras.CameraRig.elements`) and
    an offscreen buffer of ``offscreen`` (width, height)."""
    radius = _default_link_radius(robot) if link_radius is None else float(link_radius)
    reach = max(radius * 30.0, 0.3)
    root = ET.Element("mujoco", model=f"{robot.name}_scene")
    ET.SubElement(root, "include", file=str(robot_file))
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth=str(int(offscreen[0])), offheight=str(int(offscreen[1])))
    asset = ET.SubElement(root, "asset")
    for el in _scene_assets():
        asset.append(el)
    world = ET.SubElement(root, "worldbody")
    for el in [*_scene_world(robot, radius, reach, floor_z), *cameras]:
        world.append(el)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _tool_markers(body: ET.Element, markers: "ToolMarkers", site_pos: np.ndarray, site_quat: np.ndarray) -> None:
    """The markers at their offsets in the tool frame (site pose in ``body``): ``ee_marker`` (the
    ``marker`` material), ``ee_marker_1``, … (``marker_1``, …).
    They are geoms of the tool's body, so rigid with it; no supports are drawn — a stalk leaving a
    sphere covers part of its image and would read as an occlusion (docs/vision.md §3)."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(site_quat, dtype=float))
    R = R.reshape(3, 3)
    for j, name in enumerate(markers.names):
        attrs = {"name": name, "class": "marker", "pos": _fmt(site_pos + R @ markers.offsets[j])}
        if j:
            attrs["material"] = f"marker_{j}"
        ET.SubElement(body, "geom", attrs)


def _link_visuals(body: ET.Element, link, X: np.ndarray, radius: float, *, last: bool, marker_clear: float,
                  marker_at: np.ndarray | None = None) -> None:
    """Capsules along the DH segments of link i, in body coordinates (frame i-1 moved by q).

    The d segment runs along the joint axis; the a segment along x_i, from (0, 0, d) to the origin
    of frame i. The last link's final segment is shortened so it never reaches into the marker,
    and its joint geom is left out when the marker (at ``marker_at``) would sit inside it — a
    zero-length last link such as the SCARA's slide carries the tool point at its joint.
    """
    joint_geom = {"class": "visual", "type": "cylinder", "material": "joint"}
    joint_extent = 1.8 * radius  # the cylinder's (1.25 r, half-height 1.3 r) corner distance
    if marker_at is None or float(np.linalg.norm(marker_at)) > joint_extent + marker_clear:
        if link.is_revolute:
            ET.SubElement(body, "geom", {**joint_geom, "size": _fmt([1.25 * radius, 1.3 * radius])})
        else:
            ET.SubElement(body, "geom", {**joint_geom, "type": "box",
                                         "size": _fmt([1.2 * radius, 1.2 * radius, 1.2 * radius])})
    d_len = X[2, 3]
    origin = X[:3, 3]
    segments = []
    if abs(d_len) > 1e-9:
        segments.append((np.zeros(3), np.array([0.0, 0.0, d_len])))
    if np.linalg.norm(origin[:2]) > 1e-9:
        segments.append((np.array([0.0, 0.0, d_len]), origin.copy()))
    for k, (p0, p1) in enumerate(segments):
        if last and k == len(segments) - 1 and marker_clear > 0:
            seg = p1 - p0
            length = float(np.linalg.norm(seg))
            keep = length - marker_clear - radius
            if keep <= 1e-6:
                continue
            p1 = p0 + seg * (keep / length)
        ET.SubElement(body, "geom", {"class": "visual", "type": "capsule", "fromto": _fmt([*p0, *p1]),
                                     "size": _fmt([radius])})


def to_model(robot: DHRobot, **kwargs) -> mujoco.MjModel:
    """Compile :func:`to_mjcf` into a :class:`mujoco.MjModel`."""
    return mujoco.MjModel.from_xml_string(to_mjcf(robot, **kwargs))


def save_mjcf(robot: DHRobot, path: str | os.PathLike, **kwargs) -> Path:
    """Write :func:`to_mjcf` of ``robot`` to ``path`` (parent folders created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(to_mjcf(robot, **kwargs))
    return path
