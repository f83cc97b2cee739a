"""A short MuJoCo base environment, in the shape of Gymnasium's ``MujocoEnv``.

One compiled model and one ``MjData`` per environment; ``reset`` is a template (seed the
generators, reset the physics to the ``home`` keyframe, let the subclass set up its task, then
observe) and ``step`` runs ``frame_skip`` physics steps in one ``mj_step(..., nstep)`` call
(:func:`mjmanip.servo.loop.step_physics`). The simulation never returns NaN silently: a non-finite
state, or MuJoCo resetting an unstable simulation, raises :class:`SimulationDiverged`.
"""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from mjmanip.servo.loop import SimulationDiverged, step_physics
from mjmanip.util.checks import number

__all__ = ["MjManipEnv", "SimulationDiverged"]


class MjManipEnv(gym.Env):
    """Base class: owns ``model``/``data`` and the reset/step skeleton.

    Subclasses implement :meth:`_reset_task` (sample goals, set the start state; may read
    ``options``), :meth:`_apply_action`, :meth:`_observe` and :meth:`_evaluate`
    (reward, terminated, info); an environment whose physics runs through the servo loop overrides
    :meth:`_simulate`.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, model: mujoco.MjModel, *, frame_skip: int) -> None:
        self.frame_skip = number(frame_skip, "frame_skip", whole=True, positive=True)
        self.model = model
        self.data = mujoco.MjData(model)
        self._home = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")

    @property
    def dt(self) -> float:
        """Simulated seconds per :meth:`step`."""
        return float(self.model.opt.timestep) * self.frame_skip

    # -- template ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.action_space.seed(int(self.np_random.integers(2**31)))
        if self._home >= 0:
            mujoco.mj_resetDataKeyframe(self.model, self.data, self._home)
        else:
            mujoco.mj_resetData(self.model, self.data)
        self._reset_task(dict(options or {}))
        mujoco.mj_forward(self.model, self.data)
        return self._observe(), self._reset_info()

    def step(self, action):
        self._apply_action(np.asarray(action, dtype=float))
        self._simulate()
        obs = self._observe()
        reward, terminated, info = self._evaluate()
        return obs, reward, terminated, self._truncated(), info

    def _simulate(self) -> None:
        """``frame_skip`` physics steps; positions of the new state (not the last step's)."""
        step_physics(self.model, self.data, self.frame_skip)
        mujoco.mj_kinematics(self.model, self.data)

    def _truncated(self) -> bool:
        return False

    def _check_action(self, action: np.ndarray) -> None:
        """A clear error for an action of the wrong shape or with NaN/inf."""
        if action.shape != self._action_shape or not math.isfinite(action.sum()):
            raise ValueError(f"action must be {self._action_shape[0]} finite values, got {action!r}")

    @property
    def _action_shape(self) -> tuple[int, ...]:
        return self.action_space.shape

    # -- hooks --------------------------------------------------------------------------------------
    def _reset_task(self, options: dict) -> None:
        raise NotImplementedError

    def _apply_action(self, action: np.ndarray) -> None:
        raise NotImplementedError

    def _observe(self):
        raise NotImplementedError

    def _evaluate(self) -> tuple[float, bool, dict]:
        raise NotImplementedError

    def _reset_info(self) -> dict:
        return {}
