"""What every subcommand shares: user errors, output streams, argparse types."""
from __future__ import annotations

import argparse
import sys

import numpy as np

from ..util.jsonio import dumps
from ..util.signals import EXIT_INTERRUPTED as EXIT_SIGINT
from ..util.signals import EXIT_TERMINATED as EXIT_SIGTERM
from ..vision.sensors import MEASUREMENTS

__all__ = ["EXIT_OK", "EXIT_BROKEN_PIPE", "EXIT_USAGE", "EXIT_INCOMPLETE", "EXIT_INTERRUPTED", "EXIT_TERMINATED",
           "EXIT_CODES",
           "CliError", "say_for", "emit", "add_json", "add_measurement", "positive_float", "nonneg_int", "finite_float",
           "robot_arg", "resumed_args"]


#: The exit statuses of ``mjmanip`` (the last line on standard error says why, for every status but 0).
EXIT_OK = 0
#: Standard output closed early (``mjmanip model crs_a465 --json | head -1``): 128 + SIGPIPE, as a shell reports it.
EXIT_BROKEN_PIPE = 141
#: A bad file, field, option or parameter (argparse's status too): ``mjmanip: error: …``.
EXIT_USAGE = 2
#: Ran, but an asked-for result was not produced: a waypoint unreachable, a robot refused, a servo
#: stopped without reaching its goal: ``mjmanip: incomplete: COMMAND: …``.
EXIT_INCOMPLETE = 3
#: Interrupted (Ctrl-C, SIGINT): 128 + 2, as a shell reports it.
EXIT_INTERRUPTED = EXIT_SIGINT
#: Ended by SIGTERM (``kill PID``, a job scheduler): 128 + 15.
EXIT_TERMINATED = EXIT_SIGTERM
#: Status → meaning (the help's epilog and the docs' table).
EXIT_CODES = {
    EXIT_OK: "success: every asked-for result was produced",
    EXIT_USAGE: "bad input: a file, field, option or parameter (the message names it)",
    EXIT_INCOMPLETE: "incomplete: it ran, but an asked-for result was not produced (a waypoint unreachable, "
                     "a robot refused, a servo stopped without reaching its goal)",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C); a long run keeps what it finished and says how to resume",
    EXIT_TERMINATED: "ended by SIGTERM; as interrupted",
    EXIT_BROKEN_PIPE: "standard output was closed early (e.g. piped into head); nothing more is printed",
}


class CliError(Exception):
    """A user error: printed as one line, exit status 2 (:data:`EXIT_USAGE`)."""


def say_for(args: argparse.Namespace):
    """Human output: stdout, or stderr when --json owns stdout."""
    stream = sys.stderr if getattr(args, "json", False) else sys.stdout

    def say(text: str = "") -> None:
        print(text, file=stream, flush=True)

    return say


def emit(args: argparse.Namespace, result: dict) -> None:
    """The JSON result on standard output (with ``--json``; :mod:`mjmanip.util.jsonio`)."""
    if getattr(args, "json", False):
        print(dumps(result))


def add_json(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print the result as JSON on standard output")


def add_measurement(p: argparse.ArgumentParser, *, default: str) -> None:
    """``--measurement {rendered,closed-form}`` (:data:`mjmanip.vision.sensors.MEASUREMENTS`)."""
    p.add_argument("--measurement", choices=MEASUREMENTS, default=default,
                   help="rendered: rendered, segmented camera frames; closed-form: the closed-form projection of "
                        f"the marker (default {default})")


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def nonneg_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


def robot_arg(spec: str, variant: str | None = None):
    """A predefined robot by name, or a robot file (``.toml``; ``.yaml`` with PyYAML)."""
    from ..model import robots

    try:
        return robots.resolve(spec, variant=variant)
    except ValueError as exc:
        raise CliError(str(exc).replace("variant applies", "--variant applies")) from None


def resumed_args(args: argparse.Namespace, command: str) -> argparse.Namespace:
    """``COMMAND --resume DIR``: the options the run in DIR was started with (its journal), then the
    ones given now on top; ``recorded_argv`` keeps the recorded ones (the journal compares the
    options that change the results)."""
    from ..util.jsonio import read_json

    run = args.resume / "journal" / "run.json"
    if not run.is_file():
        raise CliError(f"--resume {args.resume}: no interrupted {command} there (no journal/run.json)")
    recorded = read_json(run)["config"]["argv"]
    given = [a for a in args.argv if a != command]
    new = args.reparse([command, *recorded, *given])
    new.argv, new.recorded_argv, new.resume, new.out = args.argv, recorded, args.resume, args.resume
    return new
