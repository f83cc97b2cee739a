"""Independent jobs through any ``concurrent.futures.Executor`` (a process pool, a dask
``Client.get_executor()``) or serially, results in order."""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Callable, Iterable, TypeVar

__all__ = ["map_in_order", "process_pool"]

T = TypeVar("T")
R = TypeVar("R")


def map_in_order(fn: Callable[[T], R], items: Iterable[T], executor: Executor | None = None,
                 on_done: Callable[[int], None] | None = None) -> list[R]:
    """``[fn(x) for x in items]``, serially or through ``executor`` (``fn`` and the items must
    then be picklable); ``on_done(k)`` after the k-th result (e.g. to advance a progress bar)."""
    results = map(fn, items) if executor is None else executor.map(fn, items)
    out: list[R] = []
    for r in results:
        out.append(r)
        if on_done is not None:
            on_done(len(out))
    return out


def process_pool(workers: int) -> ProcessPoolExecutor:
    """``workers`` worker processes (at most the CPU count), started with ``spawn``.

    Not ``fork``: a process forked after its parent has rendered inherits the locks of Mesa's
    llvmpipe threads and hangs in its first render (reproduced with a rendered co-design
    candidate: no result in 60 s), and a pool forks new workers whenever it needs them."""
    return ProcessPoolExecutor(min(int(workers), os.cpu_count() or 1), mp_context=multiprocessing.get_context("spawn"))
