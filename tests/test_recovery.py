"""Stale-reading detection on by default, and re-acquisition bounds that hold (issue 19 item 6).

The derived run length (cwstab.safety.stale_run_length) against the bundled logs and a 3 mrad
encoder; the recovery table of bench/bench_recovery.py for the faults that used to hold the MPC at
±τmax (a frozen IMU, a reading pinned at π/2) and the long outages of the PIDs (their integral rule
after a declared failure, scalar and batched).
"""

from __future__ import annotations

import math
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from module_helpers import load_module

from cwstab.config import SafetySettings, Settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.identify.checks import noise_sigma
from cwstab.model import RollModel
from cwstab.safety import STALE_FALSE_REJECT, repeat_probability, resolved_stale_samples, stale_run_length

ROOT = Path(__file__).parents[1]
Q_LOG = math.radians(0.01)  # the bundled logs' roll_deg resolution


def _bench() -> ModuleType:
    return load_module(ROOT / "bench" / "bench_recovery.py")


def test_default_run_length_from_the_default_noise() -> None:
    s = Settings()
    sigma = math.radians(s.noise.imu_sigma_deg)
    k = resolved_stale_samples(s.safety, sigma)
    assert k == stale_run_length(sigma, s.safety.reading_quantum_rad) == 7
    assert repeat_probability(sigma, Q_LOG, k) <= STALE_FALSE_REJECT < repeat_probability(sigma, Q_LOG, k - 1)
    assert design_estimation_mpc(RollModel.nominal(), s).gate.stale == 7  # what the C header carries
    assert resolved_stale_samples(SafetySettings(stale_samples=0), sigma) == 0  # explicit off stays off


def test_off_where_a_frozen_sensor_cannot_be_told_from_one_at_rest() -> None:
    assert stale_run_length(0.0, Q_LOG) == 0  # noise-free: repeats exactly
    assert stale_run_length(1e-4, 3e-3) == 0  # 3 mrad encoder at rest: σ ≪ q
    assert stale_run_length(1.83e-3, 3e-3) == 0  # 3 mrad encoder, even with the logs' noise: 24 samples needed


@pytest.mark.parametrize("log", ["motor_steps", "validation", "weight_test"])
def test_bundled_logs_repeat_as_predicted_and_never_reach_the_run_length(log: str) -> None:
    a = np.loadtxt(ROOT / "data" / f"{log}.csv", delimiter=",", skiprows=1)
    y = np.deg2rad(a[:, 1])
    sigma = noise_sigma(y)
    k = stale_run_length(sigma, Q_LOG)
    assert k == 7
    same = np.diff(a[:, 1]) == 0
    runs, r = [], 0
    for s in same:
        r = r + 1 if s else 0
        runs.append(r)
    assert max(runs) < k  # measured: 1-3 repeats in a row
    p1 = repeat_probability(sigma, Q_LOG, 1)
    assert 0.5 * p1 < float(np.mean(same)) < 1.5 * p1  # 2.3-3.0 % measured, 2.7 % predicted


def test_frozen_or_pinned_reading_does_not_hold_the_mpc_at_the_limit() -> None:
    b = _bench()
    rows = b.table(["mpc_unconstrained"], ["stuck 5s", "stuck 0.1 rad 5s", "pinned pi/2 5s", "nan 10s"])
    for row in rows:
        assert row["reacq"] is not None, row
        assert row["reacq"] <= 40, row
        assert row["held"] <= 5, row  # before: the whole freeze at 800 N·m
        assert row["failures"] == 1, row


PID_BOUNDS = {("pid", "nan 10s"): 520, ("pid", "nan 60s"): 800, ("pid_ff", "nan 10s"): 200, ("pid_ff", "nan 60s"): 300}
"""The stated bounds of docs/safety.md, samples of 0.1 s after the outage ends.

Measured: pid 500 and 771, pid_ff 180 and 278 (before the integral rule: 419 and 901 with 16 samples
at −τmax; 314 and 411).
"""


