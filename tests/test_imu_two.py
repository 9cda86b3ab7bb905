"""Two IMUs, one fault (issue 21 item 4): the estimator isolates the inconsistent IMU and continues on the other.

Two IMUs, each angle (σ 0.1°) + gyro (the PX4 logs' 0.0099 °/s per sample at 10 Hz; 0.0313 °/s at 100 Hz), at
10 Hz and at 100 Hz, the unconstrained MPC, the 15 lb step at t = 10 s, and the four fault scenarios of
:data:`cwstab.simulate.scenarios.IMU_FAULT_TABLES` (imu1 stuck 10 s, NaN 2 s, drifting 0.5 °/s, a 1 °/s gyro bias
step, each from t = 11 s, in the transient), cut to 27 s: each settles within 10 % of the fault-free two-IMU run,
stuck and NaN are isolated within 1 s, the command stays within 5 % τmax of the fault-free run's around the
isolation, never NaN nor beyond ±τmax. Both IMUs lost is today's failure ramp; N rows are N single runs.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_cli
from imu_helpers import both_imus_lost

from cwstab.artifacts.metrics_csv import HEADER, metrics_text, read_metrics
from cwstab.config import Settings
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.controllers.mpc.law import EstimationMPC
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.errors import ConfigError
from cwstab.estimators.imu.batch import BatchImuObserver
from cwstab.estimators.imu.observer import ImuObserver
from cwstab.metrics import compute_metrics
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import SimResult, make_plant, simulate
from cwstab.simulate.scenarios import Scenario, known_scenarios, scenario_from_mapping

SIGMA = math.radians(0.1)
GYRO = {10.0: 0.0099, 100.0: 0.0313}  # °/s per sample: the PX4 logs' at 10 Hz (docs/identify.md); × √10 at 100 Hz
FAULT_AT = 11.0
DURATION = 27.0


def two_imus(channels: tuple[str, ...] = ("angle", "rate"), n: int = 2, rate_hz: float = 100.0) -> Settings:
    s = Settings()
    obs = replace(s.observer, method="kalman", sensors="all", R=SIGMA**2, Q=(0.0, 0.0, 1e3))
    imu = ImuSettings(channels=channels, rate_hz=rate_hz, rate_sigma_deg_s=GYRO[rate_hz])
    return replace(s, observer=obs, sensors=SensorSettings(imu=(imu,) * n))


Setup = tuple[Settings, RollModel, EstimationMPCDesign]


def make_setup(rate_hz: float) -> Setup:
    s = two_imus(rate_hz=rate_hz)
    model = RollModel.nominal()
    return s, model, design_estimation_mpc(model, s)


@pytest.fixture(scope="module", params=[10.0, 100.0], ids=["10Hz", "100Hz"])
def setup(request: pytest.FixtureRequest) -> Setup:
    return make_setup(request.param)


def run(setup: Setup, scenario: str | Scenario, duration: float = DURATION) -> SimResult:
    s, model, d = setup
    sc = known_scenarios(s, model)[scenario] if isinstance(scenario, str) else scenario
    return simulate(EstimationMPC(d), make_plant(model, s, 0.1), replace(sc, duration_s=duration), s)


@pytest.fixture(scope="module")
def free(setup: Setup) -> SimResult:
    return run(setup, "step_15lb")


def test_the_fault_free_two_imu_run_isolates_nothing(free: SimResult) -> None:
    assert free.imu_isolations == 0
    assert free.imu_recoveries == 0
    assert free.imu_isolated is not None
    assert not free.imu_isolated.any()
    assert free.rejected_samples == 0


# scenario → (isolated within 1 s required, recovered by the end)
CASES = {
    "step_15lb_imu1_stuck": (True, True),
    "step_15lb_imu1_nan": (True, True),
    "step_15lb_imu1_drift": (False, False),
    "step_15lb_gyro1_bias": (False, False),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_one_faulty_imu_is_isolated_and_the_run_is_the_fault_free_one(setup: Setup, free: SimResult, name: str) -> None:
    soon, back = CASES[name]
    r = run(setup, name)
    tau_max = r.tau_max
    assert np.all(np.isfinite(r.tau_cmd))
    assert np.abs(r.tau_cmd).max() <= tau_max
    assert r.imu_isolated is not None
    iso = np.flatnonzero(r.imu_isolated != 0)
    assert iso.size, "never isolated"
    k = int(iso[0])
    assert set(np.unique(r.imu_isolated[iso]).tolist()) == {2}  # imu1 (bit 1), never the healthy imu0
    t_iso = r.t[k]
    assert t_iso >= FAULT_AT
    if soon:
        assert t_iso - FAULT_AT <= 1.0, t_iso
    assert r.imu_isolations == 1
    assert r.imu_recoveries == (1 if back else 0)
    assert r.sensor_failures == 0
    # the command around the isolation: within 5 % τmax of the fault-free run's (no jump at the switch)
    near = (r.t >= t_iso - 0.5) & (r.t <= t_iso + 0.5)
    dev = np.abs(r.tau_cmd - free.tau_cmd)[near].max()
    assert dev <= 0.05 * tau_max, dev
    s_free, s_fault = compute_metrics(free).settling_time_s, compute_metrics(r).settling_time_s
    assert s_fault <= 1.1 * s_free, (s_free, s_fault)


@pytest.mark.slow
def test_both_imus_lost_is_todays_failure_ramp() -> None:
    setup = make_setup(10.0)
    _, _, d = setup
    table = both_imus_lost()
    r = run(setup, scenario_from_mapping("both_lost", table), 19.5)
    assert r.sensor_failures == 1
    assert r.imu_isolations == 0  # neither has a healthy partner to be told from
    ramp = d.gate.ramp_step
    k0 = int(np.searchsorted(r.t, 14.0 + 2.0 - 1e-9))  # failure declared after failure_after_s = 2 s
    seg = r.tau_cmd[k0 : int(np.searchsorted(r.t, 19.0))]
    assert np.all(np.abs(np.diff(np.abs(seg))) <= ramp + 1e-9)
    assert np.all(np.diff(np.abs(seg)) <= 1e-9)  # towards zero
    assert np.all(np.isfinite(r.tau_cmd))
    assert np.abs(r.tau_cmd).max() <= r.tau_max


class _Recorder:
    """A controller that records the blocks it is handed and its estimator's state after each step."""

    def __init__(self, ctrl: EstimationMPC) -> None:
        self.ctrl = ctrl
        self.blocks: list[np.ndarray] = []
        self.masks: list[int] = []

    def __getattr__(self, name: str) -> object:
        return getattr(self.ctrl, name)

    def sense(self, block: np.ndarray) -> None:
        self.blocks.append(np.array(block, dtype=float))
        self.ctrl.sense(block)

    def step(self, y: float) -> float:
        u = self.ctrl.step(y)
        iso = self.ctrl.estimator.isolation  # type: ignore[attr-defined]
        self.masks.append(iso.mask)
        return u


