"""Control laws for a given robot, built from the robot's description and the law's own kinematic
model of it (:class:`~mjmanip.kinematics.site.SiteKinematics`) — never from the simulation's state.

:func:`thesis_law` is the thesis' law [V 3.1] on the tool point, with the robot's own motor
constants (:func:`motor_constants`: actuator gear = volt-to-torque constant, control range =
voltage limits); :func:`marker_law` is the same law on several markers' image points (three
markers servo the tool's pose); :class:`NullSpaceLaw` adds, for n > 3 joints on one marker, a
joint-space hold in the null space of the position Jacobian.
"""
from __future__ import annotations

import math

import numpy as np

from ..kinematics.markers import MarkerKinematics
from ..kinematics.site import SiteKinematics
from ..model.dh import DHRobot
from ..util.checks import number, vector
from ..vision.features import ImageFeatures
from .gains import THESIS_GAINS, Gains
from .observer_pid import ObserverPID, rotation_assumed

__all__ = ["motor_constants", "thesis_law", "marker_law", "NullSpaceLaw"]


def motor_constants(robot: DHRobot) -> tuple[np.ndarray, np.ndarray]:
    """(volt_to_torque, v_max), one per joint: each actuator's ``gear`` (joint torque per unit of
    control, N·m/V for a voltage motor) and the half-width of its symmetric ``ctrlrange`` (inf for
    an unlimited actuator).

    Raises
    ------
    ValueError : an asymmetric control range (the law saturates symmetrically).
    """
    gear = np.array([l.gear for l in robot.links], dtype=float)
    vmax = np.empty(robot.n)
    for i, l in enumerate(robot.links):
        if l.ctrlrange is None:
            vmax[i] = math.inf
        elif l.ctrlrange[0] != -l.ctrlrange[1]:
            raise ValueError(f"{robot.name}: joint {i + 1}'s ctrlrange {l.ctrlrange} is not symmetric; the thesis "
                             "law saturates its output at ±v_max")
        else:
            vmax[i] = l.ctrlrange[1]
    return gear, vmax


def _kinematics(robot: "DHRobot | SiteKinematics") -> tuple[SiteKinematics, DHRobot]:
    if isinstance(robot, SiteKinematics):
        if robot.robot is None:
            raise ValueError("thesis_law: the SiteKinematics must be built from a DHRobot (its motors are read off it)")
        return robot, robot.robot
    if isinstance(robot, DHRobot):
        return SiteKinematics(robot), robot
    raise ValueError(f"robot must be a mjmanip.DHRobot or a SiteKinematics, got {type(robot).__name__}")


def thesis_law(robot: "DHRobot | SiteKinematics", gains: Gains = THESIS_GAINS, *, theta1_assumed: float = 0.0,
               output: str = "torque", boundary_layer: float = 0.0, sgn_gain: float = 1.0,
               torque_out: bool = False) -> ObserverPID:
    """The thesis' observer / sliding-PID law for ``robot`` (module docstring).

    The law's J(q) and tool point p(q) come from its own :class:`SiteKinematics` of ``robot``;
    G = R_θ' (the assumed camera-one angle θ'1, rad); the output stage uses the robot's motor
    constants (:func:`motor_constants`), or none with ``torque_out=True`` (the law's output is
    then the joint torque, for a law that adds terms before the motors, :class:`NullSpaceLaw`).
    """
    theta1 = number(theta1_assumed, "theta1_assumed", where="thesis_law", what="a finite angle in radians")
    kin, dh = _kinematics(robot)
    gear, vmax = (1.0, math.inf) if torque_out else motor_constants(dh)
    return ObserverPID(kin.position_jacobian, gains, image_map=rotation_assumed(theta1), output=output,
                       boundary_layer=boundary_layer, sgn_gain=sgn_gain, v_max=vmax, volt_to_torque=gear,
                       point=kin.position)


