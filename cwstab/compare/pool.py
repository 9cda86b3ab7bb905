"""The process pool of ``cwstab compare``: one BLAS thread per worker, longest runs first, no orphans.

:func:`run_in_pool` spreads independent tasks over worker processes and returns their results in
task order. Three things make it pay off on a small machine and keep it safe:

* every worker limits BLAS (OpenBLAS, MKL) to one thread (``threadpoolctl``), so two workers on two
  cores do not start four BLAS threads that fight over them;
* the tasks are submitted longest first (a cost estimate per task), so the few long runs (the
  constrained MPC through cvxpy) do not end up at the tail behind one busy worker;
* the workers die with their parent whatever ends it: each asks the kernel for SIGKILL when its
  parent dies (``prctl(PR_SET_PDEATHSIG)`` on Linux), and while the pool runs, SIGTERM and SIGHUP
  in the parent raise :class:`cwstab.procs.Stopped`, which ends the workers before it propagates
  (the CLI prints one line and exits 2). SIGINT ends the workers the same way, then raises
  ``KeyboardInterrupt`` as usual.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any, TypeVar, cast

from cwstab.procs import STOP_SIGNALS, die_with_parent, stop_signals_raise

T = TypeVar("T")
R = TypeVar("R")

_LIMITER: list[object] = []
"""The worker's threadpoolctl limiter, kept alive for the worker's life."""


def worker_init(parent_pid: int | None) -> None:
    """Initializer of each pool worker: die with the parent, default stop signals, one BLAS thread.

    SIGINT is ignored in the worker: a Ctrl-C reaches the whole foreground process group, and the
    parent ends the workers itself (no KeyboardInterrupt traceback from each worker).
    """
    die_with_parent(parent_pid)
    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_DFL)  # not the parent's handler, inherited through fork
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from threadpoolctl import threadpool_limits

    _LIMITER.append(threadpool_limits(limits=1))


def blas_threads() -> int:
    """The largest BLAS thread count threadpoolctl sees in this process (1 inside a pool worker)."""
    from threadpoolctl import threadpool_info

    return max((int(p.get("num_threads", 1)) for p in threadpool_info()), default=1)


def _end_workers(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Cancel what has not started and kill the workers now (running tasks are abandoned)."""
    procs: dict[Any, Any] = dict(getattr(pool, "_processes", None) or {})
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs.values():
        with contextlib.suppress(Exception):
            p.kill()
    for p in procs.values():
        with contextlib.suppress(Exception):
            p.join(timeout=5.0)
    # let the pool's manager thread finish its own tear-down (it closes its wake-up pipe) before the interpreter
    # exits: otherwise concurrent.futures' exit hook can race it and print an "Exception ignored ... OSError:
    # [Errno 9] Bad file descriptor" traceback after the one-line stop message (seen once in the SIGTERM test)
    manager = getattr(pool, "_executor_manager_thread", None)
    if manager is not None:
        with contextlib.suppress(Exception):
            manager.join(timeout=5.0)


def run_in_pool(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    workers: int,
    cost: Callable[[T], float],
    on_done: Callable[[int], None] | None = None,
) -> list[R]:
    """``[fn(t) for t in tasks]`` over ``workers`` forked processes, longest (by ``cost``) first.

    Parameters
    ----------
    fn : callable
        A module-level function (picklable by reference).
    tasks : sequence
        Its arguments, one call each.
    workers : int
        Worker processes (≥ 1).
    cost : callable
        Estimated cost of a task (any unit); the largest are submitted first.
    on_done : callable, optional
        Called in this process with the task index as each task finishes (in finishing order).

    Returns
    -------
    list
        The results, in task order (independent of the order the tasks ran in).

    Raises
    ------
    cwstab.procs.Stopped
        SIGTERM or SIGHUP arrived; the workers were ended first.
    """
    # fork: the workers inherit the imported modules and the controllers already built (a spawned
    # worker would re-import cvxpy); Python 3.12+ warns about fork in a threaded process, so there
    # the fork server is used
    method = "fork" if sys.version_info < (3, 12) else "forkserver"
    ctx = multiprocessing.get_context(method)
    order = sorted(range(len(tasks)), key=lambda i: -cost(tasks[i]))
    results: list[R | None] = [None] * len(tasks)
    parent = os.getpid() if method == "fork" else None
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=worker_init, initargs=(parent,)
    )
    try:
        with stop_signals_raise("compare", "its worker processes were ended"):
            futures = {pool.submit(fn, tasks[i]): i for i in order}
            for fut in concurrent.futures.as_completed(futures):
                i = futures[fut]
                results[i] = fut.result()
                if on_done is not None:
                    on_done(i)
    except BaseException:
        _end_workers(pool)
        raise
    pool.shutdown(wait=True)
    return cast("list[R]", results)  # as_completed yielded every future: no None is left