@pytest.mark.slow
def test_n_batched_rows_are_n_single_runs() -> None:
    """At 100 Hz: ten fast samples per period, the rows isolating at different samples (different gains)."""
    s, model, d = make_setup(100.0)
    names = ["step_15lb_imu1_stuck", "step_15lb_gyro1_bias"]
    recs, results = [], []
    for name in names:
        rec = _Recorder(EstimationMPC(d))
        sc = replace(known_scenarios(s, model)[name], duration_s=12.5)
        results.append(simulate(rec, make_plant(model, s, 0.1), sc, s))  # type: ignore[arg-type]
        recs.append(rec)
    assert d.sensing is not None
    b = BatchImuObserver(d.sensing, len(names))
    iso = b.gate.isolation
    assert iso is not None
    for k in range(len(results[0].t)):
        b.sense(np.stack([r.blocks[k] for r in recs], axis=2))
        b.observe()
        assert iso.mask.tolist() == [r.masks[k] for r in recs]
        b.update(np.array([r.tau_cmd[k] for r in results]))
    assert iso.isolations.tolist() == [r.imu_isolations for r in results]
    for i, rec in enumerate(recs):
        # the rows' matrix products group differently than one row's: equal to rounding
        np.testing.assert_allclose(b.xh[:, i], rec.ctrl.estimator.x_hat, rtol=1e-12, atol=1e-15)


def test_a_gyro_bias_step_at_rest_no_longer_runs_the_estimate_away() -> None:
    """Open loop at rest: from one IMU a 1 °/s bias step cannot be told from wind (the estimate ran away); with two
    the differing gyro is isolated at once and the wind estimate stays within its noise."""
    d = design_estimation_mpc(RollModel.nominal(), two_imus(rate_hz=10.0)).sensing
    assert d is not None
    obs = ImuObserver(d)
    assert obs.isolation is not None
    rng = np.random.default_rng(0)
    sig = np.array([c.sigma for c in d.channels])
    wind = []
    for k in range(600):
        block = sig * rng.standard_normal((d.ratio, len(sig)))
        if k >= 100:
            block[:, d.channel_names.index("imu1.rate")] += math.radians(1.0)
        obs.sense(block)
        obs.observe(0.0)
        obs.update(0.0)
        wind.append(abs(obs.x_hat[2]))
    assert obs.isolation.mask == 2
    assert obs.isolation.isolations == 1
    assert max(wind[100:]) <= 2.0 * max(wind[:100])  # measured: 39 N·m against 27 N·m of noise before the step


