"""Action modes of the environments and the servo amplifier that tracks a joint set-point; the
modes, the set-points and the inner loop's law: :class:`JointServo`.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from mjmanip.util.checks import choice, number
from mjmanip.util.compat import full_inertia

__all__ = ["ACTION_MODES", "SETPOINT_MODES", "JointServo", "DEFAULT_MAX_JOINT_SPEED", "DEFAULT_MAX_DELTA_Q",
           "DEFAULT_SERVO_HZ"]

ACTION_MODES = ("voltage", "joint_velocity", "delta_q")
SETPOINT_MODES = ("joint_velocity", "delta_q")
#: rad/s: the set-point's largest speed (each joint)
DEFAULT_MAX_JOINT_SPEED = 1.0
#: rad per environment step
DEFAULT_MAX_DELTA_Q = 0.05
#: Hz: the inner loop's natural frequency
DEFAULT_SERVO_HZ = 8.0


class JointServo:
    """The servo amplifier of one robot (its modes and law below): ``set_action(a)`` each environment step,
    ``__call__(t, data) -> u`` each physics step. ``peak_u`` is the largest |u| of each motor since
    the last :meth:`set_action`.

    Parameters
    ----------
    model : the environment's compiled model (one actuator per joint, actuator j on dof j).
    qhome : the configuration the gains are computed at.
    qlim : (n, 2) joint limits (±inf: unlimited).
    ctrl_lo, ctrl_hi : the controls' bounds (the actuators' ``ctrlrange``, or torque limits).
    mode : ``"joint_velocity"`` or ``"delta_q"``.
    max_joint_speed : rad/s (number or one per joint); max_delta_q : rad per step.
    servo_hz : the loop's natural frequency, Hz.

    ``action_mode="voltage"`` — the action is the motor voltage (Reach-v0: the actuator control),
    held for a control period: what the environments always did, bit-identical.

    The set-point modes put the robot's own servo amplifier between the agent and the motors (an
    industrial arm's joint velocity or position interface), so that an agent never has to find a
    gravity-holding voltage first. The action a ∈ [−1, 1]ⁿ (float32) is

    * ``"joint_velocity"`` — q̇_ref = a · ``max_joint_speed`` (rad/s, per joint), held for the control
      period: the set-point q_ref moves at q̇_ref, integrated at the physics rate;
    * ``"delta_q"`` — q_ref ← q_ref + a · ``max_delta_q`` (rad per environment step), q̇_ref = 0.

    q_ref starts at the joint positions of the reset and is kept within the finite joint limits (a
    set-point at a limit stops there: q̇_ref is zeroed for that joint).

    The inner loop (:class:`JointServo`), at every physics step (after ``mj_step1``, so that
    ``qfrc_bias`` = c(q, q̇) + g(q) is the current state's, the environment's own model):

        τ = qfrc_bias + D q̇_ref + Kp (q_ref − q) + Kd (q̇_ref − q̇),      u = clip(τ / gear, ctrlrange)

    with D the model's joint damping (the motors' viscous friction, fed forward), and per joint
    Kp = M_jj ω², Kd = 2 M_jj ω (critically damped about the home configuration; M_jj the diagonal of
    the joint-space inertia at home, armature included; ω = 2π ``servo_hz``). Dry friction
    (``frictionloss``) is not compensated: its offset is f / Kp (for the CRS A465 at the default 8 Hz,
    Kp = 5089, 29871, 7132 N·m/rad and f ≤ 2.5 N·m: ≤ 3.5·10⁻⁴ rad). The motors are MuJoCo ``motor``
    actuators (torque = gear · u). It runs in :mod:`mjmanip.servo.loop` (the only place the physics is
    stepped): VisualServo-v0 through :class:`~mjmanip.servo.loop.ExternalControl`'s
    ``inner``, Reach-v0 through :meth:`~mjmanip.servo.loop.PhysicsStepper.run_inner`.
    """

    def __init__(self, model: mujoco.MjModel, qhome, qlim, ctrl_lo, ctrl_hi, *, mode: str,
                 max_joint_speed=DEFAULT_MAX_JOINT_SPEED, max_delta_q=DEFAULT_MAX_DELTA_Q,
                 servo_hz: float = DEFAULT_SERVO_HZ) -> None:
        self.mode = choice(mode, "action_mode", SETPOINT_MODES)
        n = model.nu
        if model.nv != n or not np.array_equal(model.actuator_trnid[:, 0], model.jnt_dofadr[:n]):
            raise ValueError("JointServo needs one actuator per joint, actuator j driving joint j")
        if (np.any(model.actuator_gaintype != mujoco.mjtGain.mjGAIN_FIXED) or np.any(model.actuator_gainprm[:, 0] != 1)
                or np.any(model.actuator_biastype != mujoco.mjtBias.mjBIAS_NONE)):
            raise ValueError("JointServo needs motor actuators (torque = gear · control)")
        servo_hz = number(servo_hz, "servo_hz", positive=True)
        self.max_joint_speed = np.broadcast_to(np.asarray(max_joint_speed, float), (n,)).copy()
        self.max_delta_q = np.broadcast_to(np.asarray(max_delta_q, float), (n,)).copy()
        for name, v in (("max_joint_speed", self.max_joint_speed), ("max_delta_q", self.max_delta_q)):
            if not np.all(np.isfinite(v) & (v > 0)):
                raise ValueError(f"{name} must be positive and finite, got {v.tolist()}")
        d = mujoco.MjData(model)
        d.qpos[:] = qhome
        mujoco.mj_forward(model, d)
        inertia = np.diag(full_inertia(model, d)).copy()
        omega = 2 * math.pi * servo_hz
        self.servo_hz = servo_hz
        self.kp, self.kd = inertia * omega**2, 2.0 * inertia * omega
        self.damping = model.dof_damping[:n].copy()
        self.gear = model.actuator_gear[:, 0].copy()
        self.ctrl_lo, self.ctrl_hi = np.asarray(ctrl_lo, float).copy(), np.asarray(ctrl_hi, float).copy()
        lim = np.asarray(qlim, float)
        self.q_lo, self.q_hi = lim[:, 0].copy(), lim[:, 1].copy()  # ±inf: clip leaves them
        self.dt = float(model.opt.timestep)
        # the hot path (every physics step) runs on Python floats: for a few joints far cheaper than ufuncs
        self._rows = list(zip(self.kp.tolist(), self.kd.tolist(), self.damping.tolist(), self.gear.tolist(),
                              self.ctrl_lo.tolist(), self.ctrl_hi.tolist(), self.q_lo.tolist(), self.q_hi.tolist()))
        self._n = n
        self.reset(qhome)

    @property
    def q_ref(self) -> np.ndarray:
        """The set-point now, rad (m for a slide)."""
        return np.array(self._q_ref)

    @property
    def qd_ref(self) -> np.ndarray:
        """The set-point's velocity at the last physics step."""
        return np.array(self._qd_ref)

    @property
    def peak_u(self) -> np.ndarray:
        """The largest |u| of each motor since the last :meth:`set_action`."""
        return np.array(self._peak)

    def reset(self, q) -> None:
        """The set-point at ``q`` (within the limits), at rest."""
        self._q_ref = np.clip(np.asarray(q, float), self.q_lo, self.q_hi).tolist()
        self._qd_cmd = [0.0] * self._n
        self._qd_ref = [0.0] * self._n
        self._peak = [0.0] * self._n

    def set_action(self, a: np.ndarray) -> None:
        """The agent's action in [−1, 1] (clipped), for the next control period."""
        a = np.clip(np.asarray(a, float), -1.0, 1.0)
        if self.mode == "joint_velocity":
            self._qd_cmd = (a * self.max_joint_speed).tolist()
        else:
            self._q_ref = np.clip(np.array(self._q_ref) + a * self.max_delta_q, self.q_lo, self.q_hi).tolist()
            self._qd_cmd = [0.0] * self._n
        self._peak = [0.0] * self._n

    def __call__(self, t: float, data: mujoco.MjData) -> list[float]:
        ramp, h = self.mode == "joint_velocity", self.dt
        q_ref, qd_cmd, qd_ref, peak = self._q_ref, self._qd_cmd, self._qd_ref, self._peak
        u = []
        for j, (q, qd, bias, (kp, kd, damp, gear, lo, hi, qlo, qhi)) in enumerate(
                zip(data.qpos.tolist(), data.qvel.tolist(), data.qfrc_bias.tolist(), self._rows)):
            r, v = q_ref[j], qd_cmd[j]
            if (r >= qhi and v > 0.0) or (r <= qlo and v < 0.0):
                v = 0.0  # a set-point at a limit, driven into it, stops there
            qd_ref[j] = v
            uj = (bias + damp * v + kp * (r - q) + kd * (v - qd)) / gear
            uj = lo if uj < lo else hi if uj > hi else uj
            if abs(uj) > peak[j]:
                peak[j] = abs(uj)
            u.append(uj)
            if ramp:  # the set-point of the next physics step
                r += v * h
                q_ref[j] = qlo if r < qlo else qhi if r > qhi else r
        return u


def check_action_mode(action_mode: str) -> str:
    return choice(action_mode, "action_mode", ACTION_MODES)
