"""The design review's linear loop against time-domain runs of the real controller, and its margins."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from cwstab.config import MPCSettings, ObserverSettings, Settings, WingSettings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.loop import (
    PlantBatch,
    closed_loop,
    discretize_batch,
    expm_batch,
    loop_matrices,
    model_batch,
    mpc_realisation,
    spectral_radii,
)
from cwstab.design.review import review_design, robustness_grid
from cwstab.design.review_text import review_markdown
from cwstab.errors import DesignError
from cwstab.model import DiscreteRollModel, RollModel

# no saturation in the linear loop: a limit the runs never reach
UNSATURATED = Settings(wing=WingSettings(tau_max_Nm=1e12))


def _design(model: RollModel, settings: Settings = UNSATURATED) -> EstimationMPCDesign:
    return design_estimation_mpc(model, settings)


def _plant_batch(dm: DiscreteRollModel, n: int) -> PlantBatch:
    """The taps of one plant written out from RollModel.discretize (independent of discretize_batch)."""
    W = np.zeros((1, n + 1, 2))
    W[0, dm.kd] += dm.B0
    if dm.frac > 0:
        W[0, dm.kd + 1] += dm.B1
    return PlantBatch(A=dm.A[None], W=W, Bw=dm.Bw[None], Ts=dm.Ts)


def _time_domain(
    design: EstimationMPCDesign, plant: DiscreteRollModel, theta0: float, wind: float, n_steps: int, gain: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Run the real EstimationMPC against the discrete plant; returns (θ, τ) per sample."""
    ctrl = EstimationMPC(design)
    x = np.array([theta0, 0.0])
    sent: list[float] = []
    thetas, taus = [], []
    for _ in range(n_steps):
        thetas.append(x[0])
        tau = ctrl.step(float(x[0]))
        sent.append(tau)
        k = len(sent) - 1

        def past(j: int, k: int = k) -> float:
            return sent[k - j] if k - j >= 0 else 0.0

        x = plant.A @ x + gain * (plant.B0 * past(plant.kd) + plant.B1 * past(plant.kd + 1)) + plant.Bw * wind
        taus.append(tau)
    return np.array(thetas), np.array(taus)


@pytest.mark.parametrize(
    ("design_model", "observer", "plant_model"),
    [
        (RollModel(), ObserverSettings(), RollModel()),
        (RollModel(Td=0.95), ObserverSettings(), RollModel(Td=0.95)),
        (RollModel(Td=0.0), ObserverSettings(wind_filter_tau_s=0.0), RollModel(Td=0.0)),
        (RollModel(), ObserverSettings(method="kalman"), RollModel()),
        # a plant unlike the design model: the controller keeps its design gains and delay
        (RollModel(), ObserverSettings(), RollModel(J=7000.0, K=22000.0, B=3500.0, Td=1.25)),
        (RollModel(Td=0.95), ObserverSettings(), RollModel(Td=0.8)),
        # the ramp wind model: a fourth observer state and the rate term of the prediction
        (RollModel(), ObserverSettings(disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85)), RollModel()),
        (
            RollModel(Td=0.95),
            ObserverSettings(disturbance="ramp", poles=(0.6, 0.7, 0.8, 0.9), rate_tau_s=0.5),
            RollModel(J=7000.0, K=22000.0, B=3500.0, Td=1.25),
        ),
        (
            RollModel(),
            ObserverSettings(disturbance="ramp", method="kalman", Q=(1e-4, 0.15, 3e8, 1e7), rate_tau_s=3.0),
            RollModel(),
        ),
    ],
)
def test_loop_matrix_reproduces_the_controller_in_closed_loop(
    design_model: RollModel, observer: ObserverSettings, plant_model: RollModel
) -> None:
    design = _design(design_model, dataclasses.replace(UNSATURATED, observer=observer))
    plant = plant_model.discretize(design.Ts)
    n = max(design.dm.n_buffer, plant.n_buffer)
    loop = closed_loop(mpc_realisation(design), _plant_batch(plant, n))
    M, E, r = loop.A[0], loop.B[0][:, loop.inputs.index("tau_w")], loop.C[loop.outputs.index("tau_m")]
    theta0, wind, steps = 0.02, 400.0, 150
    thetas, taus = _time_domain(design, plant, theta0, wind, steps)
    s = np.zeros(M.shape[0])
    s[0] = theta0
    lin_theta, lin_tau = [], []
    for _ in range(steps):
        lin_theta.append(s[0])
        lin_tau.append(r @ s)
        s = M @ s + E * wind
    assert np.max(np.abs(taus)) > 10.0  # the run is not trivially zero
    np.testing.assert_allclose(lin_tau, taus, rtol=0, atol=1e-9 * np.max(np.abs(taus)))
    np.testing.assert_allclose(lin_theta, thetas, rtol=0, atol=1e-9 * np.max(np.abs(thetas)))


