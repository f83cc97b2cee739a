"""Tests for mjmanip.optim.evonorm (EvoNorm box-bounded minimiser)."""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

from mjmanip.optim.evonorm import EvoNorm, EvoNormResult, minimize


# --- standard test functions (batch form: (pop, dim) -> (pop,)) --------------------------------

def sphere(X):
    X = np.atleast_2d(X)
    return np.sum(X**2, axis=1)


def rosenbrock(X):
    X = np.atleast_2d(X)
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


def rastrigin(X):
    X = np.atleast_2d(X)
    return 10.0 * X.shape[1] + np.sum(X**2 - 10.0 * np.cos(2.0 * np.pi * X), axis=1)


def ackley(X):
    X = np.atleast_2d(X)
    d = X.shape[1]
    return (-20.0 * np.exp(-0.2 * np.sqrt(np.sum(X**2, axis=1) / d))
            - np.exp(np.sum(np.cos(2.0 * np.pi * X), axis=1) / d) + 20.0 + np.e)


def sphere1(x):
    """Scalar sphere: one 1-D vector -> float (module level so a process pool can pickle it)."""
    return float(np.sum(np.asarray(x) ** 2))


def _shifted(lo, hi):
    # Standard box moved by 30 % of its half-width, so the optimum is not at the box centre
    # (uniform initialisation + mean-based sampling is biased towards the centre).
    h = 0.5 * (hi - lo)
    return (lo + 0.3 * h, hi + 0.3 * h)


BOXES = {
    "sphere": _shifted(-5.12, 5.12),
    "rosenbrock": (-5.0, 10.0),
    "rastrigin": _shifted(-5.12, 5.12),
    "ackley": _shifted(-32.768, 32.768),
}
FUNCS = {"sphere": sphere, "rosenbrock": rosenbrock, "rastrigin": rastrigin, "ackley": ackley}

# Budgets and targets measured over 50-100 seeds (pop_size=200, sigma_mode="std", clip):
#   2-D, 6000 evals : worst sphere 1e-24, rosenbrock 2e-7, rastrigin 2e-8, ackley 2e-11.
#   10-D, 30000 evals: worst sphere 1e-22, ackley 9e-11; rosenbrock stalls in the curved valley at
#   f = 5.5..9.5 (median 6.9); rastrigin ends in a local minimum f = 2..21 (median 6) -- EvoNorm
#   does NOT reliably solve 10-D Rosenbrock or Rastrigin; the targets below test what it reaches
#   (uniform random search with the same budget: ~8000 and ~65).
CASES = [
    ("sphere", 2, 6000, 1e-20),
    ("rosenbrock", 2, 6000, 1e-5),
    ("rastrigin", 2, 6000, 1e-6),
    ("ackley", 2, 6000, 1e-8),
    ("sphere", 10, 30000, 1e-18),
    ("rosenbrock", 10, 30000, 12.0),
    ("rastrigin", 10, 30000, 30.0),
    ("ackley", 10, 30000, 1e-8),
]


@pytest.mark.parametrize("name,dim,budget,target", CASES)
def test_reaches_measured_target(name, dim, budget, target):
    for seed in range(5):
        res = minimize(FUNCS[name], [BOXES[name]] * dim, pop_size=200, generations=None,
                       max_evals=budget, seed=seed, vectorized=True)
        assert res.nfev == budget
        assert res.fun <= target, (name, dim, seed, res.fun)


# --- behaviour ------------------------------------------------------------------------------

BOX3 = [(-5.0, 10.0)] * 3


def _same(a: EvoNormResult, b: EvoNormResult) -> None:
    assert np.array_equal(a.x, b.x) and a.fun == b.fun
    assert (a.nfev, a.nit, a.stop_reason, a.n_nonfinite) == (b.nfev, b.nit, b.stop_reason, b.n_nonfinite)
    for field in ("best_f", "mean_f", "mu", "sigma", "nfev"):
        assert np.array_equal(getattr(a.history, field), getattr(b.history, field))


