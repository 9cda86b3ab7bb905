"""The batched engine gives the single-run simulator's trajectories (1e-9 relative), all three controllers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cwstab.config import ObserverSettings, SafetySettings, Settings
from cwstab.controllers.factory import build_controllers
from cwstab.metrics import compute_metrics
from cwstab.metrics_batch import batch_metrics
from cwstab.model import RollModel
from cwstab.simulate.batch import (
    BatchGate,
    BatchSimplePlant,
    PlantBatch,
    make_batch_controller,
    run_batch,
)
from cwstab.simulate.closed_loop import simulate
from cwstab.simulate.plant import ImuNoise, SimplePlant
from cwstab.simulate.scenarios import select_scenarios

NAMES = ("pid", "mpc_unconstrained", "mpc_constrained")
SETTINGS = Settings()
SETTINGS = dataclasses.replace(SETTINGS, mpc=dataclasses.replace(SETTINGS.mpc, qp_backend="daqp"))
NOMINAL = RollModel.nominal()
RAMP = dataclasses.replace(
    SETTINGS, observer=ObserverSettings(disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85), rate_tau_s=2.0)
)
"""The ramp wind model (4 observer states, the γ_r term of the prediction)."""
WIND_MODELS = {"constant": SETTINGS, "ramp": RAMP}


def _plants(n: int, seed: int = 3) -> PlantBatch:
    rng = np.random.default_rng(seed)
    # delays on the sample grid, between grid points and on a sub-step boundary (1.005 s = 10 samples + 1 piece)
    Td = np.r_[1.0, 1.037, 1.005, rng.uniform(0.8, 1.2, n - 3)]
    return PlantBatch(
        NOMINAL.J * rng.uniform(0.7, 1.3, n),
        NOMINAL.K * rng.uniform(0.7, 1.3, n),
        NOMINAL.B * rng.uniform(0.7, 1.3, n),
        Td,
    )


def _single(
    name: str, plant: RollModel, seed: int, scenario_name: str, settings: Settings = SETTINGS
) -> tuple[object, object]:
    ctrl = build_controllers(NOMINAL, settings, [name])[name]
    sc = select_scenarios(settings, [scenario_name])[0]
    s = dataclasses.replace(settings, noise=dataclasses.replace(settings.noise, seed=seed))
    sim_plant = SimplePlant(plant, ctrl.Ts, settings.wing.tau_max_Nm, ImuNoise(np.deg2rad(0.1), seed), 20)
    res = simulate(ctrl, sim_plant, sc, s)
    return res, compute_metrics(res)


def _close(a: float, b: float, rel: float = 1e-9) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-12)


@pytest.mark.parametrize(
    ("name", "scenario", "wind"),
    [
        *((n, sc, "constant") for sc in ("step_30lb", "cosine_gust") for n in (*NAMES, "pid_ff")),
        # held steps; a smooth gust (per-row pieces); the ramp wind model's 4-state observer and γ_r term
        *((n, "step_30lb", "ramp") for n in ("mpc_unconstrained", "mpc_constrained", "pid_ff")),
        ("mpc_unconstrained", "cosine_gust", "ramp"),
    ],
)
def test_batch_equals_single_run(name: str, scenario: str, wind: str) -> None:
    settings = WIND_MODELS[wind]
    plants = _plants(4)
    seeds = np.array([11, 12, 13, 14])
    sc = select_scenarios(settings, [scenario])[0]
    br = run_batch(name, NOMINAL, settings, plants, sc, seeds)
    bm = batch_metrics(br)
    for i in range(plants.n):
        res, met = _single(name, plants.model(i), int(seeds[i]), scenario, settings)
        scale = float(np.max(np.abs(res.theta)))  # type: ignore[attr-defined]
        assert np.max(np.abs(br.theta[:, i] - res.theta)) <= 1e-9 * scale  # type: ignore[attr-defined]
        assert np.max(np.abs(br.tau_cmd[:, i] - res.tau_cmd)) <= 1e-9 * 800  # type: ignore[attr-defined]
        assert np.max(np.abs(br.tau_applied[:, i] - res.tau_applied)) <= 1e-9 * 800  # type: ignore[attr-defined]
        for col in ("settling_time_s", "peak_tip_m", "iae_m_s", "rms_tip_m", "max_torque_Nm", "saturated_frac"):
            assert _close(float(bm[col][i]), float(getattr(met, col))), (i, col)
        assert int(bm["qp_fallbacks"][i]) == met.qp_fallbacks  # type: ignore[attr-defined]
    if name == "mpc_constrained" and scenario == "step_30lb":
        assert br.qp_solves > 0  # the limit binds: DAQP was really used


def test_rows_do_not_depend_on_the_batch() -> None:
    """A row's trajectory is the same alone or among others (element-wise arithmetic per row)."""
    plants = _plants(6)
    seeds = np.arange(6) + 100
    sc = select_scenarios(SETTINGS, ["step_25lb"])[0]
    for name in ("pid", "mpc_unconstrained"):
        full = run_batch(name, NOMINAL, SETTINGS, plants, sc, seeds)
        part = run_batch(name, NOMINAL, SETTINGS, plants.take(slice(2, 4)), sc, seeds[2:4])
        assert np.array_equal(full.theta[:, 2:4], part.theta)


