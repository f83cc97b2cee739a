"""Ending a long run cleanly: SIGTERM raised like Ctrl-C's ``KeyboardInterrupt``
(:class:`Terminated`), so that one handler keeps what finished and says how to resume, and the
exit status a shell expects for each (:func:`interrupt_status`)."""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["Terminated", "sigterm_as_interrupt", "interrupt_status", "EXIT_INTERRUPTED", "EXIT_TERMINATED"]

#: 128 + the signal number, as a shell reports a process ended by it.
EXIT_INTERRUPTED = 128 + signal.SIGINT
EXIT_TERMINATED = 128 + signal.SIGTERM


class Terminated(KeyboardInterrupt):
    """The process was sent SIGTERM (``kill PID``, a scheduler ending a job)."""


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


@contextmanager
def sigterm_as_interrupt():
    """Within the block, SIGTERM raises :class:`Terminated` (in the main thread; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def interrupt_status(exc: BaseException) -> int:
    """143 for :class:`Terminated`, 130 for Ctrl-C."""
    return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED
