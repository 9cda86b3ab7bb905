"""The local worker processes of ``cwstab tune --workers N``: they end when cwstab ends, whatever the signal.

Two guards, because the default action of SIGTERM or SIGHUP kills the parent without running any Python, and
its pool workers (spawned processes) would then run the rest of the study on their own:

* each worker asks Linux for a signal when its parent dies (``prctl(PR_SET_PDEATHSIG, SIGTERM)``, through
  ctypes, in the pool's initializer) — this holds even for SIGKILL of the parent;
* a stop signal while the pool starts its workers raises only once they are started
  (:func:`cwstab.procs.stop_signals_held`: one that cut a child's start left it to print an ``EOFError``
  traceback beside the one line);
* while the pool runs, SIGTERM and SIGHUP in the parent raise instead of killing it: the pool is terminated
  (its workers are stopped and joined) and the command ends with one line and exit code 2. The trials already
  finished are in the storage, so ``--resume`` continues the study.

SIGINT is left alone (Ctrl-C reaches the whole process group and ends the workers with the parent).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable, Sequence
from typing import Any

from cwstab.procs import default_stop_signals, die_with_parent, stop_signals_held, stop_signals_raise


def _die_with_parent(parent: int) -> None:
    """Pool initializer: end this worker (SIGTERM) when ``parent`` ends, or now if it already has; SIGTERM and
    SIGHUP at their default action whatever the parent's were (the pool's terminate is a SIGTERM)."""
    default_stop_signals()
    die_with_parent(parent, signal.SIGTERM)


def run_pool(fn: Callable[[Any], Any], jobs: Sequence[Any]) -> list[Any]:
    """``[fn(job) for job in jobs]``, one spawned process per job, that all end when this process ends.

    Raises
    ------
    cwstab.procs.Stopped
        SIGTERM or SIGHUP arrived: the workers were terminated (one line; the CLI exits 2).
    """
    ctx = multiprocessing.get_context("spawn")
    note = (
        f"its {len(jobs)} worker processes were ended; the finished trials are in the storage "
        "(--resume continues the study)"
    )
    pool = None
    with stop_signals_raise("tune", note):
        try:
            with stop_signals_held():  # no stop signal cuts a child's start (a signal held here raises on leaving)
                pool = ctx.Pool(len(jobs), initializer=_die_with_parent, initargs=(os.getpid(),))
            return list(pool.map(fn, jobs))
        finally:
            if pool is not None:  # the workers are stopped and joined, also on a signal
                pool.terminate()
                pool.join()
