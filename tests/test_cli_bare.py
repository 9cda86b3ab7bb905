"""Issue 20: the main commands run bare on the nominal wing (exit 0, nothing written into the cwd), and a
bare sweep samples the documented default spread.

Each bare command runs once (``slow``: the full default runs take 10-60 s on this machine); the fast tests
check the same defaults on a small ensemble or one scenario.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from cli_helpers import run_cli

from cwstab.config import Settings, SweepSettings, with_tau_max
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.steps.sweep import NOMINAL_SPREAD_REL, nominal_spread
from cwstab.sweep.ensemble import build_ensemble


@pytest.fixture
def cwd(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty working directory: a bare command must leave it empty."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_nominal_spread_is_the_documented_one() -> None:
    settings = nominal_spread(Settings(), RollModel.nominal())
    ens = build_ensemble(RollModel.nominal(), dataclasses.replace(settings.sweep, samples=4000))
    for p, v in (("J", 6374.5), ("K", 25489.0), ("B", 3000.0)):
        x = getattr(ens, p)
        assert abs(x.mean() / v - 1) < 0.01, p
        assert abs(x.std() / v - NOMINAL_SPREAD_REL) < 0.01, p
    assert abs(ens.Td.std() - 0.1 * 2 / 3) < 0.005
    stated = nominal_spread(Settings(sweep=SweepSettings(J="normal(6000, 1)")), RollModel.nominal())
    assert stated.sweep.J == "normal(6000, 1)"  # a stated distribution is kept
    nominal = Settings(sweep=SweepSettings(source="nominal"))
    assert nominal_spread(nominal, RollModel.nominal()) == nominal  # no spread asked for: none added


def test_with_tau_max() -> None:
    s = Settings()
    assert with_tau_max(s, None) is s
    assert with_tau_max(s, 500.0).wing.tau_max_Nm == 500.0
    with pytest.raises(ConfigError, match="--tau-max"):
        with_tau_max(s, 0.0)


def test_small_sweep_without_model_or_out(cwd: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["sweep", "--samples", "8", "--workers", "1", "--scenario", "step_15lb", "--controller", "pid"]
    code, out, err = run_cli(argv, capsys)
    assert code == 0, err
    assert "plants: J ~ normal(6374.5, 637.45), K ~ normal(25489, 2548.9), B ~ normal(3000, 300)" in out
    assert "nothing written" in out
    assert list(cwd.iterdir()) == []


def test_sweep_of_a_model_without_spread_says_what_it_needs(cwd: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (cwd / "m.toml").write_text("[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n")
    code, _, err = run_cli(["sweep", "--model", "m.toml", "--samples", "8", "--workers", "1"], capsys)
    assert code == 2
    assert err.count("\n") == 1, err
    assert "needs a model.toml with [covariance] or [stderr]" in err


def test_design_refuses_an_unknown_scenario_kind(cwd: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (cwd / "c.toml").write_text("[scenarios.gust]\nkind = 'cosine_gusst'\nduration_s = 10.0\n")
    code, _, err = run_cli(["design", "--config", "c.toml", "--out", "d"], capsys)
    assert code == 2
    assert err.startswith("cwstab: error: scenarios.gust.kind: "), err
    assert err.count("\n") == 1, err
    assert sorted(p.name for p in cwd.iterdir()) == ["c.toml"]


def test_design_model_option_and_positional_conflict(cwd: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["design", "a.toml", "--model", "b.toml"], capsys)
    assert code == 2
    assert "two different models" in err
    code, _, err = run_cli(["design", "--target", "cortex-m4"], capsys)
    assert code == 2
    assert "--target: the cross build needs --out DIR" in err
    assert list(cwd.iterdir()) == []


@pytest.mark.slow
def test_bare_design_prints_and_writes_nothing(cwd: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli(["design"], capsys)
    assert code == 0, err
    assert "robustness grid" in out
    assert "nothing written" in out
    assert list(cwd.iterdir()) == []
    (cwd / "m.toml").write_text("[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n")
    h_opt = run_cli(["design", "--model", "m.toml", "--tau-max", "600"], capsys)[1].splitlines()[-1]
    h_pos = run_cli(["design", "m.toml", "--tau-max", "600"], capsys)[1].splitlines()[-1]
    assert h_opt == h_pos  # --model and the positional are one option
    assert h_opt.split(":")[0] != out.splitlines()[-1].split(":")[0]  # --tau-max changes the design


@pytest.mark.slow
def test_bare_limit(cwd: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli(["limit"], capsys)
    assert code == 0, err
    for sc in ("step_15lb", "step_25lb", "step_30lb"):
        assert sc in out
    assert list(cwd.iterdir()) == []


@pytest.mark.slow
def test_bare_compare(cwd: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from cwstab.controllers.registry import CONTROLLER_NAMES
    from cwstab.simulate.scenarios import builtin_scenarios

    code, out, err = run_cli(["compare"], capsys)
    assert code == 0, err
    assert "cwstab compare (plant: simple)" in out
    rows = [ln for ln in out.splitlines() if ln.startswith("│")]  # a wrapped cell adds lines, never fewer
    assert len(rows) >= len(builtin_scenarios()) * len(CONTROLLER_NAMES)
    assert list(cwd.iterdir()) == []


@pytest.mark.slow
@pytest.mark.dask
def test_bare_sweep(cwd: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli(["sweep"], capsys)
    assert code == 0, err
    assert out.startswith("1000 samples × 3 scenarios × 3 controllers")
    assert "plants: J ~ normal(6374.5, 637.45)" in out
    assert list(cwd.iterdir()) == []
