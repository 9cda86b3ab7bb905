"""The plant simulators against independent references (scipy lsim / expm, solve_ivp)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from cwstab.config import MotorSettings
from cwstab.model import RollModel, zoh
from cwstab.simulate.motors import MotorPlant, motor_max_torque, motor_steady_voltage, motor_time_constant
from cwstab.simulate.plant import ImuNoise, SimplePlant, delay_split, split_interval

TS = 0.1
ARM = 5.5
NOISELESS = ImuNoise(0.0, 0)


def _zero(t: np.ndarray) -> np.ndarray:
    return np.zeros_like(t)


def _run(plant: SimplePlant | MotorPlant, cmds: np.ndarray, tau_w=_zero) -> np.ndarray:
    """True θ at t_0 … t_n for the command sequence (θ at t_{k+1} after the k-th command)."""
    plant.reset(tau_w, cmds.size)
    out = [plant.theta]
    for u in cmds:
        plant.advance(float(u))
        out.append(plant.theta)
    return np.array(out)


def _step_response(model: RollModel, t: np.ndarray) -> np.ndarray:
    """θ(t) for a unit torque applied from t = 0 (exact, by the matrix exponential), rad/(N·m)."""
    A, Bc, _ = model.continuous()
    return np.array([zoh(A, Bc, float(tt))[1][0] if tt > 0 else 0.0 for tt in t])


def test_split_interval_cuts_at_the_switch() -> None:
    lengths, before = split_interval(0.1, 4, 0.037)
    assert lengths.sum() == pytest.approx(0.1, abs=1e-15)
    assert lengths.size == 5
    assert np.cumsum(lengths)[before][-1] == pytest.approx(0.037)
    lengths0, before0 = split_interval(0.1, 4, 0.0)
    assert lengths0.size == 4
    assert not before0.any()


def test_delay_split() -> None:
    assert delay_split(1.0, 0.1) == (10, 0.0)
    kd, f = delay_split(0.37, 0.1)
    assert kd == 3
    assert f == pytest.approx(0.07)


def test_no_delay_matches_scipy_lsim() -> None:
    """Zero delay, no noise, a held random command: θ at the samples equals scipy.signal.lsim."""
    model = RollModel(Td=0.0)
    plant = SimplePlant(model, TS, 1e9, NOISELESS, substeps=7)
    rng = np.random.default_rng(1)
    cmds = rng.uniform(-500, 500, 80)
    theta = _run(plant, cmds)
    A, Bc, C = model.continuous()
    sys = scipy.signal.StateSpace(A, Bc[:, None], C, np.zeros((1, 1)))
    t = np.arange(cmds.size + 1) * TS
    u = np.r_[cmds, cmds[-1]]
    _, y, _ = scipy.signal.lsim(sys, u, t, interp=False)
    np.testing.assert_allclose(theta, y, rtol=1e-9, atol=1e-12)


def test_fractional_delay_is_an_exactly_shifted_step() -> None:
    """Td = 0.37 s with Ts = 0.1 s: a held step from t = 0 acts from exactly t = 0.37 s."""
    model = RollModel(Td=0.37)
    plant = SimplePlant(model, TS, 1e9, NOISELESS, substeps=5)
    n = 60
    theta = _run(plant, np.full(n, 200.0))
    t = np.arange(n + 1) * TS
    ref = 200.0 * _step_response(model, t - 0.37)
    np.testing.assert_allclose(theta, ref, rtol=1e-9, atol=1e-13)
    assert np.all(theta[t <= 0.37 - 1e-9] == 0.0)


@settings(max_examples=25, deadline=None)
@given(
    Td=st.floats(0.0, 1.5, allow_nan=False),
    substeps=st.integers(1, 30),
    J=st.floats(0.5, 2.0),
    K=st.floats(0.0, 2.0),
)
def test_property_any_delay_and_substeps_give_the_shifted_step(Td: float, substeps: int, J: float, K: float) -> None:
    model = RollModel(J=6374.5 * J, K=25489.0 * K, B=3000.0, Td=Td)
    plant = SimplePlant(model, TS, 1e9, NOISELESS, substeps=substeps)
    n = 30
    theta = _run(plant, np.full(n, 100.0))
    t = np.arange(n + 1) * TS
    kd, f = delay_split(Td, TS)
    ref = 100.0 * _step_response(model, t - (kd * TS + f))
    np.testing.assert_allclose(theta, ref, rtol=1e-8, atol=1e-12 * max(1.0, float(np.abs(ref).max())))


def test_steady_state_is_torque_over_stiffness_and_saturates() -> None:
    model = RollModel()
    plant = SimplePlant(model, TS, 800.0, NOISELESS)
    theta = _run(plant, np.full(1000, 5000.0))  # clipped to 800 N·m
    assert plant.applied == 800.0
    assert theta[-1] == pytest.approx(800.0 / model.K, rel=1e-6)


def test_disturbance_enters_like_an_undelayed_torque() -> None:
    """A constant τw from t = 0 gives the same θ as the same command with zero delay."""
    model = RollModel()
    plant = SimplePlant(model, TS, 800.0, NOISELESS, substeps=3)
    theta_w = _run(plant, np.zeros(50), tau_w=lambda t: np.full_like(t, 300.0))
    plant0 = SimplePlant(model.with_delay(0.0), TS, 800.0, NOISELESS)
    theta_u = _run(plant0, np.full(50, 300.0))
    np.testing.assert_allclose(theta_w, theta_u, rtol=1e-10, atol=1e-14)


def test_plant_mismatch_changes_the_response() -> None:
    a = _run(SimplePlant(RollModel(), TS, 800.0, NOISELESS), np.full(1000, 300.0))
    b = _run(SimplePlant(RollModel().scaled(J=1.3, K=0.8), TS, 800.0, NOISELESS), np.full(1000, 300.0))
    assert b[-1] == pytest.approx(300.0 / (0.8 * RollModel().K), rel=1e-2)
    assert np.max(np.abs(a - b)) > 1e-3


def test_imu_noise_is_seeded_and_has_the_requested_sigma() -> None:
    sigma = math.radians(0.1)
    plant = SimplePlant(RollModel(), TS, 800.0, ImuNoise(sigma, 7))
    meas1 = [plant.reset(_zero, 5000)] + [plant.advance(0.0) for _ in range(5000)]
    meas2 = [plant.reset(_zero, 5000)] + [plant.advance(0.0) for _ in range(5000)]
    assert meas1 == meas2  # identical draws at every reset
    assert np.std(meas1) == pytest.approx(sigma, rel=0.05)
    other = SimplePlant(RollModel(), TS, 800.0, ImuNoise(sigma, 8))
    assert other.reset(_zero, 10) != meas1[0]


# ---------------------------------------------------------------- motor plant


def _motor_plant(substeps: int = 20, Tc: float | None = None) -> MotorPlant:
    m = MotorSettings() if Tc is None else MotorSettings(comm_delay_s=Tc)
    return MotorPlant(RollModel(), TS, 800.0, ARM, m, NOISELESS, substeps)


def test_default_motor_parameters_are_as_documented() -> None:
    m = MotorSettings()
    assert motor_max_torque(m, ARM) == pytest.approx(836.9, abs=1.0)
    for w in (m.idle_speed_rad_s, 625.0):
        assert 0.1 <= motor_time_constant(m, w) <= 0.2


@pytest.mark.parametrize("tau", [-650.0, -120.0, 0.0, 300.0, 800.0])
def test_motor_plant_steady_torque_equals_the_command(tau: float) -> None:
    plant = _motor_plant(substeps=10)
    _run(plant, np.full(150, tau))  # the last advance started from t = 14.9 s
    assert plant.applied == pytest.approx(tau, abs=1e-6 * 800.0)


def test_motor_plant_torque_moves_only_after_the_communication_delay() -> None:
    plant = _motor_plant(Tc=0.45)
    plant.reset(_zero, 40)
    torques = []
    for _ in range(40):
        plant.advance(500.0)
        torques.append(plant.applied)  # torque at t_k, k = 0 … 39
    t = np.arange(40) * TS
    assert np.all(np.abs(np.array(torques)[t <= 0.45]) < 1e-9)
    after = np.array(torques)[t >= 0.45 + 0.6]
    assert after[0] > 0.9 * 500.0  # motor lag ≈ 0.15 s
    assert after[-1] == pytest.approx(500.0, rel=2e-3)


@pytest.mark.slow
def test_motor_plant_matches_solve_ivp() -> None:
    """ETD2RK sub-steps vs a tight Radau solution of the same 6-state ODE (fractional Tc)."""
    m = MotorSettings(comm_delay_s=0.33)
    plant = MotorPlant(RollModel(), TS, 800.0, ARM, m, NOISELESS, 20)
    rng = np.random.default_rng(3)
    cmds = rng.uniform(-800, 800, 40)
    cmds[20:] = 0.0
    theta = _run(plant, cmds, tau_w=lambda t: np.where(t >= 0.5, 200.0, 0.0))
    volts = [plant.voltages(float(u)) for u in cmds]
    idle = float(motor_steady_voltage(m, m.idle_speed_rad_s))
    model = RollModel()

    def v_at(t: float) -> tuple[float, float]:
        j = math.floor((t - m.comm_delay_s) / TS + 1e-12)
        return volts[j] if 0 <= j < len(volts) else (idle, idle)

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        v1, v2 = v_at(t)
        tau_m = m.thrust_coeff * (z[4] ** 2 - z[2] ** 2) * ARM
        tau_w = 200.0 if t >= 0.5 else 0.0
        out = np.empty(6)
        out[0] = z[1]
        out[1] = (-model.K * z[0] - model.B * z[1] + tau_m + tau_w) / model.J
        for i, v in ((2, v1), (4, v2)):
            out[i] = (m.torque_constant * z[i + 1] - m.viscous_friction * z[i] - m.drag_coeff * z[i] ** 2) / (
                m.inertia_kgm2
            )
            out[i + 1] = (v - m.resistance_ohm * z[i + 1] - m.torque_constant * z[i]) / m.inductance_H
        return out

    plant.reset(_zero, 1)
    z = plant.state  # motors at idle, wing at rest
    ref = [z[0]]
    breaks = sorted({*(np.arange(41) * TS), *(m.comm_delay_s + np.arange(41) * TS), 0.5})
    breaks = [b for b in breaks if b <= 4.0 + 1e-12]
    for a, b in itertools.pairwise(breaks):
        mid = 0.5 * (a + b)
        sol = scipy.integrate.solve_ivp(
            lambda t, zz, mid=mid: rhs(mid, zz), (a, b), z, method="Radau", rtol=1e-10, atol=1e-12
        )
        z = sol.y[:, -1]
        if abs(b / TS - round(b / TS)) < 1e-9:
            ref.append(z[0])
    assert len(ref) == theta.size
    np.testing.assert_allclose(theta, ref, rtol=0, atol=2e-4 * np.max(np.abs(ref)))
