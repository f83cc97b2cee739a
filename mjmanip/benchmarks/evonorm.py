"""Benchmark EvoNorm against CMA-ES and uniform random search at equal evaluation budgets.

    python -m mjmanip.benchmarks.evonorm [--seeds 10] [--quick] [--doc docs/evonorm.md | --no-doc]

Sphere, Rosenbrock, Rastrigin and Ackley in 2-D and 10-D; EvoNorm (sigma_mode "std" and "thesis",
pop_size 50 and 200), CMA-ES with IPOP restarts (``cma``) and random search. The full run writes its
tables between the BENCH markers of ``--doc`` (default docs/evonorm.md of the source checkout; only
printed when there is none); ``--quick`` (3 seeds) only prints. Setup: docs/evonorm.md (*Benchmark*).
"""
from __future__ import annotations

import argparse
import re
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import mjmanip
from mjmanip.optim.evonorm import minimize


def sphere(X):
    return np.sum(X**2, axis=1)


def rosenbrock(X):
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


def rastrigin(X):
    return 10.0 * X.shape[1] + np.sum(X**2 - 10.0 * np.cos(2.0 * np.pi * X), axis=1)


def ackley(X):
    d = X.shape[1]
    return (-20.0 * np.exp(-0.2 * np.sqrt(np.sum(X**2, axis=1) / d))
            - np.exp(np.sum(np.cos(2.0 * np.pi * X), axis=1) / d) + 20.0 + np.e)


def _shifted(lo, hi):
    h = 0.5 * (hi - lo)
    return (lo + 0.3 * h, hi + 0.3 * h)


PROBLEMS = {  # name: (batch function, (low, high) per coordinate)
    "sphere": (sphere, _shifted(-5.12, 5.12)),
    "rosenbrock": (rosenbrock, (-5.0, 10.0)),
    "rastrigin": (rastrigin, _shifted(-5.12, 5.12)),
    "ackley": (ackley, _shifted(-32.768, 32.768)),
}
BUDGET = {2: 6000, 10: 30000}
TARGET = 1e-6  # success: f - f* <= TARGET


class Recorder:
    """Batch objective that records every value, to get best-so-far per evaluation."""

    def __init__(self, fun):
        self.fun, self.values = fun, []

    def __call__(self, X):
        f = self.fun(np.atleast_2d(np.asarray(X, dtype=float)))
        self.values.append(f)
        return f

    def trace(self):
        return np.minimum.accumulate(np.concatenate(self.values))


def run_evonorm(fun, lo, hi, dim, budget, seed, *, sigma_mode, pop_size):
    res = minimize(fun, [(lo, hi)] * dim, pop_size=pop_size, generations=None, max_evals=budget,
                   seed=seed, sigma_mode=sigma_mode, vectorized=True)
    return float(np.mean(res.history.sigma[-1]) / (hi - lo))


def run_cma(fun, lo, hi, dim, budget, seed):
    import cma

    rng = np.random.default_rng([seed, 2])
    popsize, evals = 4 + int(3 * np.log(dim)), 0
    while evals < budget:  # IPOP restarts
        opts = {"bounds": [lo, hi], "popsize": popsize, "seed": int(rng.integers(1, 2**31)),
                "verbose": -9, "verb_log": 0, "verb_disp": 0}
        es = cma.CMAEvolutionStrategy(rng.uniform(lo, hi, dim), 0.3 * (hi - lo), opts)
        while not es.stop() and evals < budget:
            X = np.array(es.ask())
            f = fun(X[: budget - evals])
            evals += len(f)
            if len(f) < len(X):
                break
            es.tell(list(X), list(f))
        popsize *= 2
    return None


def run_random(fun, lo, hi, dim, budget, seed):
    rng = np.random.default_rng([seed, 1])
    for start in range(0, budget, 5000):
        fun(rng.uniform(lo, hi, size=(min(5000, budget - start), dim)))
    return None


METHODS = {
    "EvoNorm std p50": lambda *a: run_evonorm(*a, sigma_mode="std", pop_size=50),
    "EvoNorm thesis p50": lambda *a: run_evonorm(*a, sigma_mode="thesis", pop_size=50),
    "EvoNorm std p200": lambda *a: run_evonorm(*a, sigma_mode="std", pop_size=200),
    "EvoNorm thesis p200": lambda *a: run_evonorm(*a, sigma_mode="thesis", pop_size=200),
    "CMA-ES (IPOP)": run_cma,
    "random search": run_random,
}


def fmt(v: float) -> str:
    return "0" if v == 0 else f"{v:.3g}" if 1e-3 <= abs(v) < 1e4 else f"{v:.1e}"


