"""`cwstab sweep --workers 2` on its own local Dask cluster, stopped by SIGTERM or SIGHUP: one line, exit 2, and
no worker process outlives it (issue 19: it used to exit −15 with a ConnectionResetError traceback)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.dask, pytest.mark.skipif(not Path("/proc").is_dir(), reason="/proc")]


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (children of each thread, recursively), from /proc."""
    out: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = {int(c) for c in (task / "children").read_text().split()}
            except OSError:
                continue
            todo += sorted(kids - out)
            out |= kids
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_sweep_stopped_by_a_signal_is_one_line_and_leaves_no_worker(tmp_path: Path, sig: signal.Signals) -> None:
    cmd = [sys.executable, "-c", "from cwstab.cli import main; main()", "sweep", "--samples", "2000"]
    cmd += ["--chunk-size", "20", "--workers", "2", "--scenario", "step_15lb", "--out", str(tmp_path / "o")]
    err_path = tmp_path / "stderr.txt"
    kids: set[int] = set()
    with err_path.open("w") as err_file:
        proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=err_file)
    try:
        deadline = time.monotonic() + 120.0
        while len(kids) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            kids = _descendants(proc.pid)
        assert len(kids) >= 2, err_path.read_text()
        time.sleep(3.0)  # the workers are running chunks
        kids |= _descendants(proc.pid)
        proc.send_signal(sig)
        proc.wait(timeout=60)
        end = time.monotonic() + 15.0
        while any(_alive(k) for k in kids) and time.monotonic() < end:
            time.sleep(0.2)
        assert not [k for k in kids if _alive(k)], "worker processes outlived cwstab sweep"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for k in kids:
            if _alive(k):
                os.kill(k, signal.SIGKILL)
    err = err_path.read_text()
    assert proc.returncode == 2, err
    assert err.strip().splitlines() == [
        f"cwstab: error: sweep: stopped by {sig.name}; its local Dask workers were ended"
    ], err
    assert not (tmp_path / "o" / "sweep.parquet").exists()