def marker_law(kinematics: MarkerKinematics, camera_rotations, gains: Gains = THESIS_GAINS, *,
               features: ImageFeatures | None = None, relative_weight: float = 1.0, output: str = "torque",
               boundary_layer: float = 0.0, sgn_gain: float = 1.0) -> ObserverPID:
    """The thesis' law on the image points of the tool's k markers, for any n ≤ m joints::

        τ = −Kp J(q)ᵀ Gᵀ s0,   J = ∂(p_1 … p_k)/∂q (3k × n),   G (m × 3k)

    s0 is the observer / sliding-PID signal of [V 3.17] on the m = 4k stacked features
    (:class:`~mjmanip.vision.features.ImageFeatures`; every coordinate its own observer, velocity
    field and integrators, as the thesis' three), J the markers' Jacobian from the law's own
    kinematic model (:class:`~mjmanip.kinematics.markers.MarkerKinematics`), and G the image map the
    law assumes: per marker and camera the camera's image axes in the world
    (:func:`~mjmanip.vision.features.camera_axes`) — the cameras' *orientations* (``camera_rotations``,
    world ← camera), nothing of their focal lengths, positions or distances, exactly what the
    thesis' R_θ' assumes of its two cameras (for one marker and the thesis' y, G = R_θ').
    ``relative_weight`` β > 1 weights the markers' motion relative to each other (the tool turning)
    β times their common motion (the tool translating): G ← T(β) G
    (:meth:`~mjmanip.vision.features.ImageFeatures.relative_weighting`), T symmetric positive
    definite, so the law's equilibrium and sign structure are unchanged.

    Jᵀ Gᵀ is a transpose-Jacobian map: it needs only the sign structure of the true image Jacobian
    L (each block of L is G's scaled by focal/depth plus perspective terms), since Jᵀ Gᵀ L J is then
    positive definite where the markers' image points determine the pose (three non-collinear
    markers; m ≥ n). The equilibrium of the law is y = y_f with the integral terms holding gravity,
    as in the thesis. Kp may be one gain per joint (the pipeline scales them so that the loop's
    slowest mode is 4 × the thesis' test one's loop gain, :func:`mjmanip.plant.pose.transfer_joint_gains`).
    The output stage uses the robot's motor constants (:func:`motor_constants`).
    """
    if not isinstance(kinematics, MarkerKinematics):
        raise ValueError(f"marker_law: kinematics must be a MarkerKinematics, got {type(kinematics).__name__}")
    rots = [np.asarray(R, dtype=float) for R in camera_rotations]
    if not rots or any(R.shape != (3, 3) or not np.all(np.isfinite(R)) for R in rots):
        raise ValueError("marker_law: camera_rotations must be one finite 3 × 3 rotation (world ← camera) per camera")
    features = features or ImageFeatures(kinematics.k, len(rots))
    if features.k != kinematics.k or features.c != len(rots):
        raise ValueError(f"marker_law: features {features!r} do not match {kinematics.k} marker(s) and {len(rots)} "
                         "camera(s)")
    if features.m < kinematics.n:
        raise ValueError(f"marker_law: {features.m} image coordinates cannot servo {kinematics.n} joints (need m >= n: "
                         "more markers)")
    if kinematics.robot is None:
        raise ValueError("marker_law: the kinematics must be built from a DHRobot (its motors are read off it)")
    beta = number(relative_weight, "relative_weight", where="marker_law", positive=True)
    G0 = features.image_map(rots)
    G = features.relative_weighting(beta) @ G0 if beta != 1.0 else G0
    gear, vmax = motor_constants(kinematics.robot)

    def masked_map(keep):  # the weighting over the markers still seen
        return features.relative_weighting(beta, keep) @ G0

    return ObserverPID(kinematics.jacobian, gains, image_map=G, output=output, masked_map=masked_map,
                       boundary_layer=boundary_layer, sgn_gain=sgn_gain, v_max=vmax, volt_to_torque=gear,
                       point=kinematics.points)


