"""Metrics on synthetic signals with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cwstab.metrics import METRIC_COLUMNS, SettlingSpec, compute_metrics, settling_times
from cwstab.simulate.closed_loop import SimResult

TS = 0.1
ARM = 5.5


def _result(tip: np.ndarray, edges: list[float], tau_cmd: np.ndarray | None = None, sigma: float = 0.0) -> SimResult:
    n = tip.size
    t = np.arange(n) * TS
    cmd = np.zeros(n) if tau_cmd is None else tau_cmd
    return SimResult(
        scenario="syn", controller="c", plant="simple", Ts=TS, arm_m=ARM, tau_max=800.0,
        edges=np.array(edges), t=t, theta=tip / ARM, theta_meas=tip / ARM, tip=tip, tau_cmd=cmd,
        tau_applied=cmd, tau_w=np.zeros(n), tau_w_hat=np.full(n, math.nan),
        step_ns=np.arange(1, n + 1, dtype=np.int64) * 1000, qp_fallbacks=3, noise_sigma_rad=sigma,
    )  # fmt: skip


def test_exponential_decay_settles_at_ln20_time_constants() -> None:
    """e = P exp(−(t − 10)/τ) after an edge at 10 s: inside 5 % of P after τ·ln 20."""
    t = np.arange(0, 60, TS)
    tau = 2.0
    e = np.where(t >= 10, 0.2 * np.exp(-(t - 10) / tau), 0.0)
    (ts,), (band,) = settling_times(t, e, np.array([10.0]))
    assert band == pytest.approx(0.01)
    expected = math.ceil(round(tau * math.log(20) / TS, 9)) * TS
    assert ts == pytest.approx(expected, abs=1e-9)


def test_band_never_below_the_noise_floor() -> None:
    t = np.arange(0, 60, TS)
    e = np.where(t >= 10, 0.2 * np.exp(-(t - 10) / 2.0), 0.0)
    (ts,), (band,) = settling_times(t, e, np.array([10.0]), noise_sigma_m=0.02)
    assert band == 0.02
    assert ts == pytest.approx(math.ceil(round(2.0 * math.log(10) / TS, 9)) * TS, abs=1e-9)


def test_not_settled_is_inf_and_no_edge_is_nan() -> None:
    t = np.arange(0, 30, TS)
    e = np.where(t >= 10, 0.1 * np.cos(t), 0.0)  # never decays
    (ts,), _ = settling_times(t, e, np.array([10.0]))
    assert ts == math.inf
    m = compute_metrics(_result(np.zeros(50), []))
    assert math.isnan(m.settling_time_s)
    assert m.settling_per_edge_s == ()


def test_a_short_dwell_at_the_end_does_not_count() -> None:
    t = np.arange(0, 20, TS)
    e = np.where((t >= 10) & (t < 19.5), 0.1, 0.0)  # back in band only for the last 0.4 s
    (ts,), _ = settling_times(t, e, np.array([10.0]), spec=SettlingSpec(min_dwell_s=1.0))
    assert ts == math.inf
    (ts0,), _ = settling_times(t, e, np.array([10.0]), spec=SettlingSpec(min_dwell_s=0.0))
    assert ts0 == pytest.approx(9.5)


def test_per_edge_worst_and_mean() -> None:
    """Two edges; the first settles after 1 s, the second after 3 s: worst 3, mean 2."""
    t = np.arange(0, 40, TS)
    e = np.zeros_like(t)
    e[(t >= 10) & (t < 11 - 1e-9)] = 0.1
    e[(t >= 20) & (t < 23 - 1e-9)] = -0.1
    m = compute_metrics(_result(e, [10.0, 20.0]))
    assert m.settling_per_edge_s == pytest.approx((1.0, 3.0))
    assert m.settling_time_s == pytest.approx(3.0)
    assert m.settling_mean_s == pytest.approx(2.0)


def test_amplitude_metrics() -> None:
    n = 100
    tip = np.full(n, 0.02)
    tip[50:] = -0.04
    cmd = np.zeros(n)
    cmd[:10] = 800.0
    cmd[10:15] = -800.0
    cmd[15:20] = 799.0
    m = compute_metrics(_result(tip, [1.0], cmd))
    assert m.peak_tip_m == pytest.approx(0.04)
    assert m.iae_m_s == pytest.approx((50 * 0.02 + 50 * 0.04) * TS)
    assert m.rms_tip_m == pytest.approx(math.sqrt((0.02**2 + 0.04**2) / 2))
    assert m.max_torque_Nm == 800.0
    assert m.saturated_frac == pytest.approx(0.15)
    assert m.qp_fallbacks == 3
    ms = np.arange(1, n + 1) * 1e-3
    assert m.step_ms_median == pytest.approx(np.median(ms))
    assert m.step_ms_p99 == pytest.approx(np.percentile(ms, 99))
    assert list(m.row()) == list(METRIC_COLUMNS)


def test_noise_floor_from_sensor_sigma_and_quiet_rms() -> None:
    rng = np.random.default_rng(0)
    tip = np.r_[0.001 * rng.standard_normal(100), np.zeros(100)]
    m = compute_metrics(_result(tip, [10.0], sigma=math.radians(0.1)))
    assert m.band_m[0] == pytest.approx(math.radians(0.1) * ARM)
    assert m.quiet_rms_m == pytest.approx(0.001, rel=0.2)
