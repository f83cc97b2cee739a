"""``mjmanip bench``: run the benchmarks that ship inside the package (:mod:`mjmanip.benchmarks`;
``scripts/bench_*.py`` are thin wrappers of the same modules), each in its own process.

``mjmanip bench all [--quick] [--json FILE]`` runs :mod:`mjmanip.benchmarks.all`: every benchmark's
headline rows in one process, each beside its anchor measured in the same run. A bare
``mjmanip bench`` runs nothing: it lists the benchmarks (as ``--list``) with a hint; name those to run."""
from __future__ import annotations

import argparse
import importlib.util
import pkgutil
import subprocess
import sys
import time

from .. import benchmarks as _benchmarks
from ..util.signals import EXIT_TERMINATED, Terminated, sigterm_as_interrupt
from .common import EXIT_INTERRUPTED, EXIT_USAGE, CliError, say_for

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
    json_file = args.json if isinstance(args.json, str) else None
    if json_file is not None:  # --json FILE: the result goes to the file, the human text to stdout
        args.json = False
    say = say_for(args)
    modules = available()
    if not modules:
        raise CliError("bench: no benchmarks found in mjmanip.benchmarks (is the package installed completely?)")
    if args.help:  # `bench NAME --help`: the benchmark's own options, from the benchmark itself
        bad = [n for n in args.names if n.replace("_", "-") not in modules]
        if bad:
            raise CliError(f"bench: unknown benchmark {bad[0]!r}; available: {', '.join(modules)}")
        if not args.names:
            args.print_help()
        for name in args.names:
            subprocess.run([sys.executable, "-m", modules[name.replace("_", "-")], "--help"], check=False)
        return {}
    if args.list or not args.names:  # a bare `mjmanip bench` lists (running every one takes long)
        for name, module in modules.items():
            say(f"{name}: python -m {module}")
        if not args.list:
            example = "vision" if "vision" in modules else next(iter(modules))
            say(f"\nno benchmark named, none run: name those to run (e.g. `mjmanip bench {example} --quick`), "
                "or `mjmanip bench all` for every headline row in one run")
        return {"benchmarks": dict(modules)}
    bad = [n for n in args.names if n.replace("_", "-") not in modules]  # servo_suite = servo-suite
    if bad:
        raise CliError(f"bench: unknown benchmark {bad[0]!r}; available: {', '.join(modules)}")
    names = [n.replace("_", "-") for n in args.names]
    results = {}
    for name in names:
        cmd = [sys.executable, "-m", modules[name], *args.extra]
        if args.quick and _takes_quick(modules[name]):
            cmd.append("--quick")
        if name == "all" and json_file is not None:
            cmd += ["--json", json_file]
        say(f"== bench {name}: {' '.join(cmd[1:])}")
        t0 = time.perf_counter()
        code = _run_child(cmd, stdout=sys.stderr if args.json else None)
        results[name] = {"exit_code": code, "wall_time_s": time.perf_counter() - t0, "command": cmd[1:]}
        say(f"== bench {name}: exit {code} in {results[name]['wall_time_s']:.1f} s")
    codes = {n: r["exit_code"] for n, r in results.items() if r["exit_code"]}
    if EXIT_TERMINATED in codes.values():
        raise Terminated
    if EXIT_INTERRUPTED in codes.values():
        raise KeyboardInterrupt
    if EXIT_USAGE in codes.values():  # the benchmark refused its options (its message is above)
        raise CliError(f"bench: {', '.join(n for n, c in codes.items() if c == EXIT_USAGE)}: bad options (see above)")
    if json_file is not None and "all" not in names:  # with `all`, FILE holds its rows
        from ..util.jsonio import write_json

        write_json(json_file, {"benchmarks": results})
    return {"benchmarks": results}


def _run_child(cmd: list[str], stdout=None) -> int:
    """Run a benchmark and return its exit status. Ctrl-C reaches the benchmark too (one process
    group): it is left to end cleanly — keep what it finished, print how to resume — and its status
    (130) is passed on; SIGTERM to this process is passed to it the same way."""
    proc = subprocess.Popen(cmd, stdout=stdout)
    with sigterm_as_interrupt():
        while True:
            try:
                return proc.wait()
            except Terminated:
                proc.terminate()  # the benchmark ends cleanly on SIGTERM, as on Ctrl-C
            except KeyboardInterrupt:
                pass  # the benchmark got the same Ctrl-C: wait for it to finish its partial output


def bench_outcome(result: dict) -> str | None:
    """Why a benchmark run is incomplete (exit status 3): a benchmark that ran and exited non-zero
    (e.g. the servo suite with no rows to report)."""
    failed = [f"{n} exited {r['exit_code']}" for n, r in (result.get("benchmarks") or {}).items()
              if isinstance(r, dict) and r.get("exit_code")]
    return ", ".join(failed) or None


def add_parser(sub) -> None:
    b = sub.add_parser("bench", add_help=False,
                       help="run the benchmarks that ship with the package (those named; none: list them)")
    b.add_argument("-h", "--help", action="store_true", help="show this help; with NAME, that benchmark's own options")
    b.add_argument("names", nargs="*", help="benchmarks to run (none: list them, as --list); `all`: "
                   "every headline row in one run; options a benchmark takes (e.g. servo-suite --out DIR) are "
                   "passed to it")
    b.add_argument("--list", action="store_true", help="list them")
    b.add_argument("--quick", action="store_true", help="pass --quick to the benchmarks that take it")
    b.add_argument("--extra", nargs=argparse.REMAINDER, default=[], help="further arguments for the benchmarks")
    b.add_argument("--json", nargs="?", const=True, default=False, metavar="FILE",
                   help="print the result as JSON on standard output; --json FILE writes it to FILE instead "
                   "(with `all`: the rows, {\"rows\": [{\"name\", \"value\", \"unit\", \"anchor\", "
                   "\"anchor_value\", \"ratio\"}, …]})")
    b.set_defaults(func=cmd_bench, print_help=b.print_help, outcome=bench_outcome)
