"""Reference checks of the model, observer and MPC design against scipy and python-control."""

from __future__ import annotations

import dataclasses
import itertools

import control
import numpy as np
import pytest
import scipy.signal

from cwstab.config import MPCSettings, ObserverSettings, Settings
from cwstab.design.mpc import design_mpc
from cwstab.design.observer import dare_residual, design_observer, kalman_observer, place_observer
from cwstab.errors import DesignError, ModelError
from cwstab.estimators.constant import SPEC as CONSTANT
from cwstab.model import AugmentedModel, RollModel, zoh

NOMINAL = RollModel()


def test_zoh_matches_scipy_cont2discrete() -> None:
    A, Bc, C = NOMINAL.continuous()
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, Bc[:, None], C, np.zeros((1, 1))), 0.1, method="zoh")
    dm = NOMINAL.discretize(0.1)
    np.testing.assert_allclose(dm.A, Ad, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(dm.Bw, Bd[:, 0], rtol=1e-12)
    assert dm.kd == 10
    assert dm.frac == 0.0
    assert dm.n_buffer == 10


@pytest.mark.parametrize("Td", [0.0, 0.03, 0.5, 0.97, 1.0, 1.234])
def test_fractional_delay_chain_equals_continuous_delayed_step(Td: float) -> None:
    """A unit step command sent at k=0 gives, at every sample, the exact continuous response
    of the model to a step delayed by Td (the ZOH invariance, with a fractional delay)."""
    model = NOMINAL.with_delay(Td)
    dm = model.discretize(0.1)
    Az, Bz, _, Cz = dm.delay_chain()
    z = np.zeros(Az.shape[0])
    y = []
    for _ in range(40):
        y.append(float(Cz[0] @ z))
        z = Az @ z + Bz * 1.0
    A, Bc, _ = model.continuous()
    t = np.arange(40) * 0.1
    exact = []
    for tk in t:
        h = tk - Td
        exact.append(0.0 if h <= 0 else float(zoh(A, Bc, h)[1][0]))
    np.testing.assert_allclose(y, exact, rtol=1e-9, atol=1e-15)


def test_model_validation_names_parameter() -> None:
    with pytest.raises(ModelError, match="J"):
        RollModel(J=0.0)
    with pytest.raises(ModelError, match="K"):
        RollModel(K=-1.0)
    with pytest.raises(ModelError, match="Td"):
        RollModel(Td=float("nan"))
    with pytest.raises(ModelError, match="Td"):
        RollModel(Td=None).discretize(0.1)


@pytest.mark.parametrize("poles", [(0.65, 0.7, 0.75), (0.5, 0.5, 0.5), (0.6, 0.3 + 0.2j, 0.3 - 0.2j), (0.0, 0.1, -0.2)])
def test_pole_placement_gives_requested_eigenvalues(poles: tuple[complex, ...]) -> None:
    aug = CONSTANT.augment(NOMINAL.discretize(0.1))
    obs = place_observer(aug, poles)
    closed = aug.A - np.outer(obs.L, aug.C[0])
    # compare characteristic polynomials: eigenvalues of a repeated pole are ill-conditioned
    np.testing.assert_allclose(np.poly(closed), np.real(np.poly(np.array(poles))), rtol=0, atol=1e-8)
    if len(set(poles)) == len(poles):
        got = np.sort_complex(np.linalg.eigvals(closed))
        np.testing.assert_allclose(got, np.sort_complex(np.array(poles, dtype=complex)), atol=1e-8)


@pytest.mark.parametrize(
    ("poles", "msg"),
    [
        ((0.6, 0.7), "expected 3 poles"),
        ((0.6, 0.7, 1.0), "unit disc"),
        ((0.6, 0.3 + 0.2j, 0.3 + 0.1j), "no conjugate"),
    ],
)
def test_bad_poles_are_rejected(poles: tuple[complex, ...], msg: str) -> None:
    aug = CONSTANT.augment(NOMINAL.discretize(0.1))
    with pytest.raises(DesignError, match=msg):
        place_observer(aug, poles)


def test_kalman_gain_equals_python_control_dlqe_and_solves_dare() -> None:
    aug = CONSTANT.augment(NOMINAL.discretize(0.1))
    Q = np.diag([1e-4, 0.15, 3e8])
    obs = kalman_observer(aug, Q, 0.01)
    L_ref, _P_ref, _ = control.dlqe(aug.A, np.eye(3), aug.C, Q, np.array([[0.01]]))
    np.testing.assert_allclose(obs.L, np.asarray(L_ref)[:, 0], rtol=1e-8)
    assert obs.P is not None
    assert dare_residual(aug, obs.P, Q, 0.01) < 1e-9
    assert np.all(np.abs(obs.error_eigenvalues) < 1.0)


def test_kalman_rejects_bad_covariances() -> None:
    aug = CONSTANT.augment(NOMINAL.discretize(0.1))
    with pytest.raises(DesignError, match=r"observer\.Q.*semidefinite"):
        kalman_observer(aug, np.diag([1.0, -1.0, 1.0]), 0.01)
    with pytest.raises(DesignError, match=r"observer\.R"):
        kalman_observer(aug, np.diag([1.0, 1.0, 1.0]), 0.0)


def test_design_observer_dispatches_on_method() -> None:
    aug = CONSTANT.augment(NOMINAL.discretize(0.1))
    assert design_observer(aug, ObserverSettings(method="kalman")).method == "kalman"
    assert design_observer(aug, ObserverSettings(method="place")).method == "place"


def test_explicit_gain_is_first_row_of_minus_Hinv_GtQc() -> None:
    dm = NOMINAL.discretize(0.1)
    mpc = design_mpc(dm, MPCSettings(blocks=()))
    ref = -np.linalg.solve(mpc.H, mpc.G.T @ np.diag(mpc.Qc))
    np.testing.assert_allclose(mpc.k_first, ref[0], rtol=0, atol=1e-9 * np.abs(ref[0]).max())
    # with move blocking U = T w: the same optimum over the blocked plans, first row of -T (TᵀHT)⁻¹ TᵀGᵀQc
    blk = design_mpc(dm, MPCSettings())
    T = blk.blocking
    assert T.shape == (blk.Np, len(MPCSettings().blocks))
    H_full = mpc.H
    ref_b = -T @ np.linalg.solve(T.T @ H_full @ T, T.T @ mpc.G.T @ np.diag(mpc.Qc))
    np.testing.assert_allclose(blk.k_first, ref_b[0], rtol=0, atol=1e-9 * np.abs(ref_b[0]).max())
    np.testing.assert_allclose(blk.H, T.T @ H_full @ T, rtol=1e-12)
    # G is the forced response: simulate one unit pulse at u(k+j) through the delay chain
    Az, Bz, _, Cz = dm.delay_chain()
    j = 4
    z = np.zeros(Az.shape[0])
    ys = []
    for i in range(dm.kd + mpc.Np + 1):
        ys.append(float(Cz[0] @ z))
        z = Az @ z + Bz * (1.0 if i == j else 0.0)
    np.testing.assert_allclose(mpc.G[:, j], ys[dm.kd + 1 :], rtol=1e-12, atol=1e-18)


def test_explicit_gain_approaches_dlqr_as_horizon_grows() -> None:
    dm = NOMINAL.discretize(0.1)
    Az, Bz, _, Cz = dm.delay_chain()
    base = MPCSettings(terminal_weight=1.0, blocks=())  # the unblocked MPC tends to the LQR
    mpc0 = design_mpc(dm, base)
    q, r = mpc0.Qc[0], mpc0.Rc[0]
    K_lqr, _, _ = control.dlqr(Az, Bz[:, None], q * Cz.T @ Cz, np.array([[r]]))
    errs = []
    for Np in (5, 10, 20, 40):
        mpc = design_mpc(dm, dataclasses.replace(base, Np=Np))
        errs.append(np.linalg.norm(mpc.gain_z + np.asarray(K_lqr)[0]) / np.linalg.norm(K_lqr))
    assert all(b <= a for a, b in itertools.pairwise(errs)), errs
    assert errs[-1] < 1e-6, errs


def test_wind_feedforward_term_cancels_persistent_wind() -> None:
    """With feed-forward, a constant wind estimate adds nothing to the prediction past the delay
    when the wind has been cancelled all along (γ only carries the delay-period transient)."""
    dm = NOMINAL.discretize(0.1)
    mpc = design_mpc(dm, MPCSettings())
    # steady state: x = 0, buffer full of −τw (already cancelled) ⇒ F = 0
    tw = 367.0
    z = np.r_[0.0, 0.0, np.full(dm.n_buffer, -tw)]
    np.testing.assert_allclose(mpc.free_response(z, tw), 0.0, atol=1e-12)


def test_settings_with_integer_ts_mismatch_is_an_error() -> None:
    dm = NOMINAL.discretize(0.05)
    with pytest.raises(DesignError, match="Ts"):
        design_mpc(dm, Settings().mpc)


def test_unobservable_pair_is_reported() -> None:
    # every RollModel is observable from θ; a wind that does not enter the dynamics is not
    aug = CONSTANT.augment(NOMINAL.discretize(0.1))
    A = aug.A.copy()
    A[:2, 2] = 0.0
    blind = AugmentedModel(A, aug.B0, aug.B1, aug.C)
    with pytest.raises(ModelError, match="not observable"):
        blind.check_observable()
    with pytest.raises(ModelError, match="not observable"):
        place_observer(blind, (0.65, 0.7, 0.75))
