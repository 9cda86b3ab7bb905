"""The IMU estimator (``[observer] sensors = "all"``): the Kalman predictor on every channel, at the IMU rate.

Reference checks of issue 21 item 3: the vector gain is python-control's ``dlqe``; with the gyro's σ → ∞ the
design reduces to today's angle-only one; at one angle sample per period it *is* today's observer, number for
number; the bias state learns a 1 °/s gyro bias; the controller stays finite and within ±τmax whatever the
block holds; and the gyro buys the settling time it should (the closed loop, simulated).
"""

from __future__ import annotations

import math
from dataclasses import replace

import control
import numpy as np
import pytest

from cwstab.compare.run import run_compare
from cwstab.config import Settings
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.controllers.mpc.law import EstimationMPC
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.loop import closed_loop, mpc_realisation, plant_from_discrete
from cwstab.errors import DesignError
from cwstab.estimators.imu.design import design_imu_estimator
from cwstab.estimators.imu.observer import ImuObserver
from cwstab.estimators.observer import DisturbanceObserver
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import known_scenarios

SIGMA = math.radians(0.1)
GYRO_10HZ = 0.0099  # °/s per sample at 10 Hz: the PX4 test logs' gyro, averaged (docs/identify.md)


def imu_settings(channels: tuple[str, ...] = ("angle", "rate"), rate_hz: float | None = None, **imu: float) -> Settings:
    """The wing's settings with the IMU estimator (R = the angle's σ², a wind random walk of 1e3 (N·m)²/sample)."""
    s = Settings()
    obs = replace(s.observer, method="kalman", sensors="all", R=SIGMA**2, Q=(0.0, 0.0, 1e3))
    sens = SensorSettings(imu=(ImuSettings(channels=channels, rate_hz=rate_hz, **imu),))  # type: ignore[arg-type]
    return replace(s, observer=obs, sensors=sens)


def test_the_vector_gain_is_python_controls_dlqe() -> None:
    s = imu_settings(rate_sigma_deg_s=0.05, rate_bias_walk_deg_s_sqrt_s=0.01)
    d = design_imu_estimator(RollModel.nominal(), s, 0.1)
    A, C = d.aug.A, d.aug.C
    L, _, _ = control.dlqe(A, np.eye(A.shape[0]), C, d.Q, d.R)  # the predictor's gain, as ours
    ours = d.observer.L
    assert ours.shape == (4, 2)
    scale = np.abs(ours).max(axis=0)  # per channel (rad and rad/s columns)
    np.testing.assert_allclose(ours / scale, np.asarray(L) / scale, rtol=1e-9, atol=1e-9)


def test_a_useless_gyro_gives_todays_angle_only_design() -> None:
    model = RollModel.nominal()
    s_angle = replace(imu_settings(), sensors=Settings().sensors)
    today = design_estimation_mpc(model, replace(s_angle, observer=replace(s_angle.observer, sensors="angle")))
    noisy_gyro = design_imu_estimator(model, imu_settings(rate_sigma_deg_s=1e4), 0.1)
    L = noisy_gyro.observer.L
    np.testing.assert_allclose(L[:3, 0], today.observer.L, rtol=1e-5)
    assert np.abs(L[:3, 1]).max() * math.radians(1e4) < 1e-3 * np.abs(today.observer.L).max() * SIGMA


def test_one_angle_per_period_is_todays_observer_number_for_number() -> None:
    """The default sensors with ``observer.sensors = "all"``: equal to the angle observer, bit for bit."""
    s = replace(Settings(), observer=replace(Settings().observer, method="kalman"))
    model = RollModel.nominal()
    d0 = design_estimation_mpc(model, s)
    d1 = design_estimation_mpc(model, replace(s, observer=replace(s.observer, sensors="all")))
    assert d1.sensing is not None
    assert d1.sensing.ratio == 1
    o0, o1 = DisturbanceObserver(d0.estimator), ImuObserver(d1.sensing)
    rng = np.random.default_rng(3)
    for k in range(400):
        y = 0.02 * math.sin(k / 15) + SIGMA * rng.standard_normal()
        if 100 <= k < 130:  # a 3 s outage: a declared failure and its recovery
            y = math.nan
        o1.sense(np.array([[y]]))
        assert o0.observe(y) == o1.observe(y)
        np.testing.assert_array_equal(o1.x_hat, o0.x_hat)
        assert o1.tau_w_hat == o0.tau_w_hat
        tau = 400.0 * rng.standard_normal()
        t0, t1 = o0.guard(tau), o1.guard(tau)
        assert t0 == t1
        o0.update(t0)
        o1.update(t1)
    assert o1.gate.rejected == o0.gate.rejected > 0
    assert o1.gate.failures == o0.gate.failures == 1


@pytest.mark.parametrize("rate_hz", [None, 100.0])
def test_the_bias_state_learns_a_one_degree_per_second_gyro_bias(rate_hz: float | None) -> None:
    """At rest, a bias that grows after the start (0 → 1 °/s in 20 s; the start-up sample cannot give it) is learnt.

    A bias *step* is not (yet) told from a wind step: the rate's innovation moves τ̂w first (docs/control.md).
    """
    s = imu_settings(rate_hz=rate_hz, rate_sigma_deg_s=GYRO_10HZ)
    s = replace(s, observer=replace(s.observer, bias_tau_s=5.0))
    d = design_imu_estimator(RollModel.nominal(), s, 0.1)
    obs = ImuObserver(d)
    rng = np.random.default_rng(7)
    r, b = d.ratio, math.radians(1.0)
    seen = []
    for k in range(600):
        block = np.stack([SIGMA * rng.standard_normal(r), math.radians(GYRO_10HZ) * rng.standard_normal(r)], 1)
        block[:, 1] += b * np.clip((k + np.arange(1, r + 1) / r) / 200.0, 0.0, 1.0)
        obs.sense(block)
        obs.observe(0.0)
        obs.update(obs.guard(0.0))
        seen.append(obs.x_hat[-1])
    assert abs(seen[-1] - b) < 0.03 * b  # within 3 % 40 s after the drift ended (bias_tau_s = 5 s)
    assert obs.gate.rejected <= 2  # of 600·ratio·2 samples


