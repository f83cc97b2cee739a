"""The benchmark's controllers, all behind one interface: a policy with ``reset(obs)`` after
``env.reset`` and ``policy(obs) -> action`` (motor volts) before each ``env.step``, built by a
factory from a :class:`Context` (what the controller is allowed to know).

Built in:

* ``thesis-multirate`` — the thesis' observer-based sliding PID [V ch. 3], 22 frames/s cameras,
  1 kHz output with the encoder prediction (:class:`mjmanip.envs.policies.ThesisServo`);
* ``thesis-continuous`` — the same law continuous-equivalent: a frame and an update every 1 ms;
* ``ibvs-broyden`` — classic uncalibrated IBVS, Broyden image Jacobian, inner velocity loop
  (:class:`mjmanip.envs.ibvs.BroydenIBVS`);
* ``calibrated-reference`` — triangulation with the true cameras, IK, joint PD
  (:class:`mjmanip.envs.reference.CalibratedReference`): the upper bound.

Any other controller: ``register(name, factory)``, or :func:`from_callable` for a function of the
observation (e.g. a Stable-Baselines3 model's ``lambda obs: model.predict(obs, deterministic=True)[0]``).
Factories must be picklable (module-level functions) to run on worker processes or a dask cluster.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..control.gains import Gains
from ..model.dh import DHRobot
from ..vision.cameras import CameraRig

__all__ = ["Context", "CONTROLLERS", "register", "make_controller", "from_callable", "CONTROL_PERIOD",
           "camera_rate", "THREE_JOINTS"]

#: Controllers whose law needs exactly 3 joints (J is 3 × 3).
THREE_JOINTS = {"thesis-multirate", "thesis-continuous"}

#: Every built-in controller's control period (the thesis law's 1 kHz output), s.
CONTROL_PERIOD = 1e-3


@dataclass(frozen=True)
class Context:
    """What a controller is told: the robot as its model believes it (``model``: the kinematics
    family perturbs it), the true robot and cameras (for the calibrated reference only), the
    environment's control period, the thesis gains for this plant's loop (``None``: the thesis'
    own, [V Table 4.8]) and the per-joint factor of its motor terms relative to the CRS A465's
    (:class:`mjmanip.servobench.plant.Plant`), for controllers tuned on the CRS A465."""

    model: DHRobot
    true_robot: DHRobot
    true_rig: CameraRig
    control_period: float = CONTROL_PERIOD
    gains: Gains | None = None
    motor_scale: np.ndarray | None = None


def _thesis_multirate(ctx: Context):
    from ..envs.policies import ThesisServo

    p = ThesisServo(ctx.model, ctx.control_period, sampling="multirate", gains=ctx.gains)
    p.name = "thesis-multirate"
    return p


def _thesis_continuous(ctx: Context):
    from ..envs.policies import ThesisServo

    p = ThesisServo(ctx.model, ctx.control_period, sampling="continuous", gains=ctx.gains)
    p.name = "thesis-continuous"
    return p


def _ibvs(ctx: Context):
    from ..envs.ibvs import BroydenIBVS

    scale = 1.0 if ctx.motor_scale is None else np.asarray(ctx.motor_scale, float)
    # the inner velocity loop's gains scale with the motor terms (the CRS A465's: × 1)
    return BroydenIBVS(ctx.true_robot, ctx.control_period, kv=60.0 * scale, ki=600.0 * scale)  # motor constants only


def _reference(ctx: Context):
    from ..envs.reference import CalibratedReference

    return CalibratedReference(ctx.true_robot, ctx.true_rig, ctx.control_period)


CONTROLLERS: dict[str, Callable[[Context], object]] = {
    "thesis-multirate": _thesis_multirate,
    "thesis-continuous": _thesis_continuous,
    "ibvs-broyden": _ibvs,
    "calibrated-reference": _reference,
}


def camera_rate(controller: str, nominal_fps: float) -> float:
    """The camera frame rate a controller runs with: the continuous-equivalent law a frame every
    control period, the others the scenario's."""
    return 1.0 / CONTROL_PERIOD if controller == "thesis-continuous" else nominal_fps


def register(name: str, factory: Callable[[Context], object]) -> None:
    """Add a controller (``factory(context) -> policy``) under ``name``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"register: name must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise ValueError(f"register: factory must be callable (context -> policy), got {factory!r}")
    CONTROLLERS[name] = factory


def make_controller(name: str, ctx: Context):
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; available: {', '.join(CONTROLLERS)}") from None
    return factory(ctx)


class from_callable:  # noqa: N801  (reads as a function at the call site)
    """A policy from a function of the observation (no state to reset)."""

    def __init__(self, fn: Callable[[dict], np.ndarray], name: str = "user") -> None:
        self.fn, self.name = fn, name

    def reset(self, obs: dict) -> None:
        pass

    def __call__(self, obs: dict) -> np.ndarray:
        return np.asarray(self.fn(obs), dtype=float)
