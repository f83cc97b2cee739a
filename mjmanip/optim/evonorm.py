"""EvoNorm: an estimation-of-distribution evolutionary minimiser with box bounds [D §3.2.2, §3.3].

Each generation fits a per-parameter normal N(mu, sigma) to the best ``select_frac`` of the
population [D 3.2.2, 3.2.3] and draws every child, on a fair coin flip, around the selected mean or
around the best individual so far [D 3.2.2 step 5, §3.3.3], clipped or reflected into the box.
:func:`minimize` is the one-call form (an :class:`EvoNormResult`), :class:`EvoNorm` the ask/tell
form. Where it departs from the printed thesis (``sigma_mode``, the best individual's spread, exact
normal deviates, elitism): docs/evonorm.md.
"""
from __future__ import annotations

import math
import numbers
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..util.checks import choice, number

__all__ = ["EvoNorm", "EvoNormHistory", "EvoNormResult", "minimize"]

SIGMA_MODES = ("std", "thesis")
BOUNDARY_MODES = ("clip", "reflect")
ArrayLike = Any


@dataclass(frozen=True)
class EvoNormHistory:
    """Per-generation record; row ``g`` describes generation ``g`` (0-based).

    Attributes
    ----------
    best_f : (nit,) best-so-far fitness after the generation (never increases).
    mean_f : (nit,) mean fitness of the generation's evaluated individuals, over finite
        values only (``inf`` if none was finite).
    mu, sigma : (nit, dim) distribution fitted to the selection [D 3.2.2, 3.2.3]; the next
        generation is sampled from it.
    nfev : (nit,) cumulative number of evaluations after the generation.
    """

    best_f: np.ndarray
    mean_f: np.ndarray
    mu: np.ndarray
    sigma: np.ndarray
    nfev: np.ndarray


@dataclass(frozen=True)
class EvoNormResult:
    """Outcome of :func:`minimize`.

    Attributes
    ----------
    x : (dim,) best individual found.
    fun : its fitness.
    nfev : number of fitness evaluations.
    nit : number of generations completed (a budget-truncated last generation counts).
    history : :class:`EvoNormHistory`.
    stop_reason : ``"target"``, ``"max_evals"``, ``"generations"`` or ``"callback"``.
    message : human-readable form of ``stop_reason``.
    n_nonfinite : number of evaluations that returned NaN or +-inf (NaN is ranked as +inf).
    """

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    history: EvoNormHistory
    stop_reason: str
    message: str
    n_nonfinite: int


def _as_bounds(bounds: ArrayLike) -> np.ndarray:
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"bounds must be a sequence of (low, high) number pairs: {exc}") from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise ValueError(
            f"bounds must have shape (dim, 2) -- one (low, high) pair per parameter -- "
            f"got shape {b.shape}"
        )
    if not np.all(np.isfinite(b)):
        raise ValueError(f"bounds must be finite, got non-finite entries in rows "
                         f"{np.flatnonzero(~np.isfinite(b).all(axis=1)).tolist()}")
    bad = np.flatnonzero(b[:, 0] >= b[:, 1])
    if bad.size:
        raise ValueError(f"bounds need low < high in every row; rows {bad.tolist()} violate it "
                         f"({b[bad].tolist()})")
    return b


