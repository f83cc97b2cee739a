#!/usr/bin/env python
"""Write the constraints files the test suite is run with (docs/testing.md).

    python scripts/lock.py verified   # tests/constraints/verified.txt: this environment, pinned
    python scripts/lock.py oldest     # tests/constraints/oldest.txt: pyproject's floors, pinned

``verified`` records every distribution installed in the running interpreter's environment
(``importlib.metadata``, mjmanip itself left out) — run it from the virtual environment the whole
suite has just passed in, e.g. after ``pip install -U -e ".[test]"`` and ``pytest``. ``oldest`` pins
each runtime dependency of ``pyproject.toml`` at its lower bound, so the floors have one source;
tests/test_packaging.py fails when the file and the floors disagree.
"""
from __future__ import annotations

import platform
import sys
import tomllib
from datetime import date
from importlib.metadata import distributions
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
CONSTRAINTS = ROOT / "tests" / "constraints"
#: the package itself, and the virtual environment's own installers (they also build the wheel)
NOT_PINNED = {"mjmanip", "pip", "setuptools", "wheel"}


def floors(pyproject: Path = ROOT / "pyproject.toml") -> dict[str, str]:
    """``{name: lower bound}`` of every runtime dependency (each must state one with ``>=``)."""
    out = {}
    for text in tomllib.loads(pyproject.read_text())["project"]["dependencies"]:
        req = Requirement(text)
        lower = [s.version for s in req.specifier if s.operator == ">="]
        if len(lower) != 1:
            raise ValueError(f"pyproject.toml: dependency {text!r} must state one lower bound (>=)")
        out[req.name] = lower[0]
    return out


def oldest_text() -> str:
    lines = ["# The oldest versions pyproject.toml allows: its runtime floors, written by",
             "# `python scripts/lock.py oldest` (do not edit; change the floors in pyproject.toml).",
             "# Test tools resolve freely. Use: pip install -c tests/constraints/oldest.txt -e \".[test]\""]
    return "\n".join(lines + [f"{name}=={v}" for name, v in floors().items()]) + "\n"


def verified_text() -> str:
    pins = sorted({canonicalize_name(d.metadata["Name"]): d.version for d in distributions()
                   if d.metadata["Name"] and canonicalize_name(d.metadata["Name"]) not in NOT_PINNED}.items())
    lines = [f"# The versions the whole suite last passed with ({date.today().isoformat()}, Python "
             f"{platform.python_version()}, {platform.system()} {platform.machine()}),",
             "# written by `python scripts/lock.py verified` from that virtual environment.",
             "# Use: pip install -c tests/constraints/verified.txt -e \".[test]\" (the README's test command)."]
    return "\n".join(lines + [f"{name}=={v}" for name, v in pins]) + "\n"


def main(argv: list[str]) -> int:
    if argv not in (["verified"], ["oldest"]):
        print(__doc__.strip().split("\n\n")[1], file=sys.stderr)
        return 2
    CONSTRAINTS.mkdir(parents=True, exist_ok=True)
    path = CONSTRAINTS / f"{argv[0]}.txt"
    path.write_text(verified_text() if argv[0] == "verified" else oldest_text())
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