class NullSpaceLaw:
    """The thesis law for n > 3 joints with a joint-space hold in the null space of J_p::

        τ = −Kp J_p(q)ᵀ R_θ'ᵀ s0 + N(q) [K_n (q_ref − q) − D_n q̇],   v = sat(τ / gear)

    The image-space term is the :class:`~mjmanip.control.observer_pid.ObserverPID` unchanged
    (:func:`thesis_law` with ``torque_out=True``). J_p (3 × n) leaves an n − 3 dimensional null
    space, held by a joint-space PD to a reference ``q_ref`` (the pipeline: the IK solution of the
    current waypoint), projected so that it does not accelerate the tool point —
    N = I − J_pᵀ Λ J_p M⁻¹, Λ = (J_p M⁻¹ J_pᵀ)⁻¹, the dynamically consistent projector (the static
    I − J_p⁺J_p lets a re-orienting wrist shove the tool point by centimetres). This term uses a
    dynamic model — M(q) of the law's own model of the robot (its :class:`SiteKinematics`; in the
    pipeline that is the simulated robot itself, so M is exact) — and the joint reference from IK,
    q̇ by backward difference of the encoders between updates. So unlike the thesis law it is
    neither model-free nor pure image-based control: results are labelled *joint-assisted*. At a
    goal switch the reference moves from the previous ``q_ref`` to the new one along the profile
    y_d follows, 1 − e^{−k1 t} [V 3.3].

    Parameters
    ----------
    image_law : the image-space law, torque output (:func:`thesis_law` ``(..., torque_out=True)``).
    kinematics : the law's :class:`SiteKinematics` of the robot (the image law's own).
    k_null, d_null : (n,) stiffness and damping of the hold.
    """

    def __init__(self, image_law: ObserverPID, kinematics: SiteKinematics, *, k_null, d_null=None) -> None:
        if not isinstance(image_law, ObserverPID):
            raise ValueError(f"NullSpaceLaw: image_law must be an ObserverPID, got {type(image_law).__name__}")
        if not isinstance(kinematics, SiteKinematics) or kinematics.robot is None:
            raise ValueError("NullSpaceLaw: kinematics must be a SiteKinematics built from a DHRobot")
        self.image_law = image_law
        self.kinematics = kinematics
        self.n = kinematics.n
        self.gear, self.v_max = motor_constants(kinematics.robot)
        self.k_null = vector(k_null, "k_null", self.n, where="NullSpaceLaw", nonneg=True)
        self.d_null = np.zeros(self.n) if d_null is None else vector(d_null, "d_null", self.n, where="NullSpaceLaw",
                                                                     nonneg=True)
        self.k1 = float(image_law.gains.k1)
        self.image_map = image_law.image_map
        self.point = image_law.point
        self.q_from = self.q_to = None
        self.t_switch = 0.0
        self._q_prev: np.ndarray | None = None
        self._t_prev = 0.0
        self.tau = np.zeros(self.n)
        self.v = np.zeros(self.n)

    # -- the law interface (SampledServo) ------------------------------------------------------------
    @property
    def max_substep(self) -> float:
        return self.image_law.max_substep

    @max_substep.setter
    def max_substep(self, value: float) -> None:
        self.image_law.max_substep = value

    @property
    def time(self) -> float | None:
        return self.image_law.time

    @time.setter
    def time(self, t: float | None) -> None:
        self.image_law.time = t

    def __getattr__(self, name):  # the image law's signals (y_hat, y_d, s0 …) for logging
        if name in ("y_hat", "y_d", "yd_dot", "yhat_dot", "z", "int_z", "s", "s_d", "s1", "sigma", "s0", "gains",
                    "y_goal", "m"):
            return getattr(self.image_law, name)
        raise AttributeError(name)

    def reset(self, y0, y_goal, t0: float = 0.0, *, q_ref=None, **kwargs) -> None:
        """The image law's initial conditions [V Table 4.7]; the hold's reference ``q_ref`` (n,)."""
        self.image_law.reset(y0, y_goal, t0, **kwargs)
        self.q_to = None if q_ref is None else np.asarray(q_ref, dtype=float)
        self.q_from = None  # the encoders at the first call
        self.t_switch = float(t0)
        self._q_prev = None

    def set_goal(self, y_goal, *, q_ref=None) -> None:
        """Switch goals without a bump; the hold's reference travels to ``q_ref``."""
        self.image_law.set_goal(y_goal)
        if q_ref is not None:
            self.q_from = self.q_to if self.q_to is not None else self.q_from
            self.q_to = np.asarray(q_ref, dtype=float)
            self.t_switch = float(self.image_law.time)

    def q_ref(self, t: float) -> np.ndarray:
        """The hold's reference at time ``t`` (see the class docstring)."""
        a = math.exp(-self.k1 * max(t - self.t_switch, 0.0))
        return self.q_to + a * (self.q_from - self.q_to)

    def _project(self, q: np.ndarray, Jp: np.ndarray, tau0: np.ndarray) -> np.ndarray:
        """(I − J_pᵀ Λ J_p M⁻¹) τ0: the part of τ0 that gives the tool point no acceleration."""
        M = self.kinematics.mass_matrix(q)
        MinvJt = np.linalg.solve(M, Jp.T)                     # M⁻¹ J_pᵀ (n × 3)
        A = Jp @ MinvJt                                        # J_p M⁻¹ J_pᵀ = Λ⁻¹
        if np.linalg.cond(A) > 1e12:  # at a singularity of J_p fall back to the static projector
            return tau0 - Jp.T @ (np.linalg.pinv(Jp.T, rcond=1e-6) @ tau0)
        return tau0 - Jp.T @ np.linalg.solve(A, MinvJt.T @ tau0)

    def __call__(self, t: float, y, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        self.image_law(t, y, q)
        tau = np.array(self.image_law.tau)
        if self.q_from is None:
            self.q_from = q.copy()
            if self.q_to is None:
                self.q_to = q.copy()
        if self.n > 3:  # n = 3: the thesis law exactly, no extra term
            qd = (np.zeros(self.n) if self._q_prev is None or t <= self._t_prev
                  else (q - self._q_prev) / (t - self._t_prev))
            if self._q_prev is None or t > self._t_prev:
                self._q_prev, self._t_prev = q.copy(), float(t)
            tau0 = self.k_null * (self.q_ref(t) - q) - self.d_null * qd
            tau = tau + self._project(q, self.kinematics.position_jacobian(q), tau0)
        self.tau = tau
        self.v = np.clip(tau / self.gear, -self.v_max, self.v_max)
        return self.v

    def get_state(self) -> np.ndarray:
        return self.image_law.get_state()

    def set_state(self, state) -> None:
        self.image_law.set_state(state)
