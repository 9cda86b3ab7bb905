"""Worker processes that end with cwstab, and stop signals that end a run with one line.

The default action of SIGTERM or SIGHUP kills a process without running any Python: its pool or cluster
workers would be left running (or print tracebacks as their pipes break). Two guards, used by the process
pools of ``compare`` and ``tune`` and the local Dask cluster of ``sweep``:

* :func:`die_with_parent`, in each worker: Linux signals the worker when its parent dies
  (``prctl(PR_SET_PDEATHSIG)``), which holds even for SIGKILL of the parent;
* :func:`stop_signals_held` around code a stop must not cut (starting spawned workers): the stop is raised
  on leaving it;
* :func:`stop_signals_raise`, in the parent around the parallel work: SIGTERM and SIGHUP raise
  :class:`Stopped` (a :class:`~cwstab.errors.CwstabError`, so the CLI prints one line and exits 2) instead of
  killing it; the ``with`` blocks it unwinds shut the workers down. A second signal during that clean-up is
  ignored. SIGINT is left alone (Ctrl-C reaches the whole process group).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
from collections.abc import Iterator

from cwstab.errors import CwstabError

PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal the calling process gets when its parent thread ends (linux/prctl.h)."""
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)
"""The signals that end a run with one line (SIGINT keeps Python's KeyboardInterrupt)."""


class Stopped(CwstabError):
    """SIGTERM or SIGHUP arrived while workers ran; they were (or are being) ended."""

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.signum = signum


def die_with_parent(parent_pid: int | None, sig: signal.Signals = signal.SIGKILL) -> bool:
    """Ask Linux to send ``sig`` to this process when its parent ends; end now if it already has.

    Parameters
    ----------
    parent_pid : int or None
        The pid of the parent that started this process (a parent that died before the request was made is
        seen by ``getppid()`` no longer being it); None: not checked (a fork-server child, whose parent is
        the fork server, itself ended when cwstab ends).
    sig : signal.Signals
        The signal sent on the parent's death.

    Returns
    -------
    bool
        True when the request was accepted (False off Linux or without libc's ``prctl``).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        ok = libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
    if parent_pid is not None and os.getppid() != parent_pid:  # the parent died between start and request
        os._exit(1)
    return bool(ok)


_HELD: list[int] = []
"""Depth of :func:`stop_signals_held` blocks (its length) in the main thread."""
_PENDING: list[Stopped] = []
"""The stop a handler recorded while held (raised on leaving the outermost held block)."""


@contextlib.contextmanager
def stop_signals_raise(what: str, note: str = "") -> Iterator[None]:
    """While inside, SIGTERM and SIGHUP raise :class:`Stopped` ``"<what>: stopped by SIG…; <note>"``.

    Only in the main thread (elsewhere the block runs unguarded, as Python allows handlers only there).
    After the first stop signal further ones are ignored until the block is left, so the clean-up of the
    ``with`` blocks inside is not interrupted. Inside :func:`stop_signals_held` the stop is recorded and
    raised on leaving it.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, _frame: object) -> None:
        tail = f"; {note}" if note else ""
        stop = Stopped(f"{what}: stopped by {signal.Signals(signum).name}{tail}", signum)
        if _HELD:  # recorded, not ignored: a process spawned now would inherit SIG_IGN and outlive a terminate
            if not _PENDING:
                _PENDING.append(stop)
            return
        ignore_stop_signals()
        raise stop

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def stop_signals_held() -> Iterator[None]:
    """Inside :func:`stop_signals_raise`: a stop signal that arrives while inside raises only on leaving.

    For code a raise must not cut, such as starting spawned workers: a stop raised while ``Process.start``
    wrote a child's preparation data left the child to read a cut pipe and print an ``EOFError`` traceback,
    and one raised inside multiprocessing's own bookkeeping left a half-made finalizer to print another. The
    handler runs in the main thread whichever thread the signal reached, so this holds in a process with
    threads too (a signal mask would not: the kernel gives a process-directed signal to any thread that
    does not block it). Main thread only; elsewhere the block is a no-op.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _HELD.append(1)
    try:
        yield
    finally:
        _HELD.pop()
        if not _HELD and _PENDING:
            stop = _PENDING[0]
            _PENDING.clear()
            ignore_stop_signals()
            raise stop


def ignore_stop_signals() -> None:
    """SIGTERM and SIGHUP ignored (after a stop: the clean-up runs to its end)."""
    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_IGN)


def default_stop_signals() -> None:
    """SIGTERM and SIGHUP back to their default action (a worker whose parent ignored them when it was
    started inherited SIG_IGN across exec, and would outlive a terminate)."""
    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_DFL)
