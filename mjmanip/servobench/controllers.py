"""The benchmark's controllers, all behind one interface: a policy with ``reset(obs)`` after
``env.reset`` and ``policy(obs) -> action`` (motor volts) before each ``env.step``, built by a
factory from a :class:`Context` (what the controller is allowed to know).

Built in:

* ``thesis-multirate`` — the thesis' observer-based sliding PID [V ch. 3], 22 frames/s cameras,
  1 kHz output with the encoder prediction (:class:`mjmanip.envs.policies.ThesisServo`);
* ``thesis-continuous`` — the same law continuous-equivalent: a frame and an update every 1 ms;
* ``ibvs-broyden`` — classic uncalibrated IBVS, Broyden image Jacobian, inner velocity loop
  (:class:`mjmanip.envs.ibvs.BroydenIBVS`);
* ``ibvs-rls`` — the same IBVS with the robust estimator: recursive least squares with forgetting
  and a motion threshold (Piepmeier et al. 2004; :class:`mjmanip.envs.ibvs.RLSIBVS`), tuned once
  for every family;
* ``estimated-calibration`` — the same calibrated law with the cameras as a ChArUco calibration
  estimated them before the episode's perturbation (:func:`estimated_calibration`; a camera moved
  or rolled after calibrating, like a bumped camera, is not known to it) and the kinematics as its
  model believes them: the achievable calibrated baseline;
* ``calibrated-oracle`` — triangulation with the true cameras, IK, joint PD with the true robot
  (:class:`mjmanip.envs.reference.CalibratedReference`): an upper bound no real controller reaches
  (it knows the perturbed cameras exactly).

Any other controller, by name wherever a controller is named (:func:`mjmanip.servobench.runner.episodes_for`,
``mjmanip bench servo-suite --controllers``):

* ``"module:callable"`` (e.g. ``"mymodule:make"``, ``"package.sub:factory"``, ``"mymodule:Class.factory"``):
  ``callable`` is a factory like the built-in ones (``factory(context) -> policy``), imported by name
  in every process that runs an episode (:func:`resolve_controller`), so it works on worker
  processes and a dask cluster wherever the module is importable; nothing is pickled but the string;
* ``"learned:PATH"``: a trained policy's ``.npz`` (:class:`mjmanip.envs.learned.MLPPolicy`, NumPy
  only, no torch), run at its training control period (:class:`mjmanip.envs.learned.HeldPolicy`)
  in an environment built with the action keywords it was trained with (the factory's
  ``env_kwargs``, which :func:`mjmanip.servobench.runner.run_episode` passes on: e.g.
  ``action_mode="joint_velocity"``);
* ``register(name, factory)``: this process only (a worker process or a dask worker sees the name
  only if it imports the code that registers it; a command line never does).

The rows of the table name a controller by that string — the registered name or the
``module:callable`` spec as given — never by a ``name`` attribute of its policy.
:func:`from_callable` makes a policy of a function of the observation (e.g. a Stable-Baselines3
model's ``lambda obs: model.predict(obs, deterministic=True)[0]``).
"""
from __future__ import annotations

import importlib
import keyword
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..control.gains import Gains
from ..model.dh import DHRobot
from ..vision.cameras import CameraRig

__all__ = ["Context", "CONTROLLERS", "register", "make_controller", "resolve_controller", "ControllerSpecError",
           "from_callable", "CONTROL_PERIOD", "camera_rate", "THREE_JOINTS", "estimated_calibration",
           "CALIBRATION_POSES", "CALIBRATION_NOISE_PX"]

#: Controllers whose law needs exactly 3 joints (J is 3 × 3).
THREE_JOINTS = {"thesis-multirate", "thesis-continuous"}

#: Every built-in controller's control period (the thesis law's 1 kHz output), s.
CONTROL_PERIOD = 1e-3


