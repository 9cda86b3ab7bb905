"""`make report` end to end on a small copy of the project: incremental rebuilds and failing steps.

The pipeline runs once (module fixture) on a temporary tree holding the Makefile, mk/, a copy of
the cwstab sources (their mtimes are the pipeline's prerequisites) and two short simulated logs;
the commands come from the venv running the tests. The comparison is cut down (two short
scenarios, via a config and COMPARE_ARGS) and the sweep to 8 samples in one process to keep the test fast; every
step is the real command.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest
from make_helpers import copy_project, run_make

from cwstab.model import RollModel
from cwstab.simlog import SimLogSettings, simulate_log, write_log

pytestmark = pytest.mark.slow  # minutes of closed-loop runs / C builds (still part of make test)

FAST_CONFIG = """\
[scenarios.step_15lb]
kind = "weight_steps"
duration_s = 25.0
times_s = [5.0]
weights_lb = [15.0]
description = "15 lb from t = 5 s (short, for the pipeline test)"

[scenarios.step_25lb]
kind = "weight_steps"
duration_s = 20.0
times_s = [5.0]
weights_lb = [25.0]
description = "25 lb from t = 5 s (short, for the pipeline test)"
"""


def make(root: Path, *args: str, config: str = "fast.toml") -> subprocess.CompletedProcess[str]:
    """Run make in ``root`` with the test's venv and inputs."""
    return run_make(
        root,
        f"CONFIG={config}",
        "COMPARE_ARGS=--scenario step_15lb --scenario step_25lb",
        # the report's sweep step stays in the chain, small and in one process (its command with the default 200
        # samples: 7.5 s of CPU, with these 5.0 s; the sweep itself: tests/test_sweep*.py)
        "SWEEP_SAMPLES=8",
        "SWEEP_ARGS=--workers 1",
        *args,
        extra_env={"NO_COLOR": "1"},
    )


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("pipeline")
    copy_project(root)
    (root / "fast.toml").write_text(FAST_CONFIG)
    logs = root / "logs"
    logs.mkdir()
    m = RollModel.nominal()
    write_log(
        simulate_log(m, SimLogSettings(kind="weight", duration_s=30.0, rate_hz=20.0, seed=1)), logs / "weight.csv"
    )
    write_log(simulate_log(m, SimLogSettings(kind="steps", duration_s=30.0, rate_hz=20.0, seed=2)), logs / "motor.csv")
    res = make(root, "report")
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    return root


def _outputs(root: Path) -> dict[str, bytes]:
    files = ("reports/report.md", "reports/report.pdf", "build/model.toml", "build/design/design.json")
    return {f: (root / f).read_bytes() for f in files}


def _cwstab_error(stderr: str) -> str:
    assert "Traceback" not in stderr
    errors = [ln for ln in stderr.splitlines() if ln.startswith("cwstab: error:")]
    assert len(errors) == 1, stderr
    return errors[0]


def _touch_later(path: Path) -> None:
    t = time.time() + 2.0  # clearly newer than every target, whatever the filesystem's mtime resolution
    os.utime(path, (t, t))


def test_report_built_and_second_run_does_nothing(tree: Path) -> None:
    for f in ("reports/report.md", "reports/report.pdf", "reports/compare/metrics.csv", "build/design/design.json"):
        assert (tree / f).is_file(), f
    assert list((tree / "reports" / "figures").glob("*.png"))
    assert make(tree, "-q", "report").returncode == 0  # up to date: nothing to rebuild
    again = make(tree, "report")
    assert again.returncode == 0
    assert "cwstab" not in again.stdout


def test_switching_config_rebuilds_even_to_an_older_file(tree: Path) -> None:
    other = tree / "other.toml"
    other.write_text(FAST_CONFIG.replace("duration_s = 25.0", "duration_s = 26.0"))
    os.utime(other, (1_000_000_000, 1_000_000_000))  # far older than every output
    assert make(tree, "-q", "design", config="other.toml").returncode == 1
    assert make(tree, "-q", "model", config="fast.toml").returncode == 1  # the switch back is a change too


def test_touching_a_log_rebuilds_the_chain(tree: Path) -> None:
    _touch_later(tree / "logs" / "weight.csv")
    assert make(tree, "-q", "model").returncode == 1
    plan = make(tree, "-n", "report").stdout
    for step in ("cwstab identify", "cwstab design", "cwstab compare", "cwstab report"):
        assert step in plan, plan
    assert "logs/weight.csv" in plan
    assert "--validate" not in plan


def test_broken_log_stops_and_keeps_previous_report(tree: Path) -> None:
    before = _outputs(tree)
    good = (tree / "logs" / "weight.csv").read_text().splitlines()
    cells = good[50].split(",")
    cells[1] = "oops"
    bad = [*good[:50], ",".join(cells), *good[51:]]
    (tree / "logs" / "broken.csv").write_text("\n".join(bad) + "\n")
    try:
        res = make(tree, "report")
    finally:
        (tree / "logs" / "broken.csv").unlink()
    assert res.returncode != 0
    assert "broken.csv" in _cwstab_error(res.stderr)
    assert "cwstab design" not in res.stdout
    assert "cwstab report" not in res.stdout
    assert _outputs(tree) == before


def test_config_with_unknown_key_stops_and_keeps_previous_report(tree: Path) -> None:
    before = _outputs(tree)
    (tree / "bad.toml").write_text(FAST_CONFIG + "\n[mpc]\nhorizon = 30\n")
    res = make(tree, "report", config="bad.toml")
    assert res.returncode != 0
    line = _cwstab_error(res.stderr)
    assert "bad.toml" in line
    assert "mpc.horizon" in line
    assert "unknown" in line
    assert _outputs(tree) == before
    assert not list((tree / "reports").glob(".cwstab-stage-*"))