def test_faults_without_imu_or_channel_keep_their_meaning() -> None:
    """Today's keys act on the control IMU's angle: the same run as naming imu 0's angle."""
    s, model = Settings(), RollModel.nominal()
    base = {"kind": "weight_steps", "duration_s": 15.0, "times_s": [2.0], "weights_lb": [15.0]}
    old = {"nan_bursts": {"times_s": [4.0], "durations_s": [1.0]}, "drifts": {"times_s": [6.0], "rates_per_s": [0.01]}}
    new = {k: {**v, "imu": 0, "channel": "angle"} for k, v in old.items()}
    runs = []
    for faults in (old, new):
        sc = scenario_from_mapping("x", {**base, "sensor": faults})
        runs.append(simulate(EstimationMPC(design_estimation_mpc(model, s)), make_plant(model, s, 0.1), sc, s))
    np.testing.assert_array_equal(runs[0].theta, runs[1].theta)
    assert runs[0].faulted_samples == runs[1].faulted_samples > 10
    assert runs[0].imu_isolations is None  # one IMU: no isolation counters


@pytest.mark.parametrize(
    ("sensor", "message"),
    [
        ({"stuck": {"times_s": [1.0], "durations_s": [1.0], "channel": "gyro"}}, "sensor.stuck.channel: expected one"),
        ({"stuck": {"times_s": [1.0], "durations_s": [1.0], "imu": 2}}, "sensor.stuck.imu: expected an IMU index"),
        ({"spikes": {"times_s": [1.0], "values_rad": [1.0], "imu": [0, 1]}}, "sensor.spikes.imu: expected one value"),
        ({"drifts": {"times_s": [1.0], "rates_per_s": [math.inf]}}, "sensor.drifts.rates_per_s: expected finite"),
    ],
)
def test_bad_fault_tables_are_one_line_errors(sensor: dict[str, object], message: str) -> None:
    table = {"kind": "weight_steps", "duration_s": 5.0, "times_s": [1.0], "weights_lb": [1.0], "sensor": sensor}
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        scenario_from_mapping("x", table)


def test_a_fault_on_an_imu_or_channel_the_config_lacks_is_refused_before_the_run() -> None:
    model = RollModel.nominal()
    s1 = Settings()  # one IMU, the angle only
    for name, msg in (("step_15lb_imu1_nan", r"sensor\.nan_bursts\.imu: expected an IMU the config declares"),):
        sc = known_scenarios(s1, model)[name]
        with pytest.raises(ConfigError, match=msg):
            simulate(EstimationMPC(design_estimation_mpc(model, s1)), make_plant(model, s1, 0.1), sc, s1)
    s2 = two_imus(channels=("angle",))
    sc = known_scenarios(s2, model)["step_15lb_gyro1_bias"]
    with pytest.raises(ConfigError, match=r"sensor\.bias_steps\.channel: IMU 1 measures angle"):
        simulate(EstimationMPC(design_estimation_mpc(model, s2)), make_plant(model, s2, 0.1), sc, s2)


def test_the_cli_names_the_missing_imu_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    argv = ["compare", "--scenario", "step_15lb_imu1_stuck", "--controller", "pid", "--out", str(out)]
    code, _, err = run_cli(argv, capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("cwstab: error: scenarios.step_15lb_imu1_stuck.sensor.stuck.imu:")
    assert not out.exists()


def test_metrics_csv_gains_the_imu_columns_only_with_two_imus(tmp_path: Path, free: SimResult) -> None:
    m2 = compute_metrics(free)
    m1 = replace(m2, imu_isolations=None, imu_recoveries=None)
    one = metrics_text([("step_15lb", "pid", m1)])
    assert one.splitlines()[0] == ",".join(HEADER)
    both = metrics_text([("step_15lb", "pid", m1), ("step_15lb", "mpc_unconstrained", m2)])
    assert both.splitlines()[0] == ",".join((*HEADER, "imu_isolations", "imu_recoveries"))
    assert both.splitlines()[1].endswith(",,")
    assert both.splitlines()[2].endswith(",0,0")
    path = tmp_path / "metrics.csv"
    path.write_text(both)
    rows = read_metrics(path)
    assert rows[1].imu_isolations == 0
    assert "imu_isolations" not in rows[0].values
