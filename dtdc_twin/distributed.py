"""Where a sweep's runs execute: in this process, on local worker processes or on a Dask
cluster. Results come back as they finish, whatever the order of the items."""

from __future__ import annotations

import multiprocessing
import os
import select
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from dtdc_twin.errors import DtdcError, quiet_numerics
from dtdc_twin.output import process_alive

T = TypeVar("T")
R = TypeVar("R")

#: Imported once by the fork server, so that each worker starts with them loaded.
PRELOAD = ["dtdc_twin.sweep"]


def map_unordered(fn: Callable[[T], R], items: Sequence[T], jobs: int = 1,
                  scheduler: str | None = None) -> Iterator[R]:
    """`fn` over `items`, yielding the results in the order they finish.

    Args:
      fn: a picklable function (module-level, or a `functools.partial` of one).
      jobs: local worker processes; 1 runs serially in this process. Not used with
        `scheduler`.
      scheduler: the address of a Dask scheduler (``tcp://HOST:PORT``) to run on instead;
        its workers must have `dtdc_twin` installed.

    Connection and argument errors raise `DtdcError` here, before any item runs; a worker
    that dies raises it from the iteration (the results yielded so far stay valid).
    """
    if scheduler is not None:
        return _on_dask(fn, items, scheduler)
    if jobs < 1:
        raise DtdcError(f"--jobs {jobs}: must be at least 1")
    if jobs == 1:
        return map(fn, items)
    return _on_processes(fn, items, jobs)


def _on_processes(fn: Callable[[T], R], items: Sequence[T], jobs: int) -> Iterator[R]:
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(PRELOAD)
    pool = ProcessPoolExecutor(jobs, mp_context=context, initializer=_start_worker,
                               initargs=(os.getpid(),))
    try:
        futures = [pool.submit(fn, item) for item in items]
        for future in as_completed(futures):
            yield future.result()
    except BrokenProcessPool:
        raise DtdcError("a worker process died; re-run to resume from the finished rows") \
            from None
    except BaseException:  # Ctrl-C, or the caller stopped iterating
        _terminate(pool)
        raise
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _start_worker(parent: int) -> None:
    """Ctrl-C is the parent's to handle (see `_terminate`); each worker's batches step on
    one thread (the workers share the CPUs); the worker ends when `parent` (the process
    that started the pool) does, however it ends."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ["DTDC_TWIN_THREADS"] = "1"
    quiet_numerics()
    threading.Thread(target=_exit_with, args=(parent,), daemon=True,
                     name="dtdc-twin-parent-watch").start()


def _exit_with(parent: int) -> None:
    """Wait for process `parent` to end, then end this process. A parent killed with
    SIGKILL cannot tell its pool, and a pool worker waits on its task queue forever
    otherwise (holding the fork server, and the parent's stdout, alive with it)."""
    try:
        fd = os.pidfd_open(parent)  # Linux: readable once the process has ended
    except (AttributeError, OSError):
        fd = None
    if fd is not None:
        select.select([fd], [], [])
    else:
        while process_alive(parent):
            time.sleep(0.5)
    os._exit(1)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """End the pool's workers now rather than wait for their runs (what Python 3.14's
    `ProcessPoolExecutor.terminate_workers` does)."""
    for worker in list(pool._processes.values()):
        worker.terminate()


def _on_dask(fn: Callable[[T], R], items: Sequence[T], address: str) -> Iterator[R]:
    try:
        from distributed import Client
    except ImportError:
        raise DtdcError("--scheduler needs Dask: pip install 'dtdc_twin[dask]'") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise DtdcError(f"--scheduler {address}: cannot connect ({exc})") from None
    return _dask_results(client, fn, items, address)


def _dask_results(client: Any, fn: Callable[[T], R], items: Sequence[T],
                  address: str) -> Iterator[R]:
    from distributed import as_completed as completed

    with client:
        futures = client.map(fn, items, pure=False)
        try:
            for future in completed(futures):
                yield _dask_result(future, address)
        finally:
            client.cancel(futures)


def _dask_result(future: Any, address: str) -> Any:
    """The future's result; `fn` turns its own failures into results, so whatever raises
    here is the cluster's (a killed worker, a lost scheduler)."""
    try:
        return future.result()
    except Exception as exc:
        raise DtdcError(f"--scheduler {address}: {type(exc).__name__}: {exc}") from None
