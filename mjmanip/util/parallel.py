"""Independent jobs through any ``concurrent.futures.Executor`` (a process pool, a dask
``Client.get_executor()``) or serially, results in order: :func:`map_in_order`, and
:func:`run_units` for long runs (each result handed over as it finishes, a dead worker's jobs
retried, Ctrl-C ending the workers)."""
from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Callable, Iterable, Iterator, Sequence, TypeVar

__all__ = ["map_in_order", "process_pool", "executor_for", "pool_like", "run_units", "stop_workers"]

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
    return ProcessPoolExecutor(min(int(workers), os.cpu_count() or 1), mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_init, initargs=(os.getpid(),))


@contextmanager
def executor_for(workers: int, scheduler: str | None = None) -> Iterator[Executor | None]:
    """Where a run's units go: a dask cluster's executor when ``scheduler`` (an address such as
    ``tcp://host:8786``) is given — a lost worker's unit runs again on another (the scheduler's
    rescheduling, plus ``retries=1``) —, else :func:`process_pool` when ``workers`` > 1, else None
    (serial, in this process). Raises ValueError for a scheduler without dask.distributed."""
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise ValueError("--scheduler needs dask.distributed: pip install 'distributed'") from None
        with Client(scheduler) as client:
            yield client.get_executor(retries=1)
    elif workers > 1:
        with process_pool(workers) as ex:
            yield ex
    else:
        yield None


def _worker_init(parent: int) -> None:
    """In a worker: Ctrl-C (sent to the whole process group) is the parent's to handle; and a
    worker whose parent is gone ends (:func:`_end_with_parent`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_end_with_parent, args=(parent,), name="end-with-parent", daemon=True).start()


#: How often a worker checks that its parent is alive, s.
PARENT_POLL_S = 0.5


def _end_with_parent(parent: int) -> None:
    """End this worker once its parent has died (a parent killed with SIGKILL cannot end its
    workers, and they hold their queues' pipes open, so they would wait on them for ever — or
    finish their unit for nothing — as orphans)."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def pool_like(executor: Executor | None) -> Callable[[], Executor] | None:
    """A maker of pools like ``executor`` (a process pool; None for anything else), for running a
    dead worker's units again."""
    if isinstance(executor, ProcessPoolExecutor):
        workers = int(getattr(executor, "_max_workers", 2))
        return lambda: process_pool(workers)
    return None


def stop_workers(executor: Executor) -> None:
    """Cancel what has not started and end a process pool's workers now (other executors: cancel)."""
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    # earlier Pythons have no public way: the pool's own processes (shutdown forgets them: read first)
    procs = list((getattr(executor, "_processes", None) or {}).values())
    try:
        executor.shutdown(wait=False, cancel_futures=True)
    except TypeError:  # an executor without cancel_futures (dask's): it cancels on shutdown
        executor.shutdown(wait=False)
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(5)


