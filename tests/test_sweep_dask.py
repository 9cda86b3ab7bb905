"""Dask for real: a LocalCluster of 2 processes, and a scheduler + worker started as separate processes."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from cwstab.config import Settings
from cwstab.model import RollModel
from cwstab.sweep.run import SweepRun, run_sweep
from cwstab.sweep.spec import build_spec, with_sweep

pytestmark = [pytest.mark.slow, pytest.mark.dask]

SHORT = {
    "step_30lb_short": {"kind": "weight_steps", "duration_s": 20.0, "times_s": [2.0], "weights_lb": [30.0]},
    "turb_short": {"kind": "turbulence", "duration_s": 20.0, "mean_kmh": 10.0, "start_s": 2.0},
}
SETTINGS = with_sweep(
    Settings(scenarios=SHORT),
    samples=8,
    chunk_size=2,
    source="nominal",
    J="normal(6374.5, 600)",
    Td="uniform(0.9, 1.15)",
    scenarios=("step_30lb_short", "turb_short"),
    controllers=("pid", "mpc_constrained"),
)
TIMING = ("step_ms_median", "step_ms_p99")


def _same(a: SweepRun, b: SweepRun) -> None:
    assert a.columns.keys() == b.columns.keys()
    for k in a.columns:
        if k in TIMING:  # wall time, the only column that may differ
            continue
        x, y = a.columns[k], b.columns[k]
        if x.dtype == object:
            assert (x == y).all(), k
        else:
            assert np.array_equal(x, y, equal_nan=True), k


@pytest.fixture(scope="module")
def local_run() -> SweepRun:
    return run_sweep(build_spec(RollModel.nominal(), SETTINGS), workers=1)


def test_local_cluster_and_a_killed_worker_give_the_local_result(local_run: SweepRun) -> None:
    from distributed import LocalCluster

    spec = build_spec(RollModel.nominal(), SETTINGS)
    with LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1", dashboard_address="127.0.0.1:0"
    ) as cluster:
        addr = cluster.scheduler_address
        killed: list[int] = []

        def kill_one(n_done: int, client: Any) -> None:
            if n_done == 1 and not killed:
                pids = client.run(os.getpid)
                pid = sorted(pids.values())[0]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        after_kill = run_sweep(spec, scheduler=addr, on_chunk=kill_one)
    assert killed  # a worker process was SIGKILLed after the first chunk; its chunk was rerun elsewhere
    assert after_kill.workers == 2
    assert after_kill.blas_threads == 1  # threadpoolctl's limit seen inside the workers
    assert os.getpid() not in after_kill.pids  # the chunks ran in the worker processes
    _same(local_run, after_kill)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for_port(port: int, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise AssertionError(f"nothing listens on 127.0.0.1:{port}")


def test_cli_sweep_on_a_separate_scheduler_and_worker(tmp_path: Path) -> None:
    dask = shutil.which("dask", path=str(Path(sys.executable).parent))
    cwstab = shutil.which("cwstab", path=str(Path(sys.executable).parent))
    assert dask
    assert cwstab
    cfg = tmp_path / "sweep.toml"
    cfg.write_text(
        '[sweep]\nsamples = 4\nchunk_size = 2\nsource = "nominal"\nJ = "normal(6374.5, 600)"\n'
        'scenarios = ["short"]\ncontrollers = ["mpc_unconstrained"]\n'
        '[scenarios.short]\nkind = "turbulence"\nduration_s = 15.0\nmean_kmh = 10.0\nstart_s = 2.0\n',
        encoding="utf-8",
    )
    port = _free_port()
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )
    ]
    try:
        _wait_for_port(port, 30)
        procs.append(
            subprocess.Popen(
                [
                    dask,
                    "worker",
                    f"tcp://127.0.0.1:{port}",
                    "--nthreads",
                    "1",
                    "--nworkers",
                    "1",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                env=env,
            )
        )
        remote = subprocess.run(
            [
                cwstab,
                "sweep",
                "--config",
                str(cfg),
                "--scheduler",
                f"tcp://127.0.0.1:{port}",
                "--out",
                str(tmp_path / "remote"),
            ],
            capture_output=True,
            text=True,
            timeout=180,
            check=False,
        )
        assert remote.returncode == 0, remote.stderr
        assert f"Dask cluster tcp://127.0.0.1:{port}" in remote.stdout
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    from cwstab.config import load_settings
    from cwstab.sweep.spec import sweep

    local = sweep(RollModel.nominal(), with_sweep(load_settings(cfg), workers=1))
    assert local.run.where == "this process"
    a = local.table.drop(columns=list(TIMING))
    b = pd.read_parquet(tmp_path / "remote" / "sweep.parquet").drop(columns=list(TIMING))
    pd.testing.assert_frame_equal(a, b, check_dtype=False)
    c = pd.read_csv(tmp_path / "remote" / "summary.csv")
    pd.testing.assert_frame_equal(local.summary, c, check_dtype=False, rtol=1e-5)
