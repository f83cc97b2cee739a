"""Optimisers behind one ask/tell interface (pymoo's Problem / Algorithm split: the search loop
owns the evaluations, the optimiser only proposes and learns).

* :class:`EvoNormOptimizer` — the thesis' EvoNorm [D §3.2.2] (:class:`mjmanip.optim.evonorm.EvoNorm`);
* :class:`CMAESOptimizer` — CMA-ES (Hansen's ``cma``), in the box normalised to [0, 1]^d with its
  own bound handling.

Every co-design parameter is continuous; neither optimiser takes integer or categorical
parameters (a space with one is refused by :func:`make_optimizer`).
"""
from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from ..optim.evonorm import EvoNorm
from ..util.checks import choice, number

__all__ = ["Optimizer", "EvoNormOptimizer", "CMAESOptimizer", "make_optimizer", "OPTIMIZERS"]

OPTIMIZERS = ("evonorm", "cmaes")
#: What a non-finite fitness becomes for CMA-ES (which cannot rank inf or NaN): worse than any
#: finite score a candidate can get.
_WORST = 1e12


class Optimizer(Protocol):
    """The ask/tell interface of the co-design search."""

    name: str
    nfev: int
    best_x: np.ndarray | None
    best_f: float

    def ask(self) -> np.ndarray:
        """The next population, (pop, dim), inside the bounds."""

    def tell(self, X: np.ndarray, f: np.ndarray) -> None:
        """The fitness (lower is better) of the population just asked."""


class EvoNormOptimizer:
    """EvoNorm as an :class:`Optimizer` (its own ask/tell; elitist best-so-far). It selects the
    best quarter of a population, or two individuals where a quarter is fewer (small co-design
    populations)."""

    name = "evonorm"

    def __init__(self, bounds: np.ndarray, *, pop_size: int, seed: int, x0: np.ndarray | None = None) -> None:
        self._es = EvoNorm(bounds, pop_size=pop_size, seed=seed, x0=x0, generations=None,
                           select_frac=max(0.25, 2.0 / pop_size))

    @property
    def nfev(self) -> int:
        return self._es.nfev

    @property
    def best_x(self):
        return self._es.best_x

    @property
    def best_f(self) -> float:
        return float(self._es.best_f)

    def ask(self) -> np.ndarray:
        return self._es.ask()

    def tell(self, X, f) -> None:
        self._es.tell(X, f)


class CMAESOptimizer:
    """CMA-ES as an :class:`Optimizer`, on the box mapped to [0, 1]^d (so one step size suits
    every parameter) with ``cma``'s bound handling; started at the first seed (or the box centre)
    with σ0 = 0.3. Its normal deviates come from its own ``RandomState`` (seeded as ``cma`` seeds
    the global one), so a pickled optimiser continues exactly where it was."""

    name = "cmaes"

    def __init__(self, bounds: np.ndarray, *, pop_size: int, seed: int, x0: np.ndarray | None = None,
                 sigma0: float = 0.3) -> None:
        import cma

        b = np.asarray(bounds, float)
        self.lo, self.span = b[:, 0], b[:, 1] - b[:, 0]
        start = np.full(len(b), 0.5) if x0 is None else (np.atleast_2d(x0)[0] - self.lo) / self.span
        # its own generator (the stream cma's seed gives the global one: the same samples), so that
        # other code drawing from NumPy's global generator cannot change a search, and a pickled
        # optimiser (a co-design journal's generation) carries its generator
        opts = {"bounds": [0.0, 1.0], "popsize": int(pop_size), "seed": int(seed) + 1, "verbose": -9,
                "randn": np.random.RandomState(int(seed) + 1).randn}
        self._es = cma.CMAEvolutionStrategy(np.clip(start, 0.0, 1.0).tolist(), float(sigma0), opts)
        self._pending: list | None = None
        self.nfev = 0
        self.best_x, self.best_f = None, math.inf

    def ask(self) -> np.ndarray:
        self._pending = self._es.ask()
        return self.lo + np.clip(np.array(self._pending), 0.0, 1.0) * self.span

    def tell(self, X, f) -> None:
        if self._pending is None:
            raise ValueError("CMAESOptimizer.tell: call ask() first")
        f = np.asarray(f, float)
        fz = np.where(np.isfinite(f), f, _WORST)
        self._es.tell(self._pending, fz.tolist())
        self._pending = None
        self.nfev += len(fz)
        i = int(np.argmin(fz))
        if fz[i] < self.best_f:
            self.best_x, self.best_f = np.asarray(X, float)[i].copy(), float(fz[i])


def make_optimizer(name: str, bounds: np.ndarray, *, pop_size: int, seed: int, x0: np.ndarray | None = None,
                   integer: np.ndarray | None = None) -> Optimizer:
    """An optimiser by name (:data:`OPTIMIZERS`). ``integer`` marks integer parameters: refused,
    since neither optimiser handles them (the co-design space has none)."""
    choice(name, "optimizer", OPTIMIZERS)
    number(pop_size, "pop_size", integer=True, minimum=2)
    if integer is not None and np.any(integer):
        raise ValueError(f"optimizer {name!r}: integer parameters are not supported (parameters "
                         f"{np.flatnonzero(integer).tolist()} are marked integer); make them continuous or pin them")
    cls = EvoNormOptimizer if name == "evonorm" else CMAESOptimizer
    return cls(bounds, pop_size=pop_size, seed=seed, x0=x0)
