"""The joint causal limit of bench/sensors_joint_limit.py on a tiny case (today's angle at the control rate, short
scenarios, few taps): one Q for two scenarios is no faster than each scenario's own limit, it is feasible at a
large r, the Q found settles each scenario within r*·limit, and one bisection step below r* it is infeasible;
and the joint verdict of bench/bench_sensors_criteria.py."""

from __future__ import annotations

import math
from pathlib import Path
from types import ModuleType

import pytest
from module_helpers import load_module

from cwstab.config import Settings
from cwstab.limit import causal_limit
from cwstab.model import RollModel
from cwstab.simulate.scenarios import scenario_from_mapping

ROOT = Path(__file__).resolve().parents[1]
TAPS = 60
CAP = 22.6
GUST = scenario_from_mapping(
    "short_gust", {"kind": "cosine_gust", "duration_s": 12.0, "start_s": 1.0, "length_s": 4.0, "peak_kmh": 10.0}
)
STEP = scenario_from_mapping(
    "short_step", {"kind": "weight_steps", "duration_s": 10.0, "times_s": [1.0], "weights_lb": [15.0]}
)


def bench(name: str = "sensors_joint_limit") -> ModuleType:
    """bench/NAME.py as a module."""
    return load_module(ROOT / "bench" / f"{name}.py")


@pytest.mark.slow  # a dozen small SOCPs (7 s)
def test_joint_is_no_faster_than_each_limit_and_feasible_when_loose() -> None:
    mod = bench()
    settings, model = Settings(), RollModel.nominal()
    Ts = settings.mpc.Ts
    own = {sc.name: causal_limit(model, settings, sc, CAP, n_taps=TAPS).settling_time_s for sc in (GUST, STEP)}
    assert all(math.isfinite(t) and t > 0 for t in own.values())
    setup = mod.JointSetup(model, settings, ((GUST, own[GUST.name]), (STEP, own[STEP.name])), CAP, None, n_taps=TAPS)
    loose = mod.solve_at(setup, 3.0)
    assert loose.feasible
    # below the target's own limit (one sample less) no Q exists, whatever the other scenario asks
    assert not mod.solve_at(setup, (own[GUST.name] - Ts) / own[GUST.name]).feasible
    steps: list[object] = []
    r_star, best = mod.joint_bisect(setup, lo=0.5, hi=3.0, top=3.0, tol=0.1, report=steps.append)
    assert best is not None
    assert best.feasible
    assert best.r == r_star
    assert r_star >= 1.0 - Ts / min(own.values()) - 0.1  # the bisection started at 0.5: r* ≥ 1 is found
    settles = mod.socp_settles(best.problem, best.v)
    for (sc, lim), st in zip(setup.items, settles, strict=True):
        assert lim - 1e-9 <= st <= mod.samples(r_star * lim, Ts) * Ts + 1e-9, sc.name
    assert not mod.solve_at(setup, r_star - 0.1).feasible
    # the other scenario held at r*·limit: the target's least settle is within r*·limit too, and no less than its own
    t_s, pb, v = mod.target_given(setup, r_star, 3.0 * own[GUST.name])
    assert v is not None
    assert own[GUST.name] - 1e-9 <= t_s <= mod.samples(r_star * own[GUST.name], Ts) * Ts + 1e-9
    assert mod.socp_settles(pb, v)[0] <= t_s + 1e-9
    assert len(steps) >= 5


def test_joint_verdicts() -> None:
    b = bench("bench_sensors_criteria")
    assert b.joint_verdict(2.3, 2.0, 1.4) == "met at 1.15×"
    assert b.joint_verdict(2.5, 2.0, 1.4) == "out of reach jointly: judged at 1.05 × r* × limit = 2.94 s: met"
    assert b.joint_verdict(7.2, 4.6, 1.4).endswith("= 6.76 s: not met")
    assert b.joint_verdict(2.5, 2.0, 1.1) == "not met at 1.15× (jointly reachable: r* = 1.10)"
    assert b.joint_verdict(2.5, None, 1.4) == "—"
