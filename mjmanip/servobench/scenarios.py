"""The servo benchmark's scenarios: perturbation families and their levels, and how a level turns
into the environment's settings and into what each controller is told.

Every family has the levels none / mild / moderate / severe; "none" is the thesis' nominal case
(the CRS A465 thesis plant, the Table 4.3 cameras, 22 frames/s, a 1 kHz law). The numbers:

================  ==========================================================  =====  =====  ======
family            what changes (unknown to the controller)                    mild   mod.   severe
================  ==========================================================  =====  =====  ======
camera_pose       each camera moved this far in a random direction and         1 cm   3 cm   10 cm
                  turned this much about a random axis                         1°     3°     10°
focal_length      the true focal length, relative error                        2 %    5 %    15 %
theta1            camera one's roll θ1 (the thesis law assumes θ'1 = 0)        7.5°   22.5°  45°
pixel_noise       Gaussian noise σ on every measured coordinate                0.5 px 2 px   5 px
dropped_frames    probability that a frame is lost (both cameras)              0.1    0.3    0.5
latency           frames delivered late (45 ms each at 22 frames/s)            1      2      4
kinematics        link lengths (a, d) of the model the law uses, relative      2 %    5 %    10 %
frame_rate        camera frame rate, frames/s (nominal 22)                     15     10     5
================  ==========================================================  =====  =====  ======

Random directions and axes are drawn per episode from the episode's seed, the same for every
controller (drawn again, by the runner, while the cameras do not both see the arm's start). The calibrated oracle knows the true cameras and kinematics, so the families that
perturb knowledge (camera_pose, focal_length, theta1, kinematics) do not reach it; the
continuous-equivalent thesis law sees a frame every millisecond, so frame_rate and latency (in
frames) do not apply to it (no rows).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from ..model.dh import DHRobot
from ..vision.cameras import CameraRig

__all__ = ["LEVELS", "FAMILIES", "Scenario", "scenario", "perturbed_rig", "perturbed_kinematics", "LEVEL_VALUES"]

LEVELS = ("none", "mild", "moderate", "severe")

#: Family → value at each level (units in the module docstring's table).
LEVEL_VALUES: dict[str, tuple] = {
    "camera_pose": ((0.0, 0.0), (0.01, 1.0), (0.03, 3.0), (0.10, 10.0)),  # (m, degrees)
    "focal_length": (0.0, 0.02, 0.05, 0.15),
    "theta1": (0.0, 7.5, 22.5, 45.0),  # degrees
    "pixel_noise": (0.0, 0.5, 2.0, 5.0),  # px
    "dropped_frames": (0.0, 0.1, 0.3, 0.5),
    "latency": (0, 1, 2, 4),  # frames
    "kinematics": (0.0, 0.02, 0.05, 0.10),
    "frame_rate": (22.0, 15.0, 10.0, 5.0),  # frames/s
}
FAMILIES = tuple(LEVEL_VALUES)


@dataclass(frozen=True)
class Scenario:
    """One (family, level, goal seed): what the environment is built with and what the law is told."""

    family: str
    level: str
    seed: int
    env_kwargs: dict = field(default_factory=dict)
    reset_options: dict = field(default_factory=dict)
    rig_scale: tuple = ()  # per camera (offset m, rotation deg) — the true rig's perturbation
    focal_error: float = 0.0
    kinematic_error: float = 0.0

    @property
    def value(self):
        return LEVEL_VALUES[self.family][LEVELS.index(self.level)] if self.family in LEVEL_VALUES else None


def scenario(family: str, level: str, seed: int, value=None) -> Scenario:
    """The scenario of a family at a level for goal ``seed`` (family ``"none"``: the nominal case);
    with ``value``, the family at that value instead of the level's (``level`` then only a label;
    units and form as in :data:`LEVEL_VALUES`: :mod:`mjmanip.servobench.breaking`)."""
    if family == "none":
        return Scenario("none", "none", int(seed))
    if family not in LEVEL_VALUES:
        raise ValueError(f"family must be one of {', '.join(FAMILIES)}, got {family!r}")
    if value is None and level not in LEVELS:
        raise ValueError(f"level must be one of {', '.join(LEVELS)}, got {level!r}")
    v = LEVEL_VALUES[family][LEVELS.index(level)] if value is None else value
    env, opts = {}, {}
    kw = dict(family=family, level=level, seed=int(seed))
    if family == "camera_pose":
        kw["rig_scale"] = v
    elif family == "focal_length":
        kw["focal_error"] = float(v)
    elif family == "theta1":
        opts["theta1"] = math.radians(v)
    elif family == "pixel_noise":
        env["pixel_noise_px"] = float(v)
    elif family == "dropped_frames":
        env["drop_prob"] = float(v)
    elif family == "latency":
        env["latency_frames"] = int(v)
    elif family == "kinematics":
        kw["kinematic_error"] = float(v)
    elif family == "frame_rate":
        env["camera_fps"] = float(v)
    return Scenario(env_kwargs=env, reset_options=opts, **kw)


def perturbed_rig(rig: CameraRig, offset_m: float, rotation_deg: float, focal_error: float,
                  rng: np.random.Generator) -> CameraRig:
    """The true rig: each camera moved ``offset_m`` in a random direction, turned ``rotation_deg``
    about a random axis, its focal length × (1 + focal_error)."""
    if not (offset_m or rotation_deg or focal_error):
        return rig
    cams = []
    for cam in rig:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = Rotation.from_rotvec(math.radians(rotation_deg) * axis).as_matrix()
        look = R @ np.asarray(cam.direction, float)
        up = R @ cam.rotation[:, 1]  # the camera's own up, turned with it
        cams.append(cam.replace(position=np.asarray(cam.position) + offset_m * d, direction=look, up=up, roll=0.0,
                                focal_length=cam.focal_length * (1.0 + focal_error)))
    return CameraRig(cams)


def perturbed_kinematics(robot: DHRobot, error: float) -> DHRobot:
    """The robot as the law believes it: every link length a and d × (1 + error)."""
    if not error:
        return robot
    links = [l.with_(a=l.a * (1 + error), d=l.d * (1 + error)) if l.is_revolute else l.with_(a=l.a * (1 + error))
             for l in robot.links]
    return robot.replace(links=links)