def test_result_fields_and_history_shapes():
    res = minimize(sphere1, BOX3, pop_size=20, generations=7, seed=0)
    assert res.x.shape == (3,) and isinstance(res.fun, float)
    assert res.fun == pytest.approx(sphere1(res.x), abs=0.0)
    assert (res.nit, res.nfev, res.stop_reason) == (7, 140, "generations")
    assert res.message and res.n_nonfinite == 0
    h = res.history
    assert h.best_f.shape == h.mean_f.shape == h.nfev.shape == (7,)
    assert h.mu.shape == h.sigma.shape == (7, 3)
    assert h.nfev.tolist() == [20 * (g + 1) for g in range(7)]
    assert np.all(h.sigma > 0)


@pytest.mark.parametrize("sigma_mode", ["std", "thesis"])
@pytest.mark.parametrize("boundary", ["clip", "reflect"])
def test_reproducible_bit_for_bit(sigma_mode, boundary):
    kw = dict(pop_size=20, generations=15, sigma_mode=sigma_mode, boundary=boundary)
    _same(minimize(sphere1, BOX3, seed=3, **kw), minimize(sphere1, BOX3, seed=3, **kw))
    _same(minimize(sphere1, BOX3, seed=3, **kw),
          minimize(sphere1, BOX3, seed=np.random.default_rng(3), **kw))
    assert not np.array_equal(minimize(sphere1, BOX3, seed=4, **kw).x,
                              minimize(sphere1, BOX3, seed=3, **kw).x)


def test_vectorized_and_executor_paths_match_plain():
    kw = dict(pop_size=16, generations=12, seed=11)
    plain = minimize(sphere1, BOX3, **kw)
    _same(plain, minimize(sphere, BOX3, vectorized=True, **kw))
    with ThreadPoolExecutor(max_workers=2) as ex:
        _same(plain, minimize(sphere1, BOX3, executor=ex, **kw))


def test_process_pool_executor():
    kw = dict(pop_size=8, generations=3, seed=2)
    with ProcessPoolExecutor(max_workers=2) as ex:
        _same(minimize(sphere1, BOX3, **kw), minimize(sphere1, BOX3, executor=ex, **kw))


def test_ask_tell_loop_matches_minimize():
    res = minimize(rosenbrock, BOX3, pop_size=20, generations=10, seed=5, vectorized=True)
    es = EvoNorm(BOX3, pop_size=20, seed=5, generations=10)
    while not es.stop():
        X = es.ask()
        assert X.shape == (20, 3)
        assert np.array_equal(X, es.ask())  # ask is idempotent until tell
        es.tell(X, rosenbrock(X))
    assert es.stop() == "generations" and es.generation == 10 and es.nfev == 200
    assert np.array_equal(es.best_x, res.x) and es.best_f == res.fun


def test_seeded_optimum_is_found_immediately_and_kept():
    opt = np.array([1.0, 1.0, 1.0])
    res = minimize(rosenbrock, BOX3, pop_size=20, generations=30, seed=0, x0=opt, vectorized=True)
    assert res.fun == 0.0 and np.array_equal(res.x, opt)
    assert np.all(res.history.best_f == 0.0)  # gen 0 already has it; elitism keeps it
    res = minimize(rosenbrock, BOX3, pop_size=20, generations=30, seed=0, x0=opt, target=0.0,
                   vectorized=True)
    assert (res.nit, res.nfev, res.stop_reason) == (1, 20, "target")


def test_x0_rows_are_in_initial_population():
    seeds = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    es = EvoNorm(BOX3, pop_size=10, seed=0, x0=seeds)
    X = es.ask()
    assert np.array_equal(X[:2], seeds)
    assert np.all((X >= -5.0) & (X <= 10.0))


def test_elitism_best_never_worsens():
    for mode in ("std", "thesis"):
        res = minimize(rastrigin, [BOXES["rastrigin"]] * 5, pop_size=20, generations=60, seed=1,
                       sigma_mode=mode, vectorized=True)
        assert np.all(np.diff(res.history.best_f) <= 0.0)
        assert res.history.best_f[-1] == res.fun == rastrigin(res.x)[0]


