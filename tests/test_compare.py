"""The closed loop and the comparison outputs (short scenarios so the suite stays fast)."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import cwstab.compare.outputs
from cwstab.artifacts.metrics_csv import HEADER as METRICS_HEADER
from cwstab.artifacts.trajectories_csv import HEADER as TRAJ_HEADER
from cwstab.compare.outputs import write_compare_outputs
from cwstab.compare.run import run_compare
from cwstab.config import Settings, SimSettings
from cwstab.controllers.base import ControllerBase
from cwstab.controllers.registry import CONTROLLER_NAMES
from cwstab.metrics import compute_metrics
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import scenario_from_mapping

SHORT = {
    "short_step": {"kind": "weight_steps", "duration_s": 12.0, "times_s": [2.0], "weights_lb": [15.0]},
    "step_25lb": {"kind": "weight_steps", "duration_s": 12.0, "times_s": [2.0], "weights_lb": [25.0]},
}


class Proportional(ControllerBase):
    """A test controller: τ = −Kp y, saturated, with a fixed 'estimate'."""

    def __init__(self, kp: float, tau_max: float, Ts: float = 0.1) -> None:
        self.kp, self.tau_max, self.Ts, self.name = kp, tau_max, Ts, "prop"
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def step(self, y: float) -> float:
        self.calls += 1
        return float(np.clip(-self.kp * y, -self.tau_max, self.tau_max))

    @property
    def tau_w_hat(self) -> float:
        return 1.0


def _settings(plant: str = "simple") -> Settings:
    return dataclasses.replace(Settings(), scenarios=SHORT, sim=SimSettings(plant=plant))


def test_simulate_records_a_consistent_run() -> None:
    s = _settings()
    sc = scenario_from_mapping("short_step", SHORT["short_step"])
    ctrl = Proportional(2000.0, 800.0)
    res = simulate(ctrl, make_plant(RollModel(), s, 0.1), sc, s)
    n = 121
    assert ctrl.calls == n
    assert res.t.shape == res.theta.shape == res.tau_applied.shape == (n,)
    np.testing.assert_allclose(res.tip, res.theta * 5.5)
    np.testing.assert_allclose(res.tau_w[res.t >= 2.0], 367.0, rtol=2e-3)
    # the plant applies the command issued Td = 1 s (10 samples) earlier
    np.testing.assert_allclose(res.tau_applied[10:], res.tau_cmd[:-10])
    assert np.all(res.tau_applied[:10] == 0.0)
    assert np.all(res.tau_w_hat == 1.0)
    assert res.step_ns.dtype == np.int64
    assert np.all(res.step_ns >= 0)
    # identical runs: the noise is seeded and redrawn identically at every reset
    res2 = simulate(ctrl, make_plant(RollModel(), s, 0.1), sc, s)
    np.testing.assert_array_equal(res.theta_meas, res2.theta_meas)


def test_simulate_progress_counts_every_sample() -> None:
    s = _settings()
    sc = scenario_from_mapping("short_step", SHORT["short_step"])
    seen: list[int] = []
    simulate(Proportional(1.0, 800.0), make_plant(RollModel(), s, 0.1), sc, s, progress=seen.append, progress_every=50)
    assert sum(seen) == 121
    assert seen[:2] == [50, 50]


@pytest.fixture(scope="module")
def result_simple():  # type: ignore[no-untyped-def]
    return run_compare(RollModel(), _settings(), ["short_step", "step_25lb"])


def test_run_compare_all_controllers(result_simple) -> None:  # type: ignore[no-untyped-def]
    r = result_simple
    assert r.controllers == CONTROLLER_NAMES  # every registered controller, in registry order
    n = len(CONTROLLER_NAMES)
    assert [sc for sc, _c, _m in r.rows()] == ["short_step"] * n + ["step_25lb"] * n
    for key, res in r.runs.items():
        assert r.metrics[key] == compute_metrics(res)
        assert np.isnan(res.tau_w_hat).all() == (key[1] == "pid")
        assert np.all(np.abs(res.tau_applied) <= 800.0 + 1e-9)
    # the estimation-based MPC beats the PID on the 15 lb step (the paper's point)
    assert r.metrics[("short_step", "mpc_constrained")].iae_m_s < r.metrics[("short_step", "pid")].iae_m_s


def test_outputs_have_the_exact_columns(tmp_path: Path, result_simple) -> None:  # type: ignore[no-untyped-def]
    paths = write_compare_outputs(result_simple, tmp_path / "out")
    names = sorted(p.name for p in paths)
    assert names == sorted(
        ["metrics.csv", "trajectories.csv", "compare.md", "compare_short_step.png", "compare_step_25lb.png"]
    )
    listed = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert listed == [".cwstab-manifest.json", *names]  # nothing else (no stage left)
    with open(tmp_path / "out" / "metrics.csv", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == METRICS_HEADER == (
        "scenario", "controller", "settling_time_s", "peak_tip_m", "iae_m_s", "rms_tip_m", "max_torque_Nm",
        "saturated_frac", "qp_fallbacks", "step_ms_median", "step_ms_p99", "rejected_samples", "sensor_failures",
    )  # fmt: skip
    assert len(rows) == 1 + 2 * len(CONTROLLER_NAMES)
    assert {r[1] for r in rows[1:]} == set(CONTROLLER_NAMES)
    with open(tmp_path / "out" / "trajectories.csv", encoding="utf-8") as fh:
        traj = list(csv.reader(fh))
    assert tuple(traj[0]) == TRAJ_HEADER
    assert len(traj) == 1 + 2 * len(CONTROLLER_NAMES) * 121
    assert float(traj[1][0]) == 0.0
    md = (tmp_path / "out" / "compare.md").read_text(encoding="utf-8")
    assert "![short_step](compare_short_step.png)" in md
    assert "| short_step | pid |" in md  # the one metrics table (cwstab.compare.table)
    assert "**Torque limit (step_25lb).**" in md
    png = (tmp_path / "out" / "compare_short_step.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_nothing_half_written_when_a_figure_fails(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    result_simple,  # type: ignore[no-untyped-def]
) -> None:
    def boom(*_a: object, **_k: object) -> None:
        raise RuntimeError("figure failed")

    monkeypatch.setattr(cwstab.compare.outputs, "compare_figure", boom)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError):
        write_compare_outputs(result_simple, out)
    assert list(tmp_path.iterdir()) == []  # no output directory was made and no stage is left


def test_motor_plant_compare_runs_and_stays_close_to_the_simple_plant() -> None:
    s = dataclasses.replace(_settings("motors"), noise=dataclasses.replace(Settings().noise, imu_sigma_deg=0.0))
    r = run_compare(RollModel(), s, ["short_step"], ["mpc_unconstrained"])
    assert r.plant == "motors"
    m = r.metrics[("short_step", "mpc_unconstrained")]
    assert math.isfinite(m.peak_tip_m)
    assert 0.05 < m.peak_tip_m < 0.3