def bench(seeds: int):
    rows, spread, timing = [], [], {m: 0.0 for m in METHODS}
    for dim in (2, 10):
        for name, (fun, (lo, hi)) in PROBLEMS.items():
            budget = BUDGET[dim]
            for method, run in METHODS.items():
                finals, hits, sig = [], [], []
                for seed in range(seeds):
                    rec = Recorder(fun)
                    t0 = time.perf_counter()
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        s = run(rec, lo, hi, dim, budget, seed)
                    timing[method] += time.perf_counter() - t0
                    trace = rec.trace()
                    assert len(trace) == budget, (method, len(trace))
                    finals.append(trace[-1])
                    ok = np.flatnonzero(trace <= TARGET)
                    if ok.size:
                        hits.append(ok[0] + 1)
                    if s is not None:
                        sig.append(s)
                q25, q50, q75 = np.quantile(finals, [0.25, 0.5, 0.75])
                rows.append(f"| {name} | {dim} | {method} | {fmt(q50)} | {fmt(q25)} – {fmt(q75)} | "
                            f"{len(hits)}/{seeds} | {int(np.median(hits)) if hits else '—'} |")
                if sig:
                    spread.append((name, dim, method, float(np.median(sig))))
            print(f"  done {name} {dim}-D", file=sys.stderr, flush=True)
    return rows, spread, timing


def render(rows, spread, timing, seeds, wall) -> str:
    head = ("| function | dim | method | median best f | IQR (q25 – q75) | "
            f"success (f ≤ {TARGET:g}) | median evals to success |\n"
            "|---|---|---|---|---|---|---|")
    evo = [m for m in METHODS if m.startswith("EvoNorm")]
    sp = {(n, d, m): v for n, d, m, v in spread}
    shead = "| function | dim | " + " | ".join(evo) + " |\n|---|---|" + "---|" * len(evo)
    srows = [f"| {n} | {d} | " + " | ".join(fmt(sp[n, d, m]) for m in evo) + " |"
             for d in (2, 10) for n in PROBLEMS]
    times = ", ".join(f"{m} {t:.1f} s" for m, t in timing.items())
    return (
        f"Budgets: {BUDGET[2]} evaluations in 2-D, {BUDGET[10]} in 10-D; {seeds} seeds "
        f"(0..{seeds - 1}); f* = 0 everywhere. Wall time {wall:.0f} s ({times}).\n\n"
        f"{head}\n" + "\n".join(rows) + "\n\n"
        "Final EvoNorm spread, median over seeds of mean(sigma) / box width "
        "(the distribution the next generation would be sampled from):\n\n"
        f"{shead}\n" + "\n".join(srows) + "\n"
    )


def write_doc(path: Path, text: str) -> None:
    block = f"<!-- BENCH:BEGIN (generated by scripts/bench_evonorm.py) -->\n{text}<!-- BENCH:END -->"
    old = path.read_text() if path.exists() else "# EvoNorm benchmark\n\n<!-- BENCH:BEGIN -->\n<!-- BENCH:END -->\n"
    new, n = re.subn(r"<!-- BENCH:BEGIN.*?<!-- BENCH:END -->", lambda _: block, old, flags=re.S)
    if n != 1:
        raise SystemExit(f"{path}: expected exactly one BENCH:BEGIN/END marker pair, found {n}")
    path.write_text(new)


def checkout_doc() -> Path | None:
    """``docs/evonorm.md`` next to the imported package when it exists (a source checkout), else None."""
    path = Path(mjmanip.__file__).resolve().parents[1] / "docs" / "evonorm.md"
    return path if path.is_file() else None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=None, help="number of seeds (default 10; 3 with --quick)")
    p.add_argument("--quick", action="store_true", help="3 seeds, print only")
    p.add_argument("--doc", type=Path, default=None,
                   help="markdown file whose BENCH markers get the tables (default: docs/evonorm.md of the "
                        "source checkout, if the package is imported from one; otherwise only print)")
    p.add_argument("--no-doc", action="store_true", help="do not update the doc")
    args = p.parse_args(argv)
    seeds = args.seeds or (3 if args.quick else 10)
    t0 = time.perf_counter()
    rows, spread, timing = bench(seeds)
    text = render(rows, spread, timing, seeds, time.perf_counter() - t0)
    print(text)
    if not (args.quick or args.no_doc):
        doc = args.doc or checkout_doc()
        if doc is None:
            print("no docs/evonorm.md next to the package (not a source checkout): printed only; "
                  "give --doc FILE to write one", file=sys.stderr)
        else:
            write_doc(doc, text)
            print(f"wrote {doc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
