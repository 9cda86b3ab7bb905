"""Controller behaviour: PID details, observer convergence, constrained vs explicit MPC."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cwstab.config import PIDSettings, SafetySettings, Settings
from cwstab.controllers.factory import build_controllers
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_cvxpy import CvxpyQP
from cwstab.controllers.pid import PID
from cwstab.design.bundle import design_estimation_mpc
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.safety import GateParams

NOMINAL = RollModel()


def _discrete_loop(ctrl: EstimationMPC | PID, tau_w: float, n: int, model: RollModel = NOMINAL) -> np.ndarray:
    """Noise-free loop on the exact discrete plant (enough for controller unit tests)."""
    dm = model.discretize(0.1)
    x = np.zeros(2)
    sent = [0.0] * (dm.kd + 2)
    ys = np.empty(n)
    for k in range(n):
        ys[k] = x[0]
        u = ctrl.step(float(x[0]))
        sent.insert(0, u)
        x = dm.A @ x + dm.B0 * sent[dm.kd] + dm.B1 * sent[dm.kd + 1] + dm.Bw * tau_w
        sent.pop()
    return ys


def _no_innovation_gate(Ts: float, tau_max: float) -> GateParams:
    return GateParams.from_settings(SafetySettings(innovation_gate_sigma=0.0), 0.0, Ts, tau_max)


def test_pid_integral_is_clamped_and_derivative_averaged() -> None:
    s = PIDSettings(Kp=0.0, Ki=1000.0, Kd=0.0, filter_tau_s=0.0)
    # the law itself: readings jump by up to 2 rad here, which the innovation gate would reject
    pid = PID(s, tau_max=500.0, gate=_no_innovation_gate(0.1, 500.0))
    for _ in range(1000):
        out = pid.step(-1.0)  # e = +1 rad for 100 s: unclamped I·Ki would be 1e5 N·m
    assert out == pytest.approx(500.0)
    # one sample of opposite error unwinds at once (the integral never went past the clamp)
    assert pid.step(1.0) == pytest.approx(500.0 - 1000.0 * 0.1 * 1.0, rel=1e-9)
    d = PID(PIDSettings(Kp=0.0, Ki=0.0, Kd=30.0, filter_tau_s=0.0), tau_max=1e9, gate=_no_innovation_gate(0.1, 1e9))
    outs = [d.step(y) for y in (0.0, -0.1, -0.2, -0.3)]
    # de = 0, 1, 1, 1 rad/s: averages 0, 0.5, 2/3, 1
    np.testing.assert_allclose(outs, [0.0, 15.0, 20.0, 30.0], rtol=1e-12)


def test_estimation_mpc_cancels_a_constant_wind_without_offset() -> None:
    ctrl = build_controllers(NOMINAL, Settings(), ["mpc_unconstrained"])["mpc_unconstrained"]
    assert isinstance(ctrl, EstimationMPC)
    ys = _discrete_loop(ctrl, tau_w=367.0, n=300)
    assert abs(ys[-1]) < 1e-6
    assert ctrl.tau_w_hat == pytest.approx(367.0, rel=1e-4)


def test_constrained_first_move_equals_explicit_when_bounds_inactive() -> None:
    design = design_estimation_mpc(NOMINAL, Settings())
    mpc_u = EstimationMPC(design)
    mpc_c = EstimationMPC(design, CvxpyQP(design.qp))
    assert mpc_c.qp is not None
    assert mpc_c.qp.problem.is_dpp()  # type: ignore[attr-defined]
    rng = np.random.default_rng(1)
    worst = 0.0
    for k in range(40):
        y = 1e-3 * np.sin(0.3 * k) + 1e-4 * rng.normal()
        uu, uc = mpc_u.step(y), mpc_c.step(y)
        assert mpc_c.last_U is not None
        assert np.max(np.abs(mpc_c.last_U - mpc_c.tau_w_hat)) < 0.9 * design.tau_max  # bounds inactive
        worst = max(worst, abs(uc - uu) / max(abs(uu), 1e-9))
    print(f"max relative difference constrained vs explicit first move: {worst:.2e}")
    assert worst < 1e-6


@pytest.mark.slow
def test_constrained_mpc_respects_the_torque_limit_when_it_binds() -> None:
    settings = Settings()
    settings = dataclasses.replace(settings, wing=dataclasses.replace(settings.wing, tau_max_Nm=450.0))
    ctrl = build_controllers(NOMINAL, settings, ["mpc_constrained"])["mpc_constrained"]
    assert isinstance(ctrl, EstimationMPC)
    dm = NOMINAL.discretize(0.1)
    x = np.zeros(2)
    sent = [0.0] * (dm.kd + 2)
    binding = 0
    for k in range(500):
        u = ctrl.step(float(x[0]))
        assert abs(u) <= 450.0 + 1e-9
        if ctrl.last_U is not None:
            applied_plan = ctrl.last_U - ctrl.tau_w_hat
            assert np.all(np.abs(applied_plan) <= 450.0 * (1 + 1e-5))
            binding += int(np.isclose(abs(applied_plan[0]), 450.0, rtol=1e-4))
        sent.insert(0, u)
        x = dm.A @ x + dm.B0 * sent[dm.kd] + dm.Bw * (500.0 if k >= 10 else 0.0)
        sent.pop()
    assert binding > 0
    assert ctrl.qp_fallbacks == 0
    # 500 N·m of wind against a 450 N·m limit: the best it can do leaves 50 N·m on the spring
    assert x[0] == pytest.approx(50.0 / NOMINAL.K, rel=2e-2)


def test_fractional_delay_controller_is_stable() -> None:
    model = NOMINAL.with_delay(1.04)
    ctrl = build_controllers(model, Settings(), ["mpc_unconstrained"])["mpc_unconstrained"]
    ys = _discrete_loop(ctrl, tau_w=300.0, n=300, model=model)  # type: ignore[arg-type]
    assert abs(ys[-1]) < 1e-6


def test_unknown_controller_name_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown"):
        build_controllers(NOMINAL, Settings(), ["lqg"])


def test_reset_restores_initial_behaviour() -> None:
    ctrl = build_controllers(NOMINAL, Settings(), ["pid", "mpc_unconstrained"])
    for c in ctrl.values():
        first = [c.step(0.01 * k) for k in range(20)]
        c.reset()
        again = [c.step(0.01 * k) for k in range(20)]
        assert first == again
