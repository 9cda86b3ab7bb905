"""Stale-reading detection on by default, and re-acquisition bounds that hold (issue 19 item 6).

The derived run length (cwstab.safety.stale_run_length) against the bundled logs and a 3 mrad
encoder; the recovery table of bench/bench_recovery.py for the faults that used to hold the MPC at
±τmax (a frozen IMU, a reading pinned at π/2) and the long outage of the PID.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from cwstab.config import SafetySettings, Settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.identify.checks import noise_sigma
from cwstab.model import RollModel
from cwstab.safety import STALE_FALSE_REJECT, repeat_probability, resolved_stale_samples, stale_run_length

ROOT = Path(__file__).parents[1]
Q_LOG = math.radians(0.01)  # the bundled logs' roll_deg resolution


def _bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_recovery", ROOT / "bench" / "bench_recovery.py")
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bench_recovery", mod)
    spec.loader.exec_module(mod)
    return mod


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


def test_pid_reacquires_within_the_run_after_a_long_outage() -> None:
    b = _bench()
    (row,) = b.table(["pid"], ["nan 10s"])
    assert row["reacq"] is not None, row
    assert row["reacq"] <= 450, row  # measured 419 samples
