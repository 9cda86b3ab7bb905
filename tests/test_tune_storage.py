"""tune's storage and processes under failure: :memory:, a read-only location, tampered trials, a kill during
the base trial, and signals to `tune --workers 2` (no worker outlives cwstab)."""

from __future__ import annotations

import contextlib
import dataclasses
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from cli_helpers import run_cli

from cwstab.cli import main
from cwstab.config import Settings, TuneSettings
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.tune.study import read_trials, run_study

pytestmark = pytest.mark.slow  # optuna studies, killed and resumed: make test, not make check

TINY = TuneSettings(scenarios=("step_15lb",), ensemble_samples=16, grid_points=2, Np=(15.0, 40.0))
NOMINAL = RollModel.nominal()
CONFIG = '[tune]\nscenarios = ["step_15lb"]\nensemble_samples = {n}\ngrid_points = 2\nNp = [15, 40]\n'


def _settings() -> Settings:
    return dataclasses.replace(Settings(), tune=TINY)


def _config(tmp_path: Path, samples: int = 16) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(CONFIG.format(n=samples), encoding="utf-8")
    return p


def _one_line(code: int, err: str, needle: str) -> None:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cwstab: error: ")
    assert needle in lines[0], err


def _states(db: Path) -> list[str]:
    # a read-write connection: after a SIGKILL the journal may need the rollback a read-only one cannot do
    with contextlib.closing(sqlite3.connect(db, timeout=30)) as con:
        return [r[0] for r in con.execute("SELECT state FROM trials ORDER BY number")]


@pytest.mark.parametrize("url", ["sqlite:///:memory:", "sqlite:///file::memory:?cache=shared"])
def test_in_memory_storage_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], url: str) -> None:
    argv = ["tune", "--config", str(_config(tmp_path)), "--storage", url, "--out", str(tmp_path / "o")]
    code, _, err = run_cli(argv, capsys)
    _one_line(code, err, "in-memory database")
    assert not (tmp_path / "o").exists()


@contextlib.contextmanager
def _read_only(directory: Path) -> Iterator[tuple[Path, str]]:
    """``directory`` seen read-only: a read-only bind mount if this machine allows it, else an immutable file."""
    view = directory.parent / (directory.name + "_ro")
    view.mkdir()
    ok = subprocess.run(["mount", "--bind", str(directory), str(view)], capture_output=True, check=False)
    if ok.returncode == 0:
        ro = subprocess.run(["mount", "-o", "remount,ro,bind", str(view)], capture_output=True, check=False)
        try:
            if ro.returncode == 0:
                yield view, "read-only file system"
                return
        finally:  # a file still open in the view (a failing run) makes it busy: detach it lazily then
            if subprocess.run(["umount", str(view)], capture_output=True, check=False).returncode:
                subprocess.run(["umount", "-l", str(view)], capture_output=True, check=False)
    db = directory / "s.db"
    chattr = shutil.which("chattr")
    if chattr is None or subprocess.run([chattr, "+i", str(db)], capture_output=True, check=False).returncode:
        pytest.skip("neither a read-only bind mount nor chattr +i is possible here (root ignores mode bits)")
    try:
        yield directory, "not writable"
    finally:
        subprocess.run([chattr, "-i", str(db)], check=False)


def test_a_read_only_location_is_refused_before_work(tmp_path: Path) -> None:
    """Tested with a read-only bind mount of the study's directory (root: mode bits would not stop it), or, where
    mounting is not allowed, an immutable (chattr +i) study file."""
    d = tmp_path / "d"
    d.mkdir()
    run_study(f"sqlite:///{d / 's.db'}", "s", NOMINAL, _settings(), n_trials=2)
    before = (d / "s.db").read_bytes()
    with _read_only(d) as (where, why):
        t0 = time.monotonic()
        with pytest.raises(ConfigError, match=why):
            run_study(f"sqlite:///{where / 's.db'}", "s", NOMINAL, _settings(), n_trials=3, resume=True)
        assert time.monotonic() - t0 < 5  # refused at open, before any trial
    assert (d / "s.db").read_bytes() == before
    assert len(read_trials(f"sqlite:///{d / 's.db'}", "s")) == 2


