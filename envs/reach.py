"""``mjmanip/Reach-v0``: any DH robot reaching Cartesian goals, from state observations.

The cheap environment for learning experiments: no cameras, one ``mj_step(nstep=frame_skip)`` per
step. Goals are the tool points of random joint configurations within the limits, so every goal
is reachable.

Observation (float64 Box): ``[qpos (n), qvel (n), tool position (3), goal (3), goal − tool (3)]``,
bounded: qpos by the joint limits ± 0.25 (an unlimited hinge observed wrapped into [−π, π)),
qvel clipped to ±100 (``envs.base.QVEL_BOUND``), positions by the base ± the chain's length.
Actions (float32 Box): ``action="torque"`` — the actuators' controls (for the CRS A465: motor
volts) within their ``ctrlrange``, or ±``torque_limit`` for unlimited ones; ``action="position"`` —
target joint positions within the joint limits, tracked by MuJoCo-side PD servos (critically
damped at ``servo_hz`` about the home configuration, force-limited at ``torque_limit``) with
gravity compensation (MuJoCo ``gravcomp``), as an industrial position-controlled arm behaves.
``normalize_action=True`` maps [−1, 1] onto either range (what SAC and PPO expect).
``action="joint_velocity"`` or ``"delta_q"`` — set-points in [−1, 1] (``max_joint_speed`` rad/s,
``max_delta_q`` rad per step) tracked at the physics rate by the robot's servo amplifier on the
motors (:mod:`mjmanip.envs.actuation`: a PD with the model's ``qfrc_bias`` fed forward, clipped to
the controls' range above; no MuJoCo ``gravcomp``). ``action_mode`` names the same choice as
VisualServo-v0 does (``"voltage"`` is ``"torque"``) and wins over ``action`` when given.
Reward: ``reward_mode="distance"`` (the default) −‖goal − tool‖ (m); ``"precision"``
−ln(1 + d/σ) / ln(1 + L/σ) ∈ [−1, 0] (d = ‖goal − tool‖, σ = ``precision_m``, default
``goal_tolerance``; L the diagonal of the workspace box, the largest d): every halving of d pays
alike, 2 cm → 1 cm as much as 40 cm → 20 cm (the log-distance cost of guided policy search, Levine
et al. 2016). ``terminated`` when within ``goal_tolerance`` (if ``terminate_on_success``);
truncation by the registered time limit.
"""
from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np

from mjmanip.model import robots
from mjmanip.model.dh import DHRobot
from mjmanip.util.checks import choice, number, vector
from mjmanip.util.compat import full_inertia

from .actuation import DEFAULT_MAX_DELTA_Q, DEFAULT_MAX_JOINT_SPEED, DEFAULT_SERVO_HZ, SETPOINT_MODES, JointServo
from .base import QVEL_BOUND, MjManipEnv, action_box, joint_bounds, workspace_bounds, wrap_hinges, wrapped_joints

__all__ = ["ReachEnv", "REWARD_MODES"]

REWARD_MODES = ("distance", "precision")


