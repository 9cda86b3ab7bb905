"""Identification that survives real logs (issue 10): initial conditions, motor lag, kHz logs, and models
that are never silently wrong; plus the identify-side crash/overwrite defects of issue 8."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from cwstab.artifacts.model_toml import read_model_toml
from cwstab.errors import CwstabError, IdentificationError, LogError, ModelError
from cwstab.identify import IdentSettings, identify, identify_files
from cwstab.identify.checks import STEP_AT_START
from cwstab.identify.result import ParamEstimate
from cwstab.identify.verdicts import _width_verdict
from cwstab.logs import RollLog, load_log
from cwstab.model import RollModel
from cwstab.simlog import SimLogSettings, simulate_log, write_log
from cwstab.steps.identify import identify_step

NOMINAL = RollModel(6374.5, 25489.0, 3000.0, 1.0)
LAGGED = RollModel(6374.5, 25489.0, 3000.0, 1.0, 0.05)


def acceptance_log(seed: int = 0, **kw: object) -> RollLog:
    """A rig step test recorded from the moment the motor switches on: 1 kHz, 3 mrad quantisation, 50 ms lag."""
    s = SimLogSettings(
        kind="steps", rate_hz=1000.0, quant_mrad=3.0, start_at_step=True, motor_Nm=800.0, seed=seed, **kw
    )  # type: ignore[arg-type]
    return simulate_log(LAGGED, s, name="rig_steps_1kHz.csv")


@pytest.mark.slow
def test_log_that_starts_at_the_step_at_1khz_with_lag_and_quantisation() -> None:
    res = identify([acceptance_log()], IdentSettings(initial="auto"))
    m = res.model
    assert pytest.approx(LAGGED.J, rel=0.02) == m.J
    assert pytest.approx(LAGGED.K, rel=0.02) == m.K
    assert m.Td is not None
    assert abs(m.Td - 1.0) < 0.010
    assert m.Tm == pytest.approx(0.05, rel=0.20)
    assert res.identifiability["Tm"].startswith("identified")
    assert res.identifiability["initial:rig_steps_1kHz.csv"].startswith("rest (auto:")
    assert res.covariance is not None
    assert res.covariance[0] == ("J", "K", "B", "Td", "Tm")


def test_single_step_at_start_refused_unless_rest_is_assumed() -> None:
    s = SimLogSettings(
        kind="steps", rate_hz=100.0, start_at_step=True, hold_s=(500.0, 500.0), seed=2, motor_Nm=800.0, noise_deg=0.05
    )
    log = simulate_log(NOMINAL, s, name="one_step.csv")
    with pytest.raises(IdentificationError) as info:
        identify([log], IdentSettings(initial="free"))
    assert STEP_AT_START in str(info.value)
    assert str(info.value).endswith(
        "a step at the start of the log cannot be separated from the initial state: record rest before the step "
        "or pass --initial rest"
    )
    res = identify([log], IdentSettings(initial="rest"))
    assert pytest.approx(NOMINAL.J, rel=0.02) == res.model.J
    assert res.model.Td is not None
    assert abs(res.model.Td - 1.0) < 0.02


def test_auto_chooses_free_when_the_log_does_not_start_at_rest() -> None:
    log = simulate_log(NOMINAL, SimLogSettings(kind="prbs", seed=3, duration_s=150.0), name="p.csv")
    moving = RollLog(
        "moving.csv", log.t[1500:] - log.t[1500], log.theta[1500:], log.tau_m[1500:], log.tau_d[1500:], 0.02
    )
    res = identify([moving])
    assert res.identifiability["initial:moving.csv"].startswith("free (auto:")
    assert pytest.approx(NOMINAL.J, rel=0.03) == res.model.J


def test_lag_free_log_keeps_tm_zero_and_says_why() -> None:
    log = simulate_log(NOMINAL, SimLogSettings(kind="steps", rate_hz=100.0, seed=100), name="s.csv")
    res = identify([log])
    assert res.model.Tm == 0.0
    assert res.identifiability["Tm"].startswith("not identified")
    assert "part of Td" in res.identifiability["Tm"]
    assert res.model.Td is not None
    assert abs(res.model.Td - 1.0) < 0.02


def test_delay_beyond_the_search_bound_is_not_identified_and_names_the_bound(tmp_path: Path) -> None:
    far = RollModel(6374.5, 25489.0, 3000.0, 4.0)
    log = simulate_log(far, SimLogSettings(kind="steps", seed=7, duration_s=150.0), name="far.csv")
    res = identify([log], IdentSettings(max_delay_s=3.0, lag="off"))
    assert not res.usable
    for k in ("Td", "J", "K", "B"):
        assert "--max-delay 3 s" in res.identifiability[k]
        assert "widen --max-delay" in res.identifiability[k]
    csv, out = tmp_path / "far.csv", tmp_path / "far.toml"
    write_log(log, csv)
    with pytest.raises(IdentificationError, match="max-delay"):
        identify_step([csv], IdentSettings(max_delay_s=3.0, lag="off"), out=out)
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    assert "search bound" in doc["identifiability"]["J"]
    with pytest.raises(ModelError, match="not usable"):
        read_model_toml(out)
    wide = identify([log], IdentSettings(max_delay_s=5.0, lag="off"))
    assert wide.usable
    assert wide.model.Td is not None
    assert abs(wide.model.Td - 4.0) < 0.02


def test_interval_wider_than_the_stated_factor_is_not_identified() -> None:
    ok = ParamEstimate("J", 100.0, 5.0, 90.0, 110.0, "kg·m²")
    assert _width_verdict(ok) is None
    wide = ParamEstimate("J", 8e-4, 1.0, 1e-10, 1e5, "kg·m²")
    why = _width_verdict(wide)
    assert why is not None
    assert "spans a factor" in why
    assert "> 3" in why


def test_integrating_axis_is_detected_and_pointed_to_inverse_dynamics() -> None:
    free = RollModel(6374.5, 0.0, 3000.0, 1.0)
    res = identify([simulate_log(free, SimLogSettings(kind="steps", motor_Nm=20.0, seed=3), name="i.csv")])
    assert "integrating" in res.identifiability["K"]
    assert "--method inverse-dynamics" in res.identifiability["K"]


def _csv(tmp_path: Path, name: str, header: str, log: RollLog, scale: float) -> Path:
    p = tmp_path / name
    rows = [f"{t:.9g},{scale * r:.9g},{m:.6g}" for t, r, m in zip(log.t, log.theta, log.tau_m, strict=True)]
    p.write_text(f"time_s,{header},motor_torque_Nm\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return p


def test_degrees_in_a_radian_column_are_an_error_naming_the_column(tmp_path: Path) -> None:
    log = simulate_log(NOMINAL, SimLogSettings(kind="steps", seed=1, motor_Nm=800.0), name="s.csv")
    big = _csv(tmp_path, "big.csv", "roll_rad", log, np.rad2deg(1.0))  # up to ~3.4 "rad": beyond ±π/2
    with pytest.raises(IdentificationError, match=r"column 'roll_rad'.*beyond ±90°.*roll_deg"):
        identify_files([big])
    quiet = simulate_log(NOMINAL, SimLogSettings(kind="steps", seed=1, motor_Nm=200.0, noise_deg=0.02), name="q")
    small = _csv(tmp_path, "small.csv", "roll_rad", quiet, np.rad2deg(1.0))  # degrees, within ±π/2 "rad"
    with pytest.raises(IdentificationError, match=r"column 'roll_rad'.*looks like degrees"):
        identify_files([small])


def test_radians_in_a_degree_column_are_an_error(tmp_path: Path) -> None:
    log = simulate_log(NOMINAL, SimLogSettings(kind="steps", seed=1, motor_Nm=800.0), name="s.csv")
    p = _csv(tmp_path, "r.csv", "roll_deg", log, 1.0)
    with pytest.raises(IdentificationError, match=r"column 'roll_deg'.*looks like radians"):
        identify_files([p])
    assert identify_files([p], IdentSettings(unit_check=False)).model.J > 50 * NOMINAL.J


# --- issue 8: identify must answer with its own one-line error, never a traceback ---------------------


def _rows(tmp_path: Path, n: int, dt: float) -> Path:
    p = tmp_path / f"short_{n}.csv"
    lines = [f"{i * dt:.6f},{1e-3 * np.sin(i):.6g},{400.0 if i > n // 2 else 0.0}" for i in range(n)]
    p.write_text("time_s,roll_rad,motor_torque_Nm\n" + "\n".join(lines) + "\n", encoding="utf-8")
    return p


@pytest.mark.parametrize(("n", "dt"), [(100, 0.001), (99, 0.001), (40, 0.001), (30, 0.02)])
def test_very_short_logs_say_too_short_first(tmp_path: Path, n: int, dt: float) -> None:
    with pytest.raises(IdentificationError, match="log too short"):
        identify_files([_rows(tmp_path, n, dt)])


def test_file_of_only_commas(tmp_path: Path) -> None:
    p = tmp_path / "commas.csv"
    p.write_text(",,,\n,,,\n,,,\n", encoding="utf-8")
    with pytest.raises(LogError, match="no header row"):
        load_log(p)


def test_max_delay_zero_is_refused() -> None:
    with pytest.raises(CwstabError, match="max_delay_s"):
        IdentSettings(max_delay_s=0.0)


def test_torque_mapped_into_the_roll_column(tmp_path: Path) -> None:
    log = simulate_log(NOMINAL, SimLogSettings(kind="steps", seed=1), name="s.csv")
    p = tmp_path / "s.csv"
    write_log(log, p)
    with pytest.raises(IdentificationError, match=r"column 'motor_torque_Nm'.*not a roll angle"):
        identify_files([p], columns={"roll": "motor_torque_Nm"})


def test_out_same_as_input_is_refused_and_the_log_kept(tmp_path: Path) -> None:
    log = simulate_log(NOMINAL, SimLogSettings(kind="steps", seed=1), name="s.csv")
    p = tmp_path / "s.csv"
    write_log(log, p)
    before = p.read_bytes()
    with pytest.raises(IdentificationError, match="same path as an input"):
        identify_step([p], out=p)
    with pytest.raises(IdentificationError, match="is a directory"):
        identify_step([p], out=tmp_path)
    assert p.read_bytes() == before


def test_runtime_warnings_never_precede_the_error_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from cwstab.cli import main

    p = tmp_path / "tiny.csv"
    p.write_text(
        "time_s,roll_rad,motor_torque_Nm\n" + "\n".join(f"{0.1 * i:.1f},0.0,{1e300 * (i % 2)}" for i in range(40)),
        encoding="utf-8",
    )
    with pytest.raises(SystemExit) as info:
        main(["identify", str(p)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("cwstab: error: ")


def test_plant_motor_lag_matches_the_log_generator_and_zero_lag_is_unchanged() -> None:
    from cwstab.simlog import simulate_roll
    from cwstab.simulate.plant import ImuNoise, SimplePlant

    rng = np.random.default_rng(1)
    u = np.repeat(rng.uniform(-700.0, 700.0, 40), 10)
    zero = np.zeros(u.size)
    for model in (RollModel(6374.5, 25489.0, 3000.0, 1.0137, 0.05), NOMINAL):
        plant = SimplePlant(model, 0.1, 800.0, ImuNoise(0.0, 0), substeps=5)
        plant.reset(lambda t: np.zeros_like(t), u.size)
        theta = [plant.theta]
        for k in range(u.size - 1):
            plant.advance(float(u[k]))
            theta.append(plant.theta)
        ref = simulate_roll(model, 0.1, u, zero, pre=0.0)
        np.testing.assert_allclose(theta, ref, atol=1e-12)


def test_log_parameters_on_their_search_bound_are_flagged() -> None:
    from cwstab.identify.fit import log_bound_hits

    lo = np.array([-20.0, 0.0, -5.0, 0.0])
    hi = np.array([30.0, np.inf, 45.0, 3.0])
    assert log_bound_hits(np.array([5.0, 0.0, 20.0, 3.0]), lo, hi) == []  # K at 0 and Td at its bound: not J/B
    assert log_bound_hits(np.array([30.0, 1.0, 20.0, 1.0]), lo, hi) == ["J"]
    assert log_bound_hits(np.array([-20.0 + 1e-9, 1.0, -5.0, 1.0]), lo, hi) == ["J", "B"]
