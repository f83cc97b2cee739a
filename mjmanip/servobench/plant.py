"""The benchmark's plant: a robot with motors, its two cameras and the thesis gains for its loop.

The default is the thesis' own case — the CRS A465 thesis plant [V App. A] with the Table 4.3
cameras and the thesis gains [V Table 4.8], unchanged. Any other robot with at least 3 joints (a
predefined name or a robot file) is set up the way the design-then-servo pipeline sets up a
designed robot: the CRS A465's motors behind gears scaled to its gravity load at home
(:func:`mjmanip.plant.motors.scaled_crs_motors`), the cameras of the placement rule [V §3.2]
at home (:func:`mjmanip.vision.thesis_model.thesis_placement`, what ``VisualServo-v0`` uses for it),
and Kp transferred so that the loop gain equals test one's
(:func:`mjmanip.plant.setup.transfer_gains`). The thesis law's image-space gains are kept.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..control.gains import Gains
from ..model import robots
from ..model.dh import DHRobot
from ..plant.motors import scaled_crs_motors
from ..plant.setup import loop_gain, transfer_gains
from ..vision.cameras import CameraRig
from ..vision.thesis_model import thesis_placement

__all__ = ["SuitePlant", "plant", "DEFAULT_ROBOT"]

DEFAULT_ROBOT = "crs_a465"


@dataclass(frozen=True)
class SuitePlant:
    """What the scenarios perturb: the true robot (with motors), its nominal cameras, the thesis
    gains for its loop (``None``: the thesis' own), and the per-joint factor of the motor terms
    relative to the CRS A465's (damping × this; 1 for the CRS A465)."""

    name: str
    robot: DHRobot
    rig: CameraRig
    gains: Gains | None
    motor_scale: np.ndarray
    note: str


@lru_cache(maxsize=16)
def plant(spec: str = DEFAULT_ROBOT) -> SuitePlant:
    """The plant of ``spec`` (module docstring): ``"crs_a465"`` (the thesis' case), another
    predefined robot's name or a robot file's path."""
    if spec == DEFAULT_ROBOT:
        robot = robots.crs_a465()
        return SuitePlant(spec, robot, CameraRig.thesis(), None, np.ones(robot.n),
                          "CRS A465 thesis plant, Table 4.3 cameras, thesis gains")
    raw = robots.resolve(spec)
    if raw.n < 3:
        raise ValueError(f"robot {spec!r} has {raw.n} joints: the benchmark servoes a 3-D image point "
                         "(y1, y2, y3) and needs at least 3")
    q0 = np.asarray(raw.qhome, float)
    robot, scaling = scaled_crs_motors(raw, q0[None])
    rig = thesis_placement(robot, q0)
    gains, factor = transfer_gains(loop_gain(robot, q0, rig))
    scale = scaling.k ** 2  # the rule scales the CRS motors' damping (and armature) by k²
    return SuitePlant(raw.name, robot, rig, gains, scale,
                      f"{raw.name}: CRS A465 motors behind gears k = {np.round(scaling.k, 3).tolist()}, placement-rule "
                      f"cameras at home, thesis gains with Kp × {factor:.3g}")
