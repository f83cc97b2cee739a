"""Baseline policies for the Gymnasium environments (``mjmanip.envs.policies``).

:class:`ThesisServo` is the thesis' controller (:mod:`mjmanip.control`) acting on
``mjmanip/VisualServo-v0`` observations only: the latest frame's image coordinates and
visibility flags, how old that frame is, the joint encoders and the goal. It needs the robot's
geometric Jacobian and the assumed camera-one angle, as the thesis allows — no dynamic model, no
velocities, no calibration.

The environment's control period must match the sampling: ``continuous`` needs a camera frame
and a control update every physics step (``control_period = camera period = timestep``);
``multirate`` runs at the camera's 22 frames/s with a 1 kHz (or 200 Hz) control period. See
:func:`env_kwargs`.
"""
from __future__ import annotations

import numpy as np

from mjmanip.control.gains import THESIS_GAINS, Gains
from mjmanip.control.sampling import make_sampling
from mjmanip.control.servo_spec import ServoSpec, make_servo
from mjmanip.kinematics.site import SiteKinematics
from mjmanip.model.dh import DHRobot

from .base import wrapped_joints

__all__ = ["ThesisServo", "env_kwargs"]


def env_kwargs(sampling: str, timestep: float = 0.001, *, control_period: float | None = None) -> dict:
    """``gymnasium.make`` keywords of ``VisualServo-v0`` that match a sampling configuration."""
    if sampling == "continuous":
        return {"control_period": timestep, "camera_fps": 1.0 / timestep}
    if sampling == "multirate":
        return {"control_period": control_period or make_sampling("multirate").control_period,
                "camera_fps": 22.0}
    raise ValueError(f"sampling must be 'continuous' or 'multirate' (the configurations that converge), got {sampling!r}")


class ThesisServo:
    """The thesis controller as a policy over ``VisualServo-v0`` observations.

    Parameters
    ----------
    robot : the robot (its position Jacobian, 3 joints).
    control_period : the environment's step, s.
    sampling : ``"continuous"`` or ``"multirate"`` (see :func:`env_kwargs`).
    theta1_assumed : the controller's assumed roll of camera one, rad (the thesis: 0).
    gains, output : as :class:`~mjmanip.control.observer_pid.ObserverPID` (motor constants: the
        robot's own, :func:`mjmanip.control.laws.motor_constants`).

    Use ``policy.reset(obs)`` after ``env.reset`` and ``action = policy(obs)`` before each step.
    """

    def __init__(self, robot: DHRobot, control_period: float, *, sampling: str = "multirate",
                 theta1_assumed: float = 0.0, gains: Gains | None = None, output: str = "torque") -> None:
        if robot.n != 3:
            raise ValueError(f"ThesisServo: the thesis controller needs a 3-joint robot (J is 3x3), got {robot.n} joints")
        env_kwargs(sampling)  # validates the name
        self.robot = robot
        self._kinematics = SiteKinematics(robot)  # the policy's own model of the robot (mj_jacSite)
        self.dt = float(control_period)
        # stepped once per environment step: the sampling's clocks are the environment's
        spec = ServoSpec(robot, gains or THESIS_GAINS, make_sampling(sampling, camera_period=None, control_period=None),
                         theta1_assumed=theta1_assumed, output=output)
        self.servo = make_servo(spec, self.dt, kinematics=self._kinematics)
        self._t: float | None = None
        # the environment observes unlimited hinges wrapped into [−π, π): the encoders are unwrapped
        self._wrapped = wrapped_joints(robot)
        self._any_wrapped = bool(self._wrapped.any())
        self._q = np.zeros(robot.n)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric position Jacobian J(q) (3 × 3), from the policy's own MuJoCo model of the robot."""
        return self._kinematics.position_jacobian(q)

    @staticmethod
    def _frame(obs: dict) -> tuple[np.ndarray, np.ndarray]:
        vis = np.asarray(obs["visible"], dtype=bool)
        return np.asarray(obs["image_coords"][:3], dtype=float), np.array([vis[0], vis[0], vis[1]])

    def reset(self, obs: dict) -> None:
        """Start an episode from the reset observation (its frame is y(0), Table 4.7)."""
        y0, _ = self._frame(obs)
        self._q = np.asarray(obs["qpos"], dtype=float).copy()
        self.servo.reset(y0, np.asarray(obs["goal"], dtype=float), self._q.copy())
        self._t = None

    def _encoders(self, obs: dict) -> np.ndarray:
        q = np.array(obs["qpos"], dtype=float)
        w = self._wrapped
        if self._any_wrapped:  # continuous angle: the previous one plus the wrapped change
            q[w] = self._q[w] + (np.mod(q[w] - self._q[w] + np.pi, 2 * np.pi) - np.pi)
        self._q = q
        return q

    def __call__(self, obs: dict) -> np.ndarray:
        """The voltages for the next control period."""
        if self._t is None:  # the reset observation: the law was evaluated at t = 0 by reset()
            self._t = 0.0
            return self.servo.v.copy()
        self._t += self.dt
        fresh = float(obs["frame_age"][0]) < 0.5 * self.dt
        return self.servo.step(self._t, self._encoders(obs), self._frame(obs) if fresh else None).copy()
