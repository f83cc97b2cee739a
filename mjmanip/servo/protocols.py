"""What :class:`~mjmanip.servo.loop.ServoLoop` needs of its parts, as :class:`typing.Protocol` s:
a sensor, a servo, a goal schedule and an observer. The loop checks them when it is built (a missing member is
named) and then uses them as declared, without guessing.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from ..vision.features import ImageFeatures

__all__ = ["LoopSensor", "LoopServo", "LoopGoals", "LoopObserver", "check_part"]


@runtime_checkable
class LoopSensor(Protocol):
    """A camera measurement of the scene (:mod:`mjmanip.vision.sensors`): ``measure(data)`` gives
    the image coordinates ``y`` (m,) and per-coordinate visibility; ``measurement`` is
    ``"rendered"`` or ``"closed-form"`` (a closed-form sensor also gives the true image point,
    ``true_y(data)``, and a rendered one its frames, ``render(data)``)."""

    features: ImageFeatures
    measurement: str

    def measure(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]: ...


@runtime_checkable
class LoopServo(Protocol):
    """A controller on the loop's clock (:class:`~mjmanip.control.sampled.SampledServo`, or
    :class:`~mjmanip.servo.loop.ExternalControl` for an environment's actions). ``law`` is None
    when the controls come from outside; ``determined`` says whether the latest frame's visible
    coordinates determine the pose (a law that degrades to the visible features)."""

    law: object
    determined: bool
    frames: int
    updates: int
    lost_time: float
    v: np.ndarray

    def reset(self, y0, y_goal, q0, t0: float = 0.0) -> None: ...

    def frame_due(self, t: float) -> bool: ...

    def step(self, t: float, q, frame: tuple | None = None) -> np.ndarray: ...


@runtime_checkable
class LoopGoals(Protocol):
    """The goals a run pursues, in order (:class:`~mjmanip.servo.goals.GoalSchedule`): ``current``
    goal and its ``index`` (+ ``offset`` in the task), when it began (``t_start``), whether it moves on
    to the next goal when one is reached (``advance_goals``) and whether every goal is ``done``;
    ``update`` judges a frame (``"reached"``, ``"timeout"`` or None), ``next`` moves on."""

    current: object
    index: int
    offset: int
    t_start: float
    advance_goals: bool
    done: bool

    def begin(self, t: float) -> None: ...

    def update(self, t: float, frame_time: float, y, usable: bool, rotation=None, *, error=None): ...

    def next(self, t: float): ...

    def reached(self, t: float) -> bool: ...

    def steps_px(self, y_start) -> np.ndarray: ...

    def error(self, y, goal) -> float: ...


@runtime_checkable
class LoopObserver(Protocol):
    """Watches the loop without changing it (e.g. :class:`~mjmanip.servo.observers.VideoObserver`):
    ``start`` at the first frame, ``after_step`` after every control step; ``renders`` whether it
    renders the scene (the loop then keeps the cameras' poses current)."""

    renders: bool

    def start(self, loop, t0: float) -> None: ...

    def after_step(self, loop, t: float) -> None: ...


def _members(protocol: type) -> set[str]:
    return set(getattr(protocol, "__annotations__", {})) | {k for k, v in vars(protocol).items()
                                                            if callable(v) and not k.startswith("_")}


def check_part(part, protocol: type, what: str) -> None:
    """TypeError naming the members ``part`` lacks to be a ``protocol`` (``what``: its role)."""
    missing = sorted(m for m in _members(protocol) if not hasattr(part, m))
    if missing:
        raise TypeError(f"ServoLoop: the {what} ({type(part).__name__}) is not a {protocol.__name__}: "
                        f"it has no {', '.join(missing)}")
