"""The sensor gate and the command guard (cwstab.safety) in every Python controller.

Each test here reproduces a defect of issue 8 (a NaN latching, a solver exception escaping
``step()``, a spike accepted) on the real controllers and solvers.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cwstab.config import PIDSettings, SafetySettings, Settings
from cwstab.controllers.base import Controller
from cwstab.controllers.factory import build_controllers
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.pid import PID
from cwstab.design.bundle import design_estimation_mpc
from cwstab.model import RollModel
from cwstab.safety import GateParams, SensorGate

TAU_MAX = 800.0
BAD = (math.nan, math.inf, -math.inf, 1e30, -1e300, 5.0)


def _controllers(backend: str = "daqp") -> dict[str, Controller]:
    s = Settings()
    # the readings here are constant (noise-free): to the default stale rule a frozen sensor, so off
    mpc = dataclasses.replace(s.mpc, qp_backend=backend)
    s = dataclasses.replace(s, mpc=mpc, safety=SafetySettings(stale_samples=0))
    return build_controllers(RollModel(), s)


ALL = [
    ("pid", "daqp"),
    ("pid_ff", "daqp"),
    ("mpc_unconstrained", "daqp"),
    ("mpc_constrained", "daqp"),
    ("mpc_constrained", "cvxpy"),
]


@pytest.mark.parametrize(("name", "backend"), ALL)
@pytest.mark.parametrize("bad", BAD)
def test_one_bad_reading_never_latches_and_is_counted(name: str, backend: str, bad: float) -> None:
    """Issue 8: one NaN/inf/1e30 reading used to make every later command NaN (or raise, cvxpy)."""
    ctrl = _controllers(backend)[name]
    ctrl.reset()
    ys = [0.01] * 20 + [bad] + [0.01] * 30
    out = [ctrl.step(y) for y in ys]
    assert all(math.isfinite(u) and abs(u) <= TAU_MAX for u in out)
    assert ctrl.rejected_samples == 1
    assert ctrl.sensor_failures == 0
    ref = _controllers(backend)[name]
    ref.reset()
    clean = [ref.step(y) for y in [0.01] * 51]
    # the command after the fault returns to the fault-free one (the PID holds one sample)
    assert abs(out[-1] - clean[-1]) < 0.01 * TAU_MAX


@pytest.mark.parametrize(("name", "backend"), ALL)
def test_declared_failure_ramps_to_zero_and_recovers(name: str, backend: str) -> None:
    ctrl = _controllers(backend)[name]
    ctrl.reset()
    for _ in range(30):
        ctrl.step(0.02)
    last = ctrl.step(0.02)
    out = [ctrl.step(math.nan) for _ in range(120)]  # 12 s of NaN: failure after 2 s, 5 s ramp from τmax
    assert ctrl.sensor_failures == 1
    assert ctrl.rejected_samples == 120
    del last
    steps = np.abs(np.diff(out[18:]))  # from the 20th rejection (2 s) on: the ramp
    assert steps.max() <= TAU_MAX * 0.1 / 5.0 + 1e-9
    assert out[-1] == 0.0  # ramped to zero and stays there
    assert all(abs(u) <= TAU_MAX for u in out)
    after = [ctrl.step(0.02) for _ in range(10)]
    assert any(u != 0.0 for u in after)  # re-acquired: the law runs again
    assert ctrl.sensor_failures == 1


@pytest.mark.parametrize(("name", "backend"), ALL)
def test_a_reading_that_is_not_a_float_is_rejected(name: str, backend: str) -> None:
    ctrl = _controllers(backend)[name]
    ctrl.reset()
    for y in (10**400, "x", None, 0.01):
        u = ctrl.step(y)  # type: ignore[arg-type]
        assert math.isfinite(u)
    assert ctrl.rejected_samples == 3


def test_ramp_rate_during_a_failure() -> None:
    p = GateParams.from_settings(SafetySettings(), math.radians(0.1), 0.1, TAU_MAX)
    g = SensorGate(p)
    g.guard(700.0)
    for _ in range(p.fail_samples):
        g.accept(math.nan, 0.0)
    assert g.failed
    seq = [g.guard(700.0) for _ in range(60)]
    assert seq[0] == pytest.approx(700.0 - p.ramp_step)
    assert np.allclose(-np.diff(seq[:40]), p.ramp_step)
    assert seq[-1] == 0.0


def test_innovation_gate_rejects_an_in_bound_spike_and_reopens() -> None:
    p = GateParams.from_settings(SafetySettings(), math.radians(0.1), 0.1, TAU_MAX)
    g = SensorGate(p)
    assert g.accept(0.0, 0.0)
    assert not g.accept(0.5, 0.0)  # within ±π/2 but 0.5 rad off the prediction
    for k in range(p.reacquire - 1):
        assert not g.accept(0.5 + 1e-4 * (k + 1), 0.0)  # a real change: noisy, not bit-identical
    assert g.accept(0.5 + 1e-4 * p.reacquire, 0.0)  # after reacquire rejections the gate opens
    assert g.rejected == p.reacquire


def test_reopened_gate_needs_a_fresh_reading() -> None:
    """A reading stuck at an offset is not let through the re-opened gate (issue 19: 44 samples at τmax)."""
    p = GateParams.from_settings(SafetySettings(), math.radians(0.1), 0.1, TAU_MAX)
    assert p.stale == 7
    g = SensorGate(p)
    assert g.accept(0.0, 0.0)
    assert not any(g.accept(0.1, 0.0) for _ in range(50))  # stuck at 0.1 rad: never accepted
    assert g.failed
    assert g.accept(0.1001, 0.0)  # a fresh reading re-acquires
    off = SensorGate(GateParams.from_settings(SafetySettings(stale_samples=0), math.radians(0.1), 0.1, TAU_MAX))
    assert off.accept(0.0, 0.0)
    assert [off.accept(0.1, 0.0) for _ in range(6)] == [False] * 5 + [True]  # without stale detection


def test_stale_readings_are_rejected_when_configured() -> None:
    p = GateParams.from_settings(SafetySettings(stale_samples=3), math.radians(0.1), 0.1, TAU_MAX)
    g = SensorGate(p)
    res = [g.accept(0.01, 0.01) for _ in range(6)]
    assert res == [True, True, True, False, False, False]


def test_pid_rejected_spike_gives_no_derivative_kick() -> None:
    """A rejected reading used to make the next Euler difference span two samples over one Ts (2× kick)."""
    s = PIDSettings()
    gate = GateParams.from_settings(SafetySettings(), math.radians(0.1), s.Ts, TAU_MAX)
    ys = [0.02 * math.sin(0.3 * k) for k in range(60)]
    a, b = PID(s, TAU_MAX, gate), PID(s, TAU_MAX, gate)
    clean = [a.step(y) for y in ys]
    faulty = [b.step(1e30 if k == 20 else y) for k, y in enumerate(ys)]
    assert b.rejected_samples == 1
    # measured: 9.1 N·m off on the first sample after the spike before the gap was bridged, 1.5 N·m now
    assert max(abs(x - y) for x, y in zip(clean[21:], faulty[21:], strict=True)) < 3.0


class _Raising:
    """A QP path whose solver raises what real solvers raise on bad numerics."""

    def __init__(self, exc: BaseException) -> None:
        self.exc = exc

    def solve(self, F: object, tau_w_hat: float) -> None:
        raise self.exc


@pytest.mark.parametrize("exc", [RuntimeError("solver"), ArithmeticError("x"), ZeroDivisionError(), ValueError("v")])
def test_any_solver_exception_is_a_counted_fallback(exc: BaseException) -> None:
    """Issue 8: solver exceptions other than cvxpy's SolverError escaped step()."""
    design = design_estimation_mpc(RollModel(), Settings())
    qp = _Raising(exc)
    ctrl = EstimationMPC(design, qp)
    ref = EstimationMPC(design, None)
    for y in [0.0, 0.01, 0.02, 0.03]:
        u = ctrl.step(y)
        assert u == ref.step(y)  # the saturated explicit law
    assert ctrl.qp_fallbacks == 4


def test_cvxpy_path_with_a_non_finite_estimate_does_not_raise() -> None:
    """Issue 8: the cvxpy MPC raised 'Parameter value must be real' out of step() on one NaN."""
    ctrl = _controllers("cvxpy")["mpc_constrained"]
    assert isinstance(ctrl, EstimationMPC)
    ctrl.reset()
    ctrl.estimator.x_hat[:] = [math.nan, 0.0, 0.0]  # a state that cannot arise through step(): the last defence
    u = ctrl.step(0.01)
    assert math.isfinite(u)
    assert abs(u) <= TAU_MAX
    assert ctrl.qp_fallbacks == 1
    assert np.all(np.isfinite(ctrl.state_estimate))