@pytest.mark.parametrize("name", ["pid", "pid_ff"])
def test_pid_reacquires_within_its_bound_after_a_long_outage(name: str) -> None:
    """After a 10 s and a 60 s outage, within the stated bound, never held at ±τmax (issue 19 item 6)."""
    b = _bench()
    for row in b.table([name], ["nan 10s", "nan 60s"]):
        assert row["failures"] == 1, row
        assert row["reacq"] is not None, row
        assert row["reacq"] <= PID_BOUNDS[(name, row["fault"])], row
        assert row["held"] == 0, row  # before: the 60 s outage wound the PID's integral to its clamp (16 samples)


@pytest.mark.parametrize("name", ["pid", "pid_ff"])
def test_batched_pid_recovers_as_the_scalar_one(name: str) -> None:
    """The batched engine's controller, fed the 10 s outage run's readings, commands what the scalar one did.

    (The exported C carries the MPC only, not the PIDs: docs/architecture.md.)
    """
    from cwstab.simulate.batch import make_batch_controller

    b = _bench()
    sensor, length = b.FAULTS["nan 10s"]
    faulty, clean = b.run(name, sensor), b.run(name, None)
    batch = make_batch_controller(name, RollModel(), Settings(), 1)
    batch.reset()
    with np.errstate(invalid="ignore"):
        tau = np.array([float(batch.step(np.array([y]))[0]) for y in faulty.theta_meas])
    np.testing.assert_allclose(tau, faulty.tau_cmd, rtol=1e-9, atol=1e-9)
    assert int(batch.failures[0]) == faulty.sensor_failures == 1
    k0 = round((b.FAULT_AT + length) / faulty.Ts)
    late = np.flatnonzero(np.abs(tau - clean.tau_cmd)[k0:] > 0.01 * clean.tau_max)
    assert late.size > 0
    assert int(late[-1]) + 1 == b.reacquisition(faulty, clean, b.FAULT_AT + length, 0.01 * clean.tau_max)
    assert int(late[-1]) + 1 <= PID_BOUNDS[(name, "nan 10s")]


def test_pid_integral_stops_at_a_declared_failure() -> None:
    """The bridge of the first accepted reading adds fail_samples·Ts·e, not gap·Ts·e, after a declared failure."""
    from cwstab.config import PIDSettings
    from cwstab.controllers.pid import PID
    from cwstab.safety import GateParams

    gate = GateParams(math.pi / 2, 0.0, 5, 0, 20, 16.0, 800.0)
    for gap, bridged in ((10, 10), (19, 19), (20, 20), (300, 20)):  # a failure is declared at 20 rejections
        pid = PID(PIDSettings(filter_tau_s=0.0), 800.0, gate)
        pid.step(0.01)
        before = pid._integral
        for _ in range(gap - 1):
            pid.step(math.nan)
        pid.step(0.01)
        assert pid.sensor_failures == (1 if gap > 20 else 0)
        assert pid._integral == pytest.approx(before + bridged * 0.1 * -0.01, rel=1e-12), gap


def test_pid_ff_restarts_its_integral_after_a_declared_failure_only() -> None:
    from cwstab.controllers.factory import build_controllers

    for outage, restarted in ((15, False), (40, True)):  # failure_after_s = 2 s: 20 samples
        c = build_controllers(RollModel(), Settings(), ["pid_ff"])["pid_ff"]
        c.reset()
        for k in range(30):
            c.step(0.02 + 1e-3 * (k % 2))  # not a frozen reading (stale detection is on)
        held = c.pid._integral  # type: ignore[attr-defined]
        assert held != 0.0
        for _ in range(outage):
            c.step(math.nan)
        c.step(0.0215)
        after = c.pid._integral  # type: ignore[attr-defined]
        assert (after == pytest.approx(0.1 * -c.pid._theta_f, rel=1e-12)) is restarted, outage  # type: ignore[attr-defined]
        assert (after == pytest.approx(held + 0.1 * -c.pid._theta_f, rel=1e-12)) is not restarted, outage  # type: ignore[attr-defined]
