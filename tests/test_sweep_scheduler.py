"""sweep --scheduler failures named in one line, in time: bad addresses, a silent listener, an HTTP server,
a scheduler without workers, and a scheduler killed mid-sweep (chunks done kept, or finished here)."""

from __future__ import annotations

import gc
import http.server
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from cli_helpers import run_cli

from cwstab.config import Settings
from cwstab.errors import ConfigError, CwstabError
from cwstab.model import RollModel
from cwstab.steps.sweep import PARTIAL_FILE, SweepRequest, sweep_step
from cwstab.sweep.run import SweepLost, run_sweep
from cwstab.sweep.scheduler import connect
from cwstab.sweep.spec import build_spec, with_sweep

SHORT = {"short": {"kind": "weight_steps", "duration_s": 6.0, "times_s": [1.0], "weights_lb": [15.0]}}
SETTINGS = with_sweep(
    Settings(scenarios=SHORT),
    samples=12,
    chunk_size=2,
    source="nominal",
    J="normal(6374.5, 600)",
    scenarios=("short",),
    controllers=("mpc_unconstrained",),
)


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cwstab: error: "), err
    return lines[0]


def _sweep_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str, float]:
    """cwstab sweep in-process: exit code, everything on stderr (after a GC), seconds."""
    argv = ["sweep", "--source", "nominal", "--samples", "4", "--out", str(tmp_path / "out"), *extra]
    t0 = time.monotonic()
    code, _, err = run_cli(argv, capsys)
    took = time.monotonic() - t0
    gc.collect()  # a half-built Client's __del__ would print "Exception ignored in ..." here
    err += capsys.readouterr().err
    return code, err, took


@pytest.mark.parametrize(
    ("address", "needle"),
    [
        ("tls://127.0.0.1:1", "tls:// needs a CA and a client certificate"),
        ("tcp://[::1", "Invalid IPv6 URL"),
        ("tcp://", "no host"),
        ("inproc://x", "scheme inproc:// not supported"),
        ("tcp://h:1/x", "nothing after the port"),
        ("tcp://127.0.0.1:99999", "expected tcp://host:port"),
        ("localhost:1", "expected an address like tcp://"),
    ],
)
def test_a_bad_address_is_one_line_and_nothing_else(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], address: str, needle: str
) -> None:
    code, err, _ = _sweep_cli(tmp_path, capsys, "--scheduler", address)
    assert code == 2
    assert needle in _one_line(err), err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["0", "-1", "nan", "1e9"])
def test_a_bad_connect_timeout(tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str) -> None:
    code, err, _ = _sweep_cli(tmp_path, capsys, "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", value)
    assert code == 2
    assert "--connect-timeout" in _one_line(err)


