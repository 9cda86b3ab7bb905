"""The local worker processes of ``cwstab tune --workers N``: they end when cwstab ends, whatever the signal.

Two guards, because the default action of SIGTERM or SIGHUP kills the parent without running any Python, and
its pool workers (spawned processes) would then run the rest of the study on their own:

* each worker asks Linux for a signal when its parent dies (``prctl(PR_SET_PDEATHSIG, SIGTERM)``, through
  ctypes, in the pool's initializer) — this holds even for SIGKILL of the parent;
* while the pool runs, SIGTERM and SIGHUP in the parent raise instead of killing it: the pool is terminated
  (its workers are stopped and joined) and the command ends with one line and exit code 2. The trials already
  finished are in the storage, so ``--resume`` continues the study.

SIGINT is left alone (Ctrl-C reaches the whole process group and ends the workers with the parent).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

from cwstab.errors import CwstabError

PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal this process gets when its parent thread exits."""
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _die_with_parent(parent: int) -> None:
    """Pool initializer: end this worker when ``parent`` ends (Linux), or now if it already has."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


class _Stopped(BaseException):
    """Raised in the parent by SIGTERM or SIGHUP while the pool runs (never caught as a CwstabError)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _stop(signum: int, _frame: object) -> None:
    for s in STOP_SIGNALS:  # a second signal must not interrupt the pool's terminate()
        signal.signal(s, signal.SIG_IGN)
    raise _Stopped(signum)


def run_pool(fn: Callable[[Any], Any], jobs: Sequence[Any]) -> list[Any]:
    """``[fn(job) for job in jobs]``, one spawned process per job, that all end when this process ends.

    Raises
    ------
    CwstabError
        SIGTERM or SIGHUP arrived: the workers were terminated (one line; the CLI exits 2).
    """
    ctx = multiprocessing.get_context("spawn")
    main = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, _stop) for s in STOP_SIGNALS} if main else {}
    try:
        with ctx.Pool(len(jobs), initializer=_die_with_parent, initargs=(os.getpid(),)) as pool:
            return list(pool.map(fn, jobs))  # leaving the block terminates the pool, also on a signal
    except _Stopped as exc:
        raise CwstabError(
            f"tune: stopped by {signal.Signals(exc.signum).name}; its {len(jobs)} worker processes were ended; "
            "the finished trials are in the storage (--resume continues the study)"
        ) from None
    finally:
        for s, h in old.items():
            signal.signal(s, h)
