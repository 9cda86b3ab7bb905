"""The batched engine injects the scenario's sensor faults as the single run does (issue 21).

Every fault kind on the angle (the default single angle IMU, all four batched controllers), the IMU estimator
(one IMU at 100 Hz, angle + gyro: the faults at the IMU rate) and two IMUs (the faults of
:data:`cwstab.simulate.fault_scenarios.IMU_FAULT_TABLES` on imu1): each row equals a single run to 1e-12
relative, with the same rejected, sensor-failure, faulted and IMU-isolation counts.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from cwstab.config import Settings
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.controllers.factory import build_controllers
from cwstab.controllers.mpc.law import EstimationMPC
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.simulate.batch import BatchResult, PlantBatch, run_batch
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.faults import FaultChannel, SensorFaults, faults_from_mapping
from cwstab.simulate.scenarios import Scenario, known_scenarios, scenario_from_mapping

MODEL = RollModel.nominal()
SIGMA = math.radians(0.1)
DAQP = replace(Settings(), mpc=replace(Settings().mpc, qp_backend="daqp"))  # the batched constrained MPC's solver
ALL_KINDS = {
    "kind": "weight_steps",
    "duration_s": 25.0,
    "times_s": [5.0],
    "weights_lb": [30.0],  # the constrained MPC's bound binds: its QP is really solved
    "sensor": {
        "stuck": {"times_s": [6.0, 9.0], "durations_s": [1.0, 0.5], "values_rad": [0.1, math.nan]},
        "dropouts": {"times_s": [11.0], "durations_s": [0.5]},
        "bias_steps": {"times_s": [13.0], "values_rad": [0.01], "durations_s": [2.0]},
        "drifts": {"times_s": [16.0], "rates_per_s": [0.005], "durations_s": [3.0]},
        "spikes": {"times_s": [20.0], "values_rad": [1e30]},
        "nan_bursts": {"times_s": [21.0], "durations_s": [0.7]},
    },
}
"""Every fault kind, a stuck value and a held one (NaN), each event apart from the others."""


def _plants() -> PlantBatch:
    # a delay on the sample grid and one between grid points (the split piece)
    return PlantBatch(
        MODEL.J * np.array([0.9, 1.1]), MODEL.K * np.array([1.1, 0.9]), np.full(2, MODEL.B), np.r_[1.0, 1.037]
    )


SEEDS = np.array([11, 12])


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference relative to the largest magnitude; NaN exactly where the other is."""
    assert np.array_equal(np.isnan(a), np.isnan(b))
    ok = np.isfinite(b)
    return float(np.max(np.abs(a[ok] - b[ok])) / max(float(np.max(np.abs(b[ok]))), 1e-300))


def _equal_to_single(
    name: str, s: Settings, sc: Scenario, design: EstimationMPCDesign | None = None, rel: float = 1e-12
) -> BatchResult:
    plants = _plants()
    br = run_batch(name, MODEL, s, plants, sc, SEEDS, design=design, full=True)
    for i in range(plants.n):
        si = replace(s, noise=replace(s.noise, seed=int(SEEDS[i])))
        c = build_controllers(MODEL, si, [name])[name] if design is None else EstimationMPC(design)
        one = simulate(c, make_plant(plants.model(i), si, c.Ts), sc, si)
        assert _rel(br.theta[:, i], one.theta) <= rel
        assert _rel(br.tau_cmd[:, i], one.tau_cmd) <= rel
        meas = np.where(np.abs(one.theta_meas) < 1e3, one.theta_meas, 0.0)  # the 1e30 spike apart
        assert _rel(np.where(np.abs(br.theta_meas[:, i]) < 1e3, br.theta_meas[:, i], 0.0), meas) <= rel
        assert br.rejected_samples[i] == one.rejected_samples
        assert br.sensor_failures[i] == one.sensor_failures
        assert br.qp_fallbacks[i] == one.qp_fallbacks
        assert br.faulted_samples == one.faulted_samples
        if one.imu_isolations is None:
            assert br.imu_isolations is None
        else:
            assert br.imu_isolations is not None
            assert br.imu_recoveries is not None
            assert br.imu_isolations[i] == one.imu_isolations
            assert br.imu_recoveries[i] == one.imu_recoveries
    return br


