"""``mjmanip bench``: run the benchmarks that ship inside the package (:mod:`mjmanip.benchmarks`;
``scripts/bench_*.py`` are thin wrappers of the same modules), each in its own process."""
from __future__ import annotations

import argparse
import importlib.util
import pkgutil
import subprocess
import sys
import time

from .. import benchmarks as _benchmarks
from .common import CliError, add_json, say_for

__all__ = ["available", "add_parser", "cmd_bench"]

#: Modules of :mod:`mjmanip.benchmarks` that are helpers, not benchmarks.
_HELPERS = ("oracles", "common")


def available() -> dict[str, str]:
    """Benchmark name → module (``python -m`` runs it)."""
    names = sorted(m.name for m in pkgutil.iter_modules(_benchmarks.__path__)
                   if not m.name.startswith("_") and m.name not in _HELPERS)
    return {n.replace("_", "-"): f"mjmanip.benchmarks.{n}" for n in names}


def _takes_quick(module: str) -> bool:
    spec = importlib.util.find_spec(module)
    origin = getattr(spec, "origin", None)
    if not origin:
        return False
    with open(origin, encoding="utf-8") as fh:
        return "--quick" in fh.read()


def cmd_bench(args: argparse.Namespace) -> dict:
    say = say_for(args)
    modules = available()
    if not modules:
        raise CliError("bench: no benchmarks found in mjmanip.benchmarks (is the package installed completely?)")
    if args.list:
        for name, module in modules.items():
            say(f"{name}: python -m {module}")
        return {"benchmarks": dict(modules)}
    bad = [n for n in args.names if n.replace("_", "-") not in modules]  # servo_suite = servo-suite
    if bad:
        raise CliError(f"bench: unknown benchmark {bad[0]!r}; available: {', '.join(modules)}")
    names = [n.replace("_", "-") for n in args.names] or list(modules)
    results = {}
    for name in names:
        cmd = [sys.executable, "-m", modules[name], *args.extra]
        if args.quick and _takes_quick(modules[name]):
            cmd.append("--quick")
        say(f"== bench {name}: {' '.join(cmd[1:])}")
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, stdout=sys.stderr if args.json else None)
        results[name] = {"exit_code": proc.returncode, "wall_time_s": time.perf_counter() - t0, "command": cmd[1:]}
        say(f"== bench {name}: exit {proc.returncode} in {results[name]['wall_time_s']:.1f} s")
    if any(r["exit_code"] for r in results.values()):
        failed = [n for n, r in results.items() if r["exit_code"]]
        raise CliError(f"bench: {', '.join(failed)} failed (see above)")
    return {"benchmarks": results}


def add_parser(sub) -> None:
    b = sub.add_parser("bench", help="run the benchmarks that ship with the package (all, or those named)")
    b.add_argument("names", nargs="*", help="benchmarks to run, default all (see --list); options a benchmark "
                   "takes (e.g. servo-suite --out DIR) are passed to it")
    b.add_argument("--list", action="store_true", help="list them")
    b.add_argument("--quick", action="store_true", help="pass --quick to the benchmarks that take it")
    b.add_argument("--extra", nargs=argparse.REMAINDER, default=[], help="further arguments for the benchmarks")
    add_json(b)
    b.set_defaults(func=cmd_bench)
