"""model.toml has one reader (cwstab/artifacts/model_toml.py): tune, sweep, report and the steps go through it."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from cli_helpers import run_cli

from cwstab.artifacts.model_toml import design_model, read_design_model, read_model_file
from cwstab.config import Settings
from cwstab.errors import ModelError
from cwstab.model import RollModel
from cwstab.steps.target import target_design_model
from cwstab.sweep.ensemble import read_covariance
from cwstab.tune.evaluate import read_stderr, tuning_grid

MODEL = "[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n"


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "model.toml"
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        (MODEL + '[stderr]\nK = "wide"\n', "[stderr].K: expected a number"),
        (MODEL + "[stderr]\nJ = -3.0\n", "[stderr].J: expected >= 0"),
        (MODEL + "[stderr\nJ = 1.0\n", "model.toml"),
        (MODEL + "[ci95]\nJ = 6300.0\n", "ci95.J: expected [low, high]"),
        ("[model]\nJ = 6374.5\nK = 25489.0\n", "model.toml"),
    ],
    ids=["stderr_text", "stderr_negative", "bad_toml", "ci95_scalar", "no_B"],
)
def test_a_tampered_model_fed_to_tune_is_the_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expect: str
) -> None:
    """The old tune reader swallowed a bad file (returning no [stderr]); now it is the error naming the field."""
    m = _write(tmp_path, text)
    out = tmp_path / "tune"
    argv = ["tune", "--model", str(m), "--storage", f"sqlite:///{tmp_path / 't.db'}", "--out", str(out)]
    code, _, err = run_cli([*argv, "--trials", "1"], capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"cwstab: error: {m}"), err
    assert expect in lines[0], err
    assert not out.exists()
    assert not (tmp_path / "t.db").exists()
    with pytest.raises(ModelError, match=r"model\.toml"):
        read_stderr(m)


def test_an_unestimated_stderr_does_not_widen_the_tuning_grid(tmp_path: Path) -> None:
    """identify writes inf/nan for a standard error it could not estimate; the grid keeps its least widths."""
    m = _write(tmp_path, MODEL + "[stderr]\nJ = 16.9\nK = inf\nB = nan\nTd = inf\n")
    assert read_stderr(m) == {"J": 16.9}
    assert math.isinf(read_model_file(m).stderr["K"])
    s = Settings()
    grid = tuning_grid(read_model_file(m).model, s.mpc.Ts, s.tune, read_stderr(m))
    assert all(math.isfinite(v) for axis in (grid.J, grid.K, grid.B, grid.dTd_s) for v in axis)
    assert grid.K[-1] == pytest.approx(1 + s.tune.grid_rel)
    assert max(grid.dTd_s) == pytest.approx(s.tune.grid_td_samples * s.mpc.Ts)
    cov = read_covariance(m)  # the sweep's diagonal fallback: only the known standard error
    assert cov is not None
    assert cov.names == ("J",)
    assert cov.origin == "stderr"
    assert cov.matrix[0, 0] == pytest.approx(16.9**2)


def test_the_target_step_designs_on_td_plus_tm(tmp_path: Path) -> None:
    """``python -m cwstab.steps.target --model M`` used the raw [model] and so ignored a fitted motor lag."""
    m = _write(tmp_path, MODEL.replace("Td = 1.0", "Td = 1.0\nTm = 0.05"))
    assert read_model_file(m).model.Tm == 0.05
    model = target_design_model(m)
    assert model == RollModel(6374.5, 25489.0, 3000.0, 1.05)
    assert model.Tm == 0.0
    assert target_design_model(None) == RollModel.nominal()
    designed, notes = read_design_model(m, delay=0.8)
    assert designed.Td == pytest.approx(0.85)
    assert notes[0].startswith("Td = 0.8")
    assert "Td_eff = Td + Tm" in notes[1]
    with pytest.raises(ModelError, match="no Td"):
        target_design_model(_write(tmp_path, MODEL.replace("Td = 1.0\n", "")))
    assert design_model(RollModel.nominal()) == (RollModel.nominal(), ())
