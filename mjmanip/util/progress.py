"""Progress bars for long runs (generations, simulated seconds): tqdm's, on standard error so
standard output stays clean for ``--json`` (tqdm handles terminals, pipes, notebooks and nesting,
rate and ETA). ``enabled=False`` (the CLI's ``--no-progress``) prints nothing.

    bar = progress_bar(25, "design", unit="gen")
    for g in range(25):
        ...
        advance(bar, g + 1, note="best QEP 1e-12 m²")
    bar.close()
"""
from __future__ import annotations

import sys

from tqdm.auto import tqdm

__all__ = ["progress_bar", "advance", "tqdm", "FLOAT_BAR_FORMAT"]


#: The counter of a bar over a continuous quantity (simulated seconds): one decimal, not
#: ``6.500000000000505/40.0`` (tqdm prints a float count as ``str(n)``); the rest is tqdm's default.
FLOAT_BAR_FORMAT = "{l_bar}{bar}| {n:.1f}/{total:.1f} {unit} [{elapsed}<{remaining}, {rate_fmt}{postfix}]"


def progress_bar(total: float, label: str = "", *, unit: str = "", enabled: bool = True) -> tqdm:
    """A tqdm bar towards ``total`` (in ``unit``: e.g. ``"gen"``, ``"sim s"``), labelled ``label``.
    Counts in seconds (``unit`` ending in ``s`` and a space before it, e.g. ``"sim s"``) or towards a
    non-integer total are printed with one decimal (:data:`FLOAT_BAR_FORMAT`)."""
    if not (total > 0):
        raise ValueError(f"progress_bar: total must be > 0, got {total!r}")
    continuous = unit.split(" ")[-1] == "s" or float(total) != int(total)
    return tqdm(total=total, desc=label, unit=unit or "it", disable=not enabled, file=sys.stderr,
                dynamic_ncols=True, mininterval=0.5 if sys.stderr.isatty() else 10.0,
                bar_format=FLOAT_BAR_FORMAT if continuous else None)


def advance(bar: tqdm, value: float, note: str | None = None) -> None:
    """Move ``bar`` to the absolute ``value`` (callers report where they are, not increments),
    with an optional short note after it."""
    if note is not None:
        bar.set_postfix_str(note, refresh=False)
    step = max(0.0, float(value) - bar.n)
    if isinstance(bar.total, int) and step.is_integer():  # whole counts (generations) stay integers: 3/25, not 3.0/25
        step = int(step)
    bar.update(step)
