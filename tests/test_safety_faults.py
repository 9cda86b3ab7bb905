"""Sensor-fault scenarios (cwstab.simulate.faults) and the closed-loop demonstration of issue 8."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from cwstab.config import Settings, load_settings
from cwstab.controllers.factory import build_controllers
from cwstab.errors import ConfigError
from cwstab.metrics import METRIC_COLUMNS, compute_metrics
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import SimResult, make_plant, simulate
from cwstab.simulate.faults import FaultChannel, faults_from_mapping
from cwstab.simulate.scenarios import BUILTIN_TABLES, Scenario, all_scenarios, scenario_from_mapping

TAU_MAX = 800.0
RUNS = [
    ("pid", "daqp"),
    ("pid_ff", "daqp"),
    ("mpc_unconstrained", "daqp"),
    ("mpc_constrained", "daqp"),
    ("mpc_constrained", "cvxpy"),
]
REACQUIRE_MPC = 40
"""Stated in docs/safety.md: samples after good readings return until the MPC torque is within 1 % τmax."""
REACQUIRE_PID = 200
"""The same for the PID (its integral mode is slow: it settles in ≈ 48 s)."""


def _scenario(sensor: dict[str, object], name: str = "x") -> Scenario:
    return scenario_from_mapping(name, {**BUILTIN_TABLES["step_15lb"], "sensor": sensor})


def _run(name: str, backend: str, scenario: Scenario) -> SimResult:
    s = Settings()
    s = dataclasses.replace(s, mpc=dataclasses.replace(s.mpc, qp_backend=backend))
    model = RollModel()
    ctrl = build_controllers(model, s, [name])[name]
    return simulate(ctrl, make_plant(model, s, ctrl.Ts), scenario, s)


def test_fault_channel_applies_every_kind() -> None:
    t = np.arange(20) * 0.1
    faults = faults_from_mapping(
        "s",
        {
            "nan_bursts": {"times_s": [0.2], "durations_s": [0.2]},
            "dropouts": {"times_s": [0.6], "durations_s": [0.2]},
            "spikes": {"times_s": [0.9], "values_rad": [5.0]},
            "stuck": {"times_s": [1.1, 1.5], "durations_s": [0.2, 0.2], "values_rad": [0.3, math.nan]},
            "bias_steps": {"times_s": [1.8], "values_rad": [0.01]},
        },
    )
    ch = FaultChannel(faults, t)
    y = [ch(k, 0.001 * k) for k in range(20)]
    assert math.isnan(y[2])
    assert math.isnan(y[3])
    assert y[4] == 0.004
    assert y[6] == y[7] == 0.005  # dropout repeats the last delivered value
    assert y[9] == pytest.approx(5.009)  # one-sample spike, added
    assert y[10] == 0.010
    assert y[11] == y[12] == 0.3
    assert y[15] == y[16] == 0.014  # stuck without a value: the value delivered before
    assert y[18] == pytest.approx(0.028)
    assert y[19] == pytest.approx(0.029)
    assert ch.corrupted == 2 + 2 + 1 + 4 + 2


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"gremlins": {}}, r"s\.gremlins: unknown fault kind"),
        ({"spikes": {"times_s": [1.0]}}, r"s\.spikes\.values_rad: missing"),
        ({"nan_bursts": {"times_s": [1.0, 2.0], "durations_s": [1.0]}}, r"durations_s: expected 2 values"),
        ({"nan_bursts": {"times_s": [-1.0], "durations_s": [1.0]}}, r"times_s: expected times >= 0"),
        ({"nan_bursts": {"times_s": [1.0], "durations_s": [0.0]}}, r"durations_s: expected times > 0"),
        ({"dropouts": {"times_s": [1e300], "durations_s": [1.0]}}, r"times_s: expected times >= 0 and <= 1e\+07"),
        ({"stuck": {"times_s": [1.0], "durations_s": [1.0], "oops": 1}}, r"stuck\.oops: unknown key"),
        ("nan", r"s: expected a table of fault kinds"),
    ],
)
def test_bad_fault_tables_name_the_key(table: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        faults_from_mapping("s", table)


def test_sensor_table_in_a_config_file(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        "[scenarios.faulty]\nkind = 'torque_steps'\nduration_s = 5\ntimes_s = [1]\ntorques_Nm = [100]\n"
        "[scenarios.faulty.sensor]\nnan_bursts = { times_s = [2.0], durations_s = [0.5] }\n"
        "spikes = { times_s = [3.0], values_rad = [inf] }\n",
        encoding="utf-8",
    )
    sc = all_scenarios(load_settings(cfg))["faulty"]
    r = _run("mpc_unconstrained", "daqp", sc)
    assert r.faulted_samples == 6
    assert r.rejected_samples == 6
    assert compute_metrics(r).rejected_samples == 6
    assert "rejected_samples" in METRIC_COLUMNS
    assert "sensor_failures" in METRIC_COLUMNS


@pytest.mark.slow
@pytest.mark.parametrize(("name", "backend"), RUNS)
def test_step_15lb_with_nan_burst_and_spike(name: str, backend: str) -> None:
    """Issue 8's demonstration: 1 s NaN at t = 12 s and a 1e30 spike at t = 20 s on step_15lb."""
    faulty = all_scenarios(Settings())["step_15lb_faults"]
    nan_only = _scenario({"nan_bursts": {"times_s": [12.0], "durations_s": [1.0]}})
    clean = all_scenarios(Settings())["step_15lb"]
    r, r_nan, r0 = (_run(name, backend, sc) for sc in (faulty, nan_only, clean))
    assert np.all(np.isfinite(r.tau_cmd))
    assert np.abs(r.tau_cmd).max() <= TAU_MAX
    assert r.rejected_samples == 11
    assert r.sensor_failures == 0
    m, m0 = compute_metrics(r), compute_metrics(r0)
    assert math.isfinite(m.settling_time_s)
    assert m.settling_time_s <= m0.settling_time_s + 1.0
    # the spike's own effect: the run with both faults against the run with the NaN burst only
    after = r.t >= 20.0
    assert np.abs(r.tip - r_nan.tip)[after].max() < 0.01
    # re-acquisition after the burst (good readings from t = 13 s): within 1 % of τmax of the fault-free torque
    k_back = round(13.0 / r.Ts)
    diff = np.abs(r_nan.tau_cmd - r0.tau_cmd)[k_back:]
    late = np.flatnonzero(diff > 0.01 * TAU_MAX)
    n_back = 0 if late.size == 0 else int(late[-1]) + 1
    assert n_back <= (REACQUIRE_PID if name.startswith("pid") else REACQUIRE_MPC)


@pytest.mark.parametrize(("name", "backend"), [("pid", "daqp"), ("pid_ff", "daqp"), ("mpc_constrained", "daqp")])
def test_reacquisition_at_rest(name: str, backend: str) -> None:
    """A 1 s NaN burst at t = 25 s (settled): back within 1 % of τmax of the fault-free torque in time."""
    r = _run(name, backend, _scenario({"nan_bursts": {"times_s": [25.0], "durations_s": [1.0]}}))
    r0 = _run(name, backend, all_scenarios(Settings())["step_15lb"])
    diff = np.abs(r.tau_cmd - r0.tau_cmd)[260:]
    late = np.flatnonzero(diff > 0.01 * TAU_MAX)
    assert (0 if late.size == 0 else int(late[-1]) + 1) <= (REACQUIRE_PID if name.startswith("pid") else REACQUIRE_MPC)
