"""A sweep and a tune on a fault scenario count its faults: the batched engine no longer runs it healthy."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from cli_helpers import run_cli

SCENARIO = """
[scenarios.short_faults]
kind = "weight_steps"
duration_s = 15.0
times_s = [2.0]
weights_lb = [15.0]

[scenarios.short_faults.sensor]
nan_bursts = { times_s = [5.0], durations_s = [1.0] }
"""
"""1 s of NaN at 10 Hz: ten readings every gate rejects."""


@pytest.mark.slow
def test_a_sweep_on_a_fault_scenario_counts_its_rejected_readings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(SCENARIO, encoding="utf-8")
    out = tmp_path / "sweep"
    argv = ["sweep", "--config", str(cfg), "--samples", "4", "--workers", "1", "--scenario", "short_faults"]
    code, _, err = run_cli(
        [*argv, "--controller", "pid", "--controller", "mpc_unconstrained", "--out", str(out)], capsys
    )
    assert code == 0, err
    table = pd.read_parquet(out / "sweep.parquet")
    assert len(table) == 8
    assert table["rejected_samples"].tolist() == [10] * 8  # the NaN burst, on every plant, both controllers
    assert table["sensor_failures"].tolist() == [0] * 8
    assert _rerun(table.iloc[5], tmp_path, capsys)["rejected_samples"] == 10  # its rerun file holds the faults


def _rerun(row: pd.Series, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> pd.Series:
    """``metrics.csv`` of the row's rerun command (its ``rerun_toml``, as tests/test_sweep.py reruns one)."""
    f = tmp_path / "rerun.toml"
    f.write_text(row.rerun_toml, encoding="utf-8")
    cmd = row.rerun_toml.splitlines()[0].lstrip("# ").split()
    argv = [a.replace("rerun.toml", str(f)) for a in cmd[1:]] + ["--out", str(tmp_path / "c")]
    code, _, err = run_cli(argv, capsys)
    assert code == 0, err
    return pd.read_csv(tmp_path / "c" / "metrics.csv").iloc[0]


TWO_IMUS = """
[observer]
method = "kalman"
sensors = "all"
R = 3.0461741978670857e-06
Q = [0.0, 0.0, 1000.0]

[[sensors.imu]]
channels = ["angle", "rate"]
rate_sigma_deg_s = 0.0099

[[sensors.imu]]
channels = ["angle", "rate"]
rate_sigma_deg_s = 0.0099
"""


@pytest.mark.slow
def test_a_sweep_on_a_two_imu_fault_scenario_counts_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """imu1 stuck for 10 s (a built-in scenario of two IMUs): the estimator's gates reject its readings."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(TWO_IMUS, encoding="utf-8")
    out = tmp_path / "sweep"
    argv = ["sweep", "--config", str(cfg), "--samples", "2", "--workers", "1", "--scenario", "step_15lb_imu1_stuck"]
    code, _, err = run_cli([*argv, "--controller", "mpc_unconstrained", "--out", str(out)], capsys)
    assert code == 0, err
    table = pd.read_parquet(out / "sweep.parquet")
    assert len(table) == 2
    assert np.all(table["rejected_samples"] > 0), table["rejected_samples"]
    again = _rerun(table.iloc[1], tmp_path, capsys)
    assert again["rejected_samples"] == table["rejected_samples"].iloc[1]


@pytest.mark.slow
def test_a_tune_on_a_fault_ensemble_scenario_counts_its_fault(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The ensemble's runs see a 0.05 rad angle bias to the end: the wing holds the wrong angle, no row settles
    (healthy, every row settles)."""
    cfg = tmp_path / "c.toml"
    bias = "[scenarios.short_faults.sensor]\nbias_steps = { times_s = [5.0], values_rad = [0.05] }\n"
    cfg.write_text(
        SCENARIO.split("[scenarios.short_faults.sensor]")[0]
        + bias
        + '[tune]\nscenarios = ["step_15lb"]\nensemble_samples = 8\ngrid_points = 2\nNp = [15, 40]\n'
        + 'ensemble_scenario = "short_faults"\nmax_not_settled = 1.0\n',
        encoding="utf-8",
    )
    out = tmp_path / "tune"
    argv = ["tune", "--config", str(cfg), "--storage", f"sqlite:///{tmp_path / 's.db'}", "--trials", "2"]
    code, _, err = run_cli([*argv, "--out", str(out), "--check-samples", "8"], capsys)
    assert code == 0, err
    with (out / "trials.csv").open(encoding="utf-8") as f:
        fracs = [float(r["not_settled_frac"]) for r in csv.DictReader(f)]
    assert fracs
    assert np.all(np.array(fracs) == 1.0), fracs


@pytest.mark.parametrize("key", ["ensemble_scenario", "scenarios"])
def test_a_tune_on_a_fault_the_config_cannot_run_is_one_line_before_the_storage(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str
) -> None:
    """imu1's faults on the one-IMU default: refused before any trial (a trial's ConfigError was optuna's traceback)."""
    cfg = tmp_path / "c.toml"
    value = '"step_15lb_imu1_stuck"' if key == "ensemble_scenario" else '["step_15lb_imu1_stuck"]'
    cfg.write_text(f"[tune]\nensemble_samples = 8\ngrid_points = 2\n{key} = {value}\n", encoding="utf-8")
    db, out = tmp_path / "s.db", tmp_path / "tune"
    argv = ["tune", "--config", str(cfg), "--storage", f"sqlite:///{db}", "--trials", "2", "--out", str(out)]
    code, _, err = run_cli(argv, capsys)
    assert code == 2
    assert err.startswith("cwstab: error: scenarios.step_15lb_imu1_stuck.sensor.stuck.imu: expected an IMU"), err
    assert len(err.strip().splitlines()) == 1
    assert not db.exists()
    assert not out.exists()
