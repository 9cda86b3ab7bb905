"""The physical limit (cwstab.limit): the issue's numbers, a replay on the simulator, and a brute-force search."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
from cli_helpers import run_cli

from cwstab.artifacts.limit_csv import read_limit_csv, read_limit_trajectories
from cwstab.config import Settings
from cwstab.limit import LimitResult, limit_ratios, scenario_limit
from cwstab.metrics import settling_times
from cwstab.model import RollModel
from cwstab.simulate.plant import ImuNoise, SimplePlant
from cwstab.simulate.scenarios import builtin_scenarios

pytestmark = pytest.mark.slow  # the limit LPs on every scenario: make test, not make check

SETTINGS = Settings()
NOMINAL = RollModel.nominal()
SCEN = builtin_scenarios()


@pytest.fixture(scope="module")
def limits() -> dict[str, LimitResult]:
    return {n: scenario_limit(NOMINAL, SETTINGS, SCEN[n], 0.0) for n in ("step_15lb", "step_25lb", "step_30lb")}


@pytest.mark.parametrize(
    ("name", "settle", "peak"), [("step_15lb", 1.7, 0.105), ("step_25lb", 2.0, 0.183), ("step_30lb", 2.1, 0.222)]
)
def test_issue_numbers_on_the_nominal_wing(
    limits: dict[str, LimitResult], name: str, settle: float, peak: float
) -> None:
    lim = limits[name]
    assert lim.settling_time_s == pytest.approx(settle, abs=1e-6)
    assert lim.peak_tip_m == pytest.approx(peak, abs=1.5e-3)
    e = lim.edges[0]
    assert np.all(np.abs(e.tau_settle) <= SETTINGS.wing.tau_max_Nm * (1 + 1e-9))
    assert np.all(np.abs(e.tau_peak) <= SETTINGS.wing.tau_max_Nm * (1 + 1e-9))


def test_reaction_time_only_costs(limits: dict[str, LimitResult]) -> None:
    late = scenario_limit(NOMINAL, SETTINGS, SCEN["step_15lb"], 0.5)
    assert late.settling_time_s >= limits["step_15lb"].settling_time_s
    assert late.peak_tip_m > limits["step_15lb"].peak_tip_m
    # the torque cannot move before the reaction time: the commands up to t_e + 0.5 s hold (zero here)
    e = late.edges[0]
    assert np.all(e.tau_settle[e.t < 10.0 + 0.5 - 1e-9] == 0.0)


def test_replayed_on_the_simulator(limits: dict[str, LimitResult]) -> None:
    """The LP's command sequence, fed to the SimplePlant over the whole run, gives the same settle and peak."""
    sc = SCEN["step_15lb"]
    e = limits["step_15lb"].edges[0]
    Ts = SETTINGS.mpc.Ts
    n = round(sc.duration_s / Ts) + 1
    cmds = np.zeros(n)
    k0 = round(e.t[0] / Ts)
    cmds[k0 : k0 + e.t.size] = e.tau_settle
    plant = SimplePlant(NOMINAL, Ts, SETTINGS.wing.tau_max_Nm, ImuNoise(0.0, 0))
    plant.reset(lambda t: sc.tau_w(t, SETTINGS), n)
    theta = np.empty(n)
    for k in range(n):
        theta[k] = plant.theta
        plant.advance(float(cmds[k]))
    t = np.arange(n) * Ts
    tip = theta * SETTINGS.wing.arm_m
    sigma_tip = np.deg2rad(SETTINGS.noise.imu_sigma_deg) * SETTINGS.wing.arm_m
    times, _ = settling_times(t, tip, sc.edges(), sigma_tip)
    assert times[0] == pytest.approx(e.settling_time_s, abs=1e-9)
    np.testing.assert_allclose(tip[k0 : k0 + e.t.size], e.tip_settle, atol=1e-9)


