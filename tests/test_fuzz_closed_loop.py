"""Property: no controller output is ever non-finite or beyond ±τmax, whatever the sensor sends.

Every controller (PID, unconstrained MPC, constrained MPC through DAQP and through cvxpy) gets
arbitrary sequences of finite and non-finite readings; each command must be finite and within
±τmax, and the counters must add up. Controllers are built once per module (the QP is compiled
once) and reset before each example.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache

from fuzz_support import any_float, budget, record
from hypothesis import given
from hypothesis import strategies as st

from cwstab.config import SafetySettings, Settings, WingSettings
from cwstab.controllers.base import Controller
from cwstab.controllers.factory import build_controllers
from cwstab.model import RollModel

reading = st.one_of(
    any_float,
    st.floats(min_value=-0.2, max_value=0.2),
    st.sampled_from([0.0, 1.5707963267948966, 1.5707963267948968, -1.6, 1e35, 3.4e38]),
)
VARIANTS = ("default", "small_limit", "no_gate", "stale")


@cache
def _controllers(variant: str, backend: str) -> dict[str, Controller]:
    s = Settings()
    if variant == "small_limit":
        s = dataclasses.replace(s, wing=WingSettings(tau_max_Nm=5.0))
    elif variant == "no_gate":
        s = dataclasses.replace(s, safety=SafetySettings(innovation_gate_sigma=0.0, failure_after_s=0.3))
    elif variant == "stale":
        s = dataclasses.replace(s, safety=SafetySettings(stale_samples=2, reacquire_samples=1))
    s = dataclasses.replace(s, mpc=dataclasses.replace(s.mpc, qp_backend=backend))
    names = ["pid", "pid_ff", "mpc_unconstrained", "mpc_constrained"] if backend == "daqp" else ["mpc_constrained"]
    return build_controllers(RollModel(), s, names)


def _check(test: str, controllers: dict[str, Controller], tau_max: float, ys: list[float]) -> None:
    """Every controller on ``ys``: finite, bounded commands; one outcome line per example."""
    try:
        for ctrl in controllers.values():
            ctrl.reset()
            for y in ys:
                u = ctrl.step(y)
                assert math.isfinite(u), (ctrl.name, ys, u)
                assert abs(u) <= tau_max, (ctrl.name, ys, u)
            bad = sum(1 for y in ys if not (math.isfinite(y) and abs(y) <= math.pi / 2))
            assert ctrl.rejected_samples >= bad
    except BaseException as exc:
        record(test, exc)
        raise
    record(test)


@budget(25, 10000)
@given(variant=st.sampled_from(VARIANTS), ys=st.lists(reading, min_size=1, max_size=80))
def test_fast_controllers_never_leave_the_limits(variant: str, ys: list[float]) -> None:
    tau_max = 5.0 if variant == "small_limit" else 800.0
    _check("closed_loop_fast", _controllers(variant, "daqp"), tau_max, ys)


@budget(5, 600)
@given(variant=st.sampled_from(("default", "small_limit")), ys=st.lists(reading, min_size=1, max_size=12))
def test_cvxpy_constrained_mpc_never_leaves_the_limits(variant: str, ys: list[float]) -> None:
    tau_max = 5.0 if variant == "small_limit" else 800.0
    _check("closed_loop_cvxpy", _controllers(variant, "cvxpy"), tau_max, ys)
