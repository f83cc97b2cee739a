"""A calibrated reference for the eye-to-hand benchmark: it knows the true cameras and the
robot, so it does what the uncalibrated controllers cannot — triangulate, solve IK, servo the joints.

On ``VisualServo-v0`` observations: the goal's image point y_f is triangulated with the true
cameras (y1, y2 from camera one, y3 from camera two: three linear equations in the world point),
the robot's IK (:class:`mjmanip.kinematics.ik.IKSolver`, warm-started at the current encoders)
turns it into q_f, and a joint-space PD with gravity compensation from the robot's own MuJoCo model
tracks a minimum-jerk path from the start to q_f in ``move_s`` seconds. The images are used once,
for the goal; the measured image point never enters the loop. It is the upper bound that the
uncalibrated controllers are measured against: perturbations of the cameras or of the kinematics
the others do not know about do not reach it; noise, drops, latency and frame rate do not either,
since it does not look at the frames while it moves.
"""
from __future__ import annotations

import numpy as np
import mujoco

from mjmanip.control.laws import motor_constants
from mjmanip.kinematics.ik import IKSolver
from mjmanip.model.dh import DHRobot
from mjmanip.util.checks import number
from mjmanip.util.compat import full_inertia
from mjmanip.vision.cameras import CameraRig

__all__ = ["CalibratedReference", "triangulate"]


def triangulate(rig: CameraRig, y: np.ndarray) -> np.ndarray:
    """The world point whose image point (y1, y2, y3) [V 2.49] the rig sees: camera one's (u, v)
    and camera two's v, each a linear equation in the point (the pinhole's rows)."""
    y = np.asarray(y, float)
    rows = []
    for cam, coords in ((rig[0], ((0, y[0]), (1, y[1]))), (rig[1], ((1, y[2]),))):
        cal = cam.calibration()
        P = cal.P
        for axis, value in coords:
            w = value - 0.5  # OpenCV pixel coordinates (mjmanip.vision.calibration)
            rows.append(P[axis] - w * P[2])
    A = np.array(rows)
    x, *_ = np.linalg.lstsq(A[:, :3], -A[:, 3], rcond=None)
    return x


class CalibratedReference:
    """Triangulate the goal, IK, joint PD with gravity compensation (module docstring).

    Parameters
    ----------
    robot : the true robot.   rig : the true cameras.   control_period : the environment's step, s.
    move_s : duration of the minimum-jerk joint path.   bandwidth_hz : the PD's natural frequency
    (critically damped with the joint-space inertia at the start).
    """

    name = "calibrated-reference"

    def __init__(self, robot: DHRobot, rig: CameraRig, control_period: float, *, move_s: float = 1.5,
                 bandwidth_hz: float = 4.0) -> None:
        self.robot, self.rig = robot, rig
        self.dt = number(control_period, "control_period", positive=True)
        self.move_s = number(move_s, "move_s", positive=True)
        self.omega = 2 * np.pi * number(bandwidth_hz, "bandwidth_hz", positive=True)
        self.gear, self.vmax = motor_constants(robot)
        self.model = robot.to_model(scene=False, marker=False)
        self.data = mujoco.MjData(self.model)
        self.ik = IKSolver(robot)

    def reset(self, obs: dict) -> None:
        q0 = np.asarray(obs["qpos"], float)
        self.q0 = q0.copy()
        x_goal = triangulate(self.rig, obs["goal"])
        sol = self.ik.solve(x_goal, q0=q0, n_starts=8)
        self.q_goal = sol.q
        self.ik_error_m = float(sol.position_error)
        self.data.qpos[:] = q0
        mujoco.mj_forward(self.model, self.data)
        M = np.diag(full_inertia(self.model, self.data))
        D = np.array([l.damping for l in self.robot.links])
        self.kp = M * self.omega ** 2
        self.kd = np.maximum(2 * M * self.omega - D, 0.0)
        self.t = 0.0
        self.q_prev = q0.copy()

    def _path(self, t: float) -> np.ndarray:
        s = min(max(t / self.move_s, 0.0), 1.0)
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
        return self.q0 + blend * (self.q_goal - self.q0)

    def __call__(self, obs: dict) -> np.ndarray:
        q = np.asarray(obs["qpos"], float)
        qd = (q - self.q_prev) / self.dt
        self.q_prev = q.copy()
        self.t += self.dt
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        gravity = self.data.qfrc_bias.copy()  # at zero velocity: the gravity torques of the true model
        tau = self.kp * (self._path(self.t) - q) - self.kd * qd + gravity
        return np.clip(tau / self.gear, -self.vmax, self.vmax)
