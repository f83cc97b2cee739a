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

__all__ = ["progress_bar", "advance", "tqdm"]


def progress_bar(total: float, label: str = "", *, unit: str = "", enabled: bool = True) -> tqdm:
    """A tqdm bar towards ``total`` (in ``unit``: e.g. ``"gen"``, ``"sim s"``), labelled ``label``."""
    if not (total > 0):
        raise ValueError(f"progress_bar: total must be > 0, got {total!r}")
    return tqdm(total=total, desc=label, unit=unit or "it", disable=not enabled, file=sys.stderr,
                dynamic_ncols=True, mininterval=0.5 if sys.stderr.isatty() else 10.0)


def advance(bar: tqdm, value: float, note: str | None = None) -> None:
    """Move ``bar`` to the absolute ``value`` (callers report where they are, not increments),
    with an optional short note after it."""
    if note is not None:
        bar.set_postfix_str(note, refresh=False)
    bar.update(max(0.0, float(value) - bar.n))
