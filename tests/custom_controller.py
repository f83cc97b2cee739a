"""A user's controller in a module of its own, for ``--controllers tests.custom_controller:make``
(tests/test_servobench_custom.py): the factory is imported by name in every worker process."""
from __future__ import annotations

import numpy as np

#: Not a factory: ``tests.custom_controller:NOT_CALLABLE`` is refused.
NOT_CALLABLE = 3


class ZeroVolts:
    """Zero volts on every motor (the arm sags until the marker leaves a camera: a safe stop).
    Its ``name`` is not what the table shows: rows are named by the spec."""

    name = "zero-volts"

    def __init__(self, n: int) -> None:
        self.n = n
        self.resets = 0

    def reset(self, obs: dict) -> None:
        self.resets += 1

    def __call__(self, obs: dict) -> np.ndarray:
        return np.zeros(self.n)


def make(ctx):
    """The factory: ``ctx`` is a :class:`mjmanip.servobench.Context`."""
    return ZeroVolts(ctx.model.n)


class Factories:
    """A dotted callable: ``tests.custom_controller:Factories.zero``."""

    @staticmethod
    def zero(ctx):
        return ZeroVolts(ctx.model.n)


def broken(ctx):
    """A factory that fails: a safe stop (controller_error), not a crash of the suite."""
    raise RuntimeError("this factory is broken")


def reference(ctx):
    """The calibrated reference under a spec of its own (a user's wrapper of a built-in law)."""
    from mjmanip.envs.reference import CalibratedReference

    return CalibratedReference(ctx.true_robot, ctx.true_rig, ctx.control_period)
