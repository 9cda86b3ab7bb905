"""The paper's headline results, reproduced on the nominal wing (15 lb step, default IMU noise).

Each test prints the measured numbers (``pytest -s`` shows them); the limits are the paper's
claims as stated in issue 2: constrained MPC settles in at most 20 % of the PID's time and in
under 8 s, the PID takes over 30 s, the filtered wind estimate is within 5 % three seconds after
the step, and the unconstrained MPC settles close to the constrained one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cwstab.compare.page import compare_markdown
from cwstab.compare.run import CompareResult, run_compare
from cwstab.config import Settings
from cwstab.model import RollModel
from cwstab.units import lb_torque


@pytest.fixture(scope="module")
def step15() -> CompareResult:
    return run_compare(RollModel.nominal(), Settings(), scenarios=["step_15lb"])


def _settle(res: CompareResult, ctrl: str) -> float:
    return res.metrics[("step_15lb", ctrl)].settling_time_s


def test_constrained_mpc_settles_ten_times_faster_than_pid(step15: CompareResult) -> None:
    pid, con = _settle(step15, "pid"), _settle(step15, "mpc_constrained")
    print(f"\nstep_15lb settling: PID {pid:.1f} s, constrained MPC {con:.1f} s, ratio {con / pid:.3f}")
    assert pid > 30.0
    assert con < 8.0
    assert con <= 0.2 * pid


def test_unconstrained_mpc_settles_close_to_constrained(step15: CompareResult) -> None:
    con, unc = _settle(step15, "mpc_constrained"), _settle(step15, "mpc_unconstrained")
    iae_c = step15.metrics[("step_15lb", "mpc_constrained")].iae_m_s
    iae_u = step15.metrics[("step_15lb", "mpc_unconstrained")].iae_m_s
    print(f"\nstep_15lb: unconstrained {unc:.1f} s / IAE {iae_u:.4f} m·s; constrained {con:.1f} s / IAE {iae_c:.4f}")
    assert math.isfinite(unc)
    assert abs(unc - con) <= 0.25 * con
    assert iae_u >= iae_c * (1 - 1e-3)  # never meaningfully better than the constrained one


def test_filtered_wind_estimate_within_5_percent_three_seconds_after_the_step(step15: CompareResult) -> None:
    true = lb_torque(15.0, Settings().wing.arm_m)
    for ctrl in ("mpc_unconstrained", "mpc_constrained"):
        run = step15.runs[("step_15lb", ctrl)]
        k = int(np.argmin(np.abs(run.t - 13.0)))
        est = run.tau_w_hat[k]
        print(f"\n{ctrl}: filtered τ̂w at t = 13 s: {est:.1f} N·m vs true {true:.1f} N·m ({est / true - 1:+.1%})")
        assert abs(est - true) <= 0.05 * true


@pytest.mark.slow
def test_constrained_beats_clipped_unconstrained_where_the_limit_binds() -> None:
    """With the default weights the limit hardly binds; the study's aggressive weights make it bind
    for seconds, and there the constrained MPC is measurably better than the clipped one."""
    res = run_compare(
        RollModel.nominal(), Settings(), scenarios=["step_30lb"], controllers=["mpc_unconstrained", "mpc_constrained"]
    )
    assert res.study is not None
    r_aggr = min(res.study.r_values)
    mu = res.study.metrics[(r_aggr, "mpc_unconstrained")]
    mc = res.study.metrics[(r_aggr, "mpc_constrained")]
    print(
        f"\nstep_30lb, r_torque {r_aggr:g}: saturated {mu.saturated_frac:.1%} (clipped) vs "
        f"{mc.saturated_frac:.1%} (constrained); IAE {mu.iae_m_s:.4f} vs {mc.iae_m_s:.4f} m·s "
        f"({1 - mc.iae_m_s / mu.iae_m_s:+.1%}); settling {mu.settling_time_s:.1f} vs {mc.settling_time_s:.1f} s"
    )
    assert mu.saturated_frac > 0.1
    assert mc.saturated_frac > 0.05
    assert mc.iae_m_s <= 0.95 * mu.iae_m_s
    assert mc.settling_time_s < 8.0
    assert mc.qp_fallbacks == 0
    r0 = res.study.r_values[0]
    d_u = res.study.metrics[(r0, "mpc_unconstrained")]
    d_c = res.study.metrics[(r0, "mpc_constrained")]
    # the default weights keep the unconstrained MPC inside the limit: the QP buys (almost) nothing
    assert d_u.saturated_frac < 0.05
    assert abs(d_c.iae_m_s - d_u.iae_m_s) <= 0.02 * d_u.iae_m_s
    md = compare_markdown(res)
    assert "## Torque limit: when does the constrained MPC pay off? (step_30lb)" in md
    assert f"{100 * (1 - mc.iae_m_s / mu.iae_m_s):+.1f} % at r_torque = {r_aggr:g}" in md