class EvoNorm:
    """Ask/tell EvoNorm optimiser over a box [D §3.2.2, §3.3].

    Parameters
    ----------
    bounds : sequence of (low, high) pairs, shape (dim, 2); finite, low < high.
    pop_size : individuals per generation (NTI, m in [D]); >= 2.
    select_frac : fraction of the population selected, in (0, 1]; the thesis uses 0.25
        [D §3.3.3]. ``floor(select_frac * pop_size)`` must be >= 2 so a spread exists.
    seed : int, ``numpy.random.Generator`` or None.
    x0 : (dim,) or (k, dim) individuals inserted into the initial population ("sembrado",
        [D §3.3.1]); k <= pop_size, inside the bounds.
    sigma_mode : ``"std"`` (default): standard deviation of the selection,
        sqrt(sum((PS - mu)^2) / n). ``"thesis"``: the printed form sqrt(sum((PS - mu)^2))
        [D 3.2.3], sqrt(n) times larger.
    boundary : ``"clip"`` (default) or ``"reflect"`` children back into the box.
    sigma_min : sigma floor relative to the bound width: every sigma is at least
        ``sigma_min * (high - low)``. It only prevents an exact collapse to 0 (identical
        children forever); it is not a restart or diversity mechanism.
    generations, max_evals, target : stopping criteria checked by :meth:`stop`; ``None``
        disables one. The run stops when ``best_f <= target``.

    Notes
    -----
    Generation 0 is uniform in the box [D §3.3.1]. After each :meth:`tell`, the pool made of
    the told individuals plus the elite (best-so-far, with its stored fitness) is ranked,
    the best ``n_select`` are kept, and per parameter

    * mu = mean of the selection  [D 3.2.2]
    * sigma = spread of the selection (``sigma_mode``)  [D 3.2.3]

    Each child of the next generation is then ``N(mu, sigma)`` or ``N(best_x, sigma)`` with
    probability 1/2 each [D 3.2.2 step 5, §3.3.3].

    NaN fitness values are ranked as +inf (worst) and counted in :attr:`n_nonfinite`
    together with +-inf values; the distribution is fitted to parameter vectors only, so it
    never becomes NaN.
    """

    def __init__(
        self,
        bounds: ArrayLike,
        *,
        pop_size: int = 50,
        select_frac: float = 0.25,
        seed: int | np.random.Generator | None = None,
        x0: ArrayLike | None = None,
        sigma_mode: str = "std",
        boundary: str = "clip",
        sigma_min: float = 1e-12,
        generations: int | None = 100,
        max_evals: int | None = None,
        target: float | None = None,
    ) -> None:
        self.bounds = _as_bounds(bounds)
        self.low, self.high = self.bounds[:, 0].copy(), self.bounds[:, 1].copy()
        self.dim = self.bounds.shape[0]
        self.pop_size = number(pop_size, "pop_size", integer=True, minimum=2)
        self.select_frac = number(select_frac, "select_frac", positive=True, maximum=1)
        self.n_select = int(math.floor(self.select_frac * self.pop_size + 1e-9))
        if self.n_select < 2:
            raise ValueError(
                f"pop_size * select_frac must select at least 2 individuals to estimate a "
                f"spread; pop_size={self.pop_size}, select_frac={self.select_frac} selects "
                f"{self.n_select} (need pop_size >= {math.ceil(2 / self.select_frac - 1e-9)})"
            )
        self.sigma_mode = choice(sigma_mode, "sigma_mode", SIGMA_MODES)
        self.boundary = choice(boundary, "boundary", BOUNDARY_MODES)
        self.sigma_min = number(sigma_min, "sigma_min", positive=True)
        self.generations = number(generations, "generations", integer=True, minimum=1, allow=(None,))
        self.max_evals = number(max_evals, "max_evals", integer=True, minimum=1, allow=(None,))
        if target is not None and (not isinstance(target, numbers.Real) or math.isnan(target)):
            raise ValueError(f"target must be a number or None, got {target!r}")
        self.target = None if target is None else float(target)
        self.rng = np.random.default_rng(seed)
        self._x0 = self._check_x0(x0)

        self.best_x: np.ndarray | None = None
        self.best_f: float = math.inf
        self.generation = 0
        self.nfev = 0
        self.n_nonfinite = 0
        self.mu: np.ndarray | None = None
        self.sigma: np.ndarray | None = None
        self._pending: np.ndarray | None = None
        self._hist: dict[str, list] = {k: [] for k in ("best_f", "mean_f", "mu", "sigma", "nfev")}

    def _check_x0(self, x0: ArrayLike | None) -> np.ndarray | None:
        if x0 is None:
            return None
        try:
            x = np.asarray(x0, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"x0 must be a numeric (dim,) or (k, dim) array: {exc}") from None
        if x.ndim == 1:
            x = x[None, :]
        if x.ndim != 2 or x.shape[1] != self.dim or x.shape[0] < 1:
            raise ValueError(f"x0 must have shape ({self.dim},) or (k, {self.dim}), "
                             f"got {np.shape(x0)}")
        if x.shape[0] > self.pop_size:
            raise ValueError(f"x0 has {x.shape[0]} individuals, more than pop_size={self.pop_size}")
        if not np.all(np.isfinite(x)):
            raise ValueError("x0 must be finite")
        outside = np.flatnonzero(((x < self.low) | (x > self.high)).any(axis=1))
        if outside.size:
            raise ValueError(f"x0 must lie within bounds [low, high]; individuals "
                             f"{outside.tolist()} are outside")
        return x

    def _to_box(self, X: np.ndarray) -> np.ndarray:
        if self.boundary == "clip":
            return np.clip(X, self.low, self.high)
        width = self.high - self.low
        y = np.mod(X - self.low, 2.0 * width)  # mirror with period 2*width
        return np.clip(self.low + np.where(y > width, 2.0 * width - y, y), self.low, self.high)

    def ask(self) -> np.ndarray:
        """Return the next population, shape ``(pop_size, dim)`` (a copy).

        Repeated calls without :meth:`tell` return the same population.
        """
        if self._pending is None:
            if self.mu is None:  # generation 0: uniform in the box [D §3.3.1]
                X = self.rng.uniform(self.low, self.high, size=(self.pop_size, self.dim))
                if self._x0 is not None:
                    X[: len(self._x0)] = self._x0  # seeding [D §3.3.1 "Sembrado"]
            else:  # [D 3.2.2 step 5]
                around_mean = self.rng.random(self.pop_size) < 0.5
                centres = np.where(around_mean[:, None], self.mu, self.best_x)
                X = self._to_box(centres + self.sigma * self.rng.standard_normal(centres.shape))
            self._pending = X
        return self._pending.copy()

    def tell(self, X: ArrayLike, f: ArrayLike) -> None:
        """Report fitness ``f`` (k,) of individuals ``X`` (k, dim), k >= 1 (lower is better).

        ``X`` is normally (a prefix of) the last :meth:`ask`; other individuals may be told
        too. NaN fitness is ranked as +inf.
        """
        X = np.array(X, dtype=float, ndmin=2)
        f = np.array(f, dtype=float, ndmin=1)
        if X.ndim != 2 or X.shape[1] != self.dim or X.shape[0] < 1:
            raise ValueError(f"X must have shape (k, {self.dim}) with k >= 1, got {X.shape}")
        if f.shape != (X.shape[0],):
            raise ValueError(f"f must have shape ({X.shape[0]},) to match X, got {f.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("X must be finite")
        finite = np.isfinite(f)
        self.n_nonfinite += int(np.count_nonzero(~finite))
        f = np.where(np.isnan(f), np.inf, f)
        self.nfev += len(f)

        if self.best_x is not None:  # elitism: the best-so-far joins the selection pool
            pool_X, pool_f = np.vstack([X, self.best_x]), np.append(f, self.best_f)
        else:
            pool_X, pool_f = X, f
        order = np.argsort(pool_f, kind="stable")
        if self.best_x is None or pool_f[order[0]] < self.best_f:
            self.best_x, self.best_f = pool_X[order[0]].copy(), float(pool_f[order[0]])

        sel = pool_X[order[: self.n_select]]
        self.mu = sel.mean(axis=0)  # [D 3.2.2]
        ss = np.sum((sel - self.mu) ** 2, axis=0)
        spread = np.sqrt(ss) if self.sigma_mode == "thesis" else np.sqrt(ss / len(sel))  # [D 3.2.3]
        self.sigma = np.maximum(spread, self.sigma_min * (self.high - self.low))

        self.generation += 1
        self._pending = None
        h = self._hist
        h["best_f"].append(self.best_f)
        h["mean_f"].append(float(f[finite].mean()) if finite.any() else math.inf)
        h["mu"].append(self.mu.copy())
        h["sigma"].append(self.sigma.copy())
        h["nfev"].append(self.nfev)

    def stop(self) -> str:
        """Name of the first stopping criterion met (``"target"``, ``"max_evals"``,
        ``"generations"``), or ``""`` (falsy) to continue."""
        if self.target is not None and self.best_f <= self.target:
            return "target"
        if self.max_evals is not None and self.nfev >= self.max_evals:
            return "max_evals"
        if self.generations is not None and self.generation >= self.generations:
            return "generations"
        return ""

    @property
    def history(self) -> EvoNormHistory:
        """Per-generation :class:`EvoNormHistory` so far."""
        h, d = self._hist, self.dim
        return EvoNormHistory(
            best_f=np.array(h["best_f"], dtype=float),
            mean_f=np.array(h["mean_f"], dtype=float),
            mu=np.array(h["mu"], dtype=float).reshape(-1, d),
            sigma=np.array(h["sigma"], dtype=float).reshape(-1, d),
            nfev=np.array(h["nfev"], dtype=int),
        )


def _evaluate(fun: Callable, X: np.ndarray, vectorized: bool, executor: Executor | None) -> np.ndarray:
    if vectorized:
        f = np.asarray(fun(X.copy()), dtype=float)
        if f.shape != (len(X),):
            raise ValueError(f"with vectorized=True, fun must return shape ({len(X)},) for a "
                             f"({len(X)}, {X.shape[1]}) input, got {f.shape}")
        return f
    rows = [x.copy() for x in X]
    values = list(executor.map(fun, rows)) if executor is not None else [fun(x) for x in rows]
    f = np.asarray(values, dtype=float)
    if f.shape != (len(X),):
        raise ValueError("fun must return one scalar per 1-D input vector "
                         "(use vectorized=True for a batch function)")
    return f


def minimize(
    fun: Callable[[np.ndarray], float],
    bounds: ArrayLike,
    *,
    pop_size: int = 50,
    select_frac: float = 0.25,
    generations: int | None = 100,
    max_evals: int | None = None,
    target: float | None = None,
    seed: int | np.random.Generator | None = None,
    x0: ArrayLike | None = None,
    sigma_mode: str = "std",
    boundary: str = "clip",
    sigma_min: float = 1e-12,
    vectorized: bool = False,
    executor: Executor | None = None,
    callback: Callable[[EvoNorm], bool | None] | None = None,
) -> EvoNormResult:
    """Minimise ``fun`` over the box ``bounds`` with EvoNorm [D §3.2.2, §3.3].

    Parameters
    ----------
    fun : objective. ``fun(x) -> float`` for a 1-D ``x`` of length dim, or, with
        ``vectorized=True``, ``fun(X) -> (pop,)`` for a ``(pop, dim)`` array.
    bounds : sequence of (low, high) pairs, shape (dim, 2); finite, low < high.
    pop_size, select_frac, seed, x0, sigma_mode, boundary, sigma_min :
        see :class:`EvoNorm`.
    generations : maximum number of generations (NTG in [D]); None = unlimited.
    max_evals : evaluation budget, respected exactly: the last generation is truncated to
        the remaining budget (its first individuals are evaluated). None = unlimited.
    target : stop as soon as the best fitness is ``<= target``.
    vectorized : evaluate a whole population per call.
    executor : a ``concurrent.futures.Executor``; ``fun`` is mapped over the population with
        ``executor.map`` (not combinable with ``vectorized``). Results do not depend on it.
    callback : ``callback(es)`` after every generation with the :class:`EvoNorm` state;
        returning True stops the run.

    Returns
    -------
    EvoNormResult

    Notes
    -----
    NaN fitness is ranked as +inf (worst) and counted in ``result.n_nonfinite``.
    With the same ``seed`` the plain, vectorized and executor paths return bit-identical
    results.
    """
    if not callable(fun):
        raise ValueError(f"fun must be callable, got {type(fun).__name__}")
    if executor is not None and vectorized:
        raise ValueError("executor and vectorized=True are mutually exclusive: pass one of them")
    if executor is not None and not isinstance(executor, Executor):
        raise ValueError(f"executor must be a concurrent.futures.Executor, got {type(executor).__name__}")
    if generations is None and max_evals is None:
        raise ValueError("generations and max_evals cannot both be None: the run would never end")
    es = EvoNorm(bounds, pop_size=pop_size, select_frac=select_frac, seed=seed, x0=x0,
                 sigma_mode=sigma_mode, boundary=boundary, sigma_min=sigma_min,
                 generations=generations, max_evals=max_evals, target=target)
    reason = ""
    while not (reason := es.stop()):
        X = es.ask()
        if es.max_evals is not None:
            X = X[: es.max_evals - es.nfev]
        es.tell(X, _evaluate(fun, X, vectorized, executor))
        if callback is not None and callback(es):
            reason = "callback"
            break
    messages = {
        "target": f"best fitness {es.best_f:.6g} <= target {es.target}",
        "max_evals": f"evaluation budget max_evals={es.max_evals} used",
        "generations": f"{es.generations} generations done",
        "callback": "stopped by callback",
    }
    assert es.best_x is not None
    return EvoNormResult(
        x=es.best_x.copy(), fun=es.best_f, nfev=es.nfev, nit=es.generation,
        history=es.history, stop_reason=reason, message=messages[reason],
        n_nonfinite=es.n_nonfinite,
    )
