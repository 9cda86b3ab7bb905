"""Identification on simulated logs: accuracy, identifiability, model.toml, uncertainty."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from cwstab.artifacts.model_toml import model_toml_text, read_model_toml, write_model_toml
from cwstab.errors import ConfigError, IdentificationError
from cwstab.identify import IdentSettings, identify
from cwstab.identify.report import write_report
from cwstab.logs import RollLog
from cwstab.model import RollModel
from cwstab.simlog import SimLogSettings, simulate_log

NOMINAL = RollModel(6374.5, 25489.0, 3000.0, 1.0)
SOFT = RollModel(4000.0, 12000.0, 5000.0, 0.63)
STIFF = RollModel(9000.0, 40000.0, 1500.0, 1.37)


def sim(model: RollModel, kind: str, rate: float = 50.0, seed: int = 0, **kw: object) -> RollLog:
    s = SimLogSettings(kind=kind, rate_hz=rate, seed=seed, **kw)  # type: ignore[arg-type]
    return simulate_log(model, s, name=f"{kind}_{rate:g}Hz_{seed}.csv")


def assert_close(found: RollModel, true: RollModel, *, with_delay: bool) -> None:
    for name in ("J", "K", "B"):
        assert getattr(found, name) == pytest.approx(getattr(true, name), rel=0.02), name
    if with_delay:
        assert found.Td is not None
        assert abs(found.Td - true.delay) < 0.020


@pytest.mark.parametrize("rate", [20.0, 50.0, 100.0, 200.0])
@pytest.mark.parametrize("kind", ["weight", "steps"])
def test_nominal_accuracy_over_rates_and_test_kinds(rate: float, kind: str) -> None:
    res = identify([sim(NOMINAL, kind, rate, seed=int(rate))])
    assert_close(res.model, NOMINAL, with_delay=kind != "weight")
    assert res.elapsed_s < 10.0


@pytest.mark.parametrize(
    ("model", "kind", "rate"), [(SOFT, "prbs", 50.0), (STIFF, "mixed", 100.0), (SOFT, "weight", 20.0)]
)
def test_accuracy_over_parameter_sets(model: RollModel, kind: str, rate: float) -> None:
    res = identify([sim(model, kind, rate, seed=3, bias_deg=0.3, quant_deg=0.01)])
    assert_close(res.model, model, with_delay=kind != "weight")


def test_weight_only_gives_jkb_and_says_delay_not_identifiable(tmp_path: Path) -> None:
    res = identify([sim(NOMINAL, "weight")])
    assert res.model.Td is None
    assert "delay not identifiable" in res.identifiability["Td"]
    assert [p.name for p in res.params] == ["J", "K", "B"]
    out = tmp_path / "model.toml"
    write_model_toml(res, out)
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    assert "Td" not in doc["model"]
    assert "Td" not in doc["stderr"]
    assert "not identifiable" in doc["identifiability"]["Td"]
    assert read_model_toml(out).Td is None


def test_weight_plus_motor_log_gives_all_four() -> None:
    res = identify([sim(NOMINAL, "weight", seed=1), sim(NOMINAL, "steps", rate=100.0, seed=2, bias_deg=-0.4)])
    assert_close(res.model, NOMINAL, with_delay=True)
    assert res.identifiability["Td"].startswith("identified")
    assert len(res.fits) == 2
    offsets = [f.initial_state[2] for f in res.fits if f.initial_state]
    assert offsets[1] == pytest.approx(np.deg2rad(-0.4), abs=np.deg2rad(0.02))


def test_fixed_delay_is_used_and_stated() -> None:
    res = identify([sim(NOMINAL, "weight")], IdentSettings(delay=0.8))
    assert res.model.Td == 0.8
    assert "--delay" in res.identifiability["Td"]


def test_model_toml_round_trip_and_layout(tmp_path: Path) -> None:
    log = sim(NOMINAL, "mixed", seed=5)
    res = identify([log], validation=[sim(NOMINAL, "steps", seed=6)])
    out = tmp_path / "model.toml"
    write_model_toml(res, out)
    back = read_model_toml(out)
    assert back == res.model
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    assert set(doc) >= {"model", "stderr", "ci95", "fit", "source", "identifiability"}
    for key in ("J", "K", "B", "Td"):
        low, high = doc["ci95"][key]
        assert low <= doc["model"][key] <= high
        assert doc["stderr"][key] > 0
    assert doc["fit"]["logs"][log.name]["role"] == "estimation"
    assert [s["role"] for s in doc["source"]["logs"]] == ["estimation", "validation"]
    assert model_toml_text(res) == out.read_text(encoding="utf-8")  # deterministic, no timestamps


def test_intervals_cover_truth_and_bootstrap_agrees() -> None:
    res = identify([sim(NOMINAL, "mixed", seed=11)], IdentSettings(bootstrap=8, seed=1))
    for p in res.params:
        assert p.boot_stderr is not None
        assert 0.3 < p.boot_stderr / p.stderr < 3.0, p.name
        true = NOMINAL.delay if p.name == "Td" else getattr(NOMINAL, p.name)
        assert p.low - 3 * p.stderr < true < p.high + 3 * p.stderr


def test_validation_fit_and_residual_tests() -> None:
    val = sim(NOMINAL, "prbs", seed=21, duration_s=60.0)
    res = identify([sim(NOMINAL, "steps", seed=20)], validation=[val])
    est, vfit = res.fits
    assert vfit.role == "validation"
    assert vfit.fit_pct > 80.0
    assert est.whiteness.passed
    assert est.independence is not None
    assert est.independence.passed
    wrong = identify([sim(NOMINAL, "steps", seed=20)], IdentSettings(delay=0.5))
    assert not wrong.fits[0].whiteness.passed
    assert wrong.fits[0].fit_pct < est.fit_pct


def test_logs_at_different_rates_fit_jointly() -> None:
    logs = [sim(NOMINAL, "weight", rate=20.0, seed=30), sim(NOMINAL, "prbs", rate=200.0, seed=31, noise_deg=0.3)]
    res = identify(logs)
    assert_close(res.model, NOMINAL, with_delay=True)


def test_free_axis_with_k_zero_is_reachable() -> None:
    free = RollModel(100.0, 0.0, 200.0, 0.0)
    res = identify([sim(free, "prbs", rate=100.0, seed=40, motor_Nm=10.0, prbs_bit_s=0.5)])
    assert res.model.K < 0.01 * res.model.B
    assert pytest.approx(100.0, rel=0.02) == res.model.J
    assert pytest.approx(200.0, rel=0.02) == res.model.B


def test_saturated_imu_is_masked_and_noted() -> None:
    res = identify([sim(NOMINAL, "steps", seed=50, saturation_deg=1.4)])
    assert any("saturated" in n for n in res.notes)
    assert_close(res.model, NOMINAL, with_delay=True)


def test_mostly_saturated_imu_is_an_error() -> None:
    with pytest.raises(IdentificationError, match="saturated"):
        identify([sim(NOMINAL, "steps", seed=50, saturation_deg=0.2, noise_deg=0.0)])


def test_no_excitation_is_an_error() -> None:
    with pytest.raises(IdentificationError, match="no excitation"):
        identify([sim(NOMINAL, "weight", weight_lb=0.0)])


def test_too_little_excitation_is_an_error() -> None:
    with pytest.raises(IdentificationError, match="too little excitation"):
        identify([sim(NOMINAL, "weight", weight_lb=0.2, noise_deg=0.5)])


def test_log_too_short_for_the_dynamics() -> None:
    slow = RollModel(6374.5, 2000.0, 300.0, 1.0)
    with pytest.raises(IdentificationError, match="too short for the dynamics"):
        identify([sim(slow, "steps", duration_s=12.0, hold_s=(2.0, 3.0))])


def test_report_has_page_and_figures(tmp_path: Path) -> None:
    res = identify([sim(NOMINAL, "mixed", seed=60, duration_s=40.0)])
    md = write_report(res, tmp_path / "rep")
    text = md.read_text(encoding="utf-8")
    assert "| J |" in text
    assert "whiteness" in text
    assert len(list((tmp_path / "rep").glob("*.png"))) == 1


def test_settings_are_validated() -> None:
    with pytest.raises(ConfigError):
        IdentSettings(method="arx")
    with pytest.raises(ConfigError):
        IdentSettings(coulomb=True)
    with pytest.raises(ConfigError):
        IdentSettings(bootstrap=-1)