def _faulty_readings(n_rows: int, n: int, seed: int) -> np.ndarray:
    """Plausible readings with NaN, ±inf, 1e30, outliers and stuck runs mixed in."""
    rng = np.random.default_rng(seed)
    y = 0.01 * np.sin(np.arange(n)[:, None] * 0.07 + rng.uniform(0, 6, n_rows)) + 1e-3 * rng.standard_normal(
        (n, n_rows)
    )
    bad = rng.random((n, n_rows))
    y[bad < 0.03] = np.nan
    y[(bad >= 0.03) & (bad < 0.04)] = np.inf
    y[(bad >= 0.04) & (bad < 0.05)] = -1e30
    y[(bad >= 0.05) & (bad < 0.08)] += 0.3  # innovation outliers
    for r in range(n_rows):  # a long outage (declared failure, ramp) and a stuck sensor
        a = rng.integers(20, 150)
        y[a : a + 45, r] = np.nan
        b = rng.integers(160, 240)
        y[b : b + 8, r] = y[b, r]
    return y


@pytest.mark.parametrize(
    ("name", "wind"), [*((n, "constant") for n in (*NAMES, "pid_ff")), ("mpc_unconstrained", "ramp")]
)
def test_batch_controllers_follow_the_sensor_gate(name: str, wind: str) -> None:
    """Fed the same faulty readings, batched and scalar controllers return the same commands."""
    safety = SafetySettings(stale_samples=4)
    s = dataclasses.replace(WIND_MODELS[wind], safety=safety)
    n_rows, n = 4, 300
    y = _faulty_readings(n_rows, n, 7)
    batch = make_batch_controller(name, NOMINAL, s, n_rows)
    batch.reset()
    scalars = [build_controllers(NOMINAL, s, [name])[name] for _ in range(n_rows)]
    for c in scalars:
        c.reset()
    with np.errstate(invalid="ignore", over="ignore"):
        for k in range(n):
            tb = batch.step(y[k])
            ts = np.array([c.step(float(y[k, r])) for r, c in enumerate(scalars)])
            assert np.all(np.isfinite(tb))
            assert np.all(np.abs(tb) <= 800.0)
            np.testing.assert_allclose(tb, ts, rtol=1e-9, atol=1e-9)
    assert batch.rejected.tolist() == [c.rejected_samples for c in scalars]
    assert batch.failures.tolist() == [c.sensor_failures for c in scalars]
    assert min(batch.failures) >= 1  # the outage was declared a failure on every row


def test_gate_vector_matches_scalar_counters() -> None:
    from cwstab.safety import GateParams, SensorGate

    p = GateParams(theta_bound=1.0, gate=0.05, reacquire=3, stale=2, fail_samples=4, ramp_step=50.0, tau_max=800.0)
    y = _faulty_readings(3, 300, 1)
    pred = np.zeros(3)
    g = BatchGate(p, 3)
    scal = [SensorGate(p) for _ in range(3)]
    with np.errstate(invalid="ignore"):
        for k in range(300):
            ok = g.accept(y[k], pred)
            assert ok.tolist() == [s.accept(float(y[k, r]), 0.0) for r, s in enumerate(scal)]
            tau = g.guard(np.full(3, 700.0 if k % 2 else math.nan))
            assert tau.tolist() == [s.guard(700.0 if k % 2 else math.nan) for s in scal]


def test_fractional_delay_is_applied_exactly() -> None:
    """An open-loop torque step through the batched plant equals the analytic shifted step response."""
    plants = PlantBatch(np.full(2, NOMINAL.J), np.full(2, NOMINAL.K), np.full(2, NOMINAL.B), np.array([0.37, 1.0]))
    plant = BatchSimplePlant(plants, 0.1, 800.0, 20)
    n = 60
    plant.reset(lambda t: np.zeros_like(t), n, 0.0, np.zeros(2, dtype=np.int64))
    th = []
    for _ in range(n):
        th.append(plant.theta.copy())
        plant.advance(np.full(2, 100.0))
    theta = np.array(th)
    t = np.arange(n) * 0.1
    wn = math.sqrt(NOMINAL.K / NOMINAL.J)
    z = NOMINAL.B / (2 * math.sqrt(NOMINAL.K * NOMINAL.J))
    wd = wn * math.sqrt(1 - z * z)
    for col, Td in enumerate((0.37, 1.0)):
        s = np.clip(t - Td, 0.0, None)
        ref = 100.0 / NOMINAL.K * (1 - np.exp(-z * wn * s) * (np.cos(wd * s) + z * wn / wd * np.sin(wd * s)))
        np.testing.assert_allclose(theta[:, col], ref, rtol=0, atol=1e-12)