@pytest.mark.parametrize("boundary", ["clip", "reflect"])
@pytest.mark.parametrize("sigma_mode", ["std", "thesis"])
def test_bounds_always_respected(boundary, sigma_mode):
    box = np.array([(-1.0, 2.0), (0.0, 0.5), (-3.0, -2.0)])
    seen = []

    def far_optimum(X):  # pulls the search into the corner beyond (2, 0.5, -2)
        seen.append(X.copy())
        return np.sum((X - np.array([50.0, 50.0, 50.0])) ** 2, axis=1)

    res = minimize(far_optimum, box, pop_size=20, generations=40, seed=0, boundary=boundary,
                   sigma_mode=sigma_mode, vectorized=True)
    X = np.vstack(seen)
    assert np.all((X >= box[:, 0]) & (X <= box[:, 1]))
    if boundary == "clip":  # clipping puts the optimum exactly on the bound
        assert np.array_equal(res.x, box[:, 1])
    else:  # reflection only approaches it (and the std mode may stall short of it)
        assert np.allclose(res.x, box[:, 1], atol=0.05)


def test_reflect_does_not_pile_up_on_the_bound():
    box = [(0.0, 1.0)] * 2
    out = {}
    for boundary in ("clip", "reflect"):
        es = EvoNorm(box, pop_size=1000, seed=0, boundary=boundary)
        X0 = es.ask()
        es.tell(X0, -X0.sum(axis=1))  # selection near the upper corner, wide sigma
        X = es.ask()
        out[boundary] = np.mean(X == 1.0)
    assert out["clip"] > 0.05 and out["reflect"] == 0.0


def test_max_evals_respected_exactly():
    calls = []

    def f(x):
        calls.append(1)
        return sphere1(x)

    res = minimize(f, BOX3, pop_size=50, generations=None, max_evals=1234, seed=0)
    assert len(calls) == res.nfev == 1234
    assert res.nit == 25 and res.stop_reason == "max_evals"  # 24 full generations + 34 evals
    assert res.history.nfev[-1] == 1234
    # a budget smaller than one population: only the first individuals are evaluated
    res = minimize(sphere1, BOX3, pop_size=50, max_evals=7, seed=0)
    assert (res.nfev, res.nit) == (7, 1)
    # generations binds first
    res = minimize(sphere1, BOX3, pop_size=10, generations=3, max_evals=1000, seed=0)
    assert (res.nfev, res.stop_reason) == (30, "generations")


def test_target_stops_at_first_generation_reaching_it():
    res = minimize(sphere, BOX3, pop_size=20, generations=500, target=1e-3, seed=0,
                   vectorized=True)
    assert res.stop_reason == "target" and res.fun <= 1e-3
    assert res.history.best_f[-2] > 1e-3
    assert res.nit < 500


def test_callback_can_stop_and_sees_state():
    gens = []

    def cb(es):
        gens.append((es.generation, es.nfev, es.best_f))
        return es.generation == 4

    res = minimize(sphere1, BOX3, pop_size=10, generations=50, seed=0, callback=cb)
    assert res.stop_reason == "callback" and res.nit == 4
    assert [g[:2] for g in gens] == [(1, 10), (2, 20), (3, 30), (4, 40)]


def test_thesis_sigma_is_sqrt_n_times_std():
    rng = np.random.default_rng(0)
    X = rng.uniform(-5, 10, size=(40, 3))
    f = sphere(X)
    a = EvoNorm(BOX3, pop_size=40, seed=0, sigma_mode="std")
    b = EvoNorm(BOX3, pop_size=40, seed=0, sigma_mode="thesis")
    a.tell(X, f)
    b.tell(X, f)
    n = a.n_select
    assert n == 10
    sel = X[np.argsort(f)[:n]]
    assert np.allclose(a.mu, sel.mean(axis=0)) and np.array_equal(a.mu, b.mu)  # [D 3.2.2]
    assert np.allclose(a.sigma, sel.std(axis=0))
    assert np.allclose(b.sigma, math.sqrt(n) * sel.std(axis=0))  # [D 3.2.3] as printed


def test_sigma_floor_prevents_collapse():
    box = [(-1.0, 1.0), (0.0, 4.0)]
    es = EvoNorm(box, pop_size=8, seed=0, sigma_min=1e-6)
    X = np.tile([0.25, 1.0], (8, 1))  # identical individuals: zero spread
    es.tell(X, np.zeros(8))
    assert np.array_equal(es.sigma, 1e-6 * np.array([2.0, 4.0]))
    assert not np.all(es.ask() == X)