class ReachEnv(MjManipEnv):
    """Reach Cartesian goals with any :class:`~mjmanip.DHRobot` (see the module docstring).

    Parameters
    ----------
    robot : a :class:`~mjmanip.DHRobot`, a predefined robot's name or a robot file
        (:func:`mjmanip.model.robots.resolve`); default the CRS A465 at 9.81 m/s²
        (``"crs_a465_physical"``).
    action : ``"torque"``, ``"position"``, ``"joint_velocity"`` or ``"delta_q"``.
    action_mode : ``"voltage"`` (= ``"torque"``), ``"joint_velocity"`` or ``"delta_q"``; overrides ``action``.
    max_joint_speed, max_delta_q : the set-point modes' scales (rad/s; rad per step).
    frame_skip : physics steps per environment step (default 20: 0.02 s, as Gymnasium's Reacher-v5).
    torque_limit : per-joint torque bound for unlimited actuators and position servos, N·m (default:
        twice the largest gravity torque over random configurations plus the servo's torque at a
        0.5 rad error, ``M_ii(home)·(2π·servo_hz)²·0.5``).
    goal_tolerance : success radius, m.
    normalize_action : actions in [−1, 1], mapped linearly onto the range above.
    reward_mode : ``"distance"`` (default) or ``"precision"`` (the module docstring).
    precision_m : σ of the precision reward, m (> 0; default ``goal_tolerance``).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        robot: str | DHRobot | None = None,
        *,
        action: str = "torque",
        frame_skip: int = 20,
        torque_limit: float | np.ndarray | None = None,
        goal_tolerance: float = 0.01,
        terminate_on_success: bool = True,
        servo_hz: float = 2.0,
        normalize_action: bool = False,
        action_mode: str | None = None,
        max_joint_speed: float | np.ndarray = DEFAULT_MAX_JOINT_SPEED,
        max_delta_q: float | np.ndarray = DEFAULT_MAX_DELTA_Q,
        inner_servo_hz: float = DEFAULT_SERVO_HZ,
        reward_mode: str = "distance",
        precision_m: float | None = None,
    ) -> None:
        if action_mode is not None:
            if action_mode not in ("voltage", *SETPOINT_MODES):
                raise ValueError(f"action_mode must be 'voltage', 'joint_velocity' or 'delta_q', got {action_mode!r}")
            action = "torque" if action_mode == "voltage" else action_mode
        if action not in ("torque", "position", *SETPOINT_MODES):
            raise ValueError(f"action must be 'torque' or 'position', or a set-point mode ('joint_velocity', "
                             f"'delta_q'), got {action!r}")
        goal_tolerance = number(goal_tolerance, "goal_tolerance", positive=True, what="a positive distance in m")
        self.reward_mode = choice(reward_mode, "reward_mode", REWARD_MODES)
        self.precision_m = float(goal_tolerance if precision_m is None else
                                 number(precision_m, "precision_m", positive=True, what="a positive distance in m"))
        self.robot = robots.resolve("crs_a465_physical" if robot is None else robot)
        model = self.robot.to_model(scene=False, marker=False, gravcomp=(action == "position"))
        super().__init__(model, frame_skip=frame_skip)
        m, n = self.model, self.robot.n
        self._site = m.site("ee").id
        self.goal_tolerance = float(goal_tolerance)
        self.terminate_on_success = bool(terminate_on_success)
        self.action_mode = action
        self._torque_limit = self._torque_limits(torque_limit, servo_hz)
        lim = self.robot.qlim
        self._qlo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
        self._qhi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
        self._amp = None
        if action in ("torque", *SETPOINT_MODES):
            limited = m.actuator_ctrllimited.astype(bool)
            lo = np.where(limited, m.actuator_ctrlrange[:, 0], -self._torque_limit)
            hi = np.where(limited, m.actuator_ctrlrange[:, 1], self._torque_limit)
            if action != "torque":
                self._amp = JointServo(m, self.robot.qhome, lim, lo, hi, mode=action, max_joint_speed=max_joint_speed,
                                       max_delta_q=max_delta_q, servo_hz=inner_servo_hz)
                lo, hi = -np.ones(n), np.ones(n)
        else:
            self._make_position_servos(servo_hz)
            lo, hi = self._qlo, self._qhi
        self._act_lo, self._act_hi = np.asarray(lo, float), np.asarray(hi, float)
        self.normalize_action = bool(normalize_action)
        self.action_space = action_box(lo, hi, self.normalize_action or self._amp is not None)
        qlo, qhi = joint_bounds(self.robot)
        wlo, whi = workspace_bounds(self.robot)
        self.observation_space = gym.spaces.Box(
            np.concatenate([qlo, np.full(n, -QVEL_BOUND), wlo, wlo, wlo - whi]),
            np.concatenate([qhi, np.full(n, QVEL_BOUND), whi, whi, whi - wlo]), dtype=np.float64)
        self.goal = np.zeros(3)
        # the observation is assembled in one buffer through views made once (the step's hot path)
        self._obs = np.zeros(2 * n + 9)
        o = self._obs
        # views of the buffer: qpos (wrapped in place), [qpos, qvel, tip, goal] (one copy), goal − tip
        self._o_q, self._o_state, self._o_delta = o[:n], o[:2 * n + 6], o[2 * n + 6:]
        self._o_clip = np.zeros_like(o)
        self._wrap_idx = np.flatnonzero(wrapped_joints(self.robot))
        self._obs_lo, self._obs_hi = self.observation_space.low, self.observation_space.high
        self._log_reach = math.log1p(float(np.linalg.norm(whi - wlo)) / self.precision_m)  # the precision reward's −1
        self._tip = self.data.site_xpos[self._site]  # a view: always the current tool point

    # -- construction helpers ----------------------------------------------------------------------
    def _torque_limits(self, torque_limit, servo_hz: float) -> np.ndarray:
        n = self.robot.n
        if torque_limit is not None:
            lim = vector(torque_limit, "torque_limit", [(), (1,), n], positive=True,
                         what="positive and finite: a number or one per joint")
            return np.broadcast_to(lim, (n,)).copy()
        rng = np.random.default_rng(0)
        d = mujoco.MjData(self.model)
        worst = np.zeros(n)
        lim = self.robot.qlim
        lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
        hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
        gear = np.abs(self.model.actuator_gear[:, 0])
        for _ in range(64):
            d.qpos[:] = rng.uniform(lo, hi)
            mujoco.mj_forward(self.model, d)
            worst = np.maximum(worst, np.abs(d.qfrc_bias) / gear)
        d.qpos[:] = self.robot.qhome
        mujoco.mj_forward(self.model, d)
        servo = np.diag(full_inertia(self.model, d)) * (2 * np.pi * servo_hz) ** 2 * 0.5 / gear
        return 2.0 * worst + servo

    def _make_position_servos(self, servo_hz: float) -> None:
        """Turn each motor into a PD servo in the compiled model (kp, kv from M at home)."""
        m = self.model
        d = mujoco.MjData(m)
        d.qpos[:] = self.robot.qhome
        mujoco.mj_forward(m, d)
        inertia = np.diag(full_inertia(m, d))
        omega = 2 * np.pi * float(servo_hz)
        kp, kv = inertia * omega**2, 2.0 * inertia * omega
        torque = self._torque_limit * np.abs(m.actuator_gear[:, 0])
        m.actuator_gear[:, 0] = 1.0
        m.actuator_gaintype[:] = mujoco.mjtGain.mjGAIN_FIXED
        m.actuator_biastype[:] = mujoco.mjtBias.mjBIAS_AFFINE
        m.actuator_gainprm[:, 0] = kp
        m.actuator_biasprm[:, :3] = np.column_stack([np.zeros_like(kp), -kp, -kv])
        m.actuator_ctrllimited[:] = 1
        m.actuator_ctrlrange[:] = np.column_stack([self._qlo, self._qhi])
        m.actuator_forcelimited[:] = 1
        m.actuator_forcerange[:] = np.column_stack([-torque, torque])

    # -- hooks ---------------------------------------------------------------------------------------
    def _reset_task(self, options: dict) -> None:
        n = self.robot.n
        if "qpos" in options:
            q = np.asarray(options["qpos"], dtype=float)
            if q.shape != (n,) or not np.all(np.isfinite(q)):
                raise ValueError(f"options['qpos'] must be {n} finite joint positions, got {options['qpos']!r}")
            self.data.qpos[:] = q
        if self.action_mode == "position":
            self.data.ctrl[:] = self.data.qpos
        if self._amp is not None:
            self._amp.reset(self.data.qpos)
        if "goal" in options:
            g = np.asarray(options["goal"], dtype=float)
            if g.shape != (3,) or not np.all(np.isfinite(g)):
                raise ValueError(f"options['goal'] must be a finite 3-vector in m, got {options['goal']!r}")
            self.goal = g.copy()
        else:
            q_goal = self.np_random.uniform(self._qlo, self._qhi)
            self.goal = self.robot.fk(q_goal)[:3, 3]

    def _apply_action(self, action: np.ndarray) -> None:
        if self._amp is not None:
            self._amp.set_action(action)
            return
        if self.normalize_action:
            action = self._act_lo + (np.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (self._act_hi - self._act_lo)
        self.data.ctrl[:] = action  # MuJoCo clamps to ctrlrange

    @property
    def servo_amplifier(self):
        """The set-point modes' inner loop (:class:`mjmanip.envs.actuation.JointServo`), or None."""
        return self._amp

    def _simulate(self) -> None:
        if self._amp is None:
            super()._simulate()
            return
        self._stepper.run_inner(self.frame_skip, self._amp)  # the servo amplifier at the physics rate
        mujoco.mj_kinematics(self.model, self.data)

    def _observe(self) -> np.ndarray:
        d = self.data
        np.concatenate((d.qpos, d.qvel, self._tip, self.goal), out=self._o_state)  # one copy, not four
        if self._wrap_idx.size:
            wrap_hinges(self._o_q, self._wrap_idx)
        np.subtract(self.goal, self._tip, out=self._o_delta)
        # one clip to the observation space: the joint bounds, ±QVEL_BOUND, the workspace box
        return np.minimum(np.maximum(self._obs, self._obs_lo, out=self._o_clip), self._obs_hi)

    def _evaluate(self) -> tuple[float, bool, dict]:
        delta = self._o_delta
        dist = math.sqrt(delta @ delta)
        success = dist < self.goal_tolerance
        reward = -dist if self.reward_mode == "distance" else -math.log1p(dist / self.precision_m) / self._log_reach
        return reward, bool(success and self.terminate_on_success), {"distance": dist, "is_success": success}

    def _reset_info(self) -> dict:
        return {"distance": float(np.linalg.norm(self._obs[-3:])), "is_success": False}
