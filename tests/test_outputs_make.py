"""mk/report.mk runs no shell code from a user's paths: log names, LOGS, BUILD, OUT and CONFIG."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from make_helpers import copy_project, run_make

from cwstab.model import RollModel
from cwstab.simlog import SimLogSettings, simulate_log, write_log

pytestmark = pytest.mark.slow  # make on a copy of the project: make test, not make check

EVIL_LOGS = ("$(touch${IFS}PWNED1).csv", "q'u`touch${IFS}PWNED2`ote.csv", 'd"q>y&z.csv')
BUILD = "b'x$(touch${IFS}PWNED3)"
CONFIG = "c'`touch${IFS}PWNED4`.toml"


def _make(root: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return run_make(
        root,
        # make expands $ in a command-line value: $$ passes a literal $ to the file names
        "BUILD=" + BUILD.replace("$", "$$"),
        "CONFIG=" + CONFIG.replace("$", "$$"),
        "OUT=o'ut",
        "COMPARE_ARGS=--scenario 'x;touch PWNED5'",
        *args,
    )


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    copy_project(tmp_path)
    (tmp_path / CONFIG).write_text("[mpc]\nNp = 30\n")
    logs = tmp_path / "logs"
    logs.mkdir()
    m = RollModel.nominal()
    for i, name in enumerate(EVIL_LOGS):
        kind = "weight" if i == 0 else "steps"
        write_log(simulate_log(m, SimLogSettings(kind=kind, duration_s=20.0, rate_hz=20.0, seed=i + 1)), logs / name)
    return tmp_path


def _pwned(root: Path) -> list[Path]:
    return list(root.rglob("PWNED*"))  # what the embedded commands would create


def test_model_step_runs_for_real_on_hostile_names(tree: Path) -> None:
    """Issue 8: `$(LOG_FILES)` unquoted in mk/report.mk ran shell code embedded in a log's name."""
    plan = _make(tree, "-n", "report")
    assert plan.returncode == 0, plan.stderr
    assert "/cwstab identify 'logs/$(touch${IFS}PWNED1).csv'" in plan.stdout
    res = _make(tree, "model")
    assert res.returncode == 0, res.stderr
    assert (tree / BUILD / "model.toml").is_file()
    assert "wrote" in res.stdout
    assert _pwned(tree) == []


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("a;b.csv", "may not contain any of ; :"),
        ("a|b.csv", "may not contain any of ; :"),
        ("a b.csv", "may not contain blanks"),
    ],
)
def test_names_make_cannot_carry_are_refused(tree: Path, name: str, message: str) -> None:
    shutil.copy2(tree / "logs" / EVIL_LOGS[0], tree / "logs" / name)
    res = _make(tree, "model")
    assert res.returncode != 0
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("cwstab: error: ")]
    assert len(lines) == 1, res.stderr
    assert message in lines[0]
    assert _pwned(tree) == []
    assert not (tree / BUILD / "model.toml").exists()


def test_a_path_variable_with_a_semicolon_stops_make(tree: Path) -> None:
    res = _make(tree, "model", "OUT=x;touch PWNED6")
    assert res.returncode != 0
    assert "may not contain ';' or ':'" in res.stderr
    assert _pwned(tree) == []