def test_nan_fitness_is_ranked_worst_and_counted():
    def half_nan(X):
        f = sphere(X)
        f[X[:, 0] < 0.5] = np.nan
        return f

    res = minimize(half_nan, BOX3, pop_size=20, generations=30, seed=0, vectorized=True)
    assert res.n_nonfinite > 0 and math.isfinite(res.fun)
    assert res.x[0] >= 0.5
    h = res.history
    assert np.all(np.isfinite(h.mu)) and np.all(np.isfinite(h.sigma)) and np.all(np.isfinite(h.mean_f))


def test_all_nan_fitness_keeps_distribution_finite():
    res = minimize(lambda x: float("nan"), BOX3, pop_size=10, generations=5, seed=0)
    assert res.fun == math.inf and res.n_nonfinite == res.nfev == 50
    assert np.all(np.isfinite(res.history.mu)) and np.all(np.isfinite(res.history.sigma))
    assert np.all(res.history.mean_f == math.inf)
    assert np.all((res.x >= -5.0) & (res.x <= 10.0))


# --- bad input ------------------------------------------------------------------------------

BAD = [
    (dict(bounds=[(1.0, 1.0)]), "bounds"),
    (dict(bounds=[(0.0, 1.0), (2.0, -2.0)]), "bounds"),
    (dict(bounds=[(0.0, np.inf)]), "bounds"),
    (dict(bounds=[(np.nan, 1.0)]), "bounds"),
    (dict(bounds=[0.0, 1.0]), "bounds"),
    (dict(bounds=[(0.0, 1.0, 2.0)]), "bounds"),
    (dict(bounds=[]), "bounds"),
    (dict(bounds=[(0.0, 1.0), (0.0,)]), "bounds"),
    (dict(bounds=[("a", "b")]), "bounds"),
    (dict(pop_size=1), "pop_size"),
    (dict(pop_size=7), "pop_size"),  # 25 % of 7 selects 1
    (dict(pop_size=10.0), "pop_size"),
    (dict(pop_size=True), "pop_size"),
    (dict(select_frac=0.0), "select_frac"),
    (dict(select_frac=1.5), "select_frac"),
    (dict(select_frac=float("nan")), "select_frac"),
    (dict(select_frac="0.5"), "select_frac"),
    (dict(sigma_mode="variance"), "sigma_mode"),
    (dict(boundary="wrap"), "boundary"),
    (dict(sigma_min=0.0), "sigma_min"),
    (dict(sigma_min=-1.0), "sigma_min"),
    (dict(x0=[0.5]), "x0"),
    (dict(x0=[[0.5, 0.5, 0.5]]), "x0"),
    (dict(x0=[0.5, 2.0]), "x0"),
    (dict(x0=[0.5, np.nan]), "x0"),
    (dict(x0=np.zeros((11, 2)) + 0.5), "x0"),
    (dict(generations=0), "generations"),
    (dict(max_evals=0), "max_evals"),
    (dict(target=float("nan")), "target"),
    (dict(generations=None, max_evals=None), "generations"),
    (dict(vectorized=True, executor="pool"), "executor"),
]


@pytest.mark.parametrize("kwargs,param", BAD, ids=[f"{p}-{i}" for i, (_, p) in enumerate(BAD)])
def test_bad_input_raises_valueerror_naming_parameter(kwargs, param):
    kw = dict(bounds=[(0.0, 1.0), (0.0, 1.0)], pop_size=10)
    kw.update(kwargs)
    bounds = kw.pop("bounds")
    with pytest.raises(ValueError, match=param):
        minimize(sphere1, bounds, **kw)


def test_bad_executor_and_fun():
    with pytest.raises(ValueError, match="executor"):
        minimize(sphere1, BOX3, executor=object())
    with pytest.raises(ValueError, match="fun"):
        minimize("sphere", BOX3)
    with pytest.raises(ValueError, match="fun"):
        minimize(lambda x: np.array([1.0, 2.0]), BOX3, pop_size=8)
    with pytest.raises(ValueError, match="vectorized"):
        minimize(lambda X: np.zeros(3), BOX3, pop_size=8, vectorized=True)


def test_tell_shape_errors():
    es = EvoNorm(BOX3, pop_size=8, seed=0)
    X = es.ask()
    with pytest.raises(ValueError, match="X"):
        es.tell(X[:, :2], np.zeros(8))
    with pytest.raises(ValueError, match="f"):
        es.tell(X, np.zeros(7))
