"""A short MuJoCo base environment, in the shape of Gymnasium's ``MujocoEnv``.

One compiled model and one ``MjData`` per environment; ``reset`` is a template (seed the
generators, reset the physics to the ``home`` keyframe, let the subclass set up its task, then
observe) and ``step`` runs ``frame_skip`` physics steps in one ``mj_step(..., nstep)`` call
(:class:`mjmanip.servo.loop.PhysicsStepper`). The simulation never returns NaN silently: a non-finite
state, or MuJoCo resetting an unstable simulation, raises :class:`SimulationDiverged`.

``step`` is the hot path (about 8 µs of Python around the physics for ``Reach-v0`` on a warm
core): views and buffers are made once, in ``__init__``, and the action check is three builtins
(``sum``, ``min``, ``max``) over the values.
"""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from mjmanip.servo.loop import PhysicsStepper, SimulationDiverged
from mjmanip.util.checks import number

__all__ = ["MjManipEnv", "SimulationDiverged", "action_box", "joint_bounds", "observed_qpos", "wrapped_joints",
           "wrap_hinges", "workspace_bounds", "QVEL_BOUND"]

#: Observed joint speeds are clipped to ± this (rad/s, m/s for slides), so that the observation
#: space is finite: random bang-bang torques drive the CRS A465 to 31 rad/s in Reach-v0.
QVEL_BOUND = 100.0
#: Margin added to the joint limits in the observation space, rad or m: MuJoCo's limits are soft
#: constraints, so a joint can sit slightly past its range.
QPOS_MARGIN = 0.25


#: MuJoCo's mjMAXVAL: a control beyond it is "bad", zeroed with a warning.
_MJMAXVAL = 1e10


def action_box(lo: np.ndarray, hi: np.ndarray, normalize: bool) -> gym.spaces.Box:
    """float32 action space (Gymnasium's MuJoCo convention): [lo, hi], or [−1, 1] if ``normalize``."""
    if normalize:
        return gym.spaces.Box(-1.0, 1.0, shape=np.shape(lo), dtype=np.float32)
    return gym.spaces.Box(np.asarray(lo, np.float32), np.asarray(hi, np.float32), dtype=np.float32)


def wrapped_joints(robot) -> np.ndarray:
    """(n,) bool: the unlimited hinges, observed wrapped into [−π, π) (:func:`observed_qpos`)."""
    return ~np.isfinite(robot.qlim).all(axis=1) & np.array([l.is_revolute for l in robot.links])


def joint_bounds(robot) -> tuple[np.ndarray, np.ndarray]:
    """Observation bounds of qpos: the joint limits widened by :data:`QPOS_MARGIN`; [−π, π] for an
    unlimited hinge (observed wrapped, :func:`observed_qpos`); ±inf for an unlimited slide."""
    lim = robot.qlim
    free = wrapped_joints(robot)
    lo, hi = lim[:, 0] - QPOS_MARGIN, lim[:, 1] + QPOS_MARGIN
    lo[free], hi[free] = -np.pi, np.pi
    return lo, hi


def wrap_hinges(q: np.ndarray, idx: np.ndarray) -> None:
    """Wrap the joints ``idx`` (indices of :func:`wrapped_joints`) of ``q`` into [−π, π), in place."""
    if idx.size:
        q[idx] = np.mod(q[idx] + np.pi, 2 * np.pi) - np.pi


def observed_qpos(robot, qpos: np.ndarray, lo: np.ndarray, hi: np.ndarray, wrap: np.ndarray | None = None) -> np.ndarray:
    """qpos as observed: unlimited hinges wrapped into [−π, π) (the physics is 2π-periodic in
    them), then held within [lo, hi] (:func:`joint_bounds`; only a joint pushed far past a soft
    limit is clipped). ``wrap``: indices of :func:`wrapped_joints`, if the caller keeps them."""
    q = np.array(qpos, dtype=np.float64)
    wrap_hinges(q, np.flatnonzero(wrapped_joints(robot)) if wrap is None else wrap)
    return np.minimum(np.maximum(q, lo, out=q), hi, out=q)


def workspace_bounds(robot) -> tuple[np.ndarray, np.ndarray]:
    """A box around every point the tool can reach: the base origin ± the chain's length
    (Σ hypot(a, d) with a slide's largest |d|, plus the tool offset); ±inf with an unlimited slide."""
    total = 0.0
    for link in robot.links:
        if link.is_revolute:
            d = abs(link.d)
        elif link.qlim is None:
            return np.full(3, -np.inf), np.full(3, np.inf)
        else:
            d = max(abs(s * q + link.offset) for q in link.qlim for s in (1.0, -1.0))  # a flip negates q
        total += math.hypot(link.a, d)
    total += float(np.linalg.norm(robot.tool[:3, 3]))
    c = robot.base[:3, 3]
    return c - total, c + total


class MjManipEnv(gym.Env):
    """Base class: owns ``model``/``data`` and the reset/step skeleton.

    Subclasses implement :meth:`_reset_task` (sample goals, set the start state; may read
    ``options``), :meth:`_apply_action` (given the checked float64 action), :meth:`_observe` and
    :meth:`_evaluate`
    (reward, terminated, info); an environment whose physics runs through the servo loop overrides
    :meth:`_simulate`.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, model: mujoco.MjModel, *, frame_skip: int) -> None:
        self.frame_skip = number(frame_skip, "frame_skip", whole=True, positive=True)
        self.model = model
        self.data = mujoco.MjData(model)
        self._stepper = PhysicsStepper(model, self.data)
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
        self._apply_action(self._check_action(action))
        self._simulate()
        obs = self._observe()
        reward, terminated, info = self._evaluate()
        return obs, reward, terminated, self._truncated(), info

    def _simulate(self) -> None:
        """``frame_skip`` physics steps; positions of the new state (not the last step's)."""
        self._stepper(self.frame_skip)
        mujoco.mj_kinematics(self.model, self.data)

    def _truncated(self) -> bool:
        return False

    def _check_action(self, action) -> np.ndarray:
        """The action as float64, or a clear error for one of the wrong shape, with NaN/inf, or with
        a value past ±1e10 (MuJoCo would zero such a control with a warning)."""
        shape = self.action_space.shape
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be {shape[0]} finite numbers, got {action!r}") from None
        v = (a.tolist() if a.ndim == 1 else None) or [0.0]  # a wrong shape is refused below anyway
        total = sum(v)  # NaN if any value is NaN or infinite: then min and max are not looked at
        if a.shape != shape or not (total - total == 0.0 and -_MJMAXVAL <= min(v) and max(v) <= _MJMAXVAL):
            raise ValueError(f"action must be {shape[0]} finite values within ±{_MJMAXVAL:g} (MuJoCo zeroes larger "
                             f"controls), got {action!r}")
        return a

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
