"""mjmanip: DH serial manipulators in MuJoCo — MJCF emission, two-camera visual servoing,
performance indices and EvoNorm morphology design.

Importing the package selects a headless OpenGL backend for MuJoCo (``MUJOCO_GL``) before mujoco
itself is imported (:mod:`mjmanip.vision.gl`), and registers the Gymnasium environments
``mjmanip/Reach-v0`` and ``mjmanip/VisualServo-v0`` (:mod:`mjmanip.envs`; Gymnasium 1.x style:
``gym.register_envs(mjmanip)`` beside ``import mjmanip``).

The subpackages, in the order data flows through them: :mod:`~mjmanip.model` →
:mod:`~mjmanip.kinematics` → :mod:`~mjmanip.vision` → :mod:`~mjmanip.control` →
:mod:`~mjmanip.servo` → :mod:`~mjmanip.envs`, :mod:`~mjmanip.design`, :mod:`~mjmanip.pipeline`,
:mod:`~mjmanip.cli` (docs/architecture.md).
"""
from __future__ import annotations

from .vision import gl as _gl  # noqa: F401  (first: must run before mujoco is imported anywhere)
from .envs import register_envs as _register_envs
from .model.dh import DHRobot, Link

__all__ = ["DHRobot", "Link", "__version__"]
__version__ = "0.1.0"

_register_envs()