def test_batch_discretisation_equals_the_model() -> None:
    rng = np.random.default_rng(4)
    J = rng.uniform(1e3, 1e4, 40)
    K = rng.uniform(0.0, 4e4, 40)
    B = rng.uniform(0.0, 5e3, 40)
    Td = rng.uniform(0.0, 1.5, 40)
    Td[:5] = [0.0, 0.1, 1.0, 0.3, 1.2]  # whole samples too
    batch = discretize_batch(J, K, B, Td, 0.1)
    for i in range(J.size):
        dm = RollModel(J[i], K[i], B[i], Td[i]).discretize(0.1)
        one = _plant_batch(dm, batch.n)
        np.testing.assert_allclose(batch.A[i], dm.A, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(batch.Bw[i], dm.Bw, rtol=1e-12, atol=1e-20)
        np.testing.assert_allclose(batch.W[i], one.W[0], rtol=1e-11, atol=1e-20)


def test_expm_batch_equals_scipy() -> None:
    rng = np.random.default_rng(1)
    M = rng.normal(size=(25, 4, 4)) * rng.uniform(0.01, 8.0, (25, 1, 1))
    got = expm_batch(M)
    for i in range(M.shape[0]):
        ref = scipy.linalg.expm(M[i])
        np.testing.assert_allclose(got[i], ref, rtol=1e-11, atol=1e-13 * np.abs(ref).max())


def test_nominal_loop_separates_observer_and_filter() -> None:
    """Separation principle: the nominal loop's eigenvalues contain the observer error eigenvalues and 1 − α."""
    poles = (0.5, 0.6 + 0.1j, 0.6 - 0.1j)
    s = dataclasses.replace(UNSATURATED, observer=ObserverSettings(poles=poles, wind_filter_tau_s=0.2))
    design = _design(RollModel(Td=0.93), s)
    review = review_design(design, s)
    eig = review.loop_eigenvalues
    for p in (*poles, 1.0 - design.wind_alpha):
        assert np.min(np.abs(eig - p)) < 1e-7, p
    assert review.observer_poles == poles
    np.testing.assert_allclose(
        np.sort_complex(review.observer_eigenvalues), np.sort_complex(np.array(poles)), atol=1e-9
    )


def test_unstable_nominal_design_is_an_error() -> None:
    # one-step horizon, no input weight: the output deadbeat cancels the zero of the fractional delay (outside |z| = 1)
    s = Settings(mpc=MPCSettings(Np=1, terminal_weight=1.0, q_theta=100.0, r_torque=1e-6))
    design = design_estimation_mpc(RollModel(Td=1.09), s)
    with pytest.raises(DesignError, match=r"unstable: spectral radius [0-9.]+ >= 1"):
        review_design(design, s)


# aggressive input weight: the default design (r_torque = 1) tolerates any extra delay up to the
# 20-sample search limit, so its delay margin is infinite and cannot show the boundary
AGGRESSIVE = Settings(wing=WingSettings(tau_max_Nm=1e12), mpc=MPCSettings(r_torque=0.1))


def test_default_design_tolerates_any_extra_delay_searched() -> None:
    review = review_design(_design(RollModel()), UNSATURATED)
    assert review.stable
    assert review.delay_margin_s == math.inf
    assert not review.fragile


def test_margins_are_the_stability_boundary() -> None:
    design = _design(RollModel(), AGGRESSIVE)
    review = review_design(design, AGGRESSIVE)
    assert review.stable
    ls = mpc_realisation(design)
    nominal = model_batch(design.model, design.Ts)

    def radius_gain(g: float) -> float:
        return float(spectral_radii(loop_matrices(ls, nominal, g))[0])

    g = review.gain_margin_up
    assert math.isfinite(g)
    assert g > 1.0
    assert radius_gain(g * (1 - 1e-4)) < 1.0 <= radius_gain(g * (1 + 1e-4))
    # everything between 1 and the margin is stable
    assert all(radius_gain(x) < 1.0 for x in np.linspace(1.0, g * (1 - 1e-4), 30))

    d = review.delay_margin_s
    assert 0.0 < d < math.inf

    def radius_delay(dt: float) -> float:
        plant = design.model.with_delay(design.model.delay + dt).discretize(design.Ts)
        n = max(plant.n_buffer, design.dm.n_buffer)
        return float(spectral_radii(loop_matrices(mpc_realisation(design), _plant_batch(plant, n)))[0])

    assert radius_delay(d * (1 - 1e-3)) < 1.0 <= radius_delay(d * (1 + 1e-3))
    m = review.delay_margin_samples
    assert all(radius_delay(j * design.Ts) < 1.0 for j in range(1, m + 1))
    assert radius_delay((m + 1) * design.Ts) >= 1.0


def test_gain_margin_shows_in_the_time_domain() -> None:
    """Just below the upper gain margin the real controller settles; just above it diverges."""
    design = _design(RollModel())
    g = review_design(design, UNSATURATED).gain_margin_up
    plant = design.dm
    _, below = _time_domain(design, plant, 0.01, 0.0, 2500, gain=0.85 * g)
    _, above = _time_domain(design, plant, 0.01, 0.0, 2500, gain=1.15 * g)
    early, late = slice(0, 500), slice(2000, 2500)
    assert np.abs(below[late]).max() < 1e-3 * np.abs(below[early]).max()
    assert np.abs(above[late]).max() > 10.0 * np.abs(above[early]).max()


def test_robustness_grid_points_and_warning() -> None:
    design = _design(RollModel())
    review = review_design(design, UNSATURATED)
    grid = review.grid
    assert grid.radius.shape == (7, 7, 7, 9)
    i1 = grid.J_factors.index(1.0)
    t0 = grid.Td_offsets.index(0.0)
    # default observer pole 0.75 = 1 − α of the wind filter: a Jordan block, whose eigenvalue moves by
    # ≈ sqrt(rounding) when the same loop is built with a longer buffer, hence 1e-5 rather than 1e-12
    assert grid.radius[i1, i1, i1, t0] == pytest.approx(review.spectral_radius, abs=1e-5)
    # two grid points recomputed one at a time from RollModel.scaled + discretize
    for idx in [(0, 6, 0, 8), (3, 2, 5, 1)]:
        i, j, k, t = idx
        plant = design.model.scaled(
            J=grid.J_factors[i], K=grid.K_factors[j], B=grid.B_factors[k], dTd=grid.Td_offsets[t] * design.Ts
        ).discretize(design.Ts)
        n = max(plant.n_buffer, design.dm.n_buffer)
        r = float(spectral_radii(loop_matrices(mpc_realisation(design), _plant_batch(plant, n)))[0])
        assert grid.radius[idx] == pytest.approx(r, abs=1e-5)
    has_warning = any("robustness-grid" in w for w in review.warnings)
    assert has_warning == (grid.n_unstable > 0)
    assert review.fragile == bool(review.warnings)
    text = review_markdown(review)
    assert f"{grid.worst_radius:.4f}" in text
    assert ("FRAGILE" in text) == review.fragile


def test_grid_leaves_out_negative_delays() -> None:
    design = _design(RollModel(Td=0.05))
    grid = robustness_grid(design)
    assert min(grid.Td_offsets) == -0.5
    assert grid.radius.shape[-1] == len(grid.Td_offsets)


@pytest.mark.parametrize("Td", [1.0, 0.95, 0.35, 0.0])
def test_delay_chain_eigenvalues_are_counted_as_exact_zeros(Td: float) -> None:
    """The predictor cancels the delay chain: n_buffer eigenvalues at exactly 0, returned by eigvals as a ring."""
    design = _design(RollModel(Td=Td), Settings())
    r = review_design(design, Settings())
    nb = design.dm.n_buffer
    assert r.loop_zero_eigenvalues == nb
    ring = np.abs(r.loop_eigenvalues[len(r.loop_eigenvalues) - nb :])
    assert np.all(ring < 0.05)  # rounding noise of a Jordan block, not dynamics
    if nb:
        assert float(ring.max()) > 1e-6  # ... which eigvals does not return as 0
        assert f"0 (× {nb})" in review_markdown(r)
    assert r.to_dict()["loop_zero_eigenvalues"] == nb
