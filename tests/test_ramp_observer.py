"""The ramp wind model (``[observer] disturbance = "ramp"``): observer, prediction and what it buys."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cwstab.config import ObserverSettings, Settings, WingSettings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.design.bundle import design_estimation_mpc
from cwstab.errors import ConfigError, DesignError
from cwstab.estimators.registry import structure, structure_of
from cwstab.model import RollModel

RAMP = ObserverSettings(disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85), rate_tau_s=1e5, wind_filter_tau_s=0.0)
UNSATURATED = Settings(wing=WingSettings(tau_max_Nm=1e12))


def test_ramp_model_has_four_states_and_the_rate_persistence() -> None:
    dm = RollModel().discretize(0.1)
    aug = structure("ramp").augment(dm, ObserverSettings(disturbance="ramp", rate_tau_s=2.0))
    assert aug.n == 4
    assert aug.A.shape == (4, 4)
    assert aug.A[2, 3] == pytest.approx(0.1)
    assert aug.A[3, 3] == pytest.approx(math.exp(-0.05))
    assert aug.rate_beta == pytest.approx(math.exp(-0.05))
    assert structure("constant").augment(dm).n == 3
    assert structure("constant").augment(dm).rate_beta is None
    assert structure_of(aug) is structure("ramp")
    aug.check_observable()


def test_ramp_poles_are_placed_and_counted() -> None:
    d = design_estimation_mpc(RollModel(), dataclasses.replace(Settings(), observer=RAMP))
    np.testing.assert_allclose(np.sort(d.observer.error_eigenvalues.real), RAMP.poles, atol=1e-9)
    with pytest.raises(DesignError, match=r"observer.poles: expected 4 poles .*ramp.*got 3"):
        design_estimation_mpc(
            RollModel(), dataclasses.replace(Settings(), observer=ObserverSettings(disturbance="ramp"))
        )
    with pytest.raises(ConfigError, match=r"observer\.disturbance"):
        ObserverSettings(disturbance="quadratic")
    with pytest.raises(ConfigError, match=r"observer\.rate_tau_s"):
        ObserverSettings(disturbance="ramp", rate_tau_s=0.0)


@pytest.mark.parametrize("rate_tau_s", [0.5, 3.0, 1e5])
def test_rate_response_is_the_delay_chain_driven_by_the_predicted_ramp(rate_tau_s: float) -> None:
    """γ_r against a brute-force run of the discrete model with the wind τw(k+j) = c_j ṙ and no input."""
    s = dataclasses.replace(Settings(), observer=dataclasses.replace(RAMP, rate_tau_s=rate_tau_s))
    d = design_estimation_mpc(RollModel(Td=0.95), s)
    dm, Np, beta = d.dm, d.mpc.Np, math.exp(-d.Ts / rate_tau_s)
    assert d.mpc.gamma_rate is not None
    x = np.zeros(2)
    ys = []
    for j in range(dm.kd + Np):
        cj = dm.Ts * sum(beta**m for m in range(j))
        x = dm.A @ x + dm.Bw * cj
        ys.append(x[0])
    np.testing.assert_allclose(d.mpc.gamma_rate, ys[dm.kd :], rtol=1e-10, atol=1e-15)


def _ramp_run(observer: ObserverSettings, slope: float = 20.0, n: int = 900) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free unsaturated run on the nominal plant against a wind torque ramp of ``slope`` N·m/s."""
    d = design_estimation_mpc(RollModel(), dataclasses.replace(UNSATURATED, observer=observer))
    ctrl = EstimationMPC(d)
    dm = d.dm
    x = np.zeros(2)
    sent: list[float] = []
    thetas, errs = [], []
    for k in range(n):
        wind = slope * k * d.Ts
        thetas.append(x[0])
        tau = ctrl.step(float(x[0]))
        errs.append(ctrl.state_estimate[2] - slope * (k + 1) * d.Ts)  # x̂(k+1) estimates τw(k+1)
        sent.append(tau)

        def past(j: int, k: int = k) -> float:
            return sent[k - j] if k - j >= 0 else 0.0

        x = dm.A @ x + dm.B0 * past(dm.kd) + dm.B1 * past(dm.kd + 1) + dm.Bw * wind
    return np.array(thetas), np.array(errs)


def test_ramp_model_tracks_a_wind_ramp_the_constant_model_lags() -> None:
    theta_c, err_c = _ramp_run(ObserverSettings(poles=(0.7, 0.75, 0.8), wind_filter_tau_s=0.0))
    theta_r, err_r = _ramp_run(RAMP)
    tail = slice(-200, None)
    # the constant model lags a ramp by a constant error; the (persistent) ramp model removes it
    assert np.max(np.abs(err_c[tail])) > 10.0  # 21.7 N·m here
    assert np.max(np.abs(err_r[tail])) < 1e-3 * np.max(np.abs(err_c[tail]))
    # the roll offset shrinks to 2 % (the input weight still trades a little offset against torque)
    assert np.max(np.abs(theta_r[tail])) < 0.05 * np.max(np.abs(theta_c[tail]))
