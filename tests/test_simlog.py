"""simulate-log: exact simulation, IMU effects, CSV that the loader reads back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cwstab.errors import ConfigError
from cwstab.identify.sim import unit_responses, zoh2
from cwstab.logs import load_log
from cwstab.model import RollModel, zoh
from cwstab.simlog import KINDS, SimLogSettings, make_inputs, simulate_log, simulate_roll, write_log


@pytest.mark.parametrize(("a", "b", "h"), [(4.0, 0.47, 0.02), (0.0, 2.1, 0.001), (1e-7, 0.0, 0.3), (400.0, 30.0, 0.1)])
def test_closed_form_zoh_matches_matrix_exponential(a: float, b: float, h: float) -> None:
    E, G = zoh(np.array([[0.0, 1.0], [-a, -b]]), np.array([0.0, 1.0]), h)
    E2, G2 = zoh2(a, b, h)
    assert np.allclose(E2, E, rtol=1e-9, atol=1e-14)
    assert np.allclose(G2, G, rtol=1e-9, atol=1e-16)


@pytest.mark.parametrize(("rate", "Td"), [(50.0, 1.0), (30.0, 0.517), (200.0, 0.0), (10.0, 1.234)])
def test_vectorised_fit_simulator_equals_stepwise_reference(rate: float, Td: float) -> None:
    """Two independent implementations: model.discretize stepped per sample vs lfilter transfer functions."""
    m = RollModel(6374.5, 25489.0, 3000.0, Td)
    t = np.arange(0, 30, 1 / rate)
    tau_m, tau_d = make_inputs(SimLogSettings(kind="mixed", seed=4, prbs_bit_s=0.7), t, 5.5)
    x0 = (0.01, -0.02)
    ref = simulate_roll(m, 1 / rate, tau_m, tau_d, x0)
    forced, f0, f1 = unit_responses(m.K / m.J, m.B / m.J, Td, 1 / rate, tau_m, tau_d)
    assert np.max(np.abs(forced / m.J + x0[0] * f0 + x0[1] * f1 - ref)) < 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_fractional_delay_equals_a_finer_grid_where_it_is_whole() -> None:
    """Td = 0.55 s at Ts = 0.1 (fractional) equals Ts = 0.05 (11 whole samples) at the common instants."""
    t = np.arange(0, 20, 0.1)
    u = np.where((t >= 1.0) & (t < 6.0), 300.0, -100.0 * (t >= 9.0))
    coarse = simulate_roll(RollModel(Td=0.55), 0.1, u, np.zeros_like(u))
    fine = simulate_roll(RollModel(Td=0.55), 0.05, np.repeat(u, 2), np.zeros(2 * u.size))
    assert np.allclose(coarse, fine[::2], rtol=1e-10, atol=1e-14)


def test_step_response_reaches_static_gain() -> None:
    t = np.arange(0, 60, 0.05)
    u = np.full_like(t, 500.0)
    y = simulate_roll(RollModel(), 0.05, u, np.zeros_like(u))
    assert y[-1] == pytest.approx(500.0 / 25489.0, rel=1e-6)


@pytest.mark.parametrize("kind", KINDS)
def test_kinds_excite_the_right_inputs(kind: str) -> None:
    log = simulate_log(RollModel(), SimLogSettings(kind=kind, duration_s=60, rate_hz=20))
    assert (np.ptp(log.tau_d) > 0) == (kind in ("weight", "mixed"))
    assert (np.ptp(log.tau_m) > 0) == (kind != "weight")


def test_imu_noise_bias_quantisation_and_saturation() -> None:
    m = RollModel()
    quiet = simulate_log(m, SimLogSettings(noise_deg=0.0, duration_s=60))
    noisy = simulate_log(m, SimLogSettings(noise_deg=0.1, bias_deg=0.5, quant_deg=0.01, duration_s=60))
    err = np.rad2deg(noisy.theta - quiet.theta)
    assert np.mean(err) == pytest.approx(0.5, abs=0.01)
    assert np.std(err) == pytest.approx(0.1, rel=0.05)
    q = np.rad2deg(noisy.theta) / 0.01
    assert np.allclose(q, np.round(q), atol=1e-6)
    sat = simulate_log(m, SimLogSettings(saturation_deg=0.3, duration_s=60))
    assert np.max(np.abs(np.rad2deg(sat.theta))) == pytest.approx(0.3)


def test_seeded_and_reproducible() -> None:
    a = simulate_log(RollModel(), SimLogSettings(kind="prbs", seed=7, duration_s=20))
    b = simulate_log(RollModel(), SimLogSettings(kind="prbs", seed=7, duration_s=20))
    c = simulate_log(RollModel(), SimLogSettings(kind="prbs", seed=8, duration_s=20))
    assert np.array_equal(a.theta, b.theta)
    assert not np.array_equal(a.theta, c.theta)


@pytest.mark.parametrize(("unit", "weight"), [("deg", False), ("rad", True)])
def test_csv_round_trip_through_the_loader(tmp_path: Path, unit: str, weight: bool) -> None:
    log = simulate_log(RollModel(), SimLogSettings(kind="mixed", duration_s=30, rate_hz=100))
    p = tmp_path / "sim.csv"
    write_log(log, p, roll_unit=unit, weight_arm_m=5.5 if weight else None)
    back = load_log(p, arm_m=5.5)
    assert back.n == log.n
    assert back.Ts == pytest.approx(0.01)
    assert np.allclose(back.theta, log.theta, rtol=1e-6, atol=1e-9)
    assert np.allclose(back.tau_d, log.tau_d, rtol=1e-5)
    assert np.allclose(back.tau_m, log.tau_m)


@pytest.mark.parametrize(
    "kw", [{"kind": "sine"}, {"rate_hz": 5.0}, {"rate_hz": 5000.0}, {"noise_deg": -1.0}, {"hold_s": (5.0, 1.0)}]
)
def test_bad_settings(kw: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        SimLogSettings(**kw)  # type: ignore[arg-type]
