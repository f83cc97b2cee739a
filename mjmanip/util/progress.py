"""A small, dependency-free progress printer for long runs (generations, simulated seconds).

It writes to standard error, so standard output stays clean for ``--json``. On a terminal it
redraws one line (``\\r``); otherwise (a log file, CI, a test's captured stream) it prints a line
at most every ``min_interval`` seconds and at every 10 % step, so logs stay short.

    with Progress(total=25, label="design", unit="gen") as bar:
        for g in range(25):
            ...
            bar.update(g + 1)
"""
from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """Progress of one run towards ``total`` (in ``unit`` s).

    Parameters
    ----------
    total : the value at completion (> 0).
    label : what is running (printed first).
    unit : unit of ``total``, e.g. ``"gen"`` or ``"s"`` (simulated seconds).
    stream : where to print (default ``sys.stderr``); ``enabled=False`` prints nothing.
    width : characters of the bar.
    min_interval : smallest wall time between two redraws, s.
    """

    def __init__(self, total: float, label: str = "", *, unit: str = "", stream: TextIO | None = None,
                 enabled: bool = True, width: int = 24, min_interval: float = 0.2) -> None:
        if not (total > 0):
            raise ValueError(f"Progress: total must be > 0, got {total!r}")
        self.total = float(total)
        self.label, self.unit, self.width = label, unit, int(width)
        self.stream = sys.stderr if stream is None else stream
        self.enabled = bool(enabled)
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval = float(min_interval) if self.tty else max(float(min_interval), 5.0)
        self.value = 0.0
        self.note = ""
        self._t0 = time.perf_counter()
        self._last_draw = -float("inf")
        self._last_decile = -1
        self._closed = False
        self._printed: tuple | None = None

    def _line(self) -> str:
        frac = min(max(self.value / self.total, 0.0), 1.0)
        fill = int(round(frac * self.width))
        elapsed = time.perf_counter() - self._t0
        eta = f", eta {elapsed * (1 - frac) / frac:.0f} s" if 0 < frac < 1 else ""
        unit = f" {self.unit}" if self.unit else ""
        note = f" {self.note}" if self.note else ""
        return (f"{self.label} [{'#' * fill}{'.' * (self.width - fill)}] {self.value:.4g}/{self.total:.4g}{unit} "
                f"({elapsed:.0f} s{eta}){note}")

    def update(self, value: float, note: str | None = None) -> None:
        """Set the progress to ``value`` (and an optional short note); redraw when due."""
        self.value = float(value)
        if note is not None:
            self.note = note
        if not self.enabled or self._closed:
            return
        now = time.perf_counter()
        decile = int(10 * min(self.value / self.total, 1.0))
        if self.tty:
            if now - self._last_draw >= self.min_interval or self.value >= self.total:
                self.stream.write("\r" + self._line() + "\x1b[K")
                self.stream.flush()
                self._last_draw = now
        elif decile > self._last_decile or now - self._last_draw >= self.min_interval:
            self._print_line()
            self._last_draw, self._last_decile = now, decile

    def _print_line(self) -> None:
        line = self._line()
        self.stream.write(line + "\n")
        self.stream.flush()
        self._printed = (self.value, self.note)

    def close(self, note: str | None = None) -> None:
        """Finish the line (idempotent)."""
        if self._closed:
            return
        if note is not None:
            self.note = note
        if self.enabled and self.tty:
            self.stream.write("\r" + self._line() + "\x1b[K\n")
            self.stream.flush()
        elif self.enabled and self._printed != (self.value, self.note):
            self._print_line()
        self._closed = True

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
