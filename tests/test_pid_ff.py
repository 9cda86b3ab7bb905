"""``pid_ff``: the paper's PID plus the estimated-wind feed-forward, composed from the MPC's estimator."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cwstab.config import PIDSettings, Settings
from cwstab.controllers.factory import build_controllers
from cwstab.controllers.pid_ff import PIDFeedForward
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import select_scenarios


def _run(names: list[str], settings: Settings | None = None) -> dict[str, object]:
    s = settings or Settings()
    sc = select_scenarios(s, ["step_15lb"])[0]
    out = {}
    for n, c in build_controllers(RollModel.nominal(), s, names).items():
        out[n] = simulate(c, make_plant(RollModel.nominal(), s, c.Ts), sc, s)
    return out


def test_feed_forward_halves_the_pid_error_and_estimates_the_wind() -> None:
    runs = _run(["pid", "pid_ff"])
    pid, ff = runs["pid"], runs["pid_ff"]
    iae = {k: float(np.abs(r.tip).sum() * r.Ts) for k, r in runs.items()}  # type: ignore[attr-defined]
    assert iae["pid_ff"] < 0.6 * iae["pid"]  # measured: 0.775 vs 1.511 m·s
    late = ff.t > 30.0  # type: ignore[attr-defined]
    est, true = ff.tau_w_hat[late], ff.tau_w[late]  # type: ignore[attr-defined]
    assert abs(est.mean() - true.mean()) < 0.01 * true.mean()  # the IMU noise makes single samples scatter
    assert np.all(np.isnan(pid.tau_w_hat))  # type: ignore[attr-defined]


def test_uses_the_mpc_observer_and_the_pid_law() -> None:
    s = Settings()
    ctrl = build_controllers(RollModel.nominal(), s, ["pid_ff", "mpc_unconstrained"])
    ff, mpc = ctrl["pid_ff"], ctrl["mpc_unconstrained"]
    assert isinstance(ff, PIDFeedForward)
    np.testing.assert_array_equal(ff.estimator.design.observer.L, mpc.estimator.design.observer.L)  # type: ignore[attr-defined]
    # the command is the PID's output minus the estimate fed forward at that step
    pid = build_controllers(RollModel.nominal(), s, ["pid"])["pid"]
    for y in (0.0, 0.001, 0.002, 0.004):
        tau = ff.step(y)
        assert tau == min(max(pid.step(y) - ff.tau_w_hat, -800.0), 800.0)


def test_pid_at_another_rate_gets_its_own_estimator() -> None:
    s = dataclasses.replace(Settings(), pid=PIDSettings(Ts=0.05))
    ff = build_controllers(RollModel.nominal(), s, ["pid_ff"])["pid_ff"]
    assert ff.Ts == 0.05
    assert ff.estimator.design.dm.kd == 20  # type: ignore[attr-defined]


def test_sensor_faults_keep_the_command_finite_and_bounded() -> None:
    s = Settings()
    ff = build_controllers(RollModel.nominal(), s, ["pid_ff"])["pid_ff"]
    tau_max = s.wing.tau_max_Nm
    rng = np.random.default_rng(3)
    ys = list(rng.normal(0.0, 0.01, 200))
    ys[20:40] = [math.nan] * 20  # a 2 s burst: a declared failure
    ys[60] = 1e30
    ys[61] = -math.inf
    taus = [ff.step(y) for y in ys]
    assert all(math.isfinite(t) and abs(t) <= tau_max for t in taus)
    assert ff.rejected_samples >= 22
    assert ff.sensor_failures == 1
    assert math.isfinite(ff.tau_w_hat)
