"""model.toml: one module writes and reads it; the joint covariance round-trips as a PSD matrix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cwstab.artifacts.model_toml import read_covariance, read_model_file, read_model_toml, write_model_toml
from cwstab.errors import ModelError
from cwstab.identify import IdentSettings, identify
from cwstab.model import RollModel
from cwstab.simlog import SimLogSettings, simulate_log

NOMINAL = RollModel(6374.5, 25489.0, 3000.0, 1.0)


def test_covariance_written_and_read_back_matches_the_stderrs(tmp_path: Path) -> None:
    log = simulate_log(NOMINAL, SimLogSettings(kind="mixed", rate_hz=50.0, seed=5), name="mixed.csv")
    res = identify([log])
    out = tmp_path / "model.toml"
    write_model_toml(res, out)
    names, cov = read_covariance(out)
    assert names == ("J", "K", "B", "Td")
    assert cov.shape == (4, 4)
    np.testing.assert_allclose(cov, cov.T)
    assert np.min(np.linalg.eigvalsh(cov)) >= -1e-12 * np.max(np.abs(cov))
    se = {p.name: p.stderr for p in res.params}
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), [se[n] for n in names], rtol=1e-9)
    mf = read_model_file(out)
    assert mf.model == read_model_toml(out) == res.model
    assert mf.cov_names == names


def test_weight_only_covariance_has_no_delay(tmp_path: Path) -> None:
    log = simulate_log(NOMINAL, SimLogSettings(kind="weight", rate_hz=50.0, seed=1), name="w.csv")
    out = tmp_path / "model.toml"
    write_model_toml(identify([log]), out)
    assert read_covariance(out)[0] == ("J", "K", "B")


def test_inverse_dynamics_covariance_without_stiffness(tmp_path: Path) -> None:
    log = simulate_log(RollModel(6000.0, 0.0, 3000.0, 0.0), SimLogSettings(kind="prbs", seed=2), name="p.csv")
    res = identify([log], IdentSettings(method="inverse-dynamics", stiffness=False))
    assert res.covariance is not None
    assert res.covariance[0] == ("J", "B")


@pytest.mark.parametrize(
    ("table", "why"),
    [
        ('names = ["K", "J"]\nmatrix = [[1.0, 0.0], [0.0, 1.0]]', "in that order"),
        ('names = ["J", "K"]\nmatrix = [[1.0, 2.0], [0.0, 1.0]]', "not symmetric"),
        ('names = ["J", "K"]\nmatrix = [[1.0, 2.0], [2.0, 1.0]]', "positive semidefinite"),
        ('names = ["J", "K"]\nmatrix = [[1.0]]', "2×2"),
        ('names = ["J", "Td"]\nmatrix = [[1.0, 0.0], [0.0, 1.0]]', "no Td"),
    ],
)
def test_bad_covariance_tables_are_refused(tmp_path: Path, table: str, why: str) -> None:
    p = tmp_path / "m.toml"
    p.write_text(f"[model]\nJ = 1.0\nK = 2.0\nB = 3.0\n\n[covariance]\n{table}\n", encoding="utf-8")
    with pytest.raises(ModelError, match=why):
        read_covariance(p)


def test_tm_round_trips_and_defaults_to_zero(tmp_path: Path) -> None:
    p = tmp_path / "m.toml"
    p.write_text("[model]\nJ = 1.0\nK = 2.0\nB = 3.0\nTd = 1.0\nTm = 0.05\n", encoding="utf-8")
    m = read_model_toml(p)
    assert m.Tm == 0.05
    assert m.effective_delay == pytest.approx(1.05)
    assert RollModel(1.0, 2.0, 3.0, 1.0).Tm == 0.0
    assert m.with_delay(0.5).Tm == 0.05


def test_design_model_takes_the_motor_lag_as_added_delay(tmp_path: Path) -> None:
    from cwstab.cli.options import load_cli_model

    p = tmp_path / "m.toml"
    p.write_text("[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\nTm = 0.05\n", encoding="utf-8")
    model, source = load_cli_model(p, None)
    assert model.Td == pytest.approx(1.05)
    assert model.Tm == 0.0
    assert "Td_eff = Td + Tm = 1.05 s" in source