def run_units(fn: Callable[[T], R], items: Sequence[T], *, executor: Executor | None = None,
              new_executor: Callable[[], Executor] | None = None, done: dict[int, R] | None = None,
              on_result: Callable[[int, R], None] | None = None,
              on_failure: Callable[[T, BaseException], R] | None = None) -> list[R]:
    """``[fn(x) for x in items]`` for a long run: the units in ``done`` (index → result, e.g. from a
    resumed run's journal) are not run again; ``on_result(i, r)`` is called as each one finishes
    (to record it); with ``executor``, units run in parallel.

    A worker process that dies (killed, out of memory) breaks a process pool: the units it had not
    finished run again on a fresh pool (``new_executor()``; default: a pool of as many workers as
    ``executor`` when it is a process pool); if that breaks too, each remaining unit
    runs alone on its own one-worker pool, and a unit that breaks that one too is the cause:
    ``on_failure(item, error)`` makes its result (without ``on_failure`` the error is raised). On a
    dask cluster the scheduler runs a lost worker's units again elsewhere; a unit it gives up on
    (``KilledWorker``: its workers died ``allowed-failures`` times — a unit waiting on a worker
    that another unit killed counts too) runs once more alone, and if its worker dies again it goes
    to ``on_failure``. Ctrl-C cancels what has not started, ends the workers
    (:func:`stop_workers`) and re-raises ``KeyboardInterrupt``: what finished was handed over."""
    results: dict[int, R] = dict(done or {})
    todo = [i for i in range(len(items)) if i not in results]

    def finish(i: int, r: R) -> None:
        results[i] = r
        if on_result is not None:
            on_result(i, r)

    if executor is None:
        for i in todo:
            finish(i, fn(items[i]))
        return [results[i] for i in range(len(items))]
    if new_executor is None:
        new_executor = pool_like(executor)
    broken, lost = _run_on(executor, fn, items, todo, finish, on_failure)
    if broken and new_executor is not None:
        pool = new_executor()
        try:
            broken, _ = _run_on(pool, fn, items, broken, finish, on_failure, last=True)
        finally:
            pool.shutdown(wait=True)
        for i in broken:  # alone, so that a pool that breaks names its unit
            solo = process_pool(1)
            try:
                if _run_on(solo, fn, items, [i], finish, on_failure, last=True)[0]:
                    err = BrokenProcessPool(f"a worker process died twice running unit {i}")
                    if on_failure is None:
                        raise err
                    finish(i, on_failure(items[i], err))
            finally:
                solo.shutdown(wait=True)
    elif broken:
        raise BrokenProcessPool(f"a worker process died; {len(broken)} unit(s) unfinished (no new_executor to retry)")
    for i in lost:  # alone, so that only a unit that kills its workers itself is recorded as failed
        _run_on(executor, fn, items, [i], finish, on_failure, last=True, again=True)
    return [results[i] for i in range(len(items))]


def _run_on(executor: Executor, fn, items, todo: list[int], finish, on_failure,
            last: bool = False, again: bool = False) -> tuple[list[int], list[int]]:
    """Run units ``todo`` on ``executor``; returns those a broken process pool left unfinished and
    those whose workers a cluster lost (dask's KilledWorker: the scheduler gave up on a unit that
    was running, or waiting, on workers that died — it may have killed them, or shared them with
    one that did); every unit that did finish is handed to ``finish`` first. With ``last``, a lost
    unit is recorded (``on_failure``) or, without ``on_failure``, its error raised. ``again``: the
    units were submitted before (dask names a task by its function and arguments, and would hand
    back the failed one: they are submitted under new names)."""
    futures: dict = {}
    handled: set[int] = set()
    lost: list[int] = []

    def take(f) -> None:
        i = futures[f]
        try:
            r = f.result()
        except BrokenProcessPool:
            raise
        except Exception as exc:  # noqa: BLE001  (a dask worker lost, …)
            if not _is_worker_loss(exc) or (last and on_failure is None):
                raise
            if not last:
                handled.add(i)
                lost.append(i)
                return
            r = on_failure(items[i], exc)
        handled.add(i)
        finish(i, r)

    try:
        try:
            fresh = {"pure": False} if again and type(executor).__name__ == "ClientExecutor" else {}
            for i in todo:
                futures[executor.submit(fn, items[i], **fresh)] = i
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in sorted(finished, key=futures.get):
                    take(f)
        except BrokenProcessPool:
            for f in sorted(futures, key=futures.get):  # what finished before the pool broke
                if futures[f] not in handled and _done_ok(f):
                    take(f)
            return [i for i in todo if i not in handled], lost
    except KeyboardInterrupt:
        stop_workers(executor)
        raise
    return [], lost


def _done_ok(future) -> bool:
    return future.done() and not future.cancelled() and future.exception() is None


def _is_worker_loss(exc: BaseException) -> bool:
    """A unit's failure that is the worker's, not the unit's (dask's KilledWorker)."""
    return type(exc).__name__ in ("KilledWorker", "BrokenProcessPool")
