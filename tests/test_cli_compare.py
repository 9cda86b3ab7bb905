"""`cwstab compare` from the command line: outputs and one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from cli_helpers import TINY_CONFIG
from cli_helpers import run_cli as _run


@pytest.fixture
def cfg(tmp_path: Path) -> Path:
    p = tmp_path / "design.toml"
    p.write_text(TINY_CONFIG, encoding="utf-8")
    return p


def test_compare_writes_outputs(tmp_path: Path, cfg: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code, stdout, _ = _run(
        ["compare", "--config", str(cfg), "--scenario", "tiny", "--controller", "pid",
         "--controller", "mpc_unconstrained", "--out", str(out)],
        capsys,
    )  # fmt: skip
    assert code == 0
    assert "tiny" in stdout
    assert "mpc_unconstrained" in stdout
    assert sorted(p.name for p in out.iterdir()) == [
        ".cwstab-manifest.json", "compare.md", "compare_tiny.png", "metrics.csv", "trajectories.csv",
    ]  # fmt: skip
    assert len((out / "metrics.csv").read_text(encoding="utf-8").splitlines()) == 3


def test_compare_motor_plant(cfg: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, stdout, _ = _run(
        ["compare", "--config", str(cfg), "--scenario", "tiny", "--controller", "pid", "--plant", "motors"], capsys
    )
    assert code == 0
    assert "motors" in stdout


def test_help_text(capsys: pytest.CaptureFixture[str]) -> None:
    code, stdout, _ = _run(["compare", "--help"], capsys)
    assert code == 0
    for opt in ("--model", "--config", "--scenario", "--controller", "--out", "--plant"):
        assert opt in stdout


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        (["--scenario", "nope"], "scenario 'nope': unknown (known: step_15lb"),
        (["--controller", "lqr"], "--controller 'lqr': unknown"),
        (["--plant", "rocket"], "--plant: expected"),
        (["--model", "/nonexistent/model.toml"], "/nonexistent/model.toml: cannot read model file"),
        (["--config", "/nonexistent/design.toml"], "/nonexistent/design.toml: cannot read config file"),
    ],
)
def test_errors_are_one_line(
    tmp_path: Path, extra: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code, _, err = _run(["compare", *extra, "--out", str(out)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cwstab: error: ")
    assert fragment in lines[0]
    assert not out.exists() or list(out.iterdir()) == []


def test_invalid_model_parameter_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "model.toml"
    model.write_text("[model]\nJ = -1\nK = 25489\nB = 3000\nTd = 1\n", encoding="utf-8")
    code, _, err = _run(["compare", "--model", str(model), "--scenario", "step_15lb"], capsys)
    assert code == 2
    assert "[model].J" in err
    assert len(err.strip().splitlines()) == 1


def test_invalid_config_scenario_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[scenarios.gusty]\nkind = 'cosine_gust'\nduration_s = 5\nstart_s = 1\n", encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = _run(["compare", "--config", str(cfg), "--out", str(out)], capsys)
    assert code == 2
    assert "scenarios.gusty.length_s: missing" in err
    assert not out.exists()


def test_out_that_is_a_file_fails_before_running(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file.txt"
    f.write_text("keep", encoding="utf-8")
    code, _, err = _run(["compare", "--out", str(f)], capsys)
    assert code == 2
    assert "--out must be a directory" in err
    assert f.read_text(encoding="utf-8") == "keep"
