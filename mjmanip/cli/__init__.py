"""The ``mjmanip`` command line; each subcommand's logic sits in the module named after what it
drives:

* ``demo`` (:mod:`~mjmanip.cli.demo`) — the main job on its defaults: the CRS A465 model check,
  then the quick design-then-servo pipeline on the weld line; prints where its report is;
* ``pipeline`` (:mod:`~mjmanip.cli.pipeline`) — design a robot for a task, then servo it (and the
  robots it is compared with) through the task's waypoints with two rendered cameras;
* ``model`` (:mod:`~mjmanip.cli.model`) — the MJCF of a predefined robot or of a robot file;
* ``render`` (:mod:`~mjmanip.cli.render`) — snapshot and video of a robot's two camera views;
* ``servo`` (:mod:`~mjmanip.cli.servo`) — the vision thesis' experiments (test one/two, or a
  custom goal or start) on the CRS A465;
* ``design`` (:mod:`~mjmanip.cli.design`) — a case study of the design thesis, or a design for a task;
* ``bench`` (:mod:`~mjmanip.cli.bench`) — the benchmarks that ship with the package
  (:mod:`mjmanip.benchmarks`).

Every subcommand takes ``--json`` (a JSON result on standard output, the human text on standard
error). Exit statuses (:data:`~mjmanip.cli.common.EXIT_CODES`): 0 success; 2 bad files, fields or
parameters (``mjmanip: error: …`` naming them); 3 ran but an asked-for result was not produced
(``mjmanip: incomplete: COMMAND: …``, the last line on standard error); 130 interrupted; 141 standard
output closed early (a pipe into ``head``).
"""
from __future__ import annotations

import argparse
import os
import sys
import textwrap
from typing import Sequence

from .common import (EXIT_BROKEN_PIPE, EXIT_CODES, EXIT_INCOMPLETE, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, CliError,
                     emit)

__all__ = ["main", "build_parser", "CliError", "DESCRIPTION"]

#: The top-level help's description.
DESCRIPTION = ("MuJoCo robotics from the shell: emit and render robot models, run the vision thesis' visual-servoing "
               "experiments on the CRS A465, design robots for tasks with EvoNorm, and servo them through a task's "
               "waypoints with two cameras.")


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__
    from . import bench, demo, design, model, pipeline, render, servo

    epilog = "exit status:\n" + "\n".join(
        textwrap.fill(text, 79, initial_indent=f"  {code:>3}  ", subsequent_indent=" " * 7)
        for code, text in sorted(EXIT_CODES.items()))
    p = argparse.ArgumentParser(prog="mjmanip", description=textwrap.fill(DESCRIPTION, 79), epilog=epilog,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"mjmanip {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for module in (demo, pipeline, model, render, servo, design, bench):
        module.add_parser(sub)
    return p


def _stdout_to_devnull() -> None:
    """After a broken pipe: point standard output at devnull, so that the interpreter's final flush
    does not fail again (the Python docs' recipe, ``signal`` module, "Note on SIGPIPE")."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # not a real file (captured, replaced): nothing to redirect
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mjmanip`` with ``argv``; returns the exit status (:data:`~mjmanip.cli.common.EXIT_CODES`:
    0 success, 2 user error, 3 incomplete, 130 interrupted, 141 standard output closed early)."""
    try:
        return _run(argv)
    except KeyboardInterrupt:
        print("mjmanip: interrupted", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `mjmanip model crs_a465 --json | head -1`: quietly
        _stdout_to_devnull()
        return EXIT_BROKEN_PIPE


def _run(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        if args.command != "bench":
            parser.error(f"unrecognized arguments: {' '.join(unknown)}")
        args.extra = [*unknown, *args.extra]  # a benchmark's own options: passed to it
    try:
        result = args.func(args)
    except (CliError, ValueError) as exc:  # a bad file, field or parameter (the message names it)
        print(f"mjmanip: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    result = result or {}
    emit(args, result)
    sys.stdout.flush()  # a closed pipe shows here, inside main's BrokenPipeError handler
    outcome = getattr(args, "outcome", None)
    why = outcome(result) if outcome is not None else None
    if why:  # the last line printed says why
        print(f"mjmanip: incomplete: {args.command}: {why}", file=sys.stderr, flush=True)
        return EXIT_INCOMPLETE
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