def test_a_constant_gyro_bias_costs_nothing_in_closed_loop() -> None:
    """The wing starts at rest, so the gyro's first sample gives its bias: a 1 °/s bias does not move the run."""
    model = RollModel.nominal()
    runs = []
    for bias in (0.0, 1.0):
        s = imu_settings(rate_sigma_deg_s=GYRO_10HZ, rate_bias_deg_s=bias)
        ctrl = EstimationMPC(design_estimation_mpc(model, s))
        scen = replace(known_scenarios(s, model)["step_15lb"], duration_s=40.0)
        runs.append(simulate(ctrl, make_plant(model, s, 0.1), scen, s))
        assert runs[-1].rejected_samples == 0
        assert ctrl.estimator.x_hat[-1] == pytest.approx(math.radians(bias), abs=math.radians(0.01))
    np.testing.assert_allclose(runs[1].theta, runs[0].theta, atol=1e-3 * np.abs(runs[0].theta).max())


def test_whatever_the_block_holds_the_command_is_finite_and_bounded() -> None:
    s = imu_settings(rate_hz=100.0, rate_sigma_deg_s=0.03)
    d = design_estimation_mpc(RollModel.nominal(), s)
    ctrl = EstimationMPC(d)
    rng = np.random.default_rng(0)
    bad = [math.nan, math.inf, -math.inf, 1e30, -1e300, 0.0]
    for k in range(600):
        block = SIGMA * rng.standard_normal((10, 2))
        if k % 7 == 0:
            block[rng.integers(10), rng.integers(2)] = bad[k % len(bad)]
        if 200 <= k < 260:
            block[:] = math.nan  # both channels lost: the failure ramp
        ctrl.sense(block if k != 300 else np.zeros(3))  # a malformed block is a lost one
        u = ctrl.step(0.0)
        assert math.isfinite(u)
        assert abs(u) <= d.tau_max
    assert ctrl.sensor_failures >= 1


def test_the_gyro_settles_the_15_lb_step_sooner_than_todays_default() -> None:
    """Measured: default (pole placement, angle at 10 Hz) 3.6 s; angle + gyro at 10 Hz 2.3 s, less chatter."""
    model = RollModel.nominal()
    today = run_compare(model, Settings(), scenarios=["step_15lb"], controllers=["mpc_unconstrained"], workers=1)
    gyro = run_compare(
        model,
        imu_settings(rate_sigma_deg_s=GYRO_10HZ),
        scenarios=["step_15lb"],
        controllers=["mpc_unconstrained"],
        workers=1,
    )
    key = ("step_15lb", "mpc_unconstrained")
    t0, t1 = today.metrics[key].settling_time_s, gyro.metrics[key].settling_time_s
    assert t1 <= 0.85 * t0, (t0, t1)

    def chatter(run: object) -> float:
        t, u = run.t, run.tau_cmd  # type: ignore[attr-defined]
        return float(np.std(u[t > t[-1] - 15.0]))

    assert chatter(gyro.runs[key]) <= chatter(today.runs[key])


def test_the_review_closes_the_loop_at_the_control_rate_and_refuses_the_lifted_one() -> None:
    model = RollModel.nominal()
    d = design_estimation_mpc(model, imu_settings(rate_sigma_deg_s=GYRO_10HZ))
    loop = closed_loop(mpc_realisation(d), plant_from_discrete(d.dm))
    assert np.max(np.abs(np.linalg.eigvals(loop.A[0]))) < 1.0
    fast = design_estimation_mpc(model, imu_settings(rate_hz=100.0, rate_sigma_deg_s=0.03))
    with pytest.raises(DesignError, match="lifted realisation"):
        mpc_realisation(fast)


def test_the_new_observer_keys_keep_todays_settings_digest() -> None:
    """``observer.sensors``/``bias_tau_s`` at their defaults are left out of to_dict: old design.json still load."""
    from cwstab.config.settings import LATER_KEYS

    s = Settings()
    for (section, key), default in LATER_KEYS.items():
        assert getattr(getattr(s, section), key) == default
        assert key not in s.to_dict()[section]
    assert s.digest() == "08532ebf8ade929e"  # the default settings' digest before the keys existed (aa1b58d)
    assert imu_settings().digest() != s.digest()
    assert "sensors" in imu_settings().to_dict()["observer"]


def test_bad_estimator_settings_are_one_line_errors() -> None:
    model = RollModel.nominal()
    s = imu_settings()
    with pytest.raises(DesignError, match=r"observer\.method: observer\.sensors = 'all' needs 'kalman'"):
        design_imu_estimator(model, replace(s, observer=replace(s.observer, method="place")), 0.1)
    two = SensorSettings(
        imu=(ImuSettings(channels=("angle",), rate_hz=10.0), ImuSettings(channels=("rate",), rate_hz=20.0))
    )
    with pytest.raises(DesignError, match="one IMU rate"):
        design_imu_estimator(model, replace(s, sensors=two), 0.1)