@pytest.fixture
def silent_listener() -> Iterator[int]:
    """A TCP listener on 127.0.0.1 that accepts every connection and never answers."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.2)
    held: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])
            except TimeoutError:
                continue
            except OSError:
                return

    th = threading.Thread(target=accept, daemon=True)
    th.start()
    try:
        yield int(srv.getsockname()[1])
    finally:
        stop.set()
        th.join(5)
        for c in held:
            c.close()
        srv.close()


@pytest.fixture
def http_server() -> Iterator[int]:
    """A local HTTP server (answers HTTP, not Dask)."""

    class Quiet(http.server.BaseHTTPRequestHandler):
        def log_message(self, format: str, *args: Any) -> None:
            pass

    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    try:
        yield int(srv.server_address[1])
    finally:
        srv.shutdown()
        srv.server_close()


@pytest.mark.dask
@pytest.mark.parametrize("server", ["silent_listener", "http_server"])
def test_something_that_does_not_speak_dask(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], request: pytest.FixtureRequest, server: str
) -> None:
    port = request.getfixturevalue(server)
    addr = f"tcp://127.0.0.1:{port}"
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="no Dask scheduler answered"):
        connect(addr, 1.0)
    assert time.monotonic() - t0 < 4.5  # 1 s per step (TCP, handshake, reply), not the 90 s hang of old
    code, err, _ = _sweep_cli(tmp_path, capsys, "--scheduler", addr, "--connect-timeout", "1")
    assert code == 2
    assert "no Dask scheduler answered within 1 s" in _one_line(err), err
    assert not (tmp_path / "out").exists()


@pytest.mark.dask
def test_nothing_listening(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: refused
        t0 = time.monotonic()
        with pytest.raises(ConfigError, match="Connection refused"):
            connect(f"tcp://127.0.0.1:{port}", 1.0)
        assert time.monotonic() - t0 < 2
        code, err, _ = _sweep_cli(tmp_path, capsys, "--scheduler", f"tcp://127.0.0.1:{port}")
    assert code == 2
    assert "Connection refused" in _one_line(err), err


@pytest.mark.dask
def test_a_scheduler_without_workers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=0, processes=False, protocol="tcp://", host="127.0.0.1", dashboard_address="127.0.0.1:0"
    ) as lc:
        t0 = time.monotonic()
        with pytest.raises(ConfigError, match="the scheduler has no workers") as info:
            run_sweep(build_spec(RollModel.nominal(), SETTINGS), scheduler=lc.scheduler_address, connect_timeout_s=1)
        assert time.monotonic() - t0 < 6  # probe (immediate), the client, 1 s for a first worker
        code, err, _ = _sweep_cli(tmp_path, capsys, "--scheduler", lc.scheduler_address, "--connect-timeout", "1")
    assert "none joined within 1 s" in str(info.value)
    assert code == 2
    assert "has no workers" in _one_line(err)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start_cluster() -> tuple[subprocess.Popen[bytes], subprocess.Popen[bytes], str]:
    """`dask scheduler` and one single-threaded `dask worker`, as separate processes on 127.0.0.1."""
    dask = shutil.which("dask", path=str(Path(sys.executable).parent))
    assert dask
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    sched = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **quiet)  # type: ignore[call-overload]
    worker = subprocess.Popen(  # type: ignore[call-overload]
        [dask, "worker", addr, "--nthreads", "1", "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1"], **quiet
    )
    return sched, worker, addr


def _stop(*procs: subprocess.Popen[bytes]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@pytest.mark.dask
@pytest.mark.slow
def test_a_scheduler_killed_mid_sweep(tmp_path: Path) -> None:
    """SIGKILL of the scheduler after the first chunk: exit 2 naming the missing chunks, the done ones kept in
    sweep.partial.parquet; with --fallback local the sweep completes here and equals the local sweep."""
    from distributed import Client

    local = run_sweep(build_spec(RollModel.nominal(), SETTINGS), workers=1)
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        '[sweep]\nsamples = 12\nchunk_size = 2\nsource = "nominal"\nJ = "normal(6374.5, 600)"\n'
        'scenarios = ["short"]\ncontrollers = ["mpc_unconstrained"]\n'
        '[scenarios.short]\nkind = "weight_steps"\nduration_s = 6.0\ntimes_s = [1.0]\nweights_lb = [15.0]\n',
        encoding="utf-8",
    )
    for fallback in ("none", "local"):
        sched, worker, addr = _start_cluster()
        try:
            with Client(addr, timeout=60, set_as_default=False) as c:  # both up before the sweep starts
                c.wait_for_workers(1, timeout=60)

            def kill_scheduler(n_done: int, client: Any, sched: subprocess.Popen[bytes] = sched) -> None:
                if n_done == 1:
                    os.kill(sched.pid, signal.SIGKILL)

            out = tmp_path / f"out_{fallback}"
            req = SweepRequest(out, config=cfg, scheduler=addr, connect_timeout=2.0, fallback=fallback)
            t0 = time.monotonic()
            if fallback == "none":
                with pytest.raises(SweepLost) as info:
                    sweep_step(req, on_chunk=kill_scheduler)
                assert isinstance(info.value, CwstabError)  # the CLI's one line and exit 2
                msg = str(info.value)
                assert "\n" not in msg
                assert f"lost the Dask scheduler {addr}" in msg or "lost the Dask scheduler" in msg
                lost = info.value
                assert lost.done >= 1
                assert lost.missing >= 1
                assert lost.done + lost.missing == 6
                assert f"{lost.missing} chunks ({2 * lost.missing} samples) missing" in msg
                part = pd.read_parquet(out / PARTIAL_FILE)
                assert len(part) == 2 * lost.done  # the chunks done, one row per sample
                assert not (out / "sweep.parquet").exists()  # not passed off as a complete sweep
                rows = {int(s): i for i, s in enumerate(local.columns["sample"])}
                for _, r in part.iterrows():
                    i = rows[int(r["sample"])]
                    assert r["iae_m_s"] == local.columns["iae_m_s"][i]
            else:
                run = sweep_step(req, on_chunk=kill_scheduler)
                assert "chunks run in this process" in run.result.run.where
                got = run.result.run.columns
                for k in ("sample", "iae_m_s", "peak_tip_m", "settling_time_s"):
                    assert np.array_equal(got[k], local.columns[k], equal_nan=True), k
                assert (out / "sweep.parquet").exists()
            assert time.monotonic() - t0 < 60
        finally:
            _stop(worker, sched)
