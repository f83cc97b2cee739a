"""URDF of a DH robot (:func:`to_urdf`, :func:`save_urdf`): the same bodies as its MJCF
(:mod:`mjmanip.model.layout`), for tools that read URDF (Pinocchio, ROS, Drake, PyBullet).

What URDF cannot carry stays in the MJCF: the joint armature (reflected rotor inertia — add it to
the mass matrix's diagonal, e.g. Pinocchio's ``model.armature``), the motor gear and voltage
range, visual geometry (the URDF has none), cameras and the marker.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from .layout import robot_layout

if TYPE_CHECKING:  # pragma: no cover
    from .dh import DHRobot

__all__ = ["to_urdf", "save_urdf"]

#: URDF requires an effort and a velocity limit on every revolute/prismatic joint; where the
#: robot gives none, these stand for "not limited" (N·m or N, rad/s or m/s).
_NO_LIMIT = 1e6


def _fmt(values) -> str:
    return " ".join(f"{(float(v) if abs(float(v)) >= 1e-14 else 0.0) + 0.0:.15g}" for v in values)


def _origin(parent: ET.Element, pos, rot: np.ndarray) -> None:
    """``<origin xyz rpy>`` of a rotation matrix: URDF's rpy is fixed-axis X, Y, Z (= R = Rz Ry Rx)."""
    rpy = Rotation.from_matrix(np.array(rot)).as_euler("xyz")  # a copy: SciPy 1.15.0 refuses read-only arrays
    ET.SubElement(parent, "origin", xyz=_fmt(pos), rpy=_fmt(rpy))


def _quat_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def to_urdf(robot: "DHRobot") -> str:
    """The URDF document of ``robot``.

    A root link ``world``; a fixed joint ``base_joint`` to link ``base`` at the robot's base
    transform; per DH link i a joint (``revolute`` when limited, ``continuous`` when not,
    ``prismatic``) named as in the MJCF, whose child ``link{i}`` is the body frame of the layout (DH
    frame i-1 moved by the joint; the joint axis its z, or −z for a flipped joint); the inertial of
    each link (mass, COM, the full inertia tensor about the COM) in that frame; and a fixed joint to
    the link ``ee`` at the tool point (the MJCF's ``ee`` site). Joint ``damping`` and
    ``frictionloss`` become ``<dynamics damping friction>``; the actuators' ``ctrlrange × gear``
    becomes the ``effort`` limit. What stays MJCF-only: the module docstring.
    """
    root = ET.Element("robot", name=robot.name)
    ET.SubElement(root, "link", name="world")
    ET.SubElement(root, "link", name="base")
    j = ET.SubElement(root, "joint", name="base_joint", type="fixed")
    ET.SubElement(j, "parent", link="world")
    ET.SubElement(j, "child", link="base")
    _origin(j, robot.base[:3, 3], robot.base[:3, :3])

    lay = robot_layout(robot)
    parent = "base"
    for i, link in enumerate(robot.links):
        name = f"link{i + 1}"
        el = ET.SubElement(root, "link", name=name)
        inertial = ET.SubElement(el, "inertial")
        ET.SubElement(inertial, "origin", xyz=_fmt(lay.ipos[0, i]), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=_fmt([link.mass]))
        R = _quat_matrix(lay.iquat[0, i])
        I = R @ np.diag(lay.inertia[0, i]) @ R.T  # about the COM, in the link frame
        ET.SubElement(inertial, "inertia", ixx=_fmt([I[0, 0]]), ixy=_fmt([I[0, 1]]), ixz=_fmt([I[0, 2]]),
                      iyy=_fmt([I[1, 1]]), iyz=_fmt([I[1, 2]]), izz=_fmt([I[2, 2]]))

        if link.is_revolute:
            kind = "revolute" if link.qlim is not None else "continuous"
        else:
            kind = "prismatic"
        jt = ET.SubElement(root, "joint", name=robot.joint_name(i), type=kind)
        ET.SubElement(jt, "parent", link=parent)
        ET.SubElement(jt, "child", link=name)
        _origin(jt, lay.body_pos[0, i], _quat_matrix(lay.body_quat[0, i]))
        ET.SubElement(jt, "axis", xyz="0 0 -1" if link.flip else "0 0 1")
        effort = (float(np.max(np.abs(link.ctrlrange))) * abs(link.gear) if link.ctrlrange is not None
                  else _NO_LIMIT)
        if kind != "continuous":
            lo, hi = link.qlim if link.qlim is not None else (-_NO_LIMIT, _NO_LIMIT)
            ET.SubElement(jt, "limit", lower=_fmt([lo]), upper=_fmt([hi]), effort=_fmt([effort]),
                          velocity=_fmt([_NO_LIMIT]))
        elif link.ctrlrange is not None:
            ET.SubElement(jt, "limit", effort=_fmt([effort]), velocity=_fmt([_NO_LIMIT]))
        if link.damping or link.frictionloss:
            ET.SubElement(jt, "dynamics", damping=_fmt([link.damping]), friction=_fmt([link.frictionloss]))
        parent = name

    ET.SubElement(root, "link", name="ee")
    je = ET.SubElement(root, "joint", name="ee_joint", type="fixed")
    ET.SubElement(je, "parent", link=parent)
    ET.SubElement(je, "child", link="ee")
    _origin(je, lay.site_pos[0], _quat_matrix(lay.site_quat[0]))
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def save_urdf(robot: "DHRobot", path: str | os.PathLike) -> Path:
    """Write :func:`to_urdf` to ``path`` (a ``.urdf`` file; parent folders are created)."""
    p = Path(path)
    if p.suffix.lower() != ".urdf":
        raise ValueError(f"path must end in .urdf, got {str(path)!r}")
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(to_urdf(robot))
    return p
