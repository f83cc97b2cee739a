"""The ``mjmanip`` command line (:func:`main`); each subcommand's logic sits in the module named
after it (:mod:`~mjmanip.cli.demo`, ``pipeline``, ``model``, ``render``, ``servo``, ``design``,
``bench``). ``demo``: the CRS A465 model check and the quick design-then-servo pipeline;
``pipeline``: design a robot for a task, then servo it; ``model``: a robot's MJCF; ``render``: its
camera views; ``servo``: the vision thesis' experiments; ``design``: a design-thesis case or a
task's design; ``calibrate``: the cameras calibrated from rendered ChArUco boards; ``bench``: the
benchmarks of :mod:`mjmanip.benchmarks`. Every subcommand takes
``--json`` (JSON on standard output, the human text on standard error); exit statuses:
:data:`~mjmanip.cli.common.EXIT_CODES`.
"""
from __future__ import annotations

import argparse
import os
import sys
import textwrap
from typing import Sequence

from ..util.files import check_output_dir
from ..util.signals import Terminated, interrupt_status, sigterm_as_interrupt
from .common import (EXIT_BROKEN_PIPE, EXIT_CODES, EXIT_INCOMPLETE, EXIT_OK, EXIT_USAGE, CliError,
                     emit)

__all__ = ["main", "build_parser", "CliError", "DESCRIPTION"]

#: The top-level help's description.
DESCRIPTION = ("MuJoCo robotics from the shell: emit and render robot models, run the vision thesis' visual-servoing "
               "experiments on the CRS A465, design robots for tasks with EvoNorm, and servo them through a task's "
               "waypoints with two cameras.")


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__
    from . import bench, calibrate, demo, design, model, pipeline, render, servo

    epilog = "exit status:\n" + "\n".join(
        textwrap.fill(text, 79, initial_indent=f"  {code:>3}  ", subsequent_indent=" " * 7)
        for code, text in sorted(EXIT_CODES.items()))
    p = argparse.ArgumentParser(prog="mjmanip", description=textwrap.fill(DESCRIPTION, 79), epilog=epilog,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"mjmanip {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for module in (demo, pipeline, model, render, calibrate, servo, design, bench):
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
        with sigterm_as_interrupt():
            return _run(argv)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (Terminated)
        print(f"mjmanip: {'terminated' if isinstance(exc, Terminated) else 'interrupted'}", file=sys.stderr, flush=True)
        return interrupt_status(exc)
    except BrokenPipeError:  # `mjmanip model crs_a465 --json | head -1`: quietly
        _stdout_to_devnull()
        return EXIT_BROKEN_PIPE


#: The subcommands whose ``--out`` is a folder they write results to (``model --out`` is a file).
OUTPUT_FOLDER_COMMANDS = ("pipeline", "demo", "design", "servo", "render", "calibrate")


def _run(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # as given (a resumed run reads it again)
    args.reparse = parser.parse_args
    if unknown:
        if args.command != "bench":
            parser.error(f"unrecognized arguments: {' '.join(unknown)}")
        args.extra = [*unknown, *args.extra]  # a benchmark's own options: passed to it
    try:
        if args.command in OUTPUT_FOLDER_COMMANDS and getattr(args, "out", None) is not None:
            check_output_dir(args.out)  # before the run: an unwritable or full disk loses nothing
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
