"""cwstab/procs.py: a stop signal while spawned workers start raises after the start, never inside it.

The tune pool's SIGHUP test (tests/test_tune_storage.py) once failed under load with a spawned child's
``EOFError: Ran out of input`` traceback beside the one line: the signal's handler raised while the pool was
writing a child's preparation data. Here the signal is sent *during* the start, on purpose.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pytest

from cwstab.procs import Stopped, stop_signals_held, stop_signals_raise


def _held_then_left(reached: list[str]) -> None:
    with stop_signals_raise("demo"):
        with stop_signals_held():
            signal.raise_signal(signal.SIGTERM)  # to this (the main) thread: its handler runs here, now
            reached.append("inside")  # still running: the stop waits
        reached.append("after")  # pragma: no cover - the held signal raises on leaving


def test_a_held_stop_signal_raises_on_leaving_not_inside() -> None:
    reached: list[str] = []
    with pytest.raises(Stopped, match="stopped by SIGTERM") as exc:
        _held_then_left(reached)
    assert reached == ["inside"]
    assert exc.value.signum == signal.SIGTERM


@pytest.mark.slow
def test_a_stop_signal_during_the_pool_start_leaves_one_line_and_no_worker() -> None:
    """SIGHUP sent by the parent to itself while the spawned workers are being started (the pool's own start
    path): the run ends with the one Stopped line, no child traceback, and every worker is gone."""
    code = textwrap.dedent(
        """
        import os, signal, sys, time
        import multiprocessing.util as mu
        from cwstab.procs import Stopped
        from cwstab.tune import pool

        real = mu.spawnv_passfds
        def spawnv(path, args, passfds):  # the signal arrives once the first worker runs, before its data is sent
            pid = real(path, args, passfds)
            if any("spawn_main" in os.fsdecode(a) for a in args):
                os.kill(os.getpid(), signal.SIGHUP)
            return pid
        mu.spawnv_passfds = spawnv
        try:
            pool.run_pool(time.sleep, [30.0, 30.0])
        except Stopped as exc:
            import multiprocessing
            print(len(multiprocessing.active_children()))  # the pool's workers: stopped and joined
            print(exc, file=sys.stderr)
            sys.exit(2)
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr  # no EOFError traceback of a cut child
    assert "tune: stopped by SIGHUP" in lines[0]
    assert proc.stdout.strip() == "0"