@dataclass(frozen=True)
class Context:
    """What a controller is told: the robot as its model believes it (``model``: the kinematics
    family perturbs it), the true robot and cameras (for the calibrated oracle only), the
    environment's control period, the thesis gains for this plant's loop (``None``: the thesis'
    own, [V Table 4.8]), the per-joint factor of its motor terms relative to the CRS A465's
    (:class:`mjmanip.servobench.plant.SuitePlant`), for controllers tuned on the CRS A465, and the
    nominal rig — the cameras before the episode's perturbation, what a calibration done before
    the episode sees (``None``: the true rig)."""

    model: DHRobot
    true_robot: DHRobot
    true_rig: CameraRig
    control_period: float = CONTROL_PERIOD
    gains: Gains | None = None
    motor_scale: np.ndarray | None = None
    nominal_rig: CameraRig | None = None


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


def _ibvs_rls(ctx: Context):
    from ..envs.ibvs import RLSIBVS

    scale = 1.0 if ctx.motor_scale is None else np.asarray(ctx.motor_scale, float)
    return RLSIBVS(ctx.true_robot, ctx.control_period, kv=60.0 * scale, ki=600.0 * scale)  # motor constants only


def _oracle(ctx: Context):
    from ..envs.reference import CalibratedReference

    return CalibratedReference(ctx.true_robot, ctx.true_rig, ctx.control_period)


#: The benchmark's calibration: board poses per camera, and the Gaussian σ on the closed-form
#: corners — the RMS residual of OpenCV's ChArUco corners on the rendered thesis-resolution
#: boards, 0.05–0.07 px (docs/calibration.md; ``mjmanip calibrate`` renders them).
CALIBRATION_POSES = 40
CALIBRATION_NOISE_PX = 0.06
_CALIBRATIONS: dict = {}


def estimated_calibration(rig: CameraRig) -> tuple:
    """The OpenCV calibrations (:class:`mjmanip.vision.calibration.CameraCalibration`) of ``rig``'s
    cameras, estimated by :func:`mjmanip.vision.calibrate.calibrate_rig` from
    :data:`CALIBRATION_POSES` ChArUco views per camera whose corners are the closed-form projection
    plus Gaussian noise :data:`CALIBRATION_NOISE_PX` (the rendered detection's residual: errors of
    the size of the rendered calibration's, docs/calibration.md; no rendering per episode), seed 0:
    the same estimate in every episode and process. Cached per rig."""
    key = tuple((c.name, *c.position, *c.rotation.ravel(), c.focal_length, c.pixel_density, *c.resolution,
                 *c.principal_point) for c in rig)
    if key not in _CALIBRATIONS:
        from ..vision.calibrate import calibrate_rig

        est = calibrate_rig(rig, poses=CALIBRATION_POSES, source="closed-form", noise_px=CALIBRATION_NOISE_PX, seed=0)
        _CALIBRATIONS[key] = tuple(e.calibration for e in est.values())
    return _CALIBRATIONS[key]


def _estimated(ctx: Context):
    from ..envs.reference import CalibratedReference

    rig = ctx.true_rig if ctx.nominal_rig is None else ctx.nominal_rig
    p = CalibratedReference(ctx.model, estimated_calibration(rig), ctx.control_period)
    p.name = "estimated-calibration"
    return p


