"""`cwstab compare` flags what no plant can mean (issue 22): a tip peak beyond a 90° roll, and true readings
rejected by the sensor gate in a run without sensor faults — one warning line each, the run still exits 0."""

from __future__ import annotations

from pathlib import Path

import pytest
from cli_helpers import run_cli

SCENARIO = "[scenarios.hard]\nkind = 'torque_steps'\nduration_s = 12\ntimes_s = [1]\ntorques_Nm = [{torque}]\n"


def _compare(tmp_path: Path, capsys: pytest.CaptureFixture[str], config: str) -> tuple[int, str]:
    cfg = tmp_path / "c.toml"
    cfg.write_text(config, encoding="utf-8")
    code, _, err = run_cli(["compare", "--config", str(cfg), "--scenario", "hard", "--controller", "pid"], capsys)
    return code, err


def test_a_peak_beyond_a_90_degree_roll_is_flagged(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 2e5 N·m on K = 25 489 N·m/rad: a static roll of ~8 rad, tip far beyond arm·π/2
    code, err = _compare(tmp_path, capsys, SCENARIO.format(torque=2e5) + "[noise]\nimu_sigma_deg = 0.0\n")
    assert code == 0
    assert "beyond a 90° roll" in err
    assert "cwstab: warning: RuntimeWarning: hard · pid: peak tip" in err


def test_true_readings_rejected_without_faults_are_flagged(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a gate of 1e-4 rad around the prediction rejects the roll that a 300 N·m step really causes
    cfg = SCENARIO.format(torque=300) + "[safety]\ninnovation_gate_sigma = 0.01\ninnovation_gate_floor_rad = 1e-4\n"
    code, err = _compare(tmp_path, capsys, cfg)
    assert code == 0
    assert "readings of a run without sensor faults" in err
    assert "innovation_gate_floor_rad" in err
