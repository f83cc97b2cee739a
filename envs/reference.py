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
since it does not look at the frames while it moves. Given the true cameras and robot it is the
benchmark's ``calibrated-oracle`` (no one has them); given cameras estimated by a calibration
before the episode's perturbation (:mod:`mjmanip.vision.calibrate`) and the robot as its model
believes it, the achievable ``estimated-calibration`` baseline (:mod:`mjmanip.servobench.controllers`).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import mujoco

from mjmanip.control.laws import motor_constants
from mjmanip.kinematics.ik import IKSolver
from mjmanip.model.dh import DHRobot
from mjmanip.util.checks import number
from mjmanip.util.compat import full_inertia
from mjmanip.vision.calibration import CameraCalibration
from mjmanip.vision.cameras import Camera, CameraRig

__all__ = ["CalibratedReference", "triangulate"]


def _undistorted(cal: CameraCalibration, w: np.ndarray) -> np.ndarray:
    """OpenCV pixel ``w`` with the calibration's lens distortion removed (the pinhole K's pixel)."""
    if not np.any(cal.dist):
        return w
    import cv2

    return cv2.undistortPoints(np.asarray(w, float).reshape(1, 1, 2), cal.K, cal.dist, P=cal.K).reshape(2)


def triangulate(rig: "CameraRig | Sequence[CameraCalibration]", y: np.ndarray) -> np.ndarray:
    """The world point whose image point (y1, y2, y3) [V 2.49] the rig sees: camera one's (u, v)
    and camera two's v, each a linear equation in the point (the pinhole's rows). ``rig``: the
    cameras, or OpenCV calibrations of them (e.g. estimated, :mod:`mjmanip.vision.calibrate`). A
    non-zero lens distortion is undone first; camera two's column, not part of y, is then taken from
    a first solution's image in it and the point solved again."""
    y = np.asarray(y, float)
    cals = [c.calibration() if isinstance(c, Camera) else c for c in (rig[0], rig[1])]
    u2 = cals[1].K[0, 2]
    for _ in range(2 if np.any(cals[0].dist) or np.any(cals[1].dist) else 1):
        rows = []
        for cal, w, axes in ((cals[0], np.array([y[0], y[1]]) - 0.5, (0, 1)),
                             (cals[1], np.array([u2, y[2] - 0.5]), (1,))):
            w = _undistorted(cal, w)  # OpenCV pixel coordinates (mjmanip.vision.calibration)
            P = cal.P
            for axis in axes:
                rows.append(P[axis] - w[axis] * P[2])
        A = np.array(rows)
        x, *_ = np.linalg.lstsq(A[:, :3], -A[:, 3], rcond=None)
        if np.any(cals[1].dist):  # camera two's (distorted) column of the first solution
            import cv2

            u2 = float(cv2.projectPoints(x.reshape(1, 3), cals[1].rvec, cals[1].t, cals[1].K, cals[1].dist)[0][0, 0, 0])
    return x


class CalibratedReference:
    """Triangulate the goal, IK, joint PD with gravity compensation (module docstring).

    Parameters
    ----------
    robot : the robot (the true one for the oracle).   rig : the cameras (the true ones for the
    oracle), or two OpenCV calibrations of them (an estimate: :func:`triangulate`).
    control_period : the environment's step, s.
    move_s : duration of the minimum-jerk joint path.   bandwidth_hz : the PD's natural frequency
    (critically damped with the joint-space inertia at the start).
    """

    name = "calibrated-oracle"

    def __init__(self, robot: DHRobot, rig: "CameraRig | Sequence[CameraCalibration]", control_period: float, *, move_s: float = 1.5,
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
