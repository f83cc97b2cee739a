"""The controller's parameters: velocity field [V Table 4.6] and observer / controller gains
[V Table 4.8], as diagonal matrices of any size."""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from ..util.checks import number, vector

__all__ = ["Gains", "THESIS_GAINS", "THESIS_Y_INITIAL", "THESIS_Y_GOAL"]

#: Test one / two initial and goal image points, px [V §4.1].
THESIS_Y_INITIAL = (1226.0, 513.0, 513.0)
THESIS_Y_GOAL = (1850.0, 100.0, 200.0)

_DIAGONAL = ("lambda_y", "lambda_z", "k_gamma", "k_p", "k_beta")
_SCALAR = ("k_d", "k", "k0", "k1", "eps")


@dataclass(frozen=True)
class Gains:
    """Velocity-field parameters [V Table 4.6] and observer / controller gains [V Table 4.8].

    Diagonal matrices are given as a scalar (times I; stored as 3 equal entries, the thesis' size)
    or their diagonal entries; :meth:`diagonal` gives them for a law of any size. ``k_p`` acts in
    joint space (one entry per joint), the others in image space (one per image coordinate).

    Attributes
    ----------
    lambda_y, lambda_z : Λy, Λz, 1/s (30).
    k_gamma : Kγ (0.1).   k_p : Kp, N·s/px (0.025).   k_beta : Kβ (5.2).
    k_d : observer gain, 1/s (500).   k : decay of s_d, 1/s (0.1).
    k0 : px/s (0.1).   k1 : 1/s (2).   eps : ε, px (0.1).

    Raises
    ------
    ValueError : a gain is not positive and finite (the message names it).
    """

    lambda_y: tuple = 30.0
    lambda_z: tuple = 30.0
    k_gamma: tuple = 0.1
    k_p: tuple = 0.025
    k_beta: tuple = 5.2
    k_d: float = 500.0
    k: float = 0.1
    k0: float = 0.1
    k1: float = 2.0
    eps: float = 0.1

    def __post_init__(self) -> None:
        for name in _DIAGONAL:
            d = vector(getattr(self, name), name, [(), None], where="Gains", positive=True,
                       what="a positive finite scalar or a sequence of positive diagonal entries")
            object.__setattr__(self, name, tuple(float(v) for v in (np.full(3, d) if d.ndim == 0 else d)))
        for name in _SCALAR:
            object.__setattr__(self, name, number(getattr(self, name), name, where="Gains", positive=True))

    def diagonal(self, name: str, size: int) -> np.ndarray:
        """The diagonal of gain ``name`` for a law with ``size`` image coordinates (or joints, for
        ``k_p``): its entries if there are ``size`` of them, or the common value of equal entries."""
        if name not in _DIAGONAL:
            raise ValueError(f"Gains.diagonal: {name!r} is not a diagonal gain; those are {_DIAGONAL}")
        d = getattr(self, name)
        if len(d) == size:
            return np.array(d)
        if all(v == d[0] for v in d):
            return np.full(size, d[0])
        raise ValueError(f"Gains: {name} has {len(d)} different diagonal entries {d}, but the law needs {size} "
                         "(give a scalar or one entry per coordinate)")

    def scaled(self, **factors: float) -> "Gains":
        """A copy with some gains multiplied by factors, e.g. ``scaled(k_p=0.5)``."""
        changes = {}
        for name, f in factors.items():
            if name not in {fl.name for fl in fields(self)}:
                raise ValueError(f"Gains.scaled: unknown gain {name!r}")
            val = getattr(self, name)
            changes[name] = tuple(v * f for v in val) if isinstance(val, tuple) else val * f
        return replace(self, **changes)


THESIS_GAINS = Gains()
