"""The controller of a servo plant, described once (:class:`ServoSpec`), and the one function that
builds it (:func:`make_servo`): the thesis law for 3 joints, :class:`~mjmanip.control.laws.NullSpaceLaw`
for more, the marker law for a pose task's tool markers — each on its own kinematic model of the
robot, under a sampling (:class:`~mjmanip.control.sampled.SampledServo`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.markers import MarkerKinematics
from ..kinematics.site import SiteKinematics
from ..model.dh import DHRobot
from ..model.markers import ToolMarkers
from ..util.checks import choice
from ..vision.features import ImageFeatures
from .gains import THESIS_GAINS, Gains
from .laws import NullSpaceLaw, marker_law, thesis_law
from .sampled import SampledServo
from .sampling import Sampling, make_sampling

__all__ = ["ServoSpec", "make_servo", "OUTPUTS"]

#: How the law's number reaches the motors: τ / gear → volts [V App. A], or read as volts.
OUTPUTS = ("torque", "volts")


@dataclass(frozen=True)
class ServoSpec:
    """Which law, on which kinematic model of the robot, with which gains, under which sampling.

    robot : the law's own kinematic model (the thesis: the CRS A465 as designed, whatever the plant).
    gains, sampling : :class:`~mjmanip.control.gains.Gains`; a :class:`Sampling` or its name.
    theta1_assumed : the camera-one roll θ'1 the law assumes, rad [V §4.2].
    output : one of :data:`OUTPUTS`.   boundary_layer : of sgn, px/s.   sgn_gain : 0 drops the sgn term
        (the linearised loop).
    null_space : ``(k_null, d_null)`` per joint for a robot with more than 3 joints (the joint hold of
        :class:`~mjmanip.control.laws.NullSpaceLaw`), else None.
    markers, camera_rotations, features, relative_weight : a pose task's tool markers (k > 1: the
        marker law on their stacked features, the cameras' orientations it assumes).
    mask_lost_after : features not seen for this long are left out of the law's output (None: never).
    M0 : the multirate predictor's initial image Jacobian (None: estimated).
    """

    robot: DHRobot
    gains: Gains = THESIS_GAINS
    sampling: str | Sampling = "continuous"
    theta1_assumed: float = 0.0
    output: str = "torque"
    boundary_layer: float = 0.0
    sgn_gain: float = 1.0
    null_space: tuple | None = None
    markers: ToolMarkers | None = None
    camera_rotations: tuple | None = None
    features: ImageFeatures | None = None
    relative_weight: float = 1.0
    mask_lost_after: float | None = None
    M0: np.ndarray | None = None

    def __post_init__(self) -> None:
        choice(self.output, "output", OUTPUTS, where="ServoSpec")
        make_sampling(self.sampling)  # raises for an unknown name
        if self.markers is not None and self.markers.k > 1 and self.camera_rotations is None:
            raise ValueError("ServoSpec: a law on several tool markers needs the cameras' rotations (camera_rotations)")
        if self.null_space is None and self.markers is None and self.robot.n > 3:
            raise ValueError(f"ServoSpec: {self.robot.name} has {self.robot.n} joints; the thesis law servoes 3 — "
                             "give null_space=(k_null, d_null) for the joints beyond them")


def make_servo(spec: ServoSpec, dt: float, *, kinematics: SiteKinematics | None = None) -> SampledServo:
    """The servo of ``spec`` for a physics step ``dt`` (s); ``kinematics``: the law's kinematic
    model when one of ``spec.robot`` is at hand (else built)."""
    kin = kinematics or SiteKinematics(spec.robot)
    if spec.markers is not None and spec.markers.k > 1:
        law = marker_law(MarkerKinematics(kin, spec.markers), list(spec.camera_rotations), spec.gains,
                         features=spec.features, relative_weight=spec.relative_weight, output=spec.output,
                         boundary_layer=spec.boundary_layer, sgn_gain=spec.sgn_gain)
    elif spec.null_space is not None:
        k_null, d_null = spec.null_space
        law = NullSpaceLaw(thesis_law(kin, spec.gains, theta1_assumed=spec.theta1_assumed,
                                      boundary_layer=spec.boundary_layer, sgn_gain=spec.sgn_gain, torque_out=True),
                           kin, k_null=k_null, d_null=d_null)
    else:
        law = thesis_law(kin, spec.gains, theta1_assumed=spec.theta1_assumed, output=spec.output,
                         boundary_layer=spec.boundary_layer, sgn_gain=spec.sgn_gain)
    return SampledServo(law, spec.sampling, dt, M0=spec.M0, mask_lost_after=spec.mask_lost_after)