def _fine_simulation(
    tau_w: float, cmds: np.ndarray, horizon_s: float, h: float = 0.01
) -> tuple[np.ndarray, np.ndarray]:
    """Independent integrator: scipy's ZOH at h = 10 ms, delay as a shift of the fine samples; rows = candidates."""
    Ts, Td = SETTINGS.mpc.Ts, NOMINAL.delay
    A, Bc, C = NOMINAL.continuous()
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, Bc[:, None], C, np.zeros((1, 1))), h, method="zoh")
    per = round(Ts / h)
    lag = round(Td / h)
    n_fine = round(horizon_s / h)
    u_fine = np.repeat(cmds, per, axis=1)[:, :n_fine]  # piecewise constant at Ts
    applied = np.zeros_like(u_fine)
    applied[:, lag:] = u_fine[:, : n_fine - lag]
    x = np.zeros((cmds.shape[0], 2))
    theta = np.empty((cmds.shape[0], n_fine // per))
    for k in range(n_fine):
        if k % per == 0:
            theta[:, k // per] = x[:, 0]
        x = x @ Ad.T + (applied[:, k] + tau_w)[:, None] * Bd[:, 0][None, :]
    return theta * SETTINGS.wing.arm_m, np.arange(theta.shape[1]) * Ts


@pytest.mark.parametrize("name", ["step_15lb", "step_30lb"])
def test_against_a_bang_bang_search(limits: dict[str, LimitResult], name: str) -> None:
    """No bang-bang-then-hold command found by exhaustive search beats the LP; the best comes close."""
    tau_w = float(SCEN[name].tau_w(np.array([20.0]), SETTINGS)[0])
    tmax = SETTINGS.wing.tau_max_Nm
    horizon = 25.0
    ns = round(horizon / SETTINGS.mpc.Ts)
    cands = []
    for n1 in range(16):
        for level in np.linspace(-tmax, tmax, 17):
            for n2 in range(8):
                u = np.full(ns, -tau_w)
                u[:n1] = -tmax
                u[n1 : n1 + n2] = level
                cands.append(u)
    U = np.array(cands)
    tip, t = _fine_simulation(tau_w, U, horizon)
    sigma_tip = np.deg2rad(SETTINGS.noise.imu_sigma_deg) * SETTINGS.wing.arm_m
    settle = np.array([settling_times(t, row, np.array([0.0]), sigma_tip)[0][0] for row in tip])
    peak = np.abs(tip).max(axis=1)
    lim = limits[name]
    best = float(np.min(settle))
    assert best >= lim.settling_time_s - 1e-9  # the LP is optimal over a superset of these commands
    assert best <= lim.settling_time_s + 0.3  # and the search gets close to it
    assert float(peak.min()) >= lim.peak_tip_m * (1 - 1e-6)
    assert float(peak.min()) <= lim.peak_tip_m * 1.03


def test_ratios() -> None:
    lim = [{"scenario": "s", "reaction_s": 0.1, "settling_time_s": 2.0, "peak_tip_m": 0.2}]
    lim.append({"scenario": "s", "reaction_s": 0.0, "settling_time_s": 1.0, "peak_tip_m": 0.1})
    rows = [{"scenario": "s", "controller": "c", "settling_time_s": 3.0, "peak_tip_m": 0.13}]
    rows.append({"scenario": "s", "controller": "d", "settling_time_s": math.inf, "peak_tip_m": 0.5})
    rows.append({"scenario": "other", "controller": "c", "settling_time_s": 3.0, "peak_tip_m": 0.13})
    r = limit_ratios(rows, lim)
    assert r[("s", "c")] == pytest.approx((3.0, 1.3))  # the oracle (smallest reaction) is the reference
    assert math.isinf(r[("s", "d")][0])
    assert ("other", "c") not in r


def test_cli_writes_the_artifacts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "lim"
    code, stdout, _ = run_cli(["limit", "--scenario", "step_15lb", "--reaction", "0", "--out", str(out)], capsys)
    assert code == 0
    assert "step_15lb" in stdout
    rows = read_limit_csv(out / "limit.csv")
    assert rows[0]["settling_time_s"] == pytest.approx(1.7, abs=1e-6)
    traj = read_limit_trajectories(out / "limit_trajectories.csv")
    assert ("step_15lb", 0.0) in traj
    assert (out / "limit.md").read_text(encoding="utf-8").startswith("# The physical limit")


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["limit", "--reaction", "-1"], "--reaction"),
        (["limit", "--scenario", "nope"], "nope"),
        (["limit", "--tau-max", "0"], "--tau-max"),
    ],
)
def test_cli_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    code, _, err = run_cli([*argv, "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    assert err.startswith("cwstab: error: ")
    assert needle in err
    assert err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_a_step_beyond_the_limit_never_settles() -> None:
    from cwstab.simulate.scenarios import scenario_from_mapping

    sc = scenario_from_mapping(
        "big", {"kind": "torque_steps", "duration_s": 30.0, "times_s": [5.0], "torques_Nm": [2000.0]}
    )
    lim = scenario_limit(NOMINAL, SETTINGS, sc, 0.0)
    assert math.isinf(lim.settling_time_s)
