"""compare --limit and the report's limit and tuning sections, through the real commands."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from cli_helpers import run_cli
from pypdf import PdfReader

from cwstab.artifacts.limit_csv import read_limit_csv

pytestmark = pytest.mark.slow  # a tuning study and its report: make test, not make check


def test_compare_limit_and_report_sections(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "model.toml"
    model.write_text("[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n", encoding="utf-8")
    cfg = tmp_path / "cfg.toml"
    cfg.write_text('[tune]\nscenarios = ["step_15lb"]\nensemble_samples = 16\ngrid_points = 2\n', encoding="utf-8")
    code, _, err = run_cli(["design", str(model), "--config", str(cfg), "--out", str(tmp_path / "d")], capsys)
    assert code == 0, err
    argv = ["compare", "--model", str(model), "--config", str(cfg), "--scenario", "step_15lb"]
    code, stdout, err = run_cli(
        [*argv, "--controller", "mpc_unconstrained", "--limit", "--out", str(tmp_path / "c")], capsys
    )
    assert code == 0, err
    assert "settle×lim" in stdout
    lim = read_limit_csv(tmp_path / "c" / "limit.csv")
    assert lim[0]["settling_time_s"] == pytest.approx(1.7, abs=1e-6)
    with open(tmp_path / "c" / "metrics.csv", encoding="utf-8") as fh:
        settle = float(next(csv.DictReader(fh))["settling_time_s"])
    md = (tmp_path / "c" / "compare.md").read_text(encoding="utf-8")
    assert f"{settle / 1.7:.2f}×" in md  # the ratio in compare.md is the measured settle over the limit
    tune = ["tune", "--config", str(cfg), "--storage", f"sqlite:///{tmp_path / 's.db'}", "--trials", "3"]
    code, _, err = run_cli([*tune, "--check-samples", "16", "--out", str(tmp_path / "t")], capsys)
    assert code == 0, err
    rep = ["report", "--model", str(model), "--design", str(tmp_path / "d"), "--compare", str(tmp_path / "c")]
    code, stdout, err = run_cli(
        [*rep, "--config", str(cfg), "--tune", str(tmp_path / "t"), "--out", str(tmp_path / "r")], capsys
    )
    assert code == 0, err
    text = (tmp_path / "r" / "report.md").read_text(encoding="utf-8")
    assert "## Distance to the physical limit" in text
    assert f"{settle / 1.7:.2f}×" in text
    assert "## Tuning" in text
    assert (tmp_path / "r" / "figures" / "limit_step_15lb.png").stat().st_size > 1000
    assert (tmp_path / "r" / "figures" / "tune_pareto.png").stat().st_size > 1000
    pdf = "".join(p.extract_text() for p in PdfReader(str(tmp_path / "r" / "report.pdf")).pages)
    assert "Distance to the physical limit" in pdf
    assert "Tuning" in pdf
    code, _, err = run_cli([*rep, "--tune", str(tmp_path / "nope"), "--out", str(tmp_path / "r2")], capsys)
    assert code == 2
    assert "tuning directory not found" in err
    assert not (tmp_path / "r2").exists()