@pytest.fixture(scope="module")
def finished_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2-trial study written by `cwstab tune` (in this process), once for the tampering tests to copy."""
    d = tmp_path_factory.mktemp("tune-study")
    db = d / "s.db"
    argv = ["tune", "--config", str(_config(d)), "--storage", f"sqlite:///{db}", "--trials", "2", "--check-samples"]
    with pytest.raises(SystemExit) as exc:
        main([*argv, "16", "--out", str(d / "first")])
    assert exc.value.code in (0, None)
    return db


@pytest.mark.parametrize(
    ("sql", "needle"),
    [
        ("UPDATE trial_values SET value = 'nan' WHERE objective = 0", "holds values cwstab never writes"),
        ("UPDATE trial_values SET value = 9e999 WHERE objective = 1", "holds values cwstab never writes"),
        ("UPDATE trial_values SET value = NULL WHERE objective = 0", "cannot read"),
    ],
)
def test_tampered_trials_are_refused_at_open(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], finished_study: Path, sql: str, needle: str
) -> None:
    db = tmp_path / "s.db"
    shutil.copy(finished_study, db)
    cfg = _config(tmp_path)
    base = ["tune", "--config", str(cfg), "--storage", f"sqlite:///{db}", "--trials", "2", "--check-samples", "16"]
    with contextlib.closing(sqlite3.connect(db)) as con:
        con.execute(sql)
        con.commit()
    code, _, err = run_cli([*base, "--resume", "--out", str(tmp_path / "o")], capsys)
    _one_line(code, err, needle)
    assert not (tmp_path / "o").exists()


def test_a_damaged_page_is_refused_at_open(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    run_study(f"sqlite:///{db}", "s", NOMINAL, _settings(), n_trials=2)
    data = bytearray(db.read_bytes())
    page = 4096
    assert len(data) > 3 * page
    data[2 * page + 8 : 3 * page] = b"\xa5" * (page - 8)  # a page's content overwritten, the header intact
    db.write_bytes(bytes(data))
    with pytest.raises(ConfigError, match=str(db)):
        run_study(f"sqlite:///{db}", "s", NOMINAL, _settings(), n_trials=3, resume=True)


def _cwstab() -> str:
    exe = shutil.which("cwstab", path=str(Path(sys.executable).parent))
    assert exe
    return exe


@pytest.mark.slow
def test_resume_after_a_kill_during_the_base_trial_scores_the_default(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGKILL of `cwstab tune` while its base-design trial runs; `--resume` evaluates the base design again."""
    db = tmp_path / "s.db"
    cfg = _config(tmp_path, samples=4000)  # a base trial of seconds: long enough to be killed in it
    argv = ["tune", "--config", str(cfg), "--storage", f"sqlite:///{db}", "--trials", "2", "--check-samples", "16"]
    proc = subprocess.Popen([_cwstab(), *argv, "--out", str(tmp_path / "o")], stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 120
        while time.monotonic() < end and proc.poll() is None:
            if db.exists() and _states_safe(db)[:1] == ["RUNNING"]:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "tune ended before its base trial could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _states(db) == ["RUNNING"]  # what the kill leaves: the base trial neither finished nor queued
    code, out, err = run_cli([*argv, "--resume", "--out", str(tmp_path / "o")], capsys)
    assert code == 0, err
    assert "default: worst settle" in out
    trials = read_trials(f"sqlite:///{db}", "cwstab-tune")
    assert [t.is_default for t in trials].count(True) == 1
    assert _states(db)[0] == "FAIL"  # the killed one, marked so
    md = (tmp_path / "o" / "tune.md").read_text(encoding="utf-8")
    trial_row = next(line for line in md.splitlines() if line.startswith("| trial |"))
    assert "—" not in trial_row, trial_row  # the default column is filled


def _states_safe(db: Path) -> list[str]:
    try:
        return _states(db)
    except sqlite3.Error:  # the schema is still being created
        return []


def _descendants(pid: int) -> list[int]:
    import psutil

    try:
        return [p.pid for p in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _alive(pid: int) -> bool:
    import psutil

    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL])
def test_no_worker_outlives_tune(tmp_path: Path, sig: signal.Signals) -> None:
    db = tmp_path / "s.db"
    argv = ["tune", "--config", str(_config(tmp_path)), "--storage", f"sqlite:///{db}", "--trials", "200"]
    proc = subprocess.Popen(
        [_cwstab(), *argv, "--workers", "2", "--out", str(tmp_path / "o")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    kids: list[int] = []
    try:
        end = time.monotonic() + 150
        while time.monotonic() < end and proc.poll() is None:  # both workers up, the study under way
            kids = _descendants(proc.pid)
            if len(kids) >= 2 and _states_safe(db).count("COMPLETE") >= 1:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        kids = _descendants(proc.pid)
        assert len(kids) >= 2
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    end = time.monotonic() + 15
    while time.monotonic() < end and any(_alive(k) for k in kids):
        time.sleep(0.2)
    assert not [k for k in kids if _alive(k)], "worker processes outlived cwstab"
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1, err  # no BrokenPipeError, no leaked-semaphore warning
        assert f"stopped by {sig.name}" in lines[0]
    n = _states(db).count("COMPLETE")
    time.sleep(2)
    assert _states(db).count("COMPLETE") == n < 200  # nobody goes on with the study


@pytest.mark.dask
def test_tune_on_a_silent_scheduler_is_one_line_in_time(tmp_path: Path) -> None:
    """`tune --scheduler` reaches the cluster as `sweep --scheduler` does: a listener that never answers is
    refused in one line within the connection timeout (5 s per step), before any work, not a hang."""
    import socket

    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(4)  # accepted by the kernel, never answered
        addr = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
        url = f"sqlite:///{tmp_path / 's.db'}"
        t0 = time.monotonic()
        with pytest.raises(ConfigError, match="no Dask scheduler answered") as info:
            run_study(url, "s", NOMINAL, _settings(), n_trials=4, workers=2, scheduler=addr)
        took = time.monotonic() - t0
    assert "\n" not in str(info.value)
    assert took < 20  # at most 3 × 5 s of connection steps
    assert not (tmp_path / "s.db").exists()  # refused before the study was created
