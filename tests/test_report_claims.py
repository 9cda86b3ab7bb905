"""The paper-claims table is computed from the data: a worse measurement flips a claim to "not met"."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cwstab.artifacts.metrics_csv import MetricsRecord
from cwstab.artifacts.trajectories_csv import Trajectory
from cwstab.metrics import METRIC_COLUMNS
from cwstab.report.claims import ClaimCriteria, compute_claims, estimator_errors

SCEN = ("step_15lb", "square_gust_15lb", "step_25lb", "step_30lb")
EDGES = {"step_15lb": (10.0,), "square_gust_15lb": (15.0, 40.0, 65.0, 90.0), "step_25lb": (10.0,), "step_30lb": (10.0,)}
END = {"step_15lb": 60.0, "square_gust_15lb": 115.0, "step_25lb": 60.0, "step_30lb": 60.0}
LEVEL = {"step_15lb": 367.0, "square_gust_15lb": 367.0, "step_25lb": 612.0, "step_30lb": 734.0}


def _row(sc: str, c: str, settle: float, iae: float) -> MetricsRecord:
    vals = dict.fromkeys(METRIC_COLUMNS, 0.0)
    peak = 0.2 if c == "pid" else 0.13  # the MPC's peak 35 % below the PID's: the peak claim met
    vals.update(settling_time_s=settle, peak_tip_m=peak, iae_m_s=iae, rms_tip_m=0.02, max_torque_Nm=700.0)
    return MetricsRecord(sc, c, vals)


def _metrics(**over: tuple[float, float]) -> dict[tuple[str, str], MetricsRecord]:
    base = {"pid": (math.inf, 1.5), "mpc_unconstrained": (4.0, 0.35), "mpc_constrained": (3.9, 0.34)}
    out = {}
    for sc in SCEN:
        for c, (ts, iae) in base.items():
            ts, iae = over.get(f"{sc}:{c}", (ts, iae))
            out[(sc, c)] = _row(sc, c, ts, iae)
    return out


def _traj(sc: str, bias: float = 0.0, lag_s: float = 0.5, noise: float = 5.0) -> Trajectory:
    t = np.arange(0.0, END[sc], 0.1)
    on = np.zeros_like(t)
    for i, e in enumerate(EDGES[sc]):
        on[t >= e] = 1.0 - (i % 2)
    tw = LEVEL[sc] * on
    est = np.zeros_like(t)
    for k in range(1, t.size):  # first-order tracking of the true torque
        est[k] = est[k - 1] + (0.1 / lag_s) * (tw[k - 1] - est[k - 1])
    est = est * (1.0 + bias) + np.random.default_rng(0).normal(0.0, noise, t.size)
    return Trajectory(sc, "mpc_constrained", t, np.zeros_like(t), -tw, tw, est)


def _trajs(**kw: float) -> dict[tuple[str, str], Trajectory]:
    return {(sc, "mpc_constrained"): _traj(sc, **kw) for sc in SCEN}


def _by_claim(claims: tuple, scenario: str, word: str) -> str:  # type: ignore[type-arg]
    (c,) = [c for c in claims if c.scenario == scenario and word in c.claim]
    return str(c.status)


def test_good_run_meets_every_claim() -> None:
    claims = compute_claims(_metrics(), _trajs(), EDGES)
    assert len(claims) == 10
    assert [c.status for c in claims] == ["met"] * 10, [(c.claim, c.measured) for c in claims]
    red = next(c for c in claims if c.scenario == "step_15lb" and "shorter" in c.claim)
    assert red.measured.startswith("≥ 92 %")  # PID not settled: lower bound 1 - 3.9/(50 - 1)


@pytest.mark.parametrize(
    ("over", "scenario", "word"),
    [
        ({"step_15lb:pid": (47.9, 1.5)}, "step_15lb", "PID does not settle"),
        ({"step_15lb:mpc_constrained": (9.5, 0.34)}, "step_15lb", "settles in about"),
        ({"square_gust_15lb:mpc_constrained": (math.inf, 0.34)}, "square_gust_15lb", "settles in about"),
        ({"step_15lb:pid": (15.0, 1.5)}, "step_15lb", "shorter"),
        ({"step_15lb:mpc_unconstrained": (4.0, 0.50)}, "step_15lb", "slightly worse"),
        ({"square_gust_15lb:mpc_unconstrained": (3.0, 0.34)}, "square_gust_15lb", "slightly worse"),
        ({"step_30lb:mpc_constrained": (3.9, 0.60)}, "step_30lb", "slightly worse"),
    ],
)
def test_worse_metric_flips_claim(over: dict[str, tuple[float, float]], scenario: str, word: str) -> None:
    assert _by_claim(compute_claims(_metrics(), _trajs(), EDGES), scenario, word) == "met"
    assert _by_claim(compute_claims(_metrics(**over), _trajs(), EDGES), scenario, word) == "not met"


def test_biased_or_slow_estimate_flips_estimator_claim() -> None:
    ok = compute_claims(_metrics(), _trajs(), EDGES)
    assert _by_claim(ok, "step_25lb", "estimator") == "met"
    for kw in ({"bias": 0.15}, {"lag_s": 2.0}, {"noise": 150.0}):
        bad = compute_claims(_metrics(), _trajs(**kw), EDGES)
        assert _by_claim(bad, "step_25lb", "estimator") == "not met", kw


def test_estimator_errors_measure_each_edge() -> None:
    errs = estimator_errors(_traj("square_gust_15lb", noise=0.0), EDGES["square_gust_15lb"], ClaimCriteria())
    assert [round(s) for s, _w, _t in errs] == [367, -367, 367, -367]
    for _s, worst, t_in in errs:
        assert worst < 0.01  # noise-free first-order lag of 0.5 s: e^-5 after 3 s (+ the 1-s average)
        assert 1.0 < t_in < 3.0


def test_missing_data_is_no_data_not_met() -> None:
    m = {k: v for k, v in _metrics().items() if k[0] != "square_gust_15lb"}
    claims = compute_claims(m, {}, {})
    status = {(c.scenario, c.claim): c.status for c in claims}
    assert status[("square_gust_15lb", "estimation-based MPC settles in about 6 s")] == "no data"
    assert status[("step_25lb", "the estimator tracks 500–600 N·m weight steps")] == "no data"
    assert status[("step_15lb", "estimation-based MPC settles in about 6 s")] == "met"


def test_criteria_are_validated_and_change_the_verdict() -> None:
    from cwstab.errors import ConfigError

    with pytest.raises(ConfigError, match=r"claims\.reduction_min"):
        ClaimCriteria(reduction_min=1.5)
    strict = dataclasses.replace(ClaimCriteria(), mpc_settle_max_s=3.0)
    assert _by_claim(compute_claims(_metrics(), _trajs(), EDGES, strict), "step_15lb", "settles in about") == "not met"
