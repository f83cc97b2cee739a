"""A robot's motors without a controller: constant or random controls through the servo loop's
physics step (:func:`mjmanip.servo.loop.step_physics`) — the demo's drop test and step response,
and MuJoCo Menagerie's model check."""
from __future__ import annotations

import mujoco
import numpy as np

from ..util.compat import warning_counts
from .physics import PhysicsStepper, SimulationDiverged, step_physics

__all__ = ["ModelCheck", "check_model", "run_controls"]


def _home(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key >= 0:
        mujoco.mj_resetDataKeyframe(model, data, key)
    return data


class ModelCheck(dict):
    """Result of :func:`check_model`: ``ok``, ``warnings`` (MuJoCo counters), ``nan``, ``steps``."""

    @property
    def ok(self) -> bool:
        return not self["warnings"] and not self["nan"]


def check_model(model: mujoco.MjModel, *, seconds: float = 1.0, seed: int = 0, torque_scale: float = 1.0) -> ModelCheck:
    """Menagerie-style check: step ``seconds`` under random controls; count warnings and NaN.

    Controls are drawn uniformly in each actuator's ``ctrlrange`` (new ones every 10 steps);
    unlimited actuators get ``±torque_scale``. The model starts from its ``home`` keyframe when it
    has one. A non-finite state or a MuJoCo instability reset ends the check (``nan`` / MuJoCo's
    warning counters say which).
    """
    rng = np.random.default_rng(seed)
    data = _home(model)
    lo = np.where(model.actuator_ctrllimited.astype(bool), model.actuator_ctrlrange[:, 0], -torque_scale)
    hi = np.where(model.actuator_ctrllimited.astype(bool), model.actuator_ctrlrange[:, 1], torque_scale)
    steps = int(round(seconds / model.opt.timestep))
    nan = False
    k = 0
    stepper = PhysicsStepper(model, data)
    for k in range(steps):
        if k % 10 == 0:
            data.ctrl[:] = rng.uniform(lo, hi)
        try:
            stepper()
        except SimulationDiverged:
            nan = not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
            break
    return ModelCheck(warnings=warning_counts(data), nan=nan, steps=k + 1)


def run_controls(model: mujoco.MjModel, seconds: float, controls: np.ndarray) -> dict:
    """Step ``seconds`` from the ``home`` keyframe under constant ``controls``; returns the final
    joint positions and the ``ee`` site's start and end. Raises
    :class:`~mjmanip.servo.loop.SimulationDiverged` if the simulation turns non-finite."""
    data = _home(model)
    data.ctrl[:] = controls
    sid = model.site("ee").id
    mujoco.mj_forward(model, data)
    start = data.site_xpos[sid].copy()
    n = int(round(seconds / model.opt.timestep))
    if n > 0:
        step_physics(model, data, n)
    mujoco.mj_kinematics(model, data)
    return {"voltages_v": np.asarray(controls, dtype=float).tolist(), "seconds": seconds,
            "q_final_rad": data.qpos.tolist(), "ee_start_m": start.tolist(), "ee_final_m": data.site_xpos[sid].tolist()}