@pytest.mark.parametrize("name", ["pid", "mpc_unconstrained", "mpc_constrained", "pid_ff"])
def test_every_fault_kind_on_the_angle_is_the_single_runs(name: str) -> None:
    br = _equal_to_single(name, DAQP, scenario_from_mapping("all_kinds", ALL_KINDS))
    assert br.faulted_samples > 50
    assert np.all(br.rejected_samples > 0)
    assert np.all(np.isnan(br.theta_meas[210:217]))  # the NaN burst, 21 s … 21.7 s
    if name == "mpc_constrained":
        assert br.qp_solves > 0


def test_the_built_in_fault_scenario_is_no_longer_run_healthy() -> None:
    sc = replace(known_scenarios(Settings(), MODEL)["step_15lb_faults"], duration_s=25.0)
    br = _equal_to_single("mpc_unconstrained", Settings(), sc)
    healthy = run_batch("mpc_unconstrained", MODEL, Settings(), _plants(), replace(sc, sensor=SensorFaults()), SEEDS)
    assert br.faulted_samples == 11
    assert np.all(br.rejected_samples == 11)
    assert np.all(healthy.rejected_samples == 0)
    assert healthy.faulted_samples == 0


def _imus(n: int, rate_hz: float) -> Settings:
    s = Settings()
    obs = replace(s.observer, method="kalman", sensors="all", R=SIGMA**2, Q=(0.0, 0.0, 1e3))
    imu = ImuSettings(channels=("angle", "rate"), rate_hz=rate_hz, rate_sigma_deg_s=0.0313)
    return replace(s, observer=obs, sensors=SensorSettings(imu=(imu,) * n))


@pytest.mark.slow
def test_the_imu_estimator_sees_the_faults_at_the_imu_rate() -> None:
    s = _imus(1, 100.0)
    sc = replace(scenario_from_mapping("all_kinds", ALL_KINDS), duration_s=22.0)
    br = _equal_to_single("mpc_unconstrained", s, sc, design_estimation_mpc(MODEL, s))
    assert np.all(br.rejected_samples > 100)  # the faulted fast samples, 10 per control period


@pytest.mark.slow
@pytest.mark.parametrize(
    ("rate_hz", "names"),
    [(10.0, ("step_15lb_imu1_stuck", "step_15lb_gyro1_bias")), (100.0, ("step_15lb_imu1_nan",))],
)
def test_two_imus_isolate_the_faulty_one_in_the_batch(rate_hz: float, names: tuple[str, ...]) -> None:
    s = _imus(2, rate_hz)
    d = design_estimation_mpc(MODEL, s)
    for nm in names:
        br = _equal_to_single("mpc_unconstrained", s, replace(known_scenarios(s, MODEL)[nm], duration_s=14.0), d)
        assert br.imu_isolations is not None
        assert np.all(br.imu_isolations == 1)


def test_a_fault_on_an_imu_the_config_lacks_is_refused_by_the_batch() -> None:
    sc = known_scenarios(Settings(), MODEL)["step_15lb_imu1_stuck"]
    with pytest.raises(ConfigError, match=r"^scenarios\.step_15lb_imu1_stuck\.sensor\.stuck\.imu: expected an IMU"):
        run_batch("pid", MODEL, Settings(), _plants(), sc, SEEDS)


def test_the_fault_channel_over_rows_is_the_scalar_one_bit_for_bit() -> None:
    faults = faults_from_mapping("s", ALL_KINDS["sensor"])
    t = np.arange(251) * 0.1
    rng = np.random.default_rng(0)
    y = rng.standard_normal((251, 3))
    y[85:90, 1] = math.nan  # a row that is NaN before a held stuck value (9 s)
    rows, scalars = FaultChannel(faults, t), [FaultChannel(faults, t) for _ in range(3)]
    for k in range(t.size):
        got = rows(k, y[k])
        want = np.array([scalars[i](k, float(y[k, i])) for i in range(3)])
        assert isinstance(got, np.ndarray)
        assert got.shape == (3,)
        np.testing.assert_array_equal(got, want)
