"""``cwstab compare`` on a process pool: the same bytes as the serial run, one BLAS thread, no orphans."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cwstab.artifacts.metrics_csv import write_metrics
from cwstab.artifacts.trajectories_csv import write_trajectories
from cwstab.compare.pool import blas_threads, run_in_pool
from cwstab.compare.run import CompareResult, run_compare
from cwstab.config import Settings
from cwstab.controllers.registry import CONTROLLER_NAMES
from cwstab.model import RollModel

SHORT = {
    "short_step": {"kind": "weight_steps", "duration_s": 8.0, "times_s": [1.0], "weights_lb": [25.0]},
    "short_gust": {"kind": "weight_steps", "duration_s": 8.0, "times_s": [1.0, 4.0], "weights_lb": [15.0, 0.0]},
}


def _files(result: CompareResult, out: Path) -> tuple[bytes, bytes]:
    """metrics.csv (per-step wall times zeroed: they are measurements, not results) and trajectories.csv."""
    out.mkdir()
    rows = [(s, c, dataclasses.replace(m, step_ms_median=0.0, step_ms_p99=0.0)) for s, c, m in result.rows()]
    return write_metrics(out / "m.csv", rows).read_bytes(), write_trajectories(out / "t.csv", result.runs).read_bytes()


def test_pool_results_are_byte_identical_to_the_serial_run(tmp_path: Path) -> None:
    """All four controllers (the constrained MPC through cvxpy) on two scenarios, workers=1 and workers=2."""
    settings = dataclasses.replace(Settings(), scenarios=SHORT)
    assert settings.mpc.qp_backend == "cvxpy"
    names = list(CONTROLLER_NAMES)
    runs = {w: run_compare(RollModel.nominal(), settings, list(SHORT), names, workers=w) for w in (1, 2)}
    serial, pooled = _files(runs[1], tmp_path / "w1"), _files(runs[2], tmp_path / "w2")
    assert serial[0].count(b"\n") == 1 + len(SHORT) * len(CONTROLLER_NAMES)
    assert serial == pooled
    assert [r[:2] for r in runs[1].rows()] == [r[:2] for r in runs[2].rows()]  # the same run order


def _probe(i: int) -> tuple[int, int, int]:
    return i, os.getpid(), blas_threads()


def test_pool_workers_are_other_processes_with_one_blas_thread() -> None:
    got = run_in_pool(_probe, list(range(6)), 2, cost=lambda i: float(i))
    assert [g[0] for g in got] == list(range(6))  # task order, although submitted longest (last) first
    assert all(pid != os.getpid() for _, pid, _ in got)
    assert {b for _, _, b in got} == {1}


def _children(pid: int) -> set[int]:
    """Direct children of ``pid`` (every thread's), from /proc."""
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            continue
    return out


def _alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL], ids=lambda s: s.name)
def test_no_worker_outlives_cwstab_compare(tmp_path: Path, sig: signal.Signals) -> None:
    """The real CLI with its 2 pool workers; after the signal no worker survives (PDEATHSIG for SIGKILL)."""
    cmd = [sys.executable, "-c", "from cwstab.cli import main; main()", "compare", "--workers", "2"]
    err_path = tmp_path / "stderr.txt"
    workers: set[int] = set()
    with err_path.open("w") as err_file:  # a file, not a pipe: a surviving worker would hold a pipe open
        proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=err_file)
    try:
        deadline = time.monotonic() + 120.0
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
            workers = _children(proc.pid)
        assert len(workers) >= 2, "the pool workers never appeared"
        time.sleep(0.5)  # inside the runs
        proc.send_signal(sig)
        proc.wait(timeout=30)
        end = time.monotonic() + 5.0
        while any(_alive(w) for w in workers) and time.monotonic() < end:
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)], "pool workers outlived cwstab compare"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for w in workers:  # a failing run must not leave its orphans behind either
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    err = err_path.read_text()
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 2
        lines = err.strip().splitlines()
        assert lines == [f"cwstab: error: compare: stopped by {sig.name}; its worker processes were ended"], err