CONTROLLERS: dict[str, Callable[[Context], object]] = {
    "thesis-multirate": _thesis_multirate,
    "thesis-continuous": _thesis_continuous,
    "ibvs-broyden": _ibvs,
    "ibvs-rls": _ibvs_rls,
    "estimated-calibration": _estimated,
    "calibrated-oracle": _oracle,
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


class ControllerSpecError(ValueError):
    """A controller name that is neither a built-in (or registered) name nor an importable
    ``module:callable`` factory; the message names the spec and what is wrong with it."""


def _dotted(text: str) -> bool:
    return bool(text) and all(p.isidentifier() and not keyword.iskeyword(p) for p in text.split("."))


def resolve_controller(name: str) -> Callable[[Context], object]:
    """The factory of the controller ``name``: a built-in or :func:`register`-ed name, or
    ``"module:callable"`` — ``module`` imported (:func:`importlib.import_module`, from ``sys.path``),
    ``callable`` (dotted: attributes of attributes) taken from it. Raises
    :class:`ControllerSpecError` saying what is wrong: not a known name nor ``module:callable``,
    the module not found or failing to import, the attribute missing, or not callable."""
    if not isinstance(name, str):
        raise ControllerSpecError(f"a controller is named by a string (a built-in name or module:callable), "
                                  f"got {name!r}")
    factory = CONTROLLERS.get(name)
    if factory is not None:
        return factory
    if name.startswith("learned:"):
        return _learned_factory(name[len("learned:"):])
    if ":" not in name:
        module_name, dot, attr = name.rpartition(".")
        hint = f"; did you mean {module_name + ':' + attr!r}?" if dot and _dotted(module_name) and _dotted(attr) else ""
        raise ControllerSpecError(
            f"unknown controller {name!r}: neither a built-in controller ({', '.join(CONTROLLERS)}) nor "
            f"module:callable (a controller factory importable by name, e.g. mymodule:make or package.sub:factory)"
            + hint)
    module_name, _, attr = name.partition(":")
    if not (_dotted(module_name) and _dotted(attr)):
        raise ControllerSpecError(f"controller {name!r}: expected module:callable, a dotted module name and a "
                                  "callable in it, e.g. mymodule:make or package.sub:factory")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        missing = exc.name or ""
        if missing and (module_name == missing or module_name.startswith(missing + ".")):
            raise ControllerSpecError(
                f"controller {name!r}: no module named {missing!r} (the module must be importable where the "
                "episodes run: from the current directory, an installed package or PYTHONPATH)") from None
        raise ControllerSpecError(f"controller {name!r}: importing module {module_name!r} failed: "
                                  f"{type(exc).__name__}: {exc}") from exc
    except Exception as exc:  # noqa: BLE001  (whatever the user's module raises on import)
        raise ControllerSpecError(f"controller {name!r}: importing module {module_name!r} failed: "
                                  f"{type(exc).__name__}: {exc}") from exc
    obj, path = module, module_name
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            what = f"module {path!r}" if obj is module else repr(path)
            raise ControllerSpecError(f"controller {name!r}: {what} has no attribute {part!r}") from None
        path = f"{path}.{part}"
    if not callable(obj):
        raise ControllerSpecError(f"controller {name!r}: {path} is not callable (type {type(obj).__name__}); "
                                  "expected a controller factory, context -> policy with reset(obs) and __call__(obs)")
    return obj


class _LearnedFactory:
    """The factory of ``learned:PATH``: the policy file read once; ``env_kwargs`` — the action
    keywords of the environment it was trained with — for the episode's environment."""

    def __init__(self, path: str) -> None:
        from ..envs.learned import MLPPolicy

        self.path = path
        self.policy = MLPPolicy.load(path)
        self.env_kwargs = self.policy.env_kwargs

    def __call__(self, ctx: Context):
        from ..envs.learned import HeldPolicy

        return HeldPolicy(self.policy, ctx.control_period)


def _learned_factory(path: str) -> _LearnedFactory:
    try:
        return _LearnedFactory(path)
    except FileNotFoundError:
        raise ControllerSpecError(f"controller 'learned:{path}': no such policy file") from None
    except Exception as exc:  # noqa: BLE001  (a file that is not a policy .npz)
        raise ControllerSpecError(f"controller 'learned:{path}': not a policy .npz "
                                  f"(mjmanip.envs.learned): {type(exc).__name__}: {exc}") from exc


def make_controller(name: str, ctx: Context):
    """The policy of the controller ``name`` (:func:`resolve_controller`) for ``ctx``."""
    return resolve_controller(name)(ctx)


class from_callable:  # noqa: N801  (reads as a function at the call site)
    """A policy from a function of the observation (no state to reset)."""

    def __init__(self, fn: Callable[[dict], np.ndarray], name: str = "user") -> None:
        self.fn, self.name = fn, name

    def reset(self, obs: dict) -> None:
        pass

    def __call__(self, obs: dict) -> np.ndarray:
        return np.asarray(self.fn(obs), dtype=float)
