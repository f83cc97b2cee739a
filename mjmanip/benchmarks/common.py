"""What the long benchmarks share: the options a run was started with (``--resume DIR`` alone takes
them), its journal, its units run through the journal (:func:`run_journaled`), and the working
directory on ``sys.path`` for module controllers."""
from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Callable

from mjmanip.util.jsonio import read_json
from mjmanip.util.journal import RunJournal
from mjmanip.util.parallel import executor_for, run_units
from mjmanip.util.progress import advance, progress_bar
from mjmanip.util.signals import interrupt_status, sigterm_as_interrupt

__all__ = ["run_options", "parse_run", "resumed", "start_journal", "run_journaled", "cwd_on_path", "check_scheduler"]


def run_options(argv) -> list[str]:
    """The options of this invocation without ``--resume DIR`` (what the journal records)."""
    opts = [str(o) for o in (sys.argv[1:] if argv is None else argv)]
    if "--resume" in opts:
        k = opts.index("--resume")
        del opts[k:k + 2]
    return opts


def parse_run(ap: argparse.ArgumentParser, argv, what: str) -> argparse.Namespace:
    """The run's options: ``argv`` parsed, or with ``--resume DIR`` those of the run there
    (:func:`resumed`; ``what`` names the run in its errors)."""
    args = ap.parse_args(argv)
    return resumed(ap, args, argv, what) if args.resume is not None else args


def resumed(ap: argparse.ArgumentParser, args: argparse.Namespace, argv, what: str) -> argparse.Namespace:
    """``--resume DIR``: the options the run in DIR was started with, then the ones given now on top
    (the journal refuses those that change the results); ``out`` is DIR, ``recorded_argv`` the
    recorded options. ``what`` names the run in the error for a DIR without a journal."""
    run = args.resume / "journal" / "run.json"
    if not run.is_file():
        ap.error(f"--resume {args.resume}: no interrupted {what} there (no journal/run.json)")
    recorded = read_json(run)["config"].get("argv", [])
    new = ap.parse_args([*recorded, *run_options(argv)])
    new.resume, new.out, new.recorded_argv = args.resume, args.resume, recorded
    return new


def start_journal(args: argparse.Namespace, config: dict, argv) -> RunJournal:
    """The run's journal in ``args.out``: a fresh one recording ``config`` and this invocation's
    options, or — with ``--resume`` — the one there, refused (ValueError, the differences named)
    when ``config`` differs from the one it was started with."""
    if getattr(args, "resume", None) is None:
        return RunJournal.start(args.out, config | {"argv": run_options(argv)})
    return RunJournal.start(args.out, config | {"argv": args.recorded_argv}, resume=True)


def run_journaled(args: argparse.Namespace, journal: RunJournal, units: list, fn: Callable, on_failure: Callable, *,
                  what: str, unit: str, write: Callable[[list, float, bool], str], command: str, wrote: str,
                  failure: Callable[[dict], str]) -> int:
    """Run ``units`` (``fn`` each, keys ``000``…) on ``args.workers`` / ``args.scheduler``, each result
    recorded in ``journal`` as it finishes and the journal's finished ones not run again, with a
    progress bar. ``write(records, wall_s, partial)`` writes the outputs and returns the table, printed;
    then ``wrote`` (what was written) and ``failure(record)`` for each unit recorded as failed.
    Returns the exit status: 0, 1 when a unit failed, and after Ctrl-C or SIGTERM — the partial outputs
    written and the resume ``command`` named — 130 / 143."""
    keys = [f"{i:03d}" for i in range(len(units))]
    finished = journal.finished()
    done = {i: finished[k] for i, k in enumerate(keys) if k in finished}
    bar = progress_bar(len(units), what, unit=unit, enabled=not args.no_progress)
    advance(bar, len(done))
    t0 = time.perf_counter()

    def record(i: int, r) -> None:
        journal.record(keys[i], r)
        advance(bar, 1)

    try:
        with sigterm_as_interrupt(), executor_for(args.workers, args.scheduler) as executor:
            records = run_units(fn, units, executor=executor, done=done, on_result=record, on_failure=on_failure)
    except KeyboardInterrupt as exc:
        bar.close()
        finished = journal.finished()
        records = [finished[k] for k in keys if k in finished]
        print(write(records, time.perf_counter() - t0, True))
        print(f"\n{what} interrupted: {len(records)} of {len(units)} {unit}s finished and kept in "
              f"{journal.directory}; resume with: {command} --resume {args.out}", file=sys.stderr)
        return interrupt_status(exc)
    bar.close()
    print(write(records, time.perf_counter() - t0, False))
    print(f"\nwrote {wrote}", file=sys.stderr)
    failed = [r for r in records if "failed" in r]
    for r in failed:
        print(failure(r), file=sys.stderr)
    return 1 if failed else 0


def cwd_on_path() -> None:
    """The current directory on ``sys.path``, first, as ``python -m`` puts it (when it is not there
    already, e.g. ``main(argv)`` called from a script elsewhere): a ``module:callable`` controller
    in it imports here and in the spawned workers, which start with this ``sys.path``."""
    cwd = os.getcwd()
    if "" not in sys.path and cwd not in sys.path:
        sys.path.insert(0, cwd)


def check_scheduler(ap: argparse.ArgumentParser, scheduler: str | None) -> None:
    """``--scheduler``: refused before the run when dask.distributed is not installed."""
    if scheduler:
        try:
            import distributed  # noqa: F401
        except ImportError:
            ap.error("--scheduler needs dask.distributed: pip install 'distributed'")
