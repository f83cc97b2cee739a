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
error). Bad files, fields or parameters end with exit status 2 and a message naming them.
"""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

from .common import CliError, emit

__all__ = ["main", "build_parser", "CliError"]


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__
    from . import bench, demo, design, model, pipeline, render, servo

    p = argparse.ArgumentParser(prog="mjmanip", description=__doc__.split("\n")[0])
    p.add_argument("--version", action="version", version=f"mjmanip {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for module in (demo, pipeline, model, render, servo, design, bench):
        module.add_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mjmanip`` with ``argv``; returns the exit status (0, or 2 for a user error)."""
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
        return 2
    emit(args, result or {})
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
